#!/usr/bin/env python3
"""Mutation score of the safety and control core (issue #17), one mutmut run per module.

Each module listed in ``[tool.ipcs_mutation]`` of the root pyproject.toml is mutated on its own, against its
own fast test files only, in a staging tree ``results/mutation/work/<name>/`` that has the plain ``src/`` layout
mutmut 3 understands (a copy of every ROS-free python package of ros2_ws/src, and the module's tests in
``tests/``). The scores go to ``results/mutation/mutation.json`` and ``results/mutation/mutation.md``.

A surviving mutant is *equivalent* when ``tools/mutation_equivalents.toml`` holds an explanation under its stable
description ``<module>::<function>: <original line> => <mutated line>``; equivalent mutants leave the score's
denominator. Timeouts count as killed (the mutant made the tests hang, so they noticed it).

Usage: ``python tools/mutation.py [--only NAME ...] [--keep]``; exit 0 when every module reaches its target
score, 1 when one misses it, 2 on bad input.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
OUT_DIR = ROOT / "results" / "mutation"
EQUIVALENTS = ROOT / "tools" / "mutation_equivalents.toml"
DETECTED = {"killed", "timeout", "caught by type check", "segfault"}


class MutationConfigError(ValueError):
    """A bad [tool.ipcs_mutation] section or equivalents file."""


# The staging tree's tests/conftest.py: a mutant's tests run fastest first (mutmut's own per-test durations
# from its clean run), so with pytest -x a killed mutant stops at the cheapest test that notices it.
FASTEST_FIRST_CONFTEST = '''"""Written by tools/mutation.py: run the selected tests fastest first."""
import json
from pathlib import Path


def pytest_collection_modifyitems(items):
    stats = Path("mutmut-stats.json")
    durations = json.loads(stats.read_text()).get("duration_by_test", {}) if stats.exists() else {}
    items.sort(key=lambda item: durations.get(item.nodeid, 0.0))
'''


def load_config(pyproject: Path = ROOT / "pyproject.toml") -> dict:
    """Read and check the [tool.ipcs_mutation] section.

    Parameters
    ----------
    pyproject : Path
        The root pyproject.toml.

    Returns
    -------
    dict
        ``target_score`` (float) and ``modules`` (list of dicts with name, source, tests, functions).
    """
    section = tomllib.loads(pyproject.read_text()).get("tool", {}).get("ipcs_mutation")
    if not section:
        raise MutationConfigError(f"{pyproject}: no [tool.ipcs_mutation] section")
    modules = section.get("modules", [])
    names = set()
    for m in modules:
        for key in ("name", "source", "tests"):
            if key not in m:
                raise MutationConfigError(f"tool.ipcs_mutation.modules: key '{key}' missing in {m}")
        if m["name"] in names:
            raise MutationConfigError(f"tool.ipcs_mutation.modules: name '{m['name']}' twice")
        names.add(m["name"])
        for path in [m["source"], *m["tests"]]:
            if not (ROOT / path).is_file():
                raise MutationConfigError(f"tool.ipcs_mutation.modules.{m['name']}: no file {path}")
        m.setdefault("functions", [])
        m.setdefault("deselect", [])
        m.setdefault("apply_functions", [])
    return {"target_score": float(section.get("target_score", 0.9)), "modules": modules}


def load_equivalents(path: Path = EQUIVALENTS) -> dict[str, str]:
    """Explanations of equivalent mutants, keyed by stable description.

    Parameters
    ----------
    path : Path
        A TOML file of ``[[equivalent]]`` tables with ``mutant`` and ``why``.

    Returns
    -------
    dict[str, str]
        Stable description -> explanation.
    """
    if not path.exists():
        return {}
    out = {}
    for entry in tomllib.loads(path.read_text()).get("equivalent", []):
        if not entry.get("mutant") or not entry.get("why"):
            raise MutationConfigError(f"{path}: every [[equivalent]] needs 'mutant' and 'why', got {entry}")
        out[entry["mutant"]] = entry["why"]
    return out


def _package_dirs() -> list[Path]:
    inits = (ROOT / "ros2_ws" / "src").glob("*/*/__init__.py")
    return sorted(p for p in inits if p.parent.name == p.parent.parent.name)


def stage(module: dict, work: Path) -> str:
    """Lay out the staging tree of one module and return the mutated file's path relative to it.

    Parameters
    ----------
    module : dict
        One entry of the config's modules.
    work : Path
        The staging directory (emptied first).

    Returns
    -------
    str
        ``src/<package>/<file>.py``, the path mutmut mutates.
    """
    shutil.rmtree(work, ignore_errors=True)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    for init in _package_dirs():
        shutil.copytree(init.parent, work / "src" / init.parent.name, ignore=ignore)
    parts = Path(module["source"]).parts  # ros2_ws/src/<package>/<package>/.../<file>.py
    relative = "/".join(["src", *parts[3:]])
    refresh_tests(module, work, relative)
    return relative


def refresh_tests(module: dict, work: Path, relative: str) -> None:
    """Copy the module's test files to ``work/tests`` and write the staging tree's mutmut config.

    The arguments are those of `mutate_module`, which documents them.
    """
    tests = work / "tests"
    tests.mkdir(parents=True, exist_ok=True)
    for test in module["tests"]:
        shutil.copy2(ROOT / test, tests / Path(test).name)
    for mirror in (work / "mutants" / "tests",):
        if mirror.exists():
            for test in module["tests"]:
                shutil.copy2(ROOT / test, mirror / Path(test).name)
    for folder in (tests, work / "mutants" / "tests"):
        if folder.exists():
            (folder / "conftest.py").write_text(FASTEST_FIRST_CONFTEST)
    deselect = []
    for node in module["deselect"]:
        deselect += ["--deselect", "tests/" + node]
    (work / "pyproject.toml").write_text(
        "[tool.mutmut]\n"
        'source_paths = ["src"]\n'
        f'only_mutate = ["{relative}"]\n'
        f'pytest_add_cli_args = {json.dumps(["-p", "no:cacheprovider", "-q", *deselect])}\n'
        'pytest_add_cli_args_test_selection = ["tests"]\n'
        "use_git_change_detection = false\n"
        "track_dependencies = false\n"
        "\n[tool.pytest.ini_options]\n"
        'addopts = "--import-mode=importlib"\n')


def verdicts(work: Path, relative: str) -> dict[str, str]:
    """mutmut's status of every generated mutant of the module ("not checked" before a run).

    Parameters
    ----------
    work : Path
        The staging directory.
    relative : str
        The mutated file relative to ``work``.

    Returns
    -------
    dict[str, str]
        Mutant name -> status.
    """
    meta = work / "mutants" / (relative + ".meta")
    if not meta.exists():
        return {}
    from mutmut.stats import status_by_exit_code
    return {name: status_by_exit_code[code] for name, code in json.loads(meta.read_text())["exit_code_by_key"].items()}


def in_scope_names(module: dict, work: Path, relative: str) -> list[str]:
    """The generated mutants the module's score counts (see ``in_scope``).

    Parameters
    ----------
    module : dict
        One entry of the config's modules.
    work : Path
        The staging directory, after mutmut generated the mutants.
    relative : str
        The mutated file relative to ``work``.

    Returns
    -------
    list[str]
        Mutant names.
    """
    names = sorted(verdicts(work, relative), key=_natural)
    if not module["functions"]:
        return names
    from mutmut.mutation.diff_apply import get_diff_for_mutant
    previous = Path.cwd()
    os.chdir(work)
    try:
        return [n for n in names if _function_listed(_readable_function(n), module["functions"])
                and in_scope(_readable_function(n), get_diff_for_mutant(n, path=relative), module["functions"])]
    finally:
        os.chdir(previous)


def _function_listed(function: str, scope: list[str]) -> bool:
    return any(entry.partition(":")[0].strip() == function for entry in scope)


def _pattern(relative: str, function: str) -> str:
    """mutmut's name pattern of every mutant of one function (``Class.method`` or ``function``)."""
    module = relative.removeprefix("src/").removesuffix(".py").replace("/", ".")
    cls, _, name = function.rpartition(".")
    return f"{module}.xǁ{cls}ǁ{name}__mutmut_*" if cls else f"{module}.x_{name}__mutmut_*"


