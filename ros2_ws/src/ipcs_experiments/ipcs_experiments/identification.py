"""`ros2 run ipcs_experiments identify`: Section 3's identification on the suite, through the driver.

Two sessions, each a run of the suite without the controller: the rig (simulated here; the card on
the real rig), the driver (safety and limits on: soft limits, watchdog, over-stop and fall trips) and
the recorder; in lockstep the rig and the driver are composed in one process (python-can's virtual
bus) with the sequencer, the controller's stand-in that answers every /ipcs/state with an
/ipcs/command from `ipcs_identification.rig_friction.sequence` (ipcs_experiments.sequencer_node), so
a sample never leaves that process; in real time the rig and the driver are separate processes on
the CAN hub and the sequencer is a node in this process.

1. carts: the rod rests on both stops (on the real rig: the operator lays it on the stops or removes
   it); velocity-loop sweeps, then breakaway ramps;
2. joints: the pendulum hangs (the rig parameter `pendulum_hanging`); the carts pump each angle up
   to 16 deg, hold still during the free oscillation, damp it.

Each session's bag is read back as the model check's Recording and both are fitted by
`rig_friction.fit`; the identified parameter file and the report go to --out.
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import yaml

from ipcs_bringup.launcher import find_executable
from ipcs_bringup.processes import ProcessGroup, local_ros_domain
from ipcs_bringup.stack import HUB_PRIORITY, Stack
from ipcs_common import names
from ipcs_identification.model_check.data import load_recording, validate
from ipcs_identification.rig_friction.fit import IdentificationInputError, identify
from ipcs_identification.rig_friction.output import write_report
from ipcs_identification.rig_friction.sequence import CartPlan, CartSession, JointPlan, JointSession
from ipcs_model.params import RigParams, RigParamsError, default_params_path, dump_rig_params, load_rig_params
from ipcs_tools.recorder import SUBSCRIBER_NODE_NAME

from .fullstack import STARTUP_TIMEOUT_S, FullStackError, _check_children, start_managed_driver, wait_on_graph
from .sequencer_node import DONE_MARK, FAULT_MARK, PROGRESS_MARK, READY_MARK, REPORT_MARK, SequenceAnswer, write_plan
from .sequencer_node import NODE_NAME as SEQUENCER_NODE

PROGRAM = "identify"
STALL_TIMEOUT_S = 20.0
# Lockstep: how long the driver waits for the sequencer's answer to a sample (the rig waits longer:
# ipcs_bringup.suite.LOCKSTEP_RIG_ANSWER_TIMEOUT_S).
ANSWER_TIMEOUT_S = 10.0
DRIVER_NODE = names.DRIVER_NODE
RECORDER_NODE = SUBSCRIBER_NODE_NAME   # the recorder's node that subscribes
BAG_TOPICS = (names.STATE, names.COMMAND, names.DAC)
COMMAND_READERS = 2     # of the composed sequencer's command: the driver's and the recorder's subscription


@dataclass(frozen=True)
class SessionSpec:
    name: str
    initial_state: tuple[float, ...]
    hanging: bool
    operator: str           # what the operator of a real rig is told before the session


def sessions(params: RigParams) -> list[SessionSpec]:
    stop = math.radians(params.pendulum.stop_angle_deg)
    return [SessionSpec("carts", (0.0, 0.0, stop, stop, 0.0, 0.0, 0.0, 0.0), False,
                        "lay the rod on both stops (or remove it); carts at the table centre"),
            SessionSpec("joints", (0.0,) * 8, True, "hang the pendulum below the joint, at rest; carts at the centre")]


class StackProbe:
    """This process's node on the run's graph: waits for the other nodes and starts the driver."""

    def __init__(self, domain_id: int, node_name: str = "ipcs_identification_probe") -> None:
        from lifecycle_msgs.srv import ChangeState

        from ipcs_common.client import BackgroundNode

        self.ros = BackgroundNode(node_name, domain_id)
        self.node = self.ros.node
        self._change_state_type = ChangeState
        self.lifecycle = self.node.create_client(ChangeState, names.DRIVER_CHANGE_STATE)
        self.errors: list[str] = []

    def wait_graph(self, topic: str, node_name: str | None, publishers: bool, group: ProcessGroup, what: str) -> None:
        wait_on_graph(self.node, topic, node_name, publishers, STARTUP_TIMEOUT_S, group, what)

    def wait_node(self, name: str, group: ProcessGroup) -> None:
        deadline = time.monotonic() + STARTUP_TIMEOUT_S
        while name not in self.node.get_node_names():
            if time.monotonic() > deadline:
                raise FullStackError(f"node '{name}' did not appear within {STARTUP_TIMEOUT_S:g} s")
            _check_children(group)
            time.sleep(0.05)

    def start_driver(self, group: ProcessGroup, timeout: float = 30.0) -> None:
        start_managed_driver(self.lifecycle, self._change_state_type, timeout, group)

    def close(self) -> None:
        self.ros.close()


class Sequencer(StackProbe):
    """The controller's stand-in in this process (real time): one /ipcs/command per /ipcs/state."""

    def __init__(self, session, params: RigParams, domain_id: int) -> None:
        from ipcs_common import qos
        from ipcs_msgs.msg import ActuatorCommand, PendulumState

        super().__init__(domain_id, "ipcs_identification_sequencer")
        self.session = session
        self.answer = SequenceAnswer(session, params)
        self.sample_time_s = params.sample_time_s
        self._command_type = ActuatorCommand
        self.pub = self.node.create_publisher(ActuatorCommand, names.COMMAND, qos.STREAM)
        self.sub = self.node.create_subscription(PendulumState, names.STATE, self._on_state, qos.SENSOR_DATA)
        self.last_sample_wall = time.monotonic()
        self.ros.start("sequencer", self.errors.append)

    @property
    def fault(self) -> str:
        return self.answer.fault

    @property
    def armed_samples(self) -> int:
        return self.answer.armed_samples

    def _on_state(self, msg) -> None:
        self.last_sample_wall = time.monotonic()
        cmd = self._command_type()
        self.answer.command(msg, cmd)
        self.pub.publish(cmd)


