"""Every package.xml declares what its Python code imports (issue #14, item 7).

Each non-stdlib module imported by a package's code (including function-level imports, launch
files and `python -m MODULE` commands) must be a run dependency of that package: the workspace
package itself, a ROS package of the same name, or a rosdep key (`ROSDEP_KEYS`). Modules without
a rosdep key are declared as `<export><pip_depend>NAME</pip_depend></export>` and must be in
requirements.txt (docs/packaging.md: the pip step).
"""

import ast
import re
import sys
import xml.etree.ElementTree as ElementTree
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[4]
SRC = ROOT / "ros2_ws" / "src"
ROSDEP_KEYS = {"numpy": "python3-numpy", "scipy": "python3-scipy", "yaml": "python3-yaml",
               "matplotlib": "python3-matplotlib", "can": "python3-can", "psutil": "python3-psutil"}
PIP_ONLY = {"rosbags": "rosbags", "highspy": "highspy", "can_remote": "python-can-remote", "mcap": "mcap",
            "mcap_ros2": "mcap-ros2-support", "control": "control"}
BUILD_ONLY = {"setuptools"}
PACKAGES = sorted(p.parent.name for p in SRC.glob("*/package.xml"))


def manifest(package: str) -> tuple[set[str], set[str]]:
    root = ElementTree.parse(SRC / package / "package.xml").getroot()
    run = {e.text.strip() for tag in ("depend", "exec_depend") for e in root.iter(tag) if e.text}
    pip = {e.text.strip() for e in root.iter("pip_depend") if e.text}
    return run, pip


def imported_modules(package: str) -> dict[str, str]:
    """Top-level module -> the first file that uses it, for the package's code (not its tests)."""
    used = {}
    for path in sorted((SRC / package).rglob("*.py")):
        if "test" in path.relative_to(SRC / package).parts or path.name == "setup.py":
            continue
        text = path.read_text()
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.Import):
                modules = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                modules = [node.module]
            else:
                continue
            for module in modules:
                used.setdefault(module.split(".")[0], str(path.relative_to(SRC)))
        for module in re.findall(r'"-m", "([A-Za-z_]+)"', text):
            used.setdefault(module, str(path.relative_to(SRC)))
    return {m: where for m, where in used.items() if m not in sys.stdlib_module_names and m not in BUILD_ONLY
            and m != package}


def requirement_names() -> set[str]:
    lines = (ROOT / "requirements.txt").read_text().splitlines()
    return {line.split("#")[0].strip().lower() for line in lines if line.split("#")[0].strip()}


@pytest.mark.parametrize("package", PACKAGES)
def test_each_import_is_a_declared_run_dependency(package):
    run, pip = manifest(package)
    missing = []
    for module, where in sorted(imported_modules(package).items()):
        if module in PIP_ONLY:
            if PIP_ONLY[module] not in pip:
                missing.append(f"{module} ({where}): <pip_depend>{PIP_ONLY[module]}</pip_depend>")
        elif ROSDEP_KEYS.get(module, module) not in run:
            missing.append(f"{module} ({where}): <exec_depend>{ROSDEP_KEYS.get(module, module)}</exec_depend>")
    assert not missing, f"{package}/package.xml misses " + "; ".join(missing)


@pytest.mark.parametrize("package", PACKAGES)
def test_pip_dependencies_are_in_the_requirements(package):
    _, pip = manifest(package)
    assert pip <= requirement_names(), f"{package}: {sorted(pip - requirement_names())} not in requirements.txt"


def test_the_pip_step_is_documented():
    text = (ROOT / "docs" / "packaging.md").read_text()
    declared = set().union(*(manifest(p)[1] for p in PACKAGES))
    assert declared and all(f"`{name}`" in text for name in declared), sorted(declared)
