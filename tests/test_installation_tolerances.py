"""Installation tolerances: random dropper length errors (Line.dropper_height_error_std / _seed)
seen by the FE and the modal catenary as the same irregular static contact-wire profile."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from fmus.common.fe import static as fe_static
from fmus.common.fe.assembly import assemble as fe_assemble
from fmus.common.fe.parameters import FEParameters
from fmus.catenary_modal.model import ModalCatenary, kernels
from fmus.catenary_modal.parameters import ModalParameters
from fmus.common.line import LineError, from_table, load, preset

STD = 0.005  # m


def _line(std=STD, seed=3, **kw):
    return preset("en50318").with_overrides(dropper_height_error_std=std, dropper_height_error_seed=seed, **kw)


def test_errors_are_reproducible_from_the_seed_and_have_the_requested_std():
    a, b, c = (_line(seed=s, n_spans=400).dropper_length_errors() for s in (7, 7, 8))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert a.size == 400 * 9
    # sample std of 3600 normal draws: relative standard error 1 / sqrt(2 n) = 1.2 %, checked to 5 %
    assert np.std(a) == pytest.approx(STD, rel=0.05)
    assert abs(np.mean(a)) < 4 * STD / np.sqrt(a.size)
    # the draw is numpy's PCG64 normal stream
    ref = np.random.Generator(np.random.PCG64(7)).normal(0.0, STD, a.size)
    np.testing.assert_array_equal(a, ref)


def test_std_zero_is_exactly_todays_line():
    base = preset("en50318")
    zero = base.with_overrides(dropper_height_error_std=0.0, dropper_height_error_seed=5)
    assert base.to_toml() == zero.to_toml()  # the defaults are not written
    assert "dropper_height_error" not in base.to_toml()
    s = np.linspace(0.0, base.length, 2001)
    np.testing.assert_array_equal(zero.static_height(s), base.static_height(s))
    for a, b in zip(zero.profile_hangers(), base.hangers()):
        np.testing.assert_array_equal(a, b)
    # a line with errors goes through its TOML text unchanged
    line = _line()
    again = load(line.to_toml())
    assert again == line
    np.testing.assert_array_equal(fe_static.dropper_height_errors(again), fe_static.dropper_height_errors(line))


def test_fe_contact_wire_moves_by_each_droppers_error():
    """FE static design with each dropper's length changed by its error: every dropper has that
    length, and the wires take the change up together: at each dropper the contact wire's lift
    minus the messenger's is minus the length error minus the dropper's extra stretch dT / k
    (the dropper's own balance, to 1e-9 m). The dropper is much stiffer than the wires (k = 1e5
    N/m), so dT / k is small: measured max 3.4 % of the largest error, checked to 5 %. The contact
    wire's share of the lift (least-squares slope of its lift on minus the length error) is
    measured 0.43 on EN 50318 (messenger 16 kN, contact wire 20 kN: the messenger, the softer wire,
    gives more), checked in 0.35..0.5."""
    params = FEParameters(element_length=0.5)
    line = _line()
    ref, err = fe_assemble(preset("en50318"), params), fe_assemble(line, params)
    dn = err.mesh.dropper_nodes
    d = line.dropper_length_errors()
    np.testing.assert_allclose(err.statics.dropper_length, ref.statics.dropper_length + d, atol=1e-12)
    dzc = err.statics.contact[dn, 0] - ref.statics.contact[dn, 0]
    dzm = err.statics.messenger[dn, 0] - ref.statics.messenger[dn, 0]
    stretch = (err.statics.dropper_tension - ref.statics.dropper_tension) / line.dropper_k()[0]
    np.testing.assert_allclose(dzc - dzm, -d - stretch, atol=1e-9)
    print(f"max |dT/k| / max |d| = {np.abs(stretch).max() / np.abs(d).max():.3f}")
    assert np.abs(stretch).max() < 0.05 * np.abs(d).max()
    share = np.polyfit(-d, dzc, 1)[0]
    print(f"contact wire share of the lift: {share:.3f}")
    assert 0.35 < share < 0.5
    np.testing.assert_allclose(fe_static.dropper_height_errors(line), dzc, atol=1e-4)  # default FE mesh vs 0.5 m
    # the supports stay at nominal height; a dropper too long for its place is refused
    np.testing.assert_array_equal(err.statics.contact[err.mesh.support_nodes, 0], 0.0)
    with pytest.raises(LineError, match="slack at rest"):
        fe_static.dropper_height_errors(_line(std=0.01, seed=18))


def test_modal_profile_carries_the_same_heights():
    """The modal outputs at rest are the irregular profile: at every dropper of the section the
    same height as the FE's static design; the profile repeats every section, not every span."""
    line = _line()
    p = ModalParameters.preset("5s-75-115", line=line)
    m = ModalCatenary(p)
    d = m.data
    x_abs = line.dropper_x()
    # window coordinates of the droppers ahead of the window's start (a few spans' worth)
    sel = x_abs[(x_abs > m.x_window + 1.0) & (x_abs < m.x_window + 3 * p.span)]
    offsets = sel - m.x_train
    n = sel.size
    x, z, vz = np.zeros(n), np.zeros(n), np.zeros(n)
    kernels().outputs(np.zeros(d.n), np.zeros(d.n), m.xs, 80.0, n, offsets, d.nc, d.window_length, d.span,
                      d.hanger_x, d.hanger_z, d.bay_curvature, d.u_c, x, z, vz, np.zeros(2))
    fe = fe_assemble(line, FEParameters())
    fe_z = dict(zip(np.round(x_abs, 9), fe.statics.contact[fe.mesh.dropper_nodes, 0]))
    np.testing.assert_allclose(z, [fe_z[round(v, 9)] for v in x], atol=1e-12)
    np.testing.assert_allclose(z, fe_static.static_height(line, x), atol=1e-12)
    assert np.abs(z - preset("en50318").static_height(x)).max() > 1e-3  # the errors are there
    # one section later the profile repeats
    np.testing.assert_allclose(fe_static.static_height(line, x + line.length), fe_static.static_height(line, x),
                               atol=1e-12)