def _overlay(path: Path, values: dict) -> str:
    path.write_text(yaml.safe_dump({"/**": {"ros__parameters": values}}, sort_keys=False))
    return str(path)


def _sequencer_lines(child, mark: str) -> list[str]:
    """The composed sequencer's log messages that start with `mark` (without the log prefix)."""
    if child.log_path is None or not child.log_path.exists():
        return []
    tag = f"{names.NAMESPACE.strip('/')}.{SEQUENCER_NODE}]: "
    lines = child.log_path.read_text(errors="replace").splitlines()
    return [line.split(tag, 1)[1] for line in lines if tag in line and line.split(tag, 1)[1].startswith(mark)]


def _wait_sequencer_line(composed, mark: str, group: ProcessGroup, what: str) -> None:
    deadline = time.monotonic() + STARTUP_TIMEOUT_S
    while not _sequencer_lines(composed, mark):
        if time.monotonic() > deadline:
            raise FullStackError(f"{what}: not seen after {STARTUP_TIMEOUT_S:g} s")
        _check_children(group)
        time.sleep(0.05)


def _wait_composed_exit(composed, group: ProcessGroup, timeout_s: float = 10.0) -> None:
    """The composed process ends itself once the recorder has left (exit 0); the stack's stop ends it else."""
    deadline = time.monotonic() + timeout_s
    while composed.process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    code = composed.process.poll()
    if code not in (0, None):
        raise FullStackError(f"the composed rig, driver and sequencer exited with code {code} after the session"
                             f"; its last output:\n{group.log_tail(composed, 8)}")


