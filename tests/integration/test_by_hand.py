"""The README's "Running nodes by hand", run command for command in one bash, as a user pastes it.

The commands are read from README.md (the first bash block of that section), so the README and
this test cannot drift apart. `ros2` is the repository's shim (ros2_ws/src/ipcs_tools/scripts/ros2)
unless a real ros2cli is on PATH. The hub listens on the README's fixed port 54701 on loopback.
"""

import os
import re
import select
import socket
import subprocess
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[2]
SHIM = ROOT / "ros2_ws" / "src" / "ipcs_tools" / "scripts" / "ros2"
HUB_PORT = 54701
STEP_TIMEOUT_S = 120.0


def readme_commands() -> list[str]:
    text = (ROOT / "README.md").read_text()
    section = text.split("## Running nodes by hand", 1)[1].split("\n## ", 1)[0]
    block = re.search(r"```bash\n(.*?)```", section, re.S).group(1)
    return [line.split("  #")[0].strip() for line in block.splitlines() if line.strip() and
            not line.strip().startswith("#")]


def port_open(port: int) -> bool:
    with socket.socket() as probe:
        probe.settimeout(0.2)
        return probe.connect_ex(("127.0.0.1", port)) == 0


class Shell:
    """One bash, fed line by line; each command's output and exit code."""

    def __init__(self, env, bin_dir: Path) -> None:
        env = dict(env, PATH=f"{bin_dir}:{env['PATH']}")
        self.process = subprocess.Popen(["bash", "--norc", "--noprofile"], cwd=ROOT, env=env, stdin=subprocess.PIPE,
                                        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True)
        self.transcript = []

    def run(self, command: str, timeout: float = STEP_TIMEOUT_S) -> tuple[int, str]:
        marker = f"__step_done_{len(self.transcript)}__"
        self.process.stdin.write(f"{command}\necho {marker} $?\n".encode())
        self.process.stdin.flush()
        lines, deadline = [], time.monotonic() + timeout
        buffer = b""
        while time.monotonic() < deadline:
            ready, _, _ = select.select([self.process.stdout], [], [], 0.5)
            if not ready:
                continue
            chunk = os.read(self.process.stdout.fileno(), 65536)
            if not chunk:
                break
            buffer += chunk
            *complete, buffer = buffer.split(b"\n")
            for raw in complete:
                line = raw.decode(errors="replace")
                if line.startswith(marker):
                    output = "\n".join(lines)
                    self.transcript.append((command, output))
                    return int(line.split()[1]), output
                lines.append(line)
        raise AssertionError(f"'{command}' did not finish within {timeout:g} s; output:\n" + "\n".join(lines[-30:]))

    def close(self) -> None:
        if self.process.poll() is None:
            self.process.stdin.write(b"kill $(jobs -p) 2>/dev/null; exit\n")
            self.process.stdin.flush()
            try:
                self.process.wait(20)
            except subprocess.TimeoutExpired:
                os.killpg(self.process.pid, 9)
                self.process.wait()


def test_the_readme_by_hand_path_runs_verbatim(ros_env, tmp_path):
    commands = readme_commands()
    kinds = [c.split()[0:3] for c in commands]
    assert kinds[0] == ["source", "tools/env.sh"] and ["python", "-m", "can_remote"] in kinds
    if port_open(HUB_PORT):
        pytest.fail(f"port {HUB_PORT} (the README's hub) is in use by another process: run this test alone")
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    (bin_dir / "ros2").symlink_to(SHIM)    # this checkout's shim, not a copy installed earlier in the venv
    shell = Shell(ros_env, bin_dir)
    try:
        results = []
        for command in commands:
            code, output = shell.run(command)
            results.append((command, code, output))
            if command.startswith("source "):     # setup.bash puts the venv first: this checkout's shim again
                shell.run(f"export PATH={bin_dir}:$PATH")
            if command.startswith("python -m can_remote"):
                deadline = time.monotonic() + 30
                while not port_open(HUB_PORT) and time.monotonic() < deadline:
                    time.sleep(0.2)
                assert port_open(HUB_PORT), "the hub listens"
            assert command.endswith("&") or code == 0, (command, output)
        by_command = {command: output for command, _, output in results}

        def output_of(prefix: str, nth: int = 0) -> str:
            return [output for command, _, output in results if command.startswith(prefix)][nth]

        assert re.search(r"^law_x: 0$", output_of("ros2 topic echo /ipcs/controller/status --once", 0), re.M)
        assert "success=True, message='armed'" in output_of("ros2 service call /ipcs/driver/arm"), by_command
        state = output_of("ros2 topic echo /ipcs/state --once")
        assert re.search(r"^driver_state: 2$", state, re.M), state
        assert "frame_id: table" in state
        status = output_of("ros2 topic echo /ipcs/controller/status --once", 1)
        laws = {int(v) for v in re.findall(r"^law_[xy]: (\d+)$", status, re.M)}
        assert laws and laws <= {1, 2, 3}, status          # swing-up, FL or H-inf: the controller runs
        assert "success=True" in output_of("ros2 service call /ipcs/driver/estop")
        dac = output_of("ros2 topic echo /ipcs/dac --once")
        assert re.search(r"^dac_code_x: 0$", dac, re.M) and re.search(r"^dac_code_y: 0$", dac, re.M), dac
        code, jobs = shell.run("jobs -r | wc -l")
        assert jobs.strip().splitlines()[-1] == "0", "kill ... && wait stopped every background job"
    finally:
        shell.close()
