"""`ros2 run ipcs_experiments identify`: Section 3's identification on the suite, through the driver.

Two sessions, each a run of the suite without the controller: the rig (simulated here; the card on
the real rig), the driver (safety and limits on: soft limits, watchdog, over-stop and fall trips) and
the recorder; in lockstep the rig and the driver are composed in one process (python-can's virtual
bus), in real time they are separate processes on the CAN hub. The sequencer node in this process takes the
controller's place: it answers every /ipcs/state with an /ipcs/command, from
`ipcs_identification.rig_friction.sequence`.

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

PROGRAM = "identify"
ARMED = 2
FAULT_STATES = (3, 4)
STALL_TIMEOUT_S = 20.0
DRIVER_NODE = names.DRIVER_NODE
RECORDER_NODE = SUBSCRIBER_NODE_NAME   # the recorder's node that subscribes
BAG_TOPICS = (names.STATE, names.COMMAND, names.DAC)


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


class Sequencer:
    """The controller's stand-in: one /ipcs/command per /ipcs/state, from a session object."""

    def __init__(self, session, params: RigParams, domain_id: int) -> None:
        from ipcs_common import names, qos
        from ipcs_common.client import BackgroundNode
        from ipcs_msgs.msg import ActuatorCommand, PendulumState

        self.session, self.params = session, params
        self.ros = BackgroundNode("ipcs_identification_sequencer", domain_id)
        self.node = self.ros.node
        self.names = names
        self._command_type = ActuatorCommand
        self.pub = self.node.create_publisher(ActuatorCommand, names.COMMAND, qos.STREAM)
        self.sub = self.node.create_subscription(PendulumState, names.STATE, self._on_state, qos.SENSOR_DATA)
        from lifecycle_msgs.srv import ChangeState
        self._change_state_type = ChangeState
        self.lifecycle = self.node.create_client(ChangeState, names.DRIVER_CHANGE_STATE)
        self.gains = (params.cart["x"].servo_gain_n_per_v, params.cart["y"].servo_gain_n_per_v)
        self.sequence = 0
        self.armed_samples = 0
        self.samples = 0
        self.last_sample_wall = time.monotonic()
        self.fault: str = ""
        self.errors: list[str] = []
        self.ros.start("sequencer", self.errors.append)

    def _on_state(self, msg) -> None:
        self.samples += 1
        self.last_sample_wall = time.monotonic()
        volts = (0.0, 0.0)
        if msg.driver_state == ARMED and not self.session.done:
            volts = self.session.step((msg.x, msg.y, msg.theta, msg.phi))
            self.armed_samples += 1
        elif msg.driver_state in FAULT_STATES and self.armed_samples and not self.fault:
            self.fault = f"the driver tripped (state {msg.driver_state}) in phase '{self.session.phase}'"
        cmd = self._command_type()
        cmd.header.stamp = msg.header.stamp
        self.sequence += 1
        cmd.sequence = self.sequence
        cmd.state_sample_counter = msg.sample_counter
        cmd.volts_x, cmd.volts_y = float(volts[0]), float(volts[1])
        cmd.force_x, cmd.force_y = volts[0] * self.gains[0], volts[1] * self.gains[1]
        self.pub.publish(cmd)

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


def _overlay(path: Path, values: dict) -> str:
    path.write_text(yaml.safe_dump({"/**": {"ros__parameters": values}}, sort_keys=False))
    return str(path)


def run_session(spec: SessionSpec, session, known: RigParams, rig_params_file: str | None, out_dir: Path,
                mode: str = "lockstep", seed: int = 0, say=print) -> Path:
    """One session on the suite without the controller; returns the bag directory."""
    out_dir.mkdir(parents=True, exist_ok=True)
    bag = out_dir / "rosbag2"
    if bag.exists():
        raise FullStackError(f"'{bag}' exists already; a bag is never overwritten")
    rig_values = {"initial_state": [float(v) for v in spec.initial_state], "seed": int(seed),
                  "hold_until_enabled": True, "pendulum_hanging": spec.hanging}
    if rig_params_file:
        rig_values["rig_params_file"] = str(rig_params_file)
    files = {"rig": (_overlay(out_dir / "rig_overlay.yaml", rig_values),),
             "driver": (_overlay(out_dir / "driver_overlay.yaml", {"autostart": False, "auto_arm": True,
                                                                   "lockstep_controller_wait_s": 10.0}),)}
    # Lockstep: the rig and the driver composed in one process (python-can's virtual bus, no hub); the
    # driver waits for the sequencer's answer to every sample, so this changes only how fast it runs.
    # Real time: the separate processes and the hub, as on the rig.
    composed = mode == "lockstep"
    stack = Stack(mode=mode, log_dir=out_dir / "logs", params_files=files,
                  hub_priority=0 if composed else HUB_PRIORITY)
    group = stack.group
    sequencer = None
    with local_ros_domain(stack.domain_id):
        try:
            say(f"{spec.name}: operator: {spec.operator}")
            say(f"{spec.name}: starting rig, recorder and driver ({mode}, "
                + ("composed" if composed else "separate, CAN hub") + f", ROS domain {stack.domain_id})")
            if not composed:
                stack.start_hub()
            sequencer = Sequencer(session, known, stack.domain_id)
            if not composed:
                stack.start("rig")
            recorder = group.start("recorder", [find_executable("ipcs_tools", "record"), "-o", str(bag), *BAG_TOPICS])
            sequencer.wait_node(RECORDER_NODE, group)
            if composed:
                stack.start_composed(nodes=("rig", "driver"))
            else:
                stack.start("driver")
            sequencer.wait_graph(sequencer.names.COMMAND, DRIVER_NODE, False, group, "the driver")
            # the recorder subscribes once the driver publishes: nothing of the session is missed
            sequencer.wait_graph(sequencer.names.STATE, RECORDER_NODE, False, group,
                                 "the recorder following the driver")
            deadline = time.monotonic() + STARTUP_TIMEOUT_S
            while sequencer.sub.get_publisher_count() == 0:
                if time.monotonic() > deadline:
                    raise FullStackError("the driver's state publisher did not match")
                _check_children(group)
                time.sleep(0.05)
            time.sleep(0.3)
            sequencer.start_driver(group)
            next_report = 0.0
            while not session.done:
                _check_children(group)
                if sequencer.errors:
                    raise FullStackError(sequencer.errors[0])
                if sequencer.fault:
                    raise FullStackError(sequencer.fault)
                if time.monotonic() - sequencer.last_sample_wall > STALL_TIMEOUT_S:
                    raise FullStackError(f"no sample for {STALL_TIMEOUT_S:g} s (phase '{session.phase}')")
                if time.monotonic() >= next_report:
                    say(f"{spec.name}: {session.phase}: t = {sequencer.armed_samples * known.sample_time_s:6.1f} s")
                    next_report = time.monotonic() + 5.0
                time.sleep(0.05)
            time.sleep(0.2)
            group.stop(recorder, timeout=15.0)
            if recorder.process.returncode not in (0, None):
                raise FullStackError(f"the recorder exited with code {recorder.process.returncode}")
            failures = getattr(session, "failures", [])
            if failures:
                say(f"{spec.name}: the sequence reports: {'; '.join(failures)}")
        finally:
            stack.stop()
            if sequencer is not None:
                sequencer.close()
    return bag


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
        session = CartSession(known, cart_plan) if spec.name == "carts" else JointSession(known, joint_plan)
        bags.append(run_session(spec, session, known, rig_params_file, out_dir / spec.name, mode, seed, say))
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
