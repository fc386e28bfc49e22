"""The paper's numbers (ipcs_experiments.paper_results): one file, read through one checked loader."""

import re

import pytest
import yaml

from ipcs_control.strategies import TABLE_VI
from ipcs_experiments.paper_results import DEFAULT_PATH, PaperResultsError, load_paper_results, read_paper_results


@pytest.fixture
def paper_data():
    return yaml.safe_load(DEFAULT_PATH.read_text())


def write(tmp_path, data) -> str:
    path = tmp_path / "paper_results.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_the_installed_file_holds_table_vi_for_every_strategy_in_the_tables_order():
    paper = load_paper_results()
    assert tuple(paper.table_vi) == TABLE_VI
    assert all(row.label for row in paper.table_vi.values())
    full = paper.table_vi["hinf_dob_tustin"]
    assert full.errors == (full.theta_deg, full.phi_deg, full.x_mm, full.y_mm)
    # The paper's own reading of its table: full compensation has the smallest errors of the seven.
    assert all(full.x_mm <= row.x_mm and full.y_mm <= row.y_mm for row in paper.table_vi.values())
    assert set(paper.moa_deg) == {"hybrid", "hinf_only"}
    assert all(h > o for h, o in zip(paper.moa_deg["hybrid"], paper.moa_deg["hinf_only"]))


def test_the_loader_reads_what_the_file_says(tmp_path, paper_data):
    paper_data["table_vi"]["hinf"]["x_mm"] = 6.25
    paper_data["battery_impact_times_s"] = [2.0, 8.5]
    paper = read_paper_results(write(tmp_path, paper_data))
    assert paper.table_vi["hinf"].x_mm == 6.25
    assert paper.battery_impact_times_s == (2.0, 8.5)


@pytest.mark.parametrize("change, message", [
    (lambda d: d["table_vi"]["hinf"].pop("x_mm"), "key 'table_vi.hinf.x_mm': missing"),
    (lambda d: d["shift"].update(distance_mm="75 mm"), "key 'shift.distance_mm': expected a finite number"),
    (lambda d: d["moa_deg"]["hybrid"].update(z=1.0), "key 'moa_deg.hybrid.z': unknown key"),
    (lambda d: d.update(battery_impact_times_s=[1.0]), "key 'battery_impact_times_s': expected a list of two"),
    (lambda d: d["head"]["light"].update(mass_g=-50.0), "key 'head.light.mass_g': must be >= 0"),
    (lambda d: d.pop("inclined"), "key 'inclined': missing"),
    (lambda d: d["table_vi"]["hinf"].update(label=""), "key 'table_vi.hinf.label': expected a text"),
])
def test_a_bad_key_is_a_one_line_error_naming_it(tmp_path, paper_data, change, message):
    change(paper_data)
    path = write(tmp_path, paper_data)
    with pytest.raises(PaperResultsError) as error:
        read_paper_results(path)
    text = str(error.value)
    assert text.startswith(str(path)) and message in text and "\n" not in text


@pytest.mark.parametrize("content, message", [
    (None, "cannot read"),
    ("table_vi: [unclosed\n", "not valid YAML"),
    ("", "key '(top level)': expected a mapping"),
    ("- a list\n", "key '(top level)': expected a mapping"),
])
def test_an_unreadable_broken_or_empty_file_is_a_one_line_error(tmp_path, content, message):
    path = tmp_path / "paper_results.yaml"
    if content is not None:
        path.write_text(content)
    with pytest.raises(PaperResultsError, match=re.escape(message)) as error:
        read_paper_results(path)
    assert "\n" not in str(error.value)
