"""Loading a rig recording (CSV or rosbag2) into one validated `Recording`.

Every problem with the input raises `ModelCheckInputError` with a one-line
message that names the problem; the CLI turns it into exit code 2.
"""

from __future__ import annotations

import csv
import gzip
import io
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

CART_COLUMNS = ("t", "x", "y", "u_x", "u_y")
ANGLE_COLUMNS = ("theta", "phi")
STATE_TOPIC = "/ipcs/state"
COMMAND_TOPIC = "/ipcs/command"
# What the driver actually wrote to the card (after its limits); preferred when recorded.
DAC_TOPIC = "/ipcs/dac"
STATE_TYPE = "ipcs_msgs/msg/PendulumState"
COMMAND_TYPE = "ipcs_msgs/msg/ActuatorCommand"
# Shortest recording the analysis accepts: it needs several alternating
# train / held-out blocks, each much longer than the smoothing kernel.
MIN_DURATION_S = 4.0
# Relative tolerance on the sample interval (CSV text rounding, clock jitter).
UNIFORM_TOLERANCE = 0.01


class ModelCheckInputError(ValueError):
    """Input data the model check cannot analyse; the message says why."""


@dataclass(frozen=True)
class Recording:
    """Uniformly sampled measurements; angles are None for cart-only data.

    Attributes
    ----------
    t : numpy.ndarray
        Sample times, in s.
    x, y : numpy.ndarray
        Cart positions, in m.
    theta, phi : numpy.ndarray or None
        Pendulum angles, in rad; None for a cart-only recording.
    u_x, u_y : numpy.ndarray
        DAC command of each sample, in V (held until the next sample).
    source : str
        Where it came from (file name), for messages.
    """

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray | None
    phi: np.ndarray | None
    u_x: np.ndarray
    u_y: np.ndarray
    source: str = ""

    @property
    def has_angles(self) -> bool:
        """Whether the recording has theta and phi."""
        return self.theta is not None

    @property
    def n(self) -> int:
        """The number of samples."""
        return len(self.t)

    @property
    def dt(self) -> float:
        """The mean sample interval, in s."""
        return float((self.t[-1] - self.t[0]) / (len(self.t) - 1))

    @property
    def duration_s(self) -> float:
        """Time from the first to the last sample, in s."""
        return float(self.t[-1] - self.t[0])

    def position(self, axis: str) -> np.ndarray:
        """One cart's positions (`axis` "x" or "y"), in m."""
        return {"x": self.x, "y": self.y}[axis]

    def volts(self, axis: str) -> np.ndarray:
        """One axis's DAC commands (`axis` "x" or "y"), in V."""
        return {"x": self.u_x, "y": self.u_y}[axis]

    def angle(self, name: str) -> np.ndarray:
        """One pendulum angle.

        Parameters
        ----------
        name : str
            "theta" or "phi".

        Returns
        -------
        numpy.ndarray
            In rad.

        Raises
        ------
        ModelCheckInputError
            For a cart-only recording.
        """
        if not self.has_angles:
            raise ModelCheckInputError(f"{self.source}: cart-only recording has no '{name}'")
        return {"theta": self.theta, "phi": self.phi}[name]  # type: ignore[return-value]  # has_angles: theta and phi are arrays


def validate(rec: Recording) -> Recording:
    """Check a recording for everything the analysis relies on; return it.

    Parameters
    ----------
    rec : Recording
        The recording.

    Returns
    -------
    Recording
        The same recording.

    Raises
    ------
    ModelCheckInputError
        On non-finite values, non-uniform or non-increasing time, or a recording that is too short.
    """
    name = rec.source or "recording"
    columns = {"t": rec.t, "x": rec.x, "y": rec.y, "u_x": rec.u_x, "u_y": rec.u_y}
    if rec.has_angles:
        columns.update(theta=rec.theta, phi=rec.phi)  # type: ignore[arg-type]  # has_angles: theta and phi are arrays
    for column, values in columns.items():
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            raise ModelCheckInputError(
                f"{name}: column '{column}' has {bad.size} NaN/inf value(s), first at sample {bad[0]}")
    if rec.n < 3:
        raise ModelCheckInputError(f"{name}: only {rec.n} sample(s); need at least {MIN_DURATION_S:g} s of data")
    steps = np.diff(rec.t)
    backwards = np.flatnonzero(steps <= 0.0)
    if backwards.size:
        i = backwards[0]
        raise ModelCheckInputError(
            f"{name}: time is not increasing at sample {i + 1} (t={rec.t[i]:.6f} s then {rec.t[i + 1]:.6f} s)")
    step = float(np.median(steps))
    off = np.flatnonzero(np.abs(steps - step) > UNIFORM_TOLERANCE * step)
    if off.size:
        i = off[0]
        raise ModelCheckInputError(
            f"{name}: time is not uniformly sampled: step {steps[i]:.6g} s at sample {i + 1} "
            f"(t={rec.t[i]:.6f} s), expected {step:.6g} s")
    if rec.duration_s < MIN_DURATION_S:
        raise ModelCheckInputError(
            f"{name}: recording too short to analyse: {rec.duration_s:.3g} s, need at least {MIN_DURATION_S:g} s")
    return rec