def mutate_module(module: dict, work: Path, relative: str, log: Path, retest: bool, workers: int = 1) -> int:
    """Run mutmut on the module's mutants that count, in one or two passes.

    A module scoped to some functions first runs the mutants of its whole-function entries (or of its
    first function), which also makes mutmut generate every mutant; then the remaining mutants in scope.
    With ``retest``, only the mutants in scope that a previous run did not kill are run again.

    Parameters
    ----------
    module : dict
        One entry of the config's modules.
    work : Path
        The staging directory.
    relative : str
        The mutated file relative to ``work``.
    log : Path
        Where mutmut's output goes.
    retest : bool
        Rerun the survivors of an earlier run instead of a fresh run.
    workers : int
        mutmut's parallel children.

    Returns
    -------
    int
        mutmut's exit code (0 when nothing was left to run).
    """
    if not retest:
        whole = [e.strip() for e in module["functions"] if ":" not in e] or \
            [module["functions"][0].partition(":")[0].strip()] if module["functions"] else []
        code = run_mutmut(work, log, [_pattern(relative, f) for f in whole] or None, workers)
        if code != 0 or not module["functions"]:
            return code
    status = verdicts(work, relative)
    names = [n for n in in_scope_names(module, work, relative)
             if status[n] not in DETECTED and (retest or status[n] == "not checked")]
    return run_mutmut(work, log.with_suffix(".rerun.log"), names, workers) if names else 0