def _follow_composed(spec: SessionSpec, composed, group: ProcessGroup, say) -> None:
    """Until the composed rig, driver and sequencer end the session; relays its progress and its fault."""
    next_report = time.monotonic() + 5.0
    said = ""
    log_size, log_changed = -1, time.monotonic()
    while composed.process.poll() is None and not _sequencer_lines(composed, DONE_MARK):
        _check_children(group, allowed=("composed",))
        now = time.monotonic()
        size = composed.log_path.stat().st_size if composed.log_path is not None and composed.log_path.exists() \
            else 0
        if size != log_size:
            log_size, log_changed = size, now
        elif now - log_changed > STALL_TIMEOUT_S:
            raise FullStackError(f"the composed rig, driver and sequencer logged nothing for {STALL_TIMEOUT_S:g} s")
        if now >= next_report:
            progress = _sequencer_lines(composed, PROGRESS_MARK)
            if progress and progress[-1] != said:
                said = progress[-1]
                say(f"{spec.name}: {said[len(PROGRESS_MARK):]}")
            next_report = now + 5.0
        time.sleep(0.05)
    code = composed.process.poll()
    if code is not None and code != 0:
        faults = _sequencer_lines(composed, FAULT_MARK)
        if faults:
            raise FullStackError(faults[-1][len(FAULT_MARK):])
        tail = group.log_tail(composed, 8)
        raise FullStackError(f"the composed rig, driver and sequencer exited with code {code}"
                             + (f"; its last output:\n{tail}" if tail else ""))
    if not _sequencer_lines(composed, DONE_MARK):
        raise FullStackError("the composed rig, driver and sequencer ended before the session was done")
    for report in _sequencer_lines(composed, REPORT_MARK):
        say(f"{spec.name}: {report}")