# ----------------------------------------------------------------------------
# CSV

def read_csv(path: str | Path) -> Recording:
    """Read a CSV with header `t,x,y,theta,phi,u_x,u_y` (theta, phi optional).

    The file is read as gzip-compressed text if its name ends in `.gz`.

    Parameters
    ----------
    path : str or Path
        The file (`.csv` or `.csv.gz`).

    Returns
    -------
    Recording
        The validated recording (SI units and volts).

    Raises
    ------
    ModelCheckInputError
        One line saying what is wrong with the input.
    """
    path = Path(path)
    try:
        if path.suffix == ".gz":
            with gzip.open(path, "rt", encoding="utf-8") as fh:
                text = fh.read()
        else:
            text = path.read_text()
    except (OSError, EOFError, UnicodeDecodeError) as exc:
        raise ModelCheckInputError(f"{path}: cannot read: {getattr(exc, 'strerror', None) or exc}") from None
    lines = text.lstrip("\ufeff").splitlines()
    if not lines or not lines[0].strip():
        raise ModelCheckInputError(f"{path}: empty file, expected a header line {','.join(CART_COLUMNS)}")
    header = [h.strip() for h in next(csv.reader([lines[0]]))]
    missing = [c for c in CART_COLUMNS if c not in header]
    if missing:
        raise ModelCheckInputError(
            f"{path}: missing column(s) {', '.join(missing)} (header has: {', '.join(header)})")
    has_theta, has_phi = "theta" in header, "phi" in header
    if has_theta != has_phi:
        absent = "phi" if has_theta else "theta"
        raise ModelCheckInputError(f"{path}: missing column {absent} (theta and phi come together or not at all)")
    duplicated = sorted({h for h in header if header.count(h) > 1})
    if duplicated:
        raise ModelCheckInputError(f"{path}: duplicated column(s) {', '.join(duplicated)}")
    body = "\n".join(lines[1:])
    try:
        table = np.loadtxt(io.StringIO(body), delimiter=",", ndmin=2) if body.strip() else np.empty((0, len(header)))
    except ValueError as exc:
        raise ModelCheckInputError(f"{path}: not a numeric table: {_first_line(exc)}") from None
    if table.shape[1] != len(header):
        raise ModelCheckInputError(f"{path}: rows have {table.shape[1]} fields, header has {len(header)}")
    col = {h: table[:, i] for i, h in enumerate(header)}
    return validate(Recording(t=col["t"], x=col["x"], y=col["y"],
                              theta=col.get("theta"), phi=col.get("phi"),
                              u_x=col["u_x"], u_y=col["u_y"], source=str(path)))


def write_csv(rec: Recording, path: str | Path) -> None:
    """The inverse of read_csv (tests and the simulator's recordings use it).

    Parameters
    ----------
    rec : Recording
        Written as it is: `read_csv` validates it when it is read back.
    path : str or Path
        The CSV to (over)write, with `read_csv`'s header (angle columns only when `rec` has angles).
    """
    names = ["t", "x", "y"] + (["theta", "phi"] if rec.has_angles else []) + ["u_x", "u_y"]
    data = np.column_stack([getattr(rec, n) for n in names])
    np.savetxt(path, data, delimiter=",", header=",".join(names), comments="", fmt="%.9g")


def _first_line(exc: Exception) -> str:
    return str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__


# ----------------------------------------------------------------------------
# rosbag2

def _msg_dirs() -> list[Path]:
    """Where ipcs_msgs' .msg files live: installed share dirs, then the source tree."""
    dirs = []
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if prefix:
            dirs.append(Path(prefix) / "share" / "ipcs_msgs" / "msg")
    dirs.append(Path(__file__).resolve().parents[3] / "ipcs_msgs" / "msg")
    return [d for d in dirs if (d / "PendulumState.msg").is_file()]


