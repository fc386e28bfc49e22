"""The launcher for real: the CAN hub and stand-in nodes as child processes.

The stand-ins are small scripts installed as lib/ipcs_sim/rig, lib/ipcs_driver/driver and
lib/ipcs_control/controller in a prefix put first on AMENT_PREFIX_PATH, so the installed `launch`
runs them instead of the real nodes. They record their PID, arguments and environment, talk over the
real hub, and either run until signalled or fail.
"""

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ipcs_bringup.launcher import ChildSpec, supervise
from ipcs_bringup.suite import LOCKSTEP_RIG_ANSWER_TIMEOUT_S, render_value

pytestmark = pytest.mark.integration

STANDIN = """#!{python}
import json, os, signal, sys, time
ROLE, OUT, BEHAVIOUR = {role!r}, {out!r}, {behaviour!r}

def on_signal(signum, _frame):
    with open(os.path.join(OUT, ROLE + ".stopped"), "w") as f:
        f.write(signal.Signals(signum).name)
    os._exit(0)

signal.signal(signal.SIGINT, on_signal)
signal.signal(signal.SIGTERM, on_signal)
info = {{"pid": os.getpid(), "argv": sys.argv[1:],
        "env": {{k: os.environ.get(k) for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE")}}}}
with open(os.path.join(OUT, ROLE + ".json.tmp"), "w") as f:
    json.dump(info, f)
os.replace(os.path.join(OUT, ROLE + ".json.tmp"), os.path.join(OUT, ROLE + ".json"))
print(ROLE, "stand-in up", flush=True)
args = sys.argv[1:]
channel = next((a.split(":=", 1)[1] for a in args if a.startswith("can_channel:=")), None)
if BEHAVIOUR in ("send", "receive", "fail"):
    import can
    bus = can.Bus(interface="remote", channel=channel)
    if BEHAVIOUR == "send":
        while True:
            bus.send(can.Message(arbitration_id=0x181, data=[1, 2, 3], is_extended_id=False))
            time.sleep(0.05)
    frame = bus.recv(10.0)
    with open(os.path.join(OUT, ROLE + ".frame"), "w") as f:
        f.write(hex(frame.arbitration_id) if frame else "none")
    if BEHAVIOUR == "fail":
        print(ROLE + ": error: CAN heartbeat lost", file=sys.stderr, flush=True)
        sys.exit(1)
while True:
    time.sleep(0.1)
"""

# The controller is a shell script that leaves a grandchild behind which ignores SIGINT/SIGTERM:
# it must not outlive the launcher.
CONTROLLER_WRAPPER = """#!/bin/sh
{python} -c 'import os, signal, time
signal.signal(signal.SIGINT, signal.SIG_IGN); signal.signal(signal.SIGTERM, signal.SIG_IGN)
open("{out}/grandchild.pid.tmp", "w").write(str(os.getpid()))
os.rename("{out}/grandchild.pid.tmp", "{out}/grandchild.pid")
time.sleep(300)' &
exec {python} {out}/controller_standin.py "$@"
"""


def install(prefix: Path, package: str, name: str, text: str) -> None:
    path = prefix / "lib" / package / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    path.chmod(0o755)


@pytest.fixture
def standins(tmp_path, ros_env):
    """Install stand-ins; returns (environment for the launcher, output dir, installer)."""
    prefix = tmp_path / "prefix"
    out = tmp_path / "out"
    out.mkdir()

    def setup(driver_behaviour="receive"):
        install(prefix, "ipcs_sim", "rig", STANDIN.format(python=sys.executable, role="rig", out=str(out),
                                                          behaviour="send"))
        install(prefix, "ipcs_driver", "driver", STANDIN.format(python=sys.executable, role="driver",
                                                                out=str(out), behaviour=driver_behaviour))
        (out / "controller_standin.py").write_text(STANDIN.format(python=sys.executable, role="controller",
                                                                  out=str(out), behaviour="idle"))
        install(prefix, "ipcs_control", "controller", CONTROLLER_WRAPPER.format(python=sys.executable, out=out))
        env = dict(ros_env)
        env["AMENT_PREFIX_PATH"] = f"{prefix}{os.pathsep}{ros_env['AMENT_PREFIX_PATH']}"
        return env, out

    return setup


def wait_for(predicate, timeout, what):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except FileNotFoundError:
        return False
    return state != "Z"