def run_mutmut(work: Path, log: Path, mutants: list[str] | None = None, workers: int = 1) -> int:
    """Run ``mutmut run`` at low priority.

    Parameters
    ----------
    work : Path
        The staging directory.
    log : Path
        Where mutmut's output goes.
    mutants : list[str] or None
        Only these mutants (rerun even if they have a verdict); None for all without one.
    workers : int
        mutmut's parallel children (``--max-children``).

    Returns
    -------
    int
        mutmut's exit code.
    """
    # Without entry-point plugin autoloading a pytest session starts in a quarter of the time (the ROS
    # environment puts hundreds of distributions on sys.path); the core's tests need no plugin.
    env = dict(os.environ, PYTHONDONTWRITEBYTECODE="1", PYTEST_DISABLE_PLUGIN_AUTOLOAD="1")
    command = ["nice", "-n", "10", sys.executable, "-m", "mutmut", "run", "--max-children", str(workers),
               *(mutants or [])]
    with log.open("w") as out:
        return subprocess.call(command, cwd=work, stdout=out, stderr=subprocess.STDOUT, env=env)


def check_by_applying(module: dict, work: Path, relative: str, log: Path) -> dict[str, int]:
    """Re-check the survivors in ``apply_functions`` by writing each into the source and running the tests.

    mutmut switches mutants at call time, so a function that runs while the module is imported (a factory
    whose closures are module-level constants, like params.py's ``_number``) always runs its original
    body: its mutants can only be tested by putting them into the source. Each is applied to the staging
    copy with ``mutmut apply``, the module's tests run in a fresh pytest process, and the copy is restored.
    The parameters are those of `mutate_module` (``log`` gets the test output).

    Returns
    -------
    dict[str, int]
        Mutant name -> pytest's exit code (1: killed, 0: survived).
    """
    if not module["apply_functions"]:
        return {}
    status = verdicts(work, relative)
    names = [n for n in in_scope_names(module, work, relative)
             if status[n] not in DETECTED and _readable_function(n) in module["apply_functions"]]
    original = work / relative
    pristine = original.read_bytes()
    env = dict(os.environ, PYTHONDONTWRITEBYTECODE="1", PYTEST_DISABLE_PLUGIN_AUTOLOAD="1",
               PYTHONPATH=f"{work / 'src'}{os.pathsep}{os.environ.get('PYTHONPATH', '')}")
    deselect = [arg for node in module["deselect"] for arg in ("--deselect", "tests/" + node)]
    codes = {}
    with log.open("w") as out:
        for name in names:
            try:
                subprocess.run([sys.executable, "-m", "mutmut", "apply", name], cwd=work, check=True,
                               stdout=out, stderr=subprocess.STDOUT, env=env)
                codes[name] = subprocess.call(
                    ["nice", "-n", "10", sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider",
                     "--import-mode=importlib", *deselect, "tests"], cwd=work, stdout=out, stderr=subprocess.STDOUT,
                    env=env)
            finally:
                original.write_bytes(pristine)
            print(f"{name}: pytest exit {codes[name]}", file=out, flush=True)
    meta = work / "mutants" / (relative + ".meta")
    data = json.loads(meta.read_text())
    for name, code in codes.items():
        data["exit_code_by_key"][name] = 1 if code == 1 else 0
    meta.write_text(json.dumps(data))
    return codes


