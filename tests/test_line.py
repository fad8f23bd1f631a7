"""Line files (fmus/common/line.py): the presets are the shipped files and reproduce the former
Python presets bit for bit; per-dropper stiffness (EA / L or a list) and clamp masses give the
dropper lengths and static forces of a hand calculation and move the FE and modal results; bad
files each give one clear error naming the file, the key, the value and the rule."""

from __future__ import annotations

import numpy as np
import pytest

from fmus.common.fe import static as fe_static
from fmus.catenary_fe.model import FECatenary
from fmus.catenary_modal import static as modal_static
from fmus.catenary_modal.assembly import assemble, dense_matrices
from fmus.catenary_modal.parameters import ModalParameters
from fmus.common.line import GRAVITY, Line, LineError, Wire, load, presets

G = GRAVITY


def former_c270() -> Line:
    """The c270 preset as line.py constructed it before the line files (values copied)."""
    return Line(name="c270", contact_wire=Wire(30000.0, 1.35, 195.0), messenger=Wire(16000.0, 1.08, 131.7),
                span_length=57.0, n_spans=20, dropper_positions=tuple(4.5 + 6.0 * i for i in range(9)),
                dropper_stiffness=1.0e5, encumbrance=1.4, presag=0.0, contact_clamp_mass=0.195,
                messenger_clamp_mass=0.165, steady_arm_mass=1.0, steady_arm_stiffness=300.0, steady_arm_damping=0.0,
                messenger_support_stiffness=5.0e4, messenger_support_damping=50.0, messenger_support_mass=0.0,
                damping_alpha=0.0125, damping_beta=1.0e-4)


def former_en50318() -> Line:
    return Line(name="en50318", contact_wire=Wire(20000.0, 1.35, 195.0), messenger=Wire(16000.0, 1.07, 131.7),
                span_length=60.0, n_spans=10, dropper_positions=(5.0, 10.5, 17.0, 23.5, 30.0, 36.5, 43.0, 49.5, 55.0),
                dropper_stiffness=1.0e5, encumbrance=1.2, presag=0.0, contact_clamp_mass=0.195,
                messenger_clamp_mass=0.165, steady_arm_mass=1.0, steady_arm_stiffness=300.0, steady_arm_damping=0.0,
                messenger_support_stiffness=5.0e4, messenger_support_damping=0.0, messenger_support_mass=0.0,
                damping_alpha=0.0125, damping_beta=1.0e-4)


# --- the presets are the shipped files ---------------------------------------------------------

@pytest.mark.parametrize("name, former", [("c270", former_c270), ("en50318", former_en50318)])
def test_preset_files_reproduce_the_former_presets_bit_for_bit(name, former):
    line, ref = load(name), former()
    assert line == ref
    for f in ("span_length", "presag", "encumbrance", "damping_beta", "dropper_stiffness"):
        assert getattr(line, f) == getattr(ref, f)  # exact floats, not approximately
    # the same run on both: FE contact heights identical to the last bit
    runs = []
    for ln in (line, ref):
        fe = FECatenary(ln, x_start=2 * ln.span_length + 10.0, speed=70.0)
        for _ in range(40):
            fe.advance(5e-4, 70.0, [150.0])
        runs.append(fe.contact_state()[1])
    assert np.array_equal(runs[0], runs[1])


@pytest.mark.parametrize("name", presets())
def test_every_shipped_line_round_trips_through_its_toml(name):
    line = load(name)
    back = load(line.to_toml())
    assert back == line and back.sources == line.sources
    line.design()  # every shipped line has a consistent static design


def test_a_line_file_relative_to_its_folder_with_base_and_overrides(tmp_path):
    (tmp_path / "lines").mkdir()
    (tmp_path / "lines" / "mine.toml").write_text(
        '[line]\nbase = "en50318"\nname = "mine"\nspan_length = 63.0\n'
        "dropper_positions = [4.5, 11.0, 18.0, 25.0, 31.5, 38.0, 45.0, 52.0, 58.5]\n"
        "[line.contact_wire]\ntension = 27000.0\n")
    line = load("lines/mine.toml", base_dir=tmp_path)
    assert line.name == "mine" and line.span_length == 63.0 and line.contact_wire.tension == 27000.0
    assert line.contact_wire.mass_per_length == 1.35 and line.messenger == load("en50318").messenger


# --- per-dropper stiffness and clamp masses: a hand calculation ------------------------------------

