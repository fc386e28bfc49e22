"""One place for the defaults: the nodes' specs. The YAML files and the docs' tables repeat them; they agree."""

import re
from pathlib import Path

import pytest
import yaml

from ipcs_common.parameters import render_default
from ipcs_control.controller_node import CONFIG_SPECS, NODE_SPECS
from ipcs_driver.driver_node import SPECS as DRIVER_SPECS
from ipcs_sim.rig_node import SPECS as RIG_SPECS

ROOT = Path(__file__).resolve().parents[4]
SRC = ROOT / "ros2_ws" / "src"
NODES = {
    "driver": (DRIVER_SPECS, SRC / "ipcs_driver" / "config" / "driver.yaml", ROOT / "docs" / "driver.md",
               "### Driver (`ipcs_driver/config/driver.yaml`)"),
    "rig": (RIG_SPECS, SRC / "ipcs_sim" / "config" / "rig.yaml", ROOT / "docs" / "driver.md",
            "### Rig (`ipcs_sim/config/rig.yaml`)"),
    "controller": (NODE_SPECS + CONFIG_SPECS, SRC / "ipcs_control" / "config" / "controller.yaml",
                   ROOT / "docs" / "controller_node.md", "## Parameters"),
}


def flatten(tree, prefix=""):
    leaves = {}
    for key, value in tree.items():
        if isinstance(value, dict):
            leaves.update(flatten(value, f"{prefix}{key}."))
        else:
            leaves[f"{prefix}{key}"] = value
    return leaves


def docs_rows(path: Path, heading: str) -> dict[str, str]:
    """key -> default text of the first table after `heading`."""
    text = path.read_text().split(heading, 1)[1]
    table = text[text.index("\n|") + 1:].split("\n\n", 1)[0]
    rows = {}
    for line in table.splitlines()[2:]:
        match = re.match(r"\| `([^`]+)` \| `([^`]*)` \|", line)
        assert match, f"{path.name}: a row that is not '| `key` | `default` | ...': {line}"
        rows[match.group(1)] = match.group(2)
    return rows


@pytest.mark.parametrize("node", NODES)
def test_the_yaml_file_repeats_the_spec_defaults_under_the_wildcard(node):
    specs, config, _, _ = NODES[node]
    data = yaml.safe_load(config.read_text())
    assert list(data) == ["/**"], f"{config.name}: one '/**' section"
    defaults = {spec.name: spec.default for spec in specs}
    values = flatten(data["/**"]["ros__parameters"])
    unknown = sorted(set(values) - set(defaults))
    assert not unknown, f"{config.name}: keys without a spec: {unknown}"
    differing = {k: (v, defaults[k]) for k, v in values.items() if v != defaults[k]}
    assert not differing, f"{config.name} (file, spec): {differing}"


@pytest.mark.parametrize("node", NODES)
def test_the_docs_table_lists_every_parameter_with_its_spec_default(node):
    specs, _, docs, heading = NODES[node]
    rows = docs_rows(docs, heading)
    assert list(rows) == [spec.name for spec in specs], f"{docs.name}: the table's keys are the specs'"
    differing = {spec.name: (rows[spec.name], render_default(spec.default)) for spec in specs
                 if rows[spec.name] != render_default(spec.default)}
    assert not differing, f"{docs.name} (table, spec): {differing}"


def test_every_spec_has_a_description():
    for node, (specs, _, _, _) in NODES.items():
        assert all(spec.description for spec in specs), node