def default_workers() -> int:
    """One mutmut child per core on a quiet machine, one when the machine is already busy.

    Returns
    -------
    int
        The number of children: the core count when the 1-minute load average is below half of it, else 1.
    """
    cores = os.cpu_count() or 1
    return cores if os.getloadavg()[0] < 0.5 * cores else 1


def _stable_description(module: str, function: str, diff: str, seen: dict[str, int]) -> str:
    removed = [line[1:].strip() for line in diff.splitlines() if line.startswith("-") and not line.startswith("---")]
    added = [line[1:].strip() for line in diff.splitlines() if line.startswith("+") and not line.startswith("+++")]
    key = f"{module}::{function}: {' / '.join(removed)} => {' / '.join(added)}"
    seen[key] = seen.get(key, 0) + 1
    return key if seen[key] == 1 else f"{key} #{seen[key]}"


def collect(module: dict, work: Path, relative: str, equivalents: dict[str, str]) -> dict:
    """Read mutmut's verdicts for one module and score them.

    Parameters
    ----------
    module : dict
        One entry of the config's modules.
    work : Path
        The staging directory mutmut ran in.
    relative : str
        The mutated file relative to ``work``.
    equivalents : dict[str, str]
        Stable description -> explanation.

    Returns
    -------
    dict
        Counts, score and the survivors (name, description, diff) and equivalents of the module.
    """
    previous = Path.cwd()
    os.chdir(work)
    try:
        from mutmut.mutation.data import SourceFileMutationData
        from mutmut.mutation.diff_apply import get_diff_for_mutant
        from mutmut.stats import status_by_exit_code
        data = SourceFileMutationData(path=Path(relative))
        data.load()
        seen: dict[str, int] = {}
        counts: dict[str, int] = {}
        survivors, equivalent = [], []
        for name, exit_code in sorted(data.exit_code_by_key.items(), key=lambda kv: _natural(kv[0])):
            function = _readable_function(name)
            if module["functions"] and not _function_listed(function, module["functions"]):
                continue
            status = status_by_exit_code[exit_code]
            diff = get_diff_for_mutant(name, path=relative)
            if not in_scope(function, diff, module["functions"]):
                continue
            description = _stable_description(module["name"], function, diff, seen)
            if status not in DETECTED and description in equivalents:
                equivalent.append({"mutant": name, "description": description, "why": equivalents[description]})
                status = "equivalent"
            elif status not in DETECTED:
                survivors.append({"mutant": name, "status": status, "description": description, "diff": diff})
            counts[status] = counts.get(status, 0) + 1
    finally:
        os.chdir(previous)
    total = sum(counts.values())
    considered = total - counts.get("equivalent", 0)
    detected = sum(v for k, v in counts.items() if k in DETECTED)
    return {"name": module["name"], "source": module["source"], "tests": module["tests"],
            "functions": module["functions"], "mutants": total, "equivalent": counts.get("equivalent", 0),
            "detected": detected, "counts": counts,
            "score": detected / considered if considered else 1.0, "survivors": survivors,
            "equivalents": equivalent}