def start_launcher(env, tmp_path, *arguments):
    stdout = open(tmp_path / "launch.out", "w")
    stderr = open(tmp_path / "launch.err", "w")
    process = subprocess.Popen(["ros2", "launch", "ipcs_bringup", "ipcs_sim.launch.py", *arguments], env=env,
                               stdout=stdout, stderr=stderr, stdin=subprocess.DEVNULL, start_new_session=True)
    stdout.close()
    stderr.close()
    return process


def started_pids(tmp_path) -> dict[str, int]:
    text = (tmp_path / "launch.err").read_text()
    return {name: int(pid) for name, pid in re.findall(r"\[launch\] (\w+): started \(pid (\d+)\)", text)}


def finish(process, timeout=20):
    try:
        return process.wait(timeout)
    except subprocess.TimeoutExpired:
        process.kill()
        raise


def test_sigint_stops_every_child_and_leaves_no_process_behind(standins, tmp_path, domain):
    env, out = standins()
    launcher = start_launcher(env, tmp_path, "mode:=lockstep", "--stop-timeout", "3")
    try:
        wait_for(lambda: (out / "driver.frame").exists() and (out / "controller.json").exists()
                 and (out / "grandchild.pid").exists(), 15, "the stand-ins to come up and exchange a frame")
    except AssertionError:
        launcher.kill()
        raise AssertionError((tmp_path / "launch.err").read_text() + (tmp_path / "launch.out").read_text()) from None
    try:
        assert (out / "driver.frame").read_text() == "0x181", "the rig's frame crossed the hub to the driver"
        infos = {role: json.loads((out / f"{role}.json").read_text()) for role in ("rig", "driver", "controller")}
        err = (tmp_path / "launch.err").read_text()
        url = re.search(r"CAN hub (ws://127\.0\.0\.1:\d+/)", err).group(1)
        assert infos["rig"]["argv"][-6:] == ["-p", f"can_channel:={url}", "-p", "mode:=lockstep",
                                             "-p", f"lockstep_timeout_s:={LOCKSTEP_RIG_ANSWER_TIMEOUT_S}"]
        assert infos["driver"]["argv"][-4:] == ["-p", f"can_channel:={url}", "-p", "use_sim_time:=true"]
        assert infos["controller"]["argv"][-2:] == ["-p", "use_sim_time:=true"]
        for info in infos.values():
            assert info["env"] == {"ROS_DOMAIN_ID": str(domain), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
        pids = started_pids(tmp_path)
        assert set(pids) == {"can_hub", "rig", "driver", "controller"}
        pids["grandchild"] = int((out / "grandchild.pid").read_text())
        assert all(alive(pid) for pid in pids.values())
    except BaseException:      # a failed check must not leave the launcher and its children running
        launcher.send_signal(signal.SIGINT)
        finish(launcher)
        raise
    launcher.send_signal(signal.SIGINT)
    code = finish(launcher)
    err = (tmp_path / "launch.err").read_text()
    assert code == 0, err
    assert err.strip().splitlines()[-1] == "[launch] stopped on SIGINT"
    assert [name for name, pid in pids.items() if alive(pid)] == []
    for role in ("rig", "driver", "controller"):
        assert (out / f"{role}.stopped").read_text() == "SIGINT", f"{role} was stopped in order, by SIGINT"
    out_text = (tmp_path / "launch.out").read_text()
    assert "[rig] rig stand-in up" in out_text and "[driver] driver stand-in up" in out_text


def test_a_failing_child_brings_the_group_down_with_a_reason(standins, tmp_path):
    env, out = standins(driver_behaviour="fail")
    launcher = start_launcher(env, tmp_path, "mode:=realtime", "--stop-timeout", "3")
    code = finish(launcher)
    err = (tmp_path / "launch.err").read_text()
    assert code == 1, err
    last = err.strip().splitlines()[-1]
    assert last == ("launch: error: driver exited with code 1 (last output: driver: error: CAN heartbeat lost); "
                    "stopped the others")
    pids = started_pids(tmp_path)
    assert {"can_hub", "rig", "driver"} <= set(pids)
    assert [name for name, pid in pids.items() if alive(pid)] == []
    # A failed child: the others get SIGTERM first, which is quiet even while they are still importing.
    assert (out / "rig.stopped").read_text() == "SIGTERM"
    rig_args = json.loads((out / "rig.json").read_text())["argv"]
    assert rig_args[-1] == "mode:=realtime" and "use_sim_time:=true" not in rig_args


def test_a_child_that_ignores_signals_is_killed_and_reported(ros_env, capsys):
    stubborn = ("import signal, time\n"
                "signal.signal(signal.SIGINT, signal.SIG_IGN)\nsignal.signal(signal.SIGTERM, signal.SIG_IGN)\n"
                "print('stubborn up', flush=True)\ntime.sleep(60)")
    quitter = "import time\ntime.sleep(1.0)\nprint('done', flush=True)"
    started = time.monotonic()
    code = supervise([ChildSpec("stubborn", [sys.executable, "-c", stubborn]),
                      ChildSpec("quitter", [sys.executable, "-c", quitter])], ros_env, stop_timeout=0.5)
    elapsed = time.monotonic() - started
    captured = capsys.readouterr()
    assert code == 1
    assert captured.err.strip().splitlines()[-1] == (
        "launch: error: quitter exited with code 0; stopped the others, but stubborn had to be killed")
    assert "[stubborn] stubborn up" in captured.out and "[quitter] done" in captured.out
    assert elapsed < 1.0 + 0.5 + 2.0 + 2.0, "SIGINT, SIGTERM and SIGKILL each waited at most their timeout"


def test_dry_run_prints_the_commands_and_bad_arguments_fail_clearly(ros_env):
    result = subprocess.run(["ros2", "launch", "ipcs_bringup", "ipcs_sim.launch.py", "--dry-run", "mode:=realtime",
                             "can_port:=40123", "controller.strategy:=hinf"], env=ros_env, capture_output=True,
                            text=True, timeout=20)
    assert result.returncode == 0, result.stderr
    lines = result.stdout.strip().splitlines()
    assert len(lines) == 4
    assert lines[0].endswith("-m can_remote -i virtual -c ipcs -H 127.0.0.1 -p 40123")
    assert lines[1].startswith("ros2 run ipcs_sim rig --ros-args")
    assert lines[1].endswith("-p can_channel:=ws://127.0.0.1:40123/ -p mode:=realtime")
    assert lines[3].startswith("ros2 run ipcs_control controller") and lines[3].endswith("-p strategy:=hinf")
    bad = subprocess.run(["ros2", "launch", "ipcs_bringup", "ipcs_sim.launch.py", "mdoe:=realtime"], env=ros_env,
                         capture_output=True, text=True, timeout=20)
    assert bad.returncode == 2
    assert bad.stderr.strip().splitlines() == [
        "launch: error: argument 'mdoe': unknown (known: can_channel, can_port, composed, controller_params_files, "
        "driver_params_files, hub_priority, mode, namespace, nodes, rig_params_files, or NODE.PARAM)"]


def test_rcl_reads_rendered_parameters_back_unchanged(ros_env):
    import rclpy
    from rclpy.context import Context

    values = {"flag": True, "count": 40, "gain": 0.5, "tiny": 1e-05, "channel": "ws://127.0.0.1:1234/",
              "yes_text": "y", "true_text": "true", "number_text": "1.5", "colon_text": "a: b", "quote": "it's"}
    args = ["--ros-args"]
    for key, value in values.items():
        args += ["-p", f"{key}:={render_value(value)}"]
    context = Context()
    rclpy.init(args=args, context=context)
    try:
        node = rclpy.create_node("render_check", context=context, start_parameter_services=False,
                                 automatically_declare_parameters_from_overrides=True)
        read = {key: node.get_parameter(key).value for key in values}
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
    assert read == values
    assert {k: type(v) for k, v in read.items()} == {k: type(v) for k, v in values.items()}


def test_an_occupied_hub_port_is_reported_before_anything_starts(ros_env):
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as listener:
        listener.bind(("127.0.0.1", 0))
        listener.listen()
        port = listener.getsockname()[1]
        result = subprocess.run(["ros2", "run", "ipcs_bringup", "launch", f"can_port:={port}"], env=ros_env,
                                capture_output=True, text=True, timeout=20)
    assert result.returncode == 1
    assert result.stderr.strip().splitlines()[-1] == (
        f"launch: error: can_hub: something else already listens on 127.0.0.1:{port}")
    assert "started" not in result.stderr
