"""A node inside a program that is not a suite node (an experiment's conductor, a benchmark).

It lives in an rclpy context of its own, on the run's domain, and a daemon thread spins it with
spin_once (as `runner` does for the suite's nodes) until `close`.
"""

from __future__ import annotations

import threading
from collections.abc import Callable

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from ipcs_common.realtime import fifo_allowed, set_realtime_priority


class BackgroundNode:
    """One rclpy node in its own context, spun in a thread of its own once `start` is called."""

    def __init__(self, node_name: str, domain_id: int) -> None:
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = Node(node_name, context=self.context, start_parameter_services=False)
        self.executor = None
        self._running = False
        self._thread: threading.Thread | None = None
        self._on_error: Callable[[str], None] | None = None
        self._priority = 0

    def start(self, thread_name: str, on_error: Callable[[str], None] | None = None, executor=None,
              realtime_priority: int = 0) -> None:
        """Spin the node (a SingleThreadedExecutor unless `executor` is given) in a daemon thread.

        An exception while spinning stops the thread; `on_error` gets "thread_name: exception"
        (without it the exception is raised in the thread). `realtime_priority` > 0: SCHED_FIFO for
        the spinning thread and the process's DDS threads where the OS allows it (else normal
        scheduling, silently), so that a busy machine does not leave this node's callbacks behind.
        """
        self.executor = executor if executor is not None else SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._on_error = on_error
        self._running = True
        self._priority = realtime_priority if fifo_allowed(realtime_priority) else 0
        self._thread = threading.Thread(target=self._spin, name=thread_name, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        if self._priority:
            set_realtime_priority(self._priority, self.node.get_logger(), with_middleware=True)
        while self._running and self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception as exc:  # a shutdown race must not kill the run silently
                if not self._running:
                    return
                if self._on_error is None:
                    raise
                self._on_error(f"{threading.current_thread().name}: {exc}")
                return

    def close(self) -> None:
        """Stop spinning, destroy the node and shut its context down."""
        self._running = False
        if self._thread is not None:
            self._thread.join(2.0)
        try:
            if self.executor is not None:
                self.executor.shutdown(timeout_sec=0)
            self.node.destroy_node()
        finally:
            rclpy.try_shutdown(context=self.context)