def in_scope(function: str, diff: str, scope: list[str]) -> bool:
    """Whether a mutant is one the module's score counts.

    Parameters
    ----------
    function : str
        ``Class.method`` or ``function`` of the mutant.
    diff : str
        The mutant's unified diff against the original function.
    scope : list[str]
        Entries ``"function"`` (all its mutants) or ``"function: text"`` (only mutants of lines containing
        ``text``); empty means every function.

    Returns
    -------
    bool
        True when the mutant counts.
    """
    if not scope:
        return True
    removed = [line[1:] for line in diff.splitlines() if line.startswith("-") and not line.startswith("---")]
    for entry in scope:
        name, _, text = entry.partition(":")
        if name.strip() == function and (not text.strip() or any(text.strip() in line for line in removed)):
            return True
    return False


def _natural(name: str) -> tuple:
    head, _, number = name.rpartition("_")
    return (head, int(number)) if number.isdigit() else (name, 0)


def _readable_function(mutant_name: str) -> str:
    """``ipcs_x.m.xǁClassǁmethod__mutmut_3`` -> ``Class.method``; ``ipcs_x.m.x_func__mutmut_3`` -> ``func``."""
    local = mutant_name.rsplit(".", 1)[1].rsplit("__mutmut_", 1)[0]
    if local.startswith("xǁ"):
        return ".".join(local[2:].split("ǁ"))
    return local.removeprefix("x_")