def run_session(spec: SessionSpec, plan: CartPlan | JointPlan | None, known_file: str, rig_params_file: str | None,
                out_dir: Path, mode: str = "lockstep", seed: int = 0, say=print) -> Path:
    """One session on the suite without the controller; returns the bag directory.

    Parameters
    ----------
    spec : SessionSpec
        The session (its name selects CartSession or JointSession).
    plan : CartPlan | JointPlan | None
        The session's plan (None: the defaults).
    known_file : str
        The rig parameter file known before the identification (the sequence's masses and gains).
    rig_params_file : str | None
        The simulated rig's true parameter file (None: the rig node's own).
    out_dir : Path
        Gets rosbag2, logs/ and the overlay files; must not hold a bag.
    mode : str
        "lockstep": the rig, the driver and the sequencer composed in one process (one executor,
        python-can's virtual bus); "realtime": the rig and the driver as separate processes on the
        CAN hub, the sequencer in this process.
    seed : int
        The rig's noise seed.
    say : callable
        Gets the progress lines.

    Returns
    -------
    Path
        The session's bag directory.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    bag = out_dir / "rosbag2"
    if bag.exists():
        raise FullStackError(f"'{bag}' exists already; a bag is never overwritten")
    rig_values = {"initial_state": [float(v) for v in spec.initial_state], "seed": int(seed),
                  "hold_until_enabled": True, "pendulum_hanging": spec.hanging}
    if rig_params_file:
        rig_values["rig_params_file"] = str(rig_params_file)
    driver_values = {"autostart": False, "auto_arm": True, "lockstep_controller_wait_s": ANSWER_TIMEOUT_S,
                     "lockstep_controller_timeout_s": ANSWER_TIMEOUT_S}
    files = {"rig": (_overlay(out_dir / "rig_overlay.yaml", rig_values),),
             "driver": (_overlay(out_dir / "driver_overlay.yaml", driver_values),)}
    # Lockstep: the rig, the driver and the sequencer composed in one process (python-can's virtual bus,
    # no hub, one executor); the driver waits for the sequencer's answer to every sample (up to 10 s: with
    # the default 0.2 s, at load 10 it went on without three answers and the session ended 3 samples early),
    # so this changes only how fast it runs. Real time: the separate processes and the hub, as on the rig.
    composed = mode == "lockstep"
    stack = Stack(mode=mode, log_dir=out_dir / "logs", params_files=files,
                  hub_priority=0 if composed else HUB_PRIORITY)
    group = stack.group
    probe: StackProbe | None = None
    sequencer: Sequencer | None = None
    session_type = CartSession if spec.name == "carts" else JointSession
    with local_ros_domain(stack.domain_id):
        try:
            say(f"{spec.name}: operator: {spec.operator}")
            say(f"{spec.name}: starting rig, recorder and driver ({mode}, "
                + ("composed with the sequencer" if composed else "separate, CAN hub")
                + f", ROS domain {stack.domain_id})")
            if composed:
                probe = StackProbe(stack.domain_id)
                probe.ros.start("probe", probe.errors.append)
            else:
                stack.start_hub()
                known = load_rig_params(known_file)
                probe = sequencer = Sequencer(session_type(known, plan), known, stack.domain_id)
                stack.start("rig")
            recorder = group.start("recorder", [find_executable("ipcs_tools", "record"), "-o", str(bag), *BAG_TOPICS])
            probe.wait_node(RECORDER_NODE, group)
            if composed:
                plan_file = str(write_plan(plan, out_dir / "plan.yaml")) if plan is not None else ""
                child = stack.start_composed(
                    params={"sequencer": {"session": spec.name, "rig_params_file": str(known_file),
                                          "plan_file": plan_file, "command_readers": COMMAND_READERS}},
                    nodes=("rig", "driver", "sequencer"))
            else:
                stack.start("driver")
            probe.wait_graph(names.COMMAND, DRIVER_NODE, False, group, "the driver")
            # the recorder subscribes once the driver publishes: nothing of the session is missed
            probe.wait_graph(names.STATE, RECORDER_NODE, False, group, "the recorder following the driver")
            if composed:
                probe.wait_graph(names.STATE, SEQUENCER_NODE, False, group, "the sequencer")
                _wait_sequencer_line(child, READY_MARK, group, "the composed process matching the recorder")
            else:
                assert sequencer is not None
                deadline = time.monotonic() + STARTUP_TIMEOUT_S
                while sequencer.sub.get_publisher_count() == 0:
                    if time.monotonic() > deadline:
                        raise FullStackError("the driver's state publisher did not match")
                    _check_children(group)
                    time.sleep(0.05)
            time.sleep(0.3)
            probe.start_driver(group)
            if composed:
                _follow_composed(spec, child, group, say)    # the sequencer's "done": the lockstep stopped
            else:
                assert sequencer is not None
                _follow_sequencer(spec, sequencer, group, STALL_TIMEOUT_S, say)
                time.sleep(0.2)
            group.stop(recorder, timeout=15.0)
            if recorder.process.returncode not in (0, None):
                raise FullStackError(f"the recorder exited with code {recorder.process.returncode}")
            if composed:
                _wait_composed_exit(child, group)
        finally:
            stack.stop()
            if probe is not None:
                probe.close()
    return bag


def _follow_sequencer(spec: SessionSpec, sequencer: Sequencer, group: ProcessGroup, stall_timeout_s: float,
                      say) -> None:
    """Until this process's sequencer has run the session (real time); relays its progress."""
    session = sequencer.session
    next_report = 0.0
    while not session.done:
        _check_children(group)
        if sequencer.errors:
            raise FullStackError(sequencer.errors[0])
        if sequencer.fault:
            raise FullStackError(sequencer.fault)
        if time.monotonic() - sequencer.last_sample_wall > stall_timeout_s:
            raise FullStackError(f"no sample for {stall_timeout_s:g} s (phase '{session.phase}')")
        if time.monotonic() >= next_report:
            say(f"{spec.name}: {session.phase}: t = {sequencer.armed_samples * sequencer.sample_time_s:6.1f} s")
            next_report = time.monotonic() + 5.0
        time.sleep(0.05)
    failures = getattr(session, "failures", [])
    if failures:
        say(f"{spec.name}: {REPORT_MARK}{'; '.join(failures)}")