def two_dropper_line(**kw) -> Line:
    """One span of 48 m with droppers at 16 and 32 m, no presag: the contact wire is straight
    between hangers, so each dropper carries w l + its clamp's weight (l = 16 m)."""
    base = dict(name="hand", contact_wire=Wire(20000.0, 1.2, 150.0), messenger=Wire(15000.0, 1.0, 100.0),
                span_length=48.0, n_spans=8, dropper_positions=(16.0, 32.0), dropper_axial_stiffness=(2.0e5, 1.0e5),
                encumbrance=1.5, presag=0.0, contact_clamp_mass=(0.3, 0.1), messenger_clamp_mass=(0.2, 0.4),
                steady_arm_mass=1.0, steady_arm_stiffness=300.0, steady_arm_damping=0.0,
                messenger_support_stiffness=5e4, messenger_support_damping=0.0, messenger_support_mass=0.0,
                damping_alpha=0.01, damping_beta=1e-4)
    base.update(kw)
    if "dropper_stiffness" in kw:
        base.pop("dropper_axial_stiffness")
    return Line(**base)


def hand_design():
    L, x = 48.0, np.array([16.0, 32.0])
    wc, wm = 1.2 * G, 1.0 * G
    T = wc * 16.0 + np.array([0.3, 0.1]) * G  # dropper tensions
    P = T + np.array([0.2, 0.4]) * G  # loads on the messenger
    ra = wm * L / 2 + (P[0] * (L - x[0]) + P[1] * (L - x[1])) / L
    moment = np.array([ra * x[0] - wm * x[0] ** 2 / 2, ra * x[1] - wm * x[1] ** 2 / 2 - P[0] * (x[1] - x[0])])
    stretched = 1.5 - moment / 15000.0
    EA = np.array([2.0e5, 1.0e5])
    length = stretched / (1 + T / EA)  # L = stretched - T L / EA
    return T, length, EA / length


def test_per_dropper_axial_stiffness_and_clamps_give_the_hand_calculation():
    line = two_dropper_line()
    T, length, k = hand_design()
    d = line.design()
    np.testing.assert_allclose(d.dropper_tension, T, rtol=1e-12)
    np.testing.assert_allclose(d.dropper_length, length, rtol=1e-12)
    np.testing.assert_allclose(line.dropper_k(), k, rtol=1e-12)
    # the FE static design: the same tensions (its bending stiffness adds only the boundary layers
    # at the hangers) and lengths within 5 mm (the messenger's kink rounded at the supports)
    span = fe_static.design(line).span(4)
    np.testing.assert_allclose(span["dropper_tension"], T, rtol=2e-3)
    np.testing.assert_allclose(span["dropper_length"], length, atol=5e-3)
    assert span["steady_arm_force"] == pytest.approx(1.2 * G * 16.0 + 1.0 * G, rel=2e-3)  # two half bays + arm


def test_the_explicit_per_dropper_list_equals_ea_over_l_and_the_fe_stiffness_follows_it():
    _, _, k = hand_design()
    a, b = two_dropper_line(), two_dropper_line(dropper_stiffness=tuple(k))
    x = 4 * 48.0 + np.array([16.0, 24.0])  # at a dropper and mid-span
    ka, kb = fe_static.stiffness(a, x, 100.0), fe_static.stiffness(b, x, 100.0)
    np.testing.assert_allclose(ka, kb, rtol=1e-9)
    # stiffer droppers: a stiffer line under the dropper; the FE result moves with them
    stiff = fe_static.stiffness(two_dropper_line(dropper_axial_stiffness=(2.0e6, 1.0e6)), x, 100.0)
    assert stiff[0] > ka[0] * 1.001
    # the modal model sees the same per-dropper stiffness
    ma = modal_static.stiffness(a, x, 100.0, preset="3s-75-115")
    mb = modal_static.stiffness(b, x, 100.0, preset="3s-75-115")
    np.testing.assert_allclose(ma, mb, rtol=1e-9)