def write_report(results: list[dict], target: float, seconds: float, run: dict | None = None) -> None:
    """Write results/mutation/mutation.json and mutation.md.

    Parameters
    ----------
    results : list[dict]
        One ``collect`` result per module.
    target : float
        The score each module must reach.
    seconds : float
        Wall time of the whole run.
    run : dict or None
        How it ran: ``workers`` and the 1-minute load average at the start and the end (``load_start``,
        ``load_end``).
    """
    run = run or {}
    OUT_DIR.mkdir(parents=True, exist_ok=True)
    previous = OUT_DIR / "mutation.json"
    if previous.exists():       # a run of some modules keeps the others' last results
        names = {r["name"] for r in results}
        kept = [r for r in json.loads(previous.read_text()).get("modules", []) if r["name"] not in names]
        results = sorted(kept + results, key=lambda r: r.get("order", 0))
    (OUT_DIR / "mutation.json").write_text(json.dumps(
        {"target_score": target, "wall_time_s": round(seconds, 1), **run, "modules": results}, indent=2) + "\n")
    lines = ["# Mutation score (mutmut, one run per module against its own test files)", "",
             f"Wall time {seconds:.0f} s; target {target:.0%} of non-equivalent mutants killed per module.",
             *([f"{run['workers']} mutmut worker(s); 1-minute load average {run['load_start']:.1f} at the start, "
                f"{run['load_end']:.1f} at the end."] if run else []), "",
             "| module | mutants | equivalent | killed | survived | score | target met | wall time |",
             "| --- | ---: | ---: | ---: | ---: | ---: | --- | ---: |"]
    for r in results:
        met = "yes" if r["score"] >= target else "NO"
        lines.append(f"| {r['name']} | {r['mutants']} | {r['equivalent']} | {r['detected']} | {len(r['survivors'])} "
                     f"| {r['score']:.1%} | {met} | {r.get('wall_time_s', 0):.0f} s |")
    for r in results:
        if r["survivors"]:
            lines += ["", f"## Surviving in {r['name']} ({r['source']})", ""]
            lines += [f"- `{s['mutant']}` ({s['status']}): `{s['description']}`" for s in r["survivors"]]
        if r["equivalents"]:
            lines += ["", f"## Equivalent in {r['name']}", ""]
            lines += [f"- `{e['description']}`: {e['why']}" for e in r["equivalents"]]
    (OUT_DIR / "mutation.md").write_text("\n".join(lines) + "\n")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", nargs="+", metavar="NAME", help="run these modules only, in this order")
    parser.add_argument("--report", action="store_true",
                        help="run nothing: score the verdicts already in results/mutation/work and write the report")
    parser.add_argument("--keep", action="store_true",
                        help="reuse the staging tree and its verdicts: rerun only the surviving mutants, "
                             "against the current test files")
    parser.add_argument("--workers", type=int, metavar="N",
                        help="mutmut children in parallel (default: one per core on a quiet machine, 1 when busy)")
    args = parser.parse_args(argv)
    if args.workers is not None and args.workers < 1:
        print(f"mutation: --workers must be at least 1, got {args.workers}", file=sys.stderr)
        return 2
    workers = args.workers or default_workers()
    try:
        config = load_config()
        equivalents = load_equivalents()
    except (MutationConfigError, tomllib.TOMLDecodeError, OSError) as exc:
        print(f"mutation: {exc}", file=sys.stderr)
        return 2
    modules = config["modules"]
    if args.only:
        unknown = sorted(set(args.only) - {m["name"] for m in modules})
        if unknown:
            print(f"mutation: unknown module '{unknown[0]}' (known: {', '.join(m['name'] for m in modules)})",
                  file=sys.stderr)
            return 2
        by_name = {m["name"]: m for m in modules}
        modules = [by_name[name] for name in dict.fromkeys(args.only)]     # in the order asked
    start = time.monotonic()
    load_start = os.getloadavg()[0]
    results = []
    for module in modules:
        work = OUT_DIR / "work" / module["name"]
        t0 = time.monotonic()
        if args.report:
            if not (work / "mutants").exists():
                print(f"[mutation] {module['name']}: no earlier run to report", flush=True)
                continue
            relative = (work / "pyproject.toml").read_text().split('only_mutate = ["')[1].split('"')[0]
            result = collect(module, work, relative, equivalents)
            result["order"] = [m["name"] for m in config["modules"]].index(module["name"])
            results.append(result)
            print(f"[mutation] {module['name']}: {result['detected']}/{result['mutants'] - result['equivalent']} "
                  f"killed ({result['score']:.1%}), {result['equivalent']} equivalent", flush=True)
            continue
        retest = args.keep and (work / "mutants").exists()
        if retest:
            relative = (work / "pyproject.toml").read_text().split('only_mutate = ["')[1].split('"')[0]
            refresh_tests(module, work, relative)
        else:
            relative = stage(module, work)
        code = mutate_module(module, work, relative, OUT_DIR / f"{module['name']}.log", retest, workers)
        if code == 0:
            check_by_applying(module, work, relative, OUT_DIR / f"{module['name']}.applied.log")
        if code != 0:
            log = OUT_DIR / f"{module['name']}.log"
            print(f"mutation: mutmut failed on {module['name']} (exit {code}); see {log}", file=sys.stderr)
            return 2
        result = collect(module, work, relative, equivalents)
        result["wall_time_s"] = round(time.monotonic() - t0, 1)
        result["order"] = [m["name"] for m in config["modules"]].index(module["name"])
        results.append(result)
        print(f"[mutation] {module['name']}: {result['detected']}/{result['mutants'] - result['equivalent']} killed "
              f"({result['score']:.1%}), {result['equivalent']} equivalent, {len(result['survivors'])} surviving, "
              f"{result['wall_time_s']:.0f} s", flush=True)
    seconds = time.monotonic() - start
    write_report(results, config["target_score"], seconds,
                 {"workers": workers, "load_start": round(load_start, 2), "load_end": round(os.getloadavg()[0], 2)})
    print(f"[mutation] report: {OUT_DIR / 'mutation.md'} ({seconds:.0f} s)")
    return 0 if all(r["score"] >= config["target_score"] for r in json.loads(
        (OUT_DIR / "mutation.json").read_text())["modules"]) else 1


if __name__ == "__main__":
    sys.exit(main())