def run_identification(out_dir: Path, base_file: str | None = None, rig_params_file: str | None = None,
                       mode: str = "lockstep", seed: int = 0, cart_plan: CartPlan | None = None,
                       joint_plan: JointPlan | None = None, say=print) -> dict:
    """Both sessions through the driver, their bags, the fit, the parameter file and the report.

    Parameters
    ----------
    out_dir : Path
        Gets carts/rosbag2, joints/rosbag2 and the report (identified_params.yaml, report.md, ...).
    base_file : str, optional
        What is known before identification (default: the paper's file); its friction is not used
        by the sequence except as the fit's first guess of v_s.
    rig_params_file : str, optional
        The simulated rig's true parameters (default: the rig node's own).

    Returns
    -------
    dict
        The report's summary.
    """
    base = base_file or str(default_params_path())
    known = load_rig_params(base)
    bags = []
    for spec in sessions(known):
        plan = cart_plan if spec.name == "carts" else joint_plan
        bags.append(run_session(spec, plan, base, rig_params_file, out_dir / spec.name, mode, seed, say))
    recordings = [validate(load_recording(bag)) for bag in bags]
    result = identify(recordings, known)
    return write_report(result, base, out_dir)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog=PROGRAM, description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="identification_run", help="output directory (must not hold bags)")
    parser.add_argument("--params", help="base rig parameter file: what is known before (default: the paper's)")
    parser.add_argument("--rig-params", help="simulated rig: its true parameter file (default: the rig node's)")
    parser.add_argument("--mode", default="lockstep", choices=("lockstep", "realtime"))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--decay-s", type=float, default=JointPlan().decay_s, help="free oscillation per release")
    args = parser.parse_args(argv)
    if not (math.isfinite(args.decay_s) and args.decay_s > 0):
        parser.error(f"--decay-s: must be a positive number of seconds, got {args.decay_s:g}")
    if not 0 <= args.seed < 2 ** 31:
        parser.error(f"--seed: must be 0..{2 ** 31 - 1} (the rig's noise seed), got {args.seed}")
    started = time.monotonic()

    def stop(_signum, _frame):
        raise KeyboardInterrupt   # SIGTERM too stops the hub, rig, driver and recorder (finally blocks)

    signal.signal(signal.SIGTERM, stop)
    try:
        if args.rig_params:
            load_rig_params(args.rig_params)
        data = run_identification(Path(args.out), args.params, args.rig_params, args.mode, args.seed,
                                  joint_plan=JointPlan(decay_s=args.decay_s),
                                  say=lambda m: print(f"{PROGRAM}: {m}", file=sys.stderr, flush=True))
    except (IdentificationInputError, RigParamsError) as exc:
        print(f"{PROGRAM}: error: {str(exc).splitlines()[0]}", file=sys.stderr)
        return 2
    except FullStackError as exc:
        print(f"{PROGRAM}: run failed: {str(exc).splitlines()[0]}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"{PROGRAM}: interrupted; the processes were stopped", file=sys.stderr)
        return 130
    for name, b in data["branches"].items():
        print(f"{name}: Tc {b['coulomb_n']['value']:.4g} N, Ts {b['stiction_n']['value']:.4g} N, "
              f"v_s {b['stribeck_velocity_m_s']['value'] * 1e3:.3g} mm/s, "
              f"Td {b['viscous_n_s_per_m']['value']:.4g} N s/m")
    for angle, j in data["joints"].items():
        print(f"{angle}: jc {j['joint_coulomb_n']['value']:.4g} N, jd {j['joint_viscous_kg_per_s']['value']:.4g} kg/s")
    print(f"{PROGRAM}: {args.out}/identified_params.yaml, report.md ({time.monotonic() - started:.0f} s)",
          file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())


__all__ = ["run_identification", "run_session", "sessions", "dump_rig_params"]