def suite_typestore():
    """A rosbags typestore with the ROS 2 Jazzy types plus the suite's messages.

    Returns
    -------
    rosbags.typesys.store.Typestore
        The typestore.
    """
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    dirs = _msg_dirs()
    if dirs:
        types = {}
        for msg_file in sorted(dirs[0].glob("*.msg")):
            types.update(get_types_from_msg(msg_file.read_text(), f"ipcs_msgs/msg/{msg_file.stem}"))
        store.register(types)
    return store


def _bag_dir(path: Path) -> Path:
    return path.parent if path.is_file() else path


def read_bag(path: str | Path) -> Recording:
    """Read a rosbag2 with /ipcs/state (PendulumState) and /ipcs/command (ActuatorCommand).

    Parameters
    ----------
    path : str or Path
        The bag directory, or a file in it.

    Returns
    -------
    Recording
        The validated recording; the command of each state sample is matched by its sample counter.

    Raises
    ------
    ModelCheckInputError
        One line saying what is wrong with the input.
    """
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import get_types_from_msg

    path = Path(path)
    store = suite_typestore()
    try:
        reader = Reader(_bag_dir(path))
        reader.open()
    except Exception as exc:  # rosbags raises several unrelated types for unreadable bags
        raise ModelCheckInputError(f"{path}: not a readable rosbag2: {_first_line(exc)}") from None
    try:
        topics = {c.topic: c for c in reader.connections}
        command_topic = DAC_TOPIC if DAC_TOPIC in topics else COMMAND_TOPIC
        for topic in (STATE_TOPIC, command_topic):
            if topic not in topics:
                raise ModelCheckInputError(
                    f"{path}: bag has no topic {topic} (it has: {', '.join(sorted(topics)) or 'none'}); "
                    f"expected {STATE_TOPIC} and {COMMAND_TOPIC} (or {DAC_TOPIC})")
        expected = {STATE_TOPIC: STATE_TYPE, command_topic: COMMAND_TYPE}
        for topic, typename in expected.items():
            conn = topics[topic]
            if conn.msgtype != typename:
                raise ModelCheckInputError(f"{path}: topic {topic} has type {conn.msgtype}, expected {typename}")
            if conn.msgtype not in store.fielddefs:
                if not conn.msgdef.data:
                    raise ModelCheckInputError(f"{path}: no definition of message type {conn.msgtype}")
                store.register(get_types_from_msg(conn.msgdef.data, conn.msgtype))
        states, commands = [], []
        for conn, _, raw in reader.messages(connections=[topics[STATE_TOPIC], topics[command_topic]]):
            msg = store.deserialize_cdr(raw, conn.msgtype)
            stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
            if conn.topic == STATE_TOPIC:
                states.append((stamp, msg.sample_counter, msg.x, msg.y, msg.theta, msg.phi))
            else:
                commands.append((stamp, msg.state_sample_counter, msg.volts_x, msg.volts_y))
    finally:
        reader.close()
    return validate(_align(states, commands, str(path), command_topic))


def _align(states: list, commands: list, source: str, command_topic: str = COMMAND_TOPIC) -> Recording:
    """Pair each state sample with the command that answered it (held between commands)."""
    if not states:
        raise ModelCheckInputError(f"{source}: topic {STATE_TOPIC} has no messages")
    if not commands:
        raise ModelCheckInputError(f"{source}: topic {command_topic} has no messages")
    s = np.array(sorted(states, key=lambda r: r[0]), dtype=float)
    c = np.array(sorted(commands, key=lambda r: r[0]), dtype=float)
    # Match by the state's sample counter when the counters agree, else by stamp.
    by_counter = {int(k): i for i, k in enumerate(c[:, 1])}
    index = np.array([by_counter.get(int(k), -1) for k in s[:, 1]])
    if np.mean(index >= 0) < 0.5:
        index = np.searchsorted(c[:, 0], s[:, 0] + 1e-7, side="right") - 1
    answered = np.flatnonzero(index >= 0)
    if answered.size == 0:
        raise ModelCheckInputError(f"{source}: no command in {command_topic} answers a state in {STATE_TOPIC}")
    s, index = s[answered[0]:], index[answered[0]:]
    held = np.maximum.accumulate(np.where(index >= 0, index, 0))
    volts = c[held, 2:4]
    theta, phi = s[:, 4], s[:, 5]
    cart_only = np.ptp(theta) == 0.0 and np.ptp(phi) == 0.0
    return Recording(t=s[:, 0], x=s[:, 2], y=s[:, 3],
                     theta=None if cart_only else theta, phi=None if cart_only else phi,
                     u_x=volts[:, 0], u_y=volts[:, 1], source=source)


