"""Scenarios and FMUs on a line of one's own: a [line] table in the scenario or a line file named
where a preset name goes (relative to the scenario file), the FMUs' String parameter `line`
holding a preset name or the line's TOML text, and one scenario switching model by one word."""

from __future__ import annotations

import numpy as np
import pytest
from fmpy import simulate_fmu

from fmus.build import ensure
from fmus.catenary_fe.model import FECatenary
from fmus.catenary_modal.model import ModalCatenary
from fmus.catenary_modal.parameters import ModalParameters
from fmus.common.line import load
from orchestrator import scenario

LINE = "conventional-12kn-50m-presag"

SCENARIO = """
name = "own-line"
[catenary]
model = "modal"
preset = "3s-75-115"
{catenary_line}
{line_table}
[[pantograph]]
preset = "3mass-hs"
[run]
speed_kmh = 200.0
x_start_m = 100.0
x_end_m = 400.0
[analysis]
x_from_m = 200.0
x_to_m = 400.0
filter_order = 4
"""


def test_a_line_file_relative_to_the_scenario_and_a_line_table(tmp_path):
    (tmp_path / "lines").mkdir()
    (tmp_path / "lines" / "mine.toml").write_text(load(LINE).to_toml())
    (tmp_path / "a.toml").write_text(SCENARIO.format(catenary_line='line = "lines/mine.toml"', line_table=""))
    (tmp_path / "b.toml").write_text(SCENARIO.format(catenary_line="", line_table='[line]\nbase = "en50318"\n'
                                                     "span_length = 63.0\n[line.contact_wire]\ntension = 27000.0\n"))
    a, b = scenario.load(tmp_path / "a.toml"), scenario.load(tmp_path / "b.toml")
    assert scenario.check(a) == [] and scenario.check(b) == []
    assert a.line_obj() == load(LINE) and a.filter_order == 4
    assert b.line_obj().span_length == 63.0 and b.line_obj().contact_wire.tension == 27000.0
    # the FMUs get the line's TOML text, which loads back to the same line
    assert load(a.catenary_fmu_parameters()["line"]) == a.line_obj()
    assert load(b.catenary_fmu_parameters()["line"]) == b.line_obj()
    assert scenario.load("default").catenary_fmu_parameters()["line"] == "c270"  # a preset by its name
    # the scenario's record (run.json) carries the line itself
    assert scenario.from_dict(b.to_dict()).line_obj() == b.line_obj()


def test_one_word_switches_the_model_and_the_window_preset_goes_only_to_the_modal_models():
    s = scenario.load("default")
    assert s.catenary_fmu_parameters()["preset"] == "3s-75-115"
    fe = s.with_changes(catenary="fe")
    assert "preset" not in fe.catenary_fmu_parameters()
    # a scenario file that names the FE model and a modal preset is told the preset does not apply
    d = s.to_dict()
    d["catenary"]["model"] = "fe"
    written = scenario.from_dict(d)
    assert "preset" not in written.catenary_fmu_parameters()
    assert any("modal window's preset" in n for n in scenario.check(written))


def test_the_analysis_section_must_lie_on_the_line(tmp_path):
    # on the FE's tension section (the periodic modal window has no end of line)
    (tmp_path / "s.toml").write_text(SCENARIO.format(catenary_line=f'line = "{LINE}"', line_table="")
                                     .replace("x_to_m = 400.0", "x_to_m = 1500.0").replace('model = "modal"', 'model = "fe"'))
    with pytest.raises(scenario.ScenarioError, match=r"\[analysis\] x_to_m = 1500 m is not on line"):
        scenario.check(scenario.load(tmp_path / "s.toml"))


@pytest.fixture(scope="module")
def fmus(fmu_cache):
    return ensure(["catenary_fe", "catenary_modal"], fmu_cache)


def test_the_fmus_take_the_line_as_toml_text_and_run_as_the_models_do(fmus):
    line = load(LINE)
    start = {"line": line.to_toml(), "speed": 50.0, "contact[1].force": 120.0, "x_start": 120.0}
    res = simulate_fmu(str(fmus["catenary_fe"]), stop_time=0.05, output_interval=0.005, start_values=start)
    fe = FECatenary(line, x_start=120.0, speed=50.0)
    z = [fe.contact_state()[1][0]]
    for _ in range(len(res) - 1):
        fe.advance(0.005, 50.0, [120.0])
        z.append(fe.contact_state()[1][0])
    np.testing.assert_allclose(res["contact[1].z"], z, rtol=1e-12, atol=1e-15)
    res = simulate_fmu(str(fmus["catenary_modal"]), stop_time=0.2, output_interval=0.005, start_values=start)
    m = ModalCatenary(ModalParameters.preset("3s-75-115", line=line, x_start=120.0))
    m.set_speed(50.0)
    m.set_forces([120.0])
    z = [m.contact_z[0]]
    for _ in range(len(res) - 1):
        m.advance(0.005)
        z.append(m.contact_z[0])
    np.testing.assert_allclose(res["contact[1].z"], z, rtol=1e-12, atol=1e-15)
