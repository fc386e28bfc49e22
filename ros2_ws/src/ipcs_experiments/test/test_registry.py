"""The experiments' registry (ipcs_experiments.registry) and the CLI built on it (ipcs_experiments.experiments_cli)."""

import inspect
import pkgutil
import sys
import types

import pytest

from ipcs_experiments import experiments_cli as cli
from ipcs_experiments import paper, registry
from ipcs_experiments.backends import FULL_STACK, IN_PROCESS


def test_every_experiment_module_is_registered_and_every_name_is_a_module():
    modules = {m.name for m in pkgutil.iter_modules(paper.__path__)}
    registered = list(registry.EXPERIMENT_MODULES.values())
    assert modules - set(registered) == {"headline"}, "an experiment module missing from the registry"
    assert set(registered) <= modules and len(set(registered)) == len(registered)


def test_every_experiment_runs_on_a_backend_with_the_common_signature():
    for name, experiment in registry.experiments().items():
        parameters = inspect.signature(experiment.run).parameters
        assert list(parameters)[:3] == ["out_dir", "backend", "say"], name
        assert parameters["backend"].default in (FULL_STACK, IN_PROCESS), name
        assert experiment.description and "\n" not in experiment.description, name


def test_list_prints_each_experiment_with_its_description_in_the_registrys_order(capsys):
    assert cli.main(["--list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines] == list(registry.EXPERIMENT_NAMES)
    for line, experiment in zip(lines, registry.experiments().values()):
        assert line.endswith(experiment.description)


def test_a_module_without_a_description_is_refused(monkeypatch):
    broken = types.ModuleType("ipcs_experiments.paper.broken")
    broken.run = lambda out_dir, backend=FULL_STACK, say=None: None
    monkeypatch.setitem(sys.modules, broken.__name__, broken)
    with pytest.raises(TypeError, match="needs DESCRIPTION"):
        registry._load("broken", "broken")
    broken.DESCRIPTION = "a description"
    broken.CLI_OPTIONS = {"realtime_s": "duration_s"}
    with pytest.raises(TypeError, match="takes no 'duration_s'"):
        registry._load("broken", "broken")


def test_the_realtime_option_reaches_the_realtime_run_only():
    options = {name: dict(e.cli_options) for name, e in registry.experiments().items()}
    assert options.pop("realtime") == {"realtime_s": "duration_s"}
    assert all(not o for o in options.values())
    with pytest.raises(KeyError, match="unknown experiment 'nope'"):
        registry.get("nope")


@pytest.mark.parametrize("argv, message", [
    (["no_such_experiment"], "unknown experiment 'no_such_experiment'"),
    (["moa", "--realtime-s", "0"], "--realtime-s 0: must be in [1, 3600]"),
    (["moa", "--realtime-s", "nan"], "must be in [1, 3600]"),
    (["moa", "--bogus"], "unrecognized argument '--bogus'"),
])
def test_bad_arguments_are_a_one_line_error_and_exit_2(tmp_path, capsys, argv, message):
    assert cli.main([*argv, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("experiments: error: ") and message in err and "\n" not in err
    assert not (tmp_path / "out").exists(), "nothing is written for bad arguments"


def test_an_earlier_report_is_not_overwritten(tmp_path, capsys):
    (tmp_path / "report.md").write_text("an earlier run")
    assert cli.main(["moa", "--out", str(tmp_path)]) == 2
    assert "holds an earlier report" in capsys.readouterr().err
    assert (tmp_path / "report.md").read_text() == "an earlier run"


def test_a_run_whose_trace_misses_a_metrics_window_is_a_one_line_error_and_exit_3(tmp_path, capsys, monkeypatch):
    """The metrics' own error for a trace that ends before the window they measure (as a bag that lost a stream's
    end did, 2026-12-18) reaches the user as one line, not a traceback."""
    import numpy as np

    from ipcs_experiments import metrics as m

    def run(out_dir, backend=FULL_STACK, say=None):
        n = 500     # 1 s of samples, a recovery window from 3 s on
        t = np.arange(n) * 0.002
        zeros = np.zeros((n, 2))
        trace = m.Trace(t, np.zeros((n, 8)), np.zeros((n, 8)), zeros, zeros, zeros, zeros, [], "synthetic")
        m.recovery(trace, 3.0, "x", end=6.0)

    short = types.ModuleType("ipcs_experiments.paper.short_trace")
    short.DESCRIPTION, short.run = "a run whose trace ends at 1 s", run
    monkeypatch.setitem(sys.modules, short.__name__, short)
    monkeypatch.setattr(registry, "get", lambda name: registry._load(name, "short_trace"))
    assert cli.main(["head_50g", "--out", str(tmp_path)]) == 3
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err == ("experiments: error: head_50g: recovery (before the event): no samples in [2, 3) s "
                   "(the run covers 0..0.998 s)")