@pytest.mark.parametrize("key, value, rule", [
    ("dropper_height_error_std", -0.001, "must be finite, >= 0 and at most 0.05 m"),
    ("dropper_height_error_std", 0.2, "must be finite, >= 0 and at most 0.05 m"),
    ("dropper_height_error_std", float("nan"), "must be finite, >= 0 and at most 0.05 m"),
    ("dropper_height_error_seed", -1, "must be a whole number >= 0"),
    ("dropper_height_error_seed", 1.5, "must be a whole number"),
])
def test_bad_values_are_refused_with_one_clear_error(key, value, rule):
    with pytest.raises(LineError) as e:
        from_table({"base": "en50318", key: value})
    msg = str(e.value)
    assert key in msg and "\n" not in msg
    assert rule in msg


def test_sweep_varies_the_line_of_a_scenario_that_names_its_line():
    """A study's line.* keys on a base naming its line preset: each run's line is that preset with
    the run's error std and seed, passed to the FMUs as its TOML text."""
    from pathlib import Path

    from orchestrator.study import sweep

    study = sweep.load(Path(__file__).parents[1] / "orchestrator/studies/en50318-tolerances.toml")
    runs = sweep.plan(study)
    assert len(runs) == 4 * 6
    r = runs[-1]
    line = r.scenario.line_obj()
    assert line.dropper_height_error_std == r.values["line.dropper_height_error_std"] == 0.01
    assert line.dropper_height_error_seed == r.values["line.dropper_height_error_seed"]
    assert load(r.scenario.line_parameter()) == line
    assert replace(line, name="en50318", dropper_height_error_std=0.0, dropper_height_error_seed=0) == preset("en50318")