def test_clamp_masses_move_the_static_forces_and_the_dynamics_of_both_models():
    light, heavy = two_dropper_line(), two_dropper_line(contact_clamp_mass=(1.3, 0.1))
    assert heavy.design().dropper_tension[0] - light.design().dropper_tension[0] == pytest.approx(1.0 * G, rel=1e-12)
    span_l, span_h = fe_static.design(light).span(4), fe_static.design(heavy).span(4)
    assert span_h["dropper_tension"][0] - span_l["dropper_tension"][0] == pytest.approx(1.0 * G, rel=1e-3)
    z = []
    for ln in (light, heavy):
        fe = FECatenary(ln, x_start=100.0, speed=60.0)
        for _ in range(600):  # 18 m, past the heavy clamp at 112 m
            fe.advance(5e-4, 60.0, [150.0])
        z.append(fe.contact_state()[1][0])
    assert abs(z[0] - z[1]) > 1e-5
    # the modal mass matrix carries each clamp as m phi(s_d) phi(s_d)^T on its wire
    p = ModalParameters.preset("3s-75-115", line=light, n_modes_contact=30, n_modes_messenger=20)
    ph = ModalParameters.preset("3s-75-115", line=heavy, n_modes_contact=30, n_modes_messenger=20)
    dl, dh = assemble(p), assemble(ph)
    dM = dense_matrices(dh)[0] - dense_matrices(dl)[0]
    rows = dl.pd_c[0::2]  # the first dropper of each span
    np.testing.assert_allclose(dM[:30, :30], 1.0 * rows.T @ rows, atol=1e-12)
    assert np.abs(dM[30:, 30:]).max() < 1e-12


# --- bad line files: one clear error each ------------------------------------------------------

GOOD = load("en50318").to_toml()


@pytest.mark.parametrize("change, key, value, rule", [
    (("dropper_positions = [5.0", "dropper_positions = [-5.0"), "dropper_positions", "-5.0", "strictly inside the span"),
    (("dropper_positions = [5.0", "dropper_positions = [65.0"), "dropper_positions", "65.0", "strictly inside the span"),
    (("tension = 20000.0", "tension = -20000.0"), "contact_wire.tension", "-20000.0", "finite positive"),
    (("presag = 0.0", "presag = 1.5"), "presag", "1.5", "below the encumbrance"),
    (("contact_clamp_mass = 0.195", "contact_clamp_mass = [0.2, 0.2]"), "contact_clamp_mass", "[0.2, 0.2]",
     "2 values but there are 9 dropper_positions"),
    (("presag = 0.0", "presag = 0.0\nspan_lenght = 60.0"), "span_lenght", "60.0", "unknown key"),
    (("presag = 0.0", 'presag = "none"'), "presag", "'none'", "must be a number"),
    (("n_spans = 10", "n_spans = 2.5"), "n_spans", "2.5", "whole number"),
    (("dropper_stiffness = 100000.0", "dropper_stiffness = 100000.0\ndropper_axial_stiffness = 1e5"),
     "dropper_axial_stiffness", "100000.0", "exactly one of"),
])
def test_bad_line_file_gives_one_error_naming_file_key_value_and_rule(tmp_path, change, key, value, rule):
    assert change[0] in GOOD
    path = tmp_path / "bad.toml"
    path.write_text(GOOD.replace(change[0], change[1], 1))
    with pytest.raises(LineError) as err:
        load(str(path))
    msg = str(err.value)
    assert "\n" not in msg and str(path) in msg and key in msg and value in msg and rule in msg, msg


def test_a_name_that_is_neither_preset_nor_file_lists_the_presets():
    with pytest.raises(LineError, match=r"line = 'c2700': neither a line preset \(c270, .*\) nor a line file"):
        load("c2700")


@pytest.mark.parametrize("files", [
    {"self.toml": 'base = "self.toml"\nname = "x"\n'},
    {"a.toml": 'base = "b.toml"\n', "b.toml": '[line]\nbase = "a.toml"\ncontact_wire.tension = 20000.0\n'},
    {"a.toml": 'base = "sub/b.toml"\n', "sub/b.toml": 'base = "../a.toml"\n'},
], ids=["itself", "two files", "two folders"])
def test_a_cycle_of_base_keys_is_one_error_naming_the_files(tmp_path, files):
    for name, text in files.items():
        (tmp_path / name).parent.mkdir(exist_ok=True)
        (tmp_path / name).write_text(text)
    first = next(iter(files))
    with pytest.raises(LineError) as err:  # before: RecursionError
        load(str(tmp_path / first))
    msg = str(err.value)
    loop = [str((tmp_path / n).resolve()) for n in files] + [str((tmp_path / first).resolve())]
    assert "\n" not in msg and "cycle" in msg and " -> ".join(loop) in msg, msg


def test_a_base_used_twice_without_a_cycle_is_no_cycle(tmp_path):
    (tmp_path / "ok.toml").write_text('base = "c270"\nn_spans = 12\n')
    (tmp_path / "a.toml").write_text('base = "ok.toml"\nname = "a"\n')
    (tmp_path / "b.toml").write_text('base = "a.toml"\npresag = 0.01\n')
    assert load(str(tmp_path / "b.toml")).n_spans == 12 and load(str(tmp_path / "a.toml")).n_spans == 12
