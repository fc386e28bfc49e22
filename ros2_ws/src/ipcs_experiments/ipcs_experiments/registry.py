"""The experiments by name: what `experiments --list` shows and runs, and what the tests run.

Each name has a module in ipcs_experiments.paper with `DESCRIPTION`, `run(out_dir, backend=..., say=...,
**options)` and, optionally, `CLI_OPTIONS` (the CLI's options it takes: {"realtime_s": "duration_s"}).
Adding an experiment is a new module there and its line in EXPERIMENT_MODULES (docs/experiments.md).
"""

from __future__ import annotations

import functools
import importlib
import inspect
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType

from .results import ExperimentResult

# name (as `experiments NAME` and the tests call it) -> its module in ipcs_experiments.paper, in the order
# `experiments` runs them when no name is given.
EXPERIMENT_MODULES = MappingProxyType({
    "swing_up": "swing_up_from_stops",
    "table_vi": "table_vi",
    "table_vi_mismatch": "table_vi_mismatch",
    "balance": "balance",
    "moa": "moa",
    "moa_bound": "moa_bound",
    "impacts": "impacts",
    "shift": "shift",
    "head_50g": "head_50g",
    "inclined": "inclined",
    "realtime": "realtime_loop",
    "realtime_balance": "realtime_balance",
})
EXPERIMENT_NAMES = tuple(EXPERIMENT_MODULES)


@dataclass(frozen=True)
class RegisteredExperiment:
    """One experiment: its name, the line `--list` shows, how to run it, the CLI options it takes."""

    name: str
    description: str
    run: Callable[..., ExperimentResult]
    cli_options: Mapping[str, str]

    def __call__(self, out_dir: Path, **options) -> ExperimentResult:
        return self.run(out_dir, **options)


def _load(name: str, module_name: str) -> RegisteredExperiment:
    module = importlib.import_module(f"{__package__}.paper.{module_name}")
    description = getattr(module, "DESCRIPTION", None)
    run = getattr(module, "run", None)
    if not isinstance(description, str) or not description or not callable(run):
        raise TypeError(f"experiment module {module.__name__}: needs DESCRIPTION (text) and run()")
    options = MappingProxyType(dict(getattr(module, "CLI_OPTIONS", {})))
    parameters = inspect.signature(run).parameters
    for keyword in ("say", "backend", *options.values()):
        if keyword not in parameters:
            raise TypeError(f"experiment module {module.__name__}: run() takes no '{keyword}'")
    return RegisteredExperiment(name, description, run, options)


@functools.cache
def experiments() -> Mapping[str, RegisteredExperiment]:
    """Every registered experiment, by name, in EXPERIMENT_MODULES' order.

    Returns
    -------
    Mapping
        name -> RegisteredExperiment.
    """
    return MappingProxyType({name: _load(name, module) for name, module in EXPERIMENT_MODULES.items()})


def get(name: str) -> RegisteredExperiment:
    """The experiment called `name`.

    Parameters
    ----------
    name : str
        A name from EXPERIMENT_NAMES.

    Returns
    -------
    RegisteredExperiment
        The experiment.

    Raises
    ------
    KeyError
        For an unknown name, with the known ones in the message.
    """
    try:
        return experiments()[name]
    except KeyError:
        raise KeyError(f"unknown experiment '{name}' (known: {', '.join(EXPERIMENT_NAMES)})") from None