def test_native_modal_build_carries_the_irregular_profile(tmp_path):
    """The native modal FMU built on a line with dropper errors writes the whole-section profile
    into its step data: its contact heights are the numba model's to 1e-9 over 2 s."""
    import fmpy

    from fmus.catenary_modal.native import build as nb

    line = _line()
    fmu = nb.build(tmp_path, line=line, platforms=("linux64",))
    dt = 2e-3
    r = fmpy.simulate_fmu(str(fmu), stop_time=2.0, output_interval=dt)
    m = ModalCatenary(ModalParameters.preset("3s-75-115", line=line))
    m.set_speed(300 / 3.6)
    m.set_forces([120.0])
    n_sub = m.steps_in(dt)
    z = [m.contact_z[0]]
    for _ in range(len(r) - 1):
        m.advance_steps(n_sub)
        z.append(m.contact_z[0])
    z = np.array(z)
    assert np.max(np.abs(r["contact[1].z"] - z)) <= 1e-9 * np.max(np.abs(z))
    x = np.asarray(r["x_train"])
    assert np.abs(fe_static.static_height(line, x) - preset("en50318").static_height(x)).max() > 1e-3  # errors in the run


def test_a_whole_section_fe_window_on_the_irregular_line_is_the_full_fe():
    """The FE window takes the FE's static design with the dropper errors: a window holding the
    whole section runs as the full FE (contact height to 1e-9), and both differ from the regular
    line by the errors."""
    from fmus.catenary_fe.model import FECatenary
    from fmus.catenary_fe_window.model import FEWindowCatenary
    from fmus.catenary_fe_window.parameters import WindowParameters

    fe05 = FEParameters(element_length=0.5)
    line = _line(n_spans=5)
    w = FEWindowCatenary(line, fe05, WindowParameters(window_spans=5, spans_ahead=2), x_start=20.0)
    f = FECatenary(line, fe05, x_start=20.0)
    plain = FECatenary(line.with_overrides(dropper_height_error_std=0.0), fe05, x_start=20.0)
    zw, zf, zp = [], [], []
    for _ in range(200):  # 0.5 s at 300 km/h under 160 N
        for m, z in ((w, zw), (f, zf), (plain, zp)):
            m.advance(2.5e-3, 300 / 3.6, [160.0])
            z.append(m.outputs()["contact[1].z"])
    zw, zf, zp = map(np.array, (zw, zf, zp))
    np.testing.assert_allclose(zw, zf, rtol=0, atol=1e-9 * np.abs(zf).max())
    assert np.abs(zf - zp).max() > 1e-3


def test_the_modal_fmu_sees_the_installed_profile_of_a_line_given_as_text(fmu_cache):
    """The pythonfmu modal FMU takes a line with installation errors as its `line` text and starts on
    the installed profile (the FE's static design, which the FMU carries for it): at rest and
    unloaded its contact height is the model's."""
    from fmpy import simulate_fmu

    from fmus.build import ensure

    fmu = ensure(["catenary_modal"], fmu_cache)["catenary_modal"]
    line = _line(std=0.004, seed=11, n_spans=12)
    x_start = 5.5 * line.span_length
    start = {"line": line.to_toml(), "x_start": x_start, "contact[1].force": 0.0, "speed": 0.0}
    res = simulate_fmu(str(fmu), start_values=start, stop_time=0.001, output=["contact[1].z"])
    model = ModalCatenary(ModalParameters.preset("3s-75-115", line=line, x_start=x_start))
    z_model = float(model.outputs()["contact_z"][0])
    plain = ModalCatenary(ModalParameters.preset("3s-75-115", line=preset("en50318").with_overrides(n_spans=12),
                                                 x_start=x_start)).outputs()["contact_z"][0]
    assert res["contact[1].z"][0] == pytest.approx(z_model, abs=1e-12)
    assert abs(z_model - plain) > 1e-4  # the errors move the wire under the contact point