def write_bag(rec: Recording, path: str | Path, topics=(STATE_TOPIC, COMMAND_TOPIC), storage: str = "mcap",
              drop_commands_before: int = 0) -> Path:
    """Write a recording as the suite's topics in a rosbag2 (for tests, and to turn a CSV into a bag).

    Each state sample k gets the command with state_sample_counter k (none for k < drop_commands_before).

    Parameters
    ----------
    rec : Recording
        The recording.
    path : str or Path
        The bag directory to create.
    topics : tuple of str
        Topics to write.
    storage : str
        "mcap" or "sqlite3".
    drop_commands_before : int
        Samples at the start that get no command.

    Returns
    -------
    Path
        The bag directory.
    """
    from rosbags.rosbag2 import StoragePlugin, Writer

    store = suite_typestore()
    state_t, command_t = store.types[STATE_TYPE], store.types[COMMAND_TYPE]
    header_t, time_t = store.types["std_msgs/msg/Header"], store.types["builtin_interfaces/msg/Time"]
    zeros = np.zeros(rec.n)
    theta, phi = (rec.theta, rec.phi) if rec.has_angles else (zeros, zeros)
    plugin = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}[storage]
    path = Path(path)
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        conns = {t: writer.add_connection(t, STATE_TYPE if t == STATE_TOPIC else COMMAND_TYPE, typestore=store)
                 for t in topics}
        for k in range(rec.n):
            ns = int(round(rec.t[k] * 1e9)) + 10 ** 9
            header = header_t(stamp=time_t(sec=ns // 10 ** 9, nanosec=ns % 10 ** 9), frame_id="")
            if STATE_TOPIC in conns:
                msg = state_t(header=header, sample_counter=k, x=rec.x[k], y=rec.y[k],
                              theta=theta[k], phi=phi[k],  # type: ignore[index]  # has_angles or zeros
                              x_dot=0.0, y_dot=0.0, theta_dot=0.0, phi_dot=0.0, x_counts=0, y_counts=0,
                              theta_counts=0, phi_counts=0, driver_state=2)
                writer.write(conns[STATE_TOPIC], ns, store.serialize_cdr(msg, STATE_TYPE))
            for topic in (COMMAND_TOPIC, DAC_TOPIC):
                if topic in conns and k >= drop_commands_before:
                    cmd = command_t(header=header, sequence=k, state_sample_counter=k,
                                    force_x=0.0, force_y=0.0, volts_x=rec.u_x[k], volts_y=rec.u_y[k],
                                    dac_code_x=0, dac_code_y=0)
                    writer.write(conns[topic], ns + 1000, store.serialize_cdr(cmd, COMMAND_TYPE))
    return path


def load_recording(path: str | Path) -> Recording:
    """Read a CSV file or rosbag2 (directory, or its .db3 / .mcap / metadata.yaml).

    Parameters
    ----------
    path : str or Path
        The file or bag.

    Returns
    -------
    Recording
        The validated recording.

    Raises
    ------
    ModelCheckInputError
        One line saying what is wrong with the input.
    """
    path = Path(path)
    if not path.exists():
        raise ModelCheckInputError(f"{path}: no such file or directory")
    if path.is_dir() or path.suffix in (".db3", ".mcap", ".yaml"):
        return read_bag(path)
    return read_csv(path)


# ----------------------------------------------------------------------------
# Friction-map files (read here only to recognise them; friction_map.py loads them)

def _head(path: Path, lines: int = 6) -> str:
    try:
        with path.open(encoding="utf-8-sig", errors="replace") as fh:
            return "".join(fh.readline() for _ in range(lines))
    except OSError as exc:
        raise ModelCheckInputError(f"{path}: cannot read: {exc.strerror or exc}") from None


def is_force_card(path: Path) -> bool:
    """True if `path` is the data-acquisition card's CSV of the rack-and-pinion friction set (load-cell force)."""
    head = _head(path)
    return "Channel name" in head and "Force" in head


def is_servo_recorder(path: Path) -> bool:
    """True if `path` is the servo amplifier's recorder CSV of the same data set (motor speed)."""
    return "Servo motor speed" in _head(path)


def looks_like_friction_data(paths) -> bool:
    """Whether the inputs are a friction data set (for the friction map mode).

    Parameters
    ----------
    paths : Iterable of str or Path
        Files or directories.

    Returns
    -------
    bool
        True if any CSV is a force-card or servo-recorder file.
    """
    files = []
    for p in map(Path, paths):
        files.extend(sorted(p.glob("*.csv")) if p.is_dir() else [p])
    try:
        return any(f.is_file() and (is_force_card(f) or is_servo_recorder(f)) for f in files)
    except ModelCheckInputError:
        return False
