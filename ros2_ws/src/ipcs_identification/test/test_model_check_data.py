"""Loading recordings for the model check: CSV and rosbag2, and every kind of bad input."""

import numpy as np
import pytest

from ipcs_identification.model_check import data
from ipcs_identification.model_check.data import ModelCheckInputError, Recording

RATE = 500.0


def make_recording(seconds=6.0, angles=True, seed=0) -> Recording:
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * RATE)) / RATE
    wave = [np.sin(2 * np.pi * f * t + p) for f, p in zip(rng.uniform(0.2, 2, 6), rng.uniform(0, 6, 6))]
    return Recording(t=t, x=0.01 * wave[0], y=0.01 * wave[1], theta=0.002 * wave[2] if angles else None,
                     phi=0.002 * wave[3] if angles else None, u_x=0.3 * wave[4], u_y=0.2 * wave[5], source="made")


def write(path, header, rows):
    lines = [",".join(header)] + [",".join(str(v) for v in row) for row in rows]
    path.write_text("\n".join(lines) + "\n")
    return path


def table(rec: Recording, names):
    return np.column_stack([getattr(rec, n) for n in names])


FULL = ["t", "x", "y", "theta", "phi", "u_x", "u_y"]


def test_csv_round_trip_keeps_every_column(tmp_path):
    rec = make_recording()
    data.write_csv(rec, tmp_path / "r.csv")
    back = data.load_recording(tmp_path / "r.csv")
    for name in FULL:
        np.testing.assert_allclose(getattr(back, name), getattr(rec, name), rtol=1e-8, atol=1e-12)
    assert back.has_angles and back.dt == pytest.approx(1 / RATE)


def test_cart_only_csv_has_no_angles(tmp_path):
    rec = make_recording(angles=False)
    names = ["t", "x", "y", "u_x", "u_y"]
    back = data.read_csv(write(tmp_path / "c.csv", names, table(rec, names)))
    assert not back.has_angles
    np.testing.assert_allclose(back.u_y, rec.u_y)


def test_columns_may_come_in_any_order(tmp_path):
    rec = make_recording()
    names = ["u_y", "phi", "t", "x", "theta", "y", "u_x"]
    back = data.read_csv(write(tmp_path / "o.csv", names, table(rec, names)))
    np.testing.assert_allclose(back.theta, rec.theta)
    np.testing.assert_allclose(back.u_x, rec.u_x)


@pytest.mark.parametrize("drop,word", [("u_y", "u_y"), ("x", "x"), ("phi", "phi")])
def test_missing_column_is_named(tmp_path, drop, word):
    rec = make_recording()
    names = [n for n in FULL if n != drop]
    with pytest.raises(ModelCheckInputError, match=f"missing column.*{word}"):
        data.read_csv(write(tmp_path / "m.csv", names, table(rec, names)))


def _bad(tmp_path, mutate):
    rec = make_recording()
    rows = table(rec, FULL)
    mutate(rows)
    return write(tmp_path / "bad.csv", FULL, rows)


def test_non_monotonic_time_is_refused(tmp_path):
    def swap(rows):
        rows[[100, 101], 0] = rows[[101, 100], 0]
    with pytest.raises(ModelCheckInputError, match="not increasing at sample 101"):
        data.read_csv(_bad(tmp_path, swap))


def test_non_uniform_time_is_refused(tmp_path):
    def gap(rows):
        rows[500:, 0] += 0.004
    with pytest.raises(ModelCheckInputError, match="not uniformly sampled"):
        data.read_csv(_bad(tmp_path, gap))


def test_nan_is_refused_with_its_column(tmp_path):
    def hole(rows):
        rows[321, 3] = np.nan
    with pytest.raises(ModelCheckInputError, match="'theta' has 1 NaN.*sample 321"):
        data.read_csv(_bad(tmp_path, hole))


def test_too_short_is_refused(tmp_path):
    rec = make_recording(seconds=2.0)
    with pytest.raises(ModelCheckInputError, match="too short"):
        data.read_csv(write(tmp_path / "s.csv", FULL, table(rec, FULL)))


def test_text_in_a_number_field_is_refused(tmp_path):
    path = _bad(tmp_path, lambda rows: None)
    lines = path.read_text().splitlines()
    lines[40] = lines[40].replace(lines[40].split(",")[2], "abc", 1)
    path.write_text("\n".join(lines))
    with pytest.raises(ModelCheckInputError, match="not a numeric table"):
        data.read_csv(path)


def test_missing_file_is_refused(tmp_path):
    with pytest.raises(ModelCheckInputError, match="no such file"):
        data.load_recording(tmp_path / "nothing.csv")


# ---------------------------------------------------------------------------- bags

@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_bag_round_trip(tmp_path, storage):
    rec = make_recording(seconds=5.0)
    back = data.load_recording(data.write_bag(rec, tmp_path / "bag", storage=storage))
    assert back.n == rec.n and back.has_angles
    for name in ("x", "y", "theta", "phi", "u_x", "u_y"):
        np.testing.assert_allclose(getattr(back, name), getattr(rec, name))
    np.testing.assert_allclose(np.diff(back.t), 1 / RATE, rtol=1e-6)


def test_bag_prefers_what_the_driver_wrote(tmp_path):
    rec = make_recording(seconds=5.0)
    path = data.write_bag(rec, tmp_path / "bag", topics=("/ipcs/state", "/ipcs/dac"))
    back = data.load_recording(path)
    np.testing.assert_allclose(back.u_x, rec.u_x)


def test_bag_states_before_the_first_command_are_dropped(tmp_path):
    rec = make_recording(seconds=6.0)
    back = data.load_recording(data.write_bag(rec, tmp_path / "bag", drop_commands_before=250))
    assert back.n == rec.n - 250
    np.testing.assert_allclose(back.u_y, rec.u_y[250:])


def test_bag_with_constant_angles_is_cart_only(tmp_path):
    rec = make_recording(seconds=5.0, angles=False)
    assert not data.load_recording(data.write_bag(rec, tmp_path / "bag")).has_angles


def test_bag_without_the_command_topic_is_refused(tmp_path):
    rec = make_recording(seconds=5.0)
    path = data.write_bag(rec, tmp_path / "bag", topics=("/ipcs/state",))
    with pytest.raises(ModelCheckInputError, match="no topic /ipcs/command"):
        data.load_recording(path)


def test_bag_without_the_state_topic_is_refused(tmp_path):
    rec = make_recording(seconds=5.0)
    path = data.write_bag(rec, tmp_path / "bag", topics=("/ipcs/command",))
    with pytest.raises(ModelCheckInputError, match="no topic /ipcs/state"):
        data.load_recording(path)


def test_directory_that_is_not_a_bag_is_refused(tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(ModelCheckInputError, match="not a readable rosbag2"):
        data.load_recording(tmp_path / "empty")
