"""Routes (fmus/common/route.py): the string design of each section against closed forms (a route
of identical sections with no offsets is the single line's design, span by span; varying spans and
raised supports against the simply supported string; a stitch wire's sag under its tension; the
vertical balance of a whole section), the shipped reference route as specified, and bad route
files refused with one error naming the file, the key, the value and the rule."""

from __future__ import annotations

import copy
import subprocess
import sys
import tomllib

import numpy as np
import pytest

from fmus.common import route as R
from fmus.common.line import GRAVITY, LineError, load as load_line

G = GRAVITY
# the string design is one sparse solve of a few hundred unknowns of order T / l ~ 1e4 N/m for
# heights of order 1 m: round-off is ~1e-12 m; 1e-9 m (and 1e-6 N) leaves three decades for it
TOL_M, TOL_N = 1e-9, 1e-6


def section(line="en50318", spans=(60.0,) * 4, offsets=None, encumbrance=None, stitch=None, position=0.0, name="S"):
    ln = load_line(line)
    n = len(spans)
    return R.Section(name=name, line=ln, position=position, spans=tuple(spans),
                     height_offset=tuple(offsets if offsets is not None else [0.0] * (n + 1)),
                     encumbrance=tuple(encumbrance if encumbrance is not None else [ln.encumbrance] * (n + 1)),
                     stitch=stitch)


def reference_table() -> dict:
    return copy.deepcopy(tomllib.loads(R._PRESET_TEXT["en50318-3sections"])["route"])


# --- closed forms of the string design ---------------------------------------------------------------

@pytest.mark.parametrize("name", ["en50318", "c270", "conventional-12kn-50m-presag", "highspeed-27kn-65m"])
def test_a_route_of_identical_sections_without_offsets_is_the_single_line_design(name):
    line = load_line(name)
    L, n = line.span_length, line.n_spans
    t = {"name": "same", "line": name,
         "section": [{"name": k, "position": i * (n - 3) * L} for i, k in enumerate("ABC")]}
    route = R.from_table(t)
    ref = line.design()
    for sec in route.sections:
        d = R.design(sec)
        nd = line.n_droppers
        for i in range(n):  # every span, the end spans too: the messenger is held at both supports of each
            sl = slice(i * nd, (i + 1) * nd)
            np.testing.assert_allclose(d.dropper_length[sl], ref.dropper_length, atol=TOL_M, rtol=0)
            np.testing.assert_allclose(d.dropper_tension[sl], ref.dropper_tension, atol=TOL_N, rtol=0)
            np.testing.assert_allclose(d.messenger_height[sl], ref.messenger_height, atol=TOL_M, rtol=0)
            np.testing.assert_allclose(d.dropper_k[sl], line.dropper_k(), rtol=1e-9)
        # interior supports: the periodic span's steady arm and messenger support
        np.testing.assert_allclose(d.steady_arm_force[1:-1], ref.steady_arm, atol=TOL_N, rtol=0)
        np.testing.assert_allclose(d.messenger_support_force[1:-1], ref.messenger_support, atol=TOL_N, rtol=0)
    # the wires of an overlap lie on each other: no handover point
    assert all(o["handover_x_m"] is None for o in R.design_table(route)["overlaps"])


def closed_form(sec: R.Section):
    """Hand calculation of a section's string design, span by span: the kink formula at every
    hanger of the contact wire, the simply supported string for the messenger of each span."""
    line = sec.line
    sx, xd = sec.support_x, sec.dropper_x()
    off = np.asarray(sec.height_offset)
    zc = sec.design_height(xd)
    x = np.concatenate([sx, xd])
    z = np.concatenate([off, zc])
    o = np.argsort(x)
    x, z = x[o], z[o]
    w, T = line.contact_wire.mass_per_length * G, line.contact_wire.tension
    slope = np.diff(z) / np.diff(x)
    bay = np.diff(x)
    mc = np.zeros(x.size)
    mc[np.isin(x, xd)] = sec.per_dropper("contact_clamp_mass")
    react = w * 0.5 * (bay[:-1] + bay[1:]) + mc[1:-1] * G + T * (slope[:-1] - slope[1:])
    is_drop = np.isin(x[1:-1], xd)
    tension = react[is_drop]
    arm = react[~is_drop]  # interior supports
    wm, Tm = line.messenger.mass_per_length * G, line.messenger.tension
    P = tension + sec.per_dropper("messenger_clamp_mass") * G
    zm = np.empty(xd.size)
    nd = line.n_droppers
    for i in range(sec.n_spans):
        a, b = sx[i], sx[i + 1]
        Ls = b - a
        xs, ps = xd[i * nd:(i + 1) * nd], P[i * nd:(i + 1) * nd]
        ra = 0.5 * wm * Ls + np.sum(ps * (b - xs)) / Ls
        for j, xj in enumerate(xs):
            M = ra * (xj - a) - 0.5 * wm * (xj - a) ** 2 - np.sum(ps[:j] * (xj - xs[:j]))
            zm[i * nd + j] = (off[i] + sec.encumbrance[i]) + (off[i + 1] + sec.encumbrance[i + 1] - off[i] - sec.encumbrance[i]) * (xj - a) / Ls - M / Tm
    stretched = zm - zc
    if line.dropper_stiffness is not None:
        length = stretched - tension / sec.per_dropper("dropper_stiffness")
    else:
        length = stretched / (1 + tension / sec.per_dropper("dropper_axial_stiffness"))
    return tension, arm, zm, length


@pytest.mark.parametrize("name", ["conventional-12kn-50m-presag", "highspeed-27kn-65m"])
def test_varying_spans_and_raised_supports_against_the_hand_calculation(name):
    # presag and per-dropper stiffness (conventional), EA droppers (high-speed); spans and offsets vary
    L = load_line(name).span_length
    sec = section(name, spans=(L, 0.8 * L, 1.1 * L, L, 0.9 * L), offsets=[0.0, 0.0, 0.12, 0.4, 0.05, 0.0],
                  encumbrance=[1.4, 1.3, 1.45, 1.2, 1.4, 1.4])
    d = R.design(sec)
    tension, arm, zm, length = closed_form(sec)
    np.testing.assert_allclose(d.dropper_tension, tension, atol=TOL_N, rtol=0)
    np.testing.assert_allclose(d.steady_arm_force[1:-1], arm, atol=TOL_N, rtol=0)
    np.testing.assert_allclose(d.upper_height, zm, atol=TOL_M, rtol=0)
    np.testing.assert_allclose(d.dropper_length, length, atol=TOL_M, rtol=0)
    # the droppers sit at the line's layout stretched to each span
    np.testing.assert_allclose(d.dropper_x[:load_line(name).n_droppers] / L, np.asarray(load_line(name).dropper_positions) / L)


def test_a_raised_wire_keeps_its_droppers_with_the_messenger_raised_and_shortens_them_with_the_messenger_kept():
    flat = R.design(section(offsets=[0.0] * 5))
    off = np.array([0.0, 0.0, 0.15, 0.5, 0.5])
    # messenger at the encumbrance above the raised wire: both wires move by the same linear ramp,
    # the droppers' loads do not change (no kink at a dropper), so neither do their lengths
    up = R.design(section(offsets=off))
    np.testing.assert_allclose(up.dropper_length, flat.dropper_length, atol=TOL_M, rtol=0)
    np.testing.assert_allclose(up.dropper_tension, flat.dropper_tension, atol=TOL_N, rtol=0)
    # the raised steady arm: the wire's kink over it changes its force by T (slope_left - slope_right)
    T = load_line("en50318").contact_wire.tension
    kink = T * (np.diff(off)[:-1] - np.diff(off)[1:]) / 60.0
    np.testing.assert_allclose(up.steady_arm_force[1:-1] - flat.steady_arm_force[1:-1], kink, atol=TOL_N, rtol=0)
    assert np.allclose(up.contact_support_height, off)
    # messenger supports kept where they were: every dropper shorter by the wire's rise at it
    kept = R.design(section(offsets=off, encumbrance=1.2 - off))
    rise = np.interp(kept.dropper_x, kept.support_x, off)
    np.testing.assert_allclose(flat.dropper_length - kept.dropper_length, rise, atol=TOL_M, rtol=0)
    assert np.all(kept.dropper_length[rise > 0] < flat.dropper_length[rise > 0])


def stitched(length=18.0, tension=3500.0, mass=0.31, supports=(1, 2, 3)):
    return section(stitch=R.Stitch(length=length, tension=tension, mass_per_length=mass, supports=supports))


def test_the_stitch_wire_sags_under_its_tension_as_the_closed_form():
    d = R.design(stitched())
    sec = d.section
    assert len(d.stitches) == 3
    h, w, Ts = 9.0, 0.31 * G, 3500.0
    for st in d.stitches:
        # EN 50318 droppers 5 m from the support: an 18 m stitch wire carries one on either side
        assert st.droppers.size == 2
        P = d.dropper_tension[st.droppers] + sec.per_dropper("messenger_clamp_mass")[st.droppers] * G
        # its clamps carry its weight and its droppers' loads
        assert st.clamp_force.sum() == pytest.approx(P.sum() + w * 2 * h, abs=TOL_N)
        # its droppers hang from it, lower than the messenger above them
        np.testing.assert_allclose(d.upper_height[st.droppers], st.z[1:-1], atol=TOL_M, rtol=0)
        assert np.all(d.messenger_height[st.droppers] - d.upper_height[st.droppers] > 0.05)
    # support 2 has equal spans either side, each stitched at both ends: the stitch wire is symmetric,
    # its clamps at one height, and each dropper hangs P (h - d) / T_s + w (h^2 - d^2) / (2 T_s) below them
    st = d.stitches[1]
    assert st.support == 2
    dd = np.abs(d.dropper_x[st.droppers] - sec.support_x[2])
    P = d.dropper_tension[st.droppers] + sec.per_dropper("messenger_clamp_mass")[st.droppers] * G
    assert st.z[0] == pytest.approx(st.z[-1], abs=TOL_M)
    np.testing.assert_allclose(st.z[0] - st.z[1:-1], (P * (h - dd) + 0.5 * w * (h**2 - dd**2)) / Ts, atol=TOL_M, rtol=0)
    np.testing.assert_allclose(st.clamp_force, [P[0] + w * h, P[1] + w * h], atol=TOL_N, rtol=0)
    # the sag: about 12 cm under 3.5 kN, so its droppers are that much shorter than unstitched ones
    flat = R.design(section())
    drop = flat.dropper_length[st.droppers] - d.dropper_length[st.droppers]
    assert np.all((0.05 < drop) & (drop < 0.3))


def test_a_stitched_section_with_raised_supports_balances_and_its_messenger_carries_the_clamp_forces():
    st = R.Stitch(length=16.0, tension=2800.0, mass_per_length=0.31, supports=(1, 2, 3))
    sec = section(spans=(60.0, 54.0, 63.0, 60.0), offsets=[0.0, 0.1, 0.35, 0.1, 0.0], stitch=st)
    d = R.design(sec)
    line = sec.line
    # stitch wire: the simply supported string between its clamps, whatever their heights
    for s in d.stitches:
        a, b = s.x[0], s.x[-1]
        l = b - a
        w = st.mass_per_length * G
        xj = s.x[1:-1]
        P = d.dropper_tension[s.droppers] + sec.per_dropper("messenger_clamp_mass")[s.droppers] * G
        ra = 0.5 * w * l + np.sum(P * (b - xj)) / l
        M = np.array([ra * (x - a) - 0.5 * w * (x - a) ** 2 - np.sum(P[:j] * (x - xj[:j])) for j, x in enumerate(xj)])
        np.testing.assert_allclose(s.z[1:-1], s.z[0] + (s.z[-1] - s.z[0]) * (xj - a) / l - M / st.tension,
                                   atol=TOL_M, rtol=0)
    # each messenger span: the simply supported string under its droppers and the stitch clamps
    wm, Tm = line.messenger.mass_per_length * G, line.messenger.tension
    on_stitch = np.zeros(d.dropper_x.size, dtype=bool)
    for s in d.stitches:
        on_stitch[s.droppers] = True
    px = list(d.dropper_x[~on_stitch])
    pf = list((d.dropper_tension + sec.per_dropper("messenger_clamp_mass") * G)[~on_stitch])
    for s in d.stitches:
        px += [s.x[0], s.x[-1]]
        pf += list(s.clamp_force)
    px, pf = np.array(px), np.array(pf)
    zs = d.messenger_support_height
    for i in range(sec.n_spans):
        a, b = d.support_x[i], d.support_x[i + 1]
        sel = (px > a) & (px < b)
        xs, ps = px[sel], pf[sel]
        ra = 0.5 * wm * (b - a) + np.sum(ps * (b - xs)) / (b - a)
        for x in xs:
            M = ra * (x - a) - 0.5 * wm * (x - a) ** 2 - np.sum(ps[xs < x] * (x - xs[xs < x]))
            expect = zs[i] + (zs[i + 1] - zs[i]) * (x - a) / (b - a) - M / Tm
            assert float(d.messenger_static_height(x)) == pytest.approx(expect, abs=TOL_M)
    # the whole section: supports and terminations carry every weight
    Ltot = sum(sec.spans)
    weight = G * (Ltot * (line.contact_wire.mass_per_length + line.messenger.mass_per_length)
                  + np.sum(sec.per_dropper("contact_clamp_mass") + sec.per_dropper("messenger_clamp_mass"))
                  + len(st.supports) * st.length * st.mass_per_length)
    assert d.steady_arm_force.sum() + d.messenger_support_force.sum() == pytest.approx(weight, rel=1e-12)


# --- the shipped reference route ------------------------------------------------------------------

def test_the_shipped_reference_route_is_as_specified():
    route = R.load("en50318-3sections")
    line = load_line("en50318")
    assert [s.name for s in route.sections] == ["A", "B", "C"]
    assert [s.start for s in route.sections] == [0.0, 540.0, 1080.0]
    for s in route.sections:
        assert s.line == line and s.spans == (60.0,) * 12 and s.encumbrance == (1.2,) * 13
    out = {11: 0.15, 12: 0.5}
    inc = {0: 0.5, 1: 0.15}
    expect = [out, {**inc, **out}, inc]
    for s, e in zip(route.sections, expect):
        assert s.height_offset == tuple(e.get(i, 0.0) for i in range(13))
    # consecutive sections share 3 spans on the same masts
    assert [(x0, x1) for _, x0, x1 in route.overlaps()] == [(540.0, 720.0), (1080.0, 1260.0)]
    np.testing.assert_array_equal(route.masts(), np.arange(31) * 60.0)
    t = R.design_table(route)
    for s in t["sections"]:
        np.testing.assert_allclose(np.subtract(s["messenger_support_height_m"], s["height_offset_m"]), 1.2, atol=1e-15)
    # linear design heights: the wires cross in the middle span of each overlap at half of +0.15 m
    for o, xh in zip(t["overlaps"], (630.0, 1170.0)):
        assert o["handover_x_m"] == pytest.approx(xh, abs=1e-6)
        assert o["handover_height_m"] == pytest.approx(0.075, abs=1e-9)


def test_catenary_hil_route_writes_the_design_and_the_profile(tmp_path):
    import json

    out = tmp_path / "out"
    p = subprocess.run([sys.executable, "-m", "orchestrator.cli", "route", "en50318-3sections", "--out", str(out)],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    t = json.loads((out / "route.json").read_text())
    assert t == json.loads(json.dumps(R.design_table(R.load("en50318-3sections"))))
    assert (out / "profile.png").stat().st_size > 10_000
    assert "static handover at x = 630.00 m" in p.stdout


# --- refusals -----------------------------------------------------------------------------------------

def refused(table, *words, source="my.toml"):
    with pytest.raises(R.RouteError) as e:
        R.from_table(table, source)
    msg = str(e.value)
    assert msg.startswith(source) and "\n" not in msg
    for w in words:
        assert w in msg, msg
    return msg


def test_masts_that_do_not_coincide_are_refused():
    t = reference_table()
    t["section"][1]["position"] = 545.0
    refused(t, "'B'", "support 0 at x = 545 m", "no mast of section 'A'", "share")
    t = reference_table()
    t["section"][1]["span_length"] = [60.0, 60.0, 61.0] + [60.0] * 9
    refused(t, "'A': support 12 at x = 720 m", "no mast of section 'B' (nearest: its support 3 at x = 721 m)")


def test_a_wire_below_operating_height_is_refused():
    t = reference_table()
    t["section"][1]["height_offset"][5] = -0.02
    refused(t, "'B'", "height_offset[5] = -0.02", "below operating height", "running zone")


def test_an_overlap_where_no_wire_is_in_running_is_refused():
    t = reference_table()
    t["section"][0]["height_offset"][10] = 0.15  # A raised at x = 600 m, where B is at +0.15 m
    refused(t, "mast x = 600 m", "no contact wire in running",
            "section 'A' height_offset[10] = 0.15 m, section 'B' height_offset[1] = 0.15 m", "an overlap")
    t = reference_table()
    t["section"][1]["height_offset"][6] = 0.1  # a raised support outside any overlap
    refused(t, "mast x = 900 m", "section 'B' height_offset[6] = 0.1 m", "a section")


@pytest.mark.parametrize("change, words", [
    (lambda t: t["section"][1].update(position=760.0), ["leaves a gap", "760"]),
    (lambda t: t["section"][1].update(position=720.0), ["at least one span"]),
    (lambda t: t["section"][2].update(position=600.0), ["inside section 'A'"]),
    (lambda t: t["section"][1].update(position=-60.0), ["in order along the route"]),
    (lambda t: t["section"][0].update(height_offset=[0.0] * 12), ["has 12 values", "13 supports"]),
    (lambda t: t["section"][0].update(span_length=[60.0] * 11), ["n_spans = 12", "lists 11 spans"]),
    (lambda t: t["section"][0].update(span_length=-60.0), ["span 0 is -60.0 m"]),
    (lambda t: t["section"][0].update(spans=60.0), ["unknown key 'spans'"]),
    (lambda t: t["section"][0].update(position="0"), ["position = '0'", "a number"]),
    (lambda t: t["section"][0].pop("position"), ["misses position"]),
    (lambda t: t["section"][1].update(name="A"), ["'A' is given twice"]),
    (lambda t: t["section"][0].update(encumbrance=0.0), ["encumbrance[0] = 0.0"]),
    (lambda t: t["section"][0].update(line="no-such-line"), ["'A': line: ", "no-such-line", "neither a line preset"]),
    (lambda t: t["section"][0].update(line={"base": "en50318", "presag": -1.0}), ["my.toml: [[route.section]] 'A' [line]: ", "presag = -1.0"]),
    (lambda t: t["section"][0].update(line={"base": "en50318", "dropper_height_error_std": 0.002}),
     ["dropper_height_error_std = 0.002", "not drawn on a route"]),
    (lambda t: t.update(colour="red"), ["unknown key 'colour'"]),
    (lambda t: t.update(section=[]), ["no [[route.section]]"]),
    (lambda t: t["section"][0].update(stitch={"length": 18.0, "tension": 3500.0, "mass_per_length": 0.31,
                                              "supports": [0]}), ["stitch.supports has 0", "terminations"]),
    (lambda t: t["section"][0].update(stitch={"length": 8.0, "tension": 3500.0, "mass_per_length": 0.31}),
     ["stitch.length = 8.0", "carries no dropper"]),
    (lambda t: t["section"][0].update(stitch={"length": 130.0, "tension": 3500.0, "mass_per_length": 0.31}),
     ["stitch.length = 130.0", "beyond the spans"]),
    (lambda t: t["section"][0].update(stitch={"length": 21.0, "tension": 3500.0, "mass_per_length": 0.31}),
     ["stitch.length = 21.0", "on a dropper"]),
    (lambda t: t["section"][0].update(stitch={"length": 18.0, "tension": -1.0, "mass_per_length": 0.31}),
     ["stitch.tension = -1.0"]),
    (lambda t: t["section"][0].update(stitch={"length": 18.0, "tension": 3500.0}), ["misses mass_per_length"]),
    (lambda t: t["section"][0].update(stitch={"length": 18.0, "tension": 3500.0, "mass_per_length": 0.31,
                                              "droppers": 1}), ["unknown key 'droppers'"]),
    (lambda t: t["section"][1].update(repeat=0), ["repeat = 0", "a whole number >= 1"]),
    (lambda t: t["section"][1].update(repeat=2.0, pitch=540.0), ["repeat = 2.0", "a whole number >= 1"]),
    (lambda t: t["section"][1].update(repeat=2), ["'B': repeat = 2 misses pitch"]),
    (lambda t: t["section"][1].update(pitch=540.0), ["'B': pitch = 540.0 m without repeat"]),
    (lambda t: t["section"][1].update(repeat=2, pitch=-540.0), ["pitch = -540.0", "> 0"]),
    (lambda t: t["section"][1].update(repeat=10**9, pitch=540.0), ["repeat = 1000000000 copies", "at most 1000"]),
    # copies 545 m apart: the second copy's masts miss the first's in their overlap
    (lambda t: (t["section"][1].update(repeat=2, pitch=545.0), t["section"][2].update(position=1625.0)),
     ["'B-2': support 0 at x = 1085 m", "no mast of section 'B-1'"]),
    # two copies 540 m apart and C where B-2 starts: C overlaps B-1 too
    (lambda t: t["section"][1].update(repeat=2, pitch=540.0), ["'C': position = 1080 m", "inside section 'B-1'"]),
])
def test_a_bad_route_is_one_error_naming_the_key_the_value_and_the_rule(change, words):
    t = reference_table()
    change(t)
    refused(t, *words)


def test_a_sagging_stitch_wire_is_refused_by_the_design():
    # a slack stitch wire sags below the contact wire: its droppers would need a negative length
    with pytest.raises(R.RouteError, match="stitch wire sags below the contact wire"):
        R.design(stitched(tension=200.0))


def test_catenary_hil_route_refuses_a_bad_file_in_one_line(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text(R._PRESET_TEXT["en50318-3sections"].replace("position = 540.0", "position = 545.0"))
    p = subprocess.run([sys.executable, "-m", "orchestrator.cli", "route", str(f), "--out", str(tmp_path / "o")],
                       capture_output=True, text=True)
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {f}:") and "545" in lines[0], p.stderr
    assert not (tmp_path / "o" / "route.json").exists()
    f.write_text("[route]\nname = 'x'\n[[route.section]]\nline = 'en50318'\nposition = 0.0\n[extra]\n")
    p = subprocess.run([sys.executable, "-m", "orchestrator.cli", "route", str(f)], capture_output=True, text=True,
                       cwd=tmp_path)
    assert p.returncode == 2 and p.stderr.count("\n") == 1 and "one [route] table" in p.stderr
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    p = subprocess.run([sys.executable, "-m", "orchestrator.cli", "route", "en50318-3sections", "--out", str(blocker)],
                       capture_output=True, text=True)
    assert p.returncode == 2 and p.stderr == (f"error: --out = {str(blocker)!r}: {str(blocker)!r} is a file, not a "
                                              "folder; the results go into a folder: give a folder path\n")


def test_a_section_line_from_a_file_beside_the_route_or_a_table(tmp_path):
    (tmp_path / "lines").mkdir()
    (tmp_path / "lines" / "stiff.toml").write_text('[line]\nbase = "en50318"\nname = "stiff"\n'
                                                  '[line.contact_wire]\ntension = 27000.0\n')
    (tmp_path / "r.toml").write_text(
        '[route]\nline = "lines/stiff.toml"\n'
        '[[route.section]]\nname = "A"\nposition = 0.0\nn_spans = 6\n'
        '[[route.section]]\nname = "B"\nposition = 240.0\nn_spans = 6\n'
        '[route.section.line]\nbase = "en50318"\nencumbrance = 1.4\n')
    route = R.load("r.toml", base_dir=tmp_path)
    assert route.name == "r"
    a, b = route.sections
    assert a.line.name == "stiff" and a.line.contact_wire.tension == 27000.0 and a.encumbrance == (1.2,) * 7
    assert b.line.contact_wire.tension == 20000.0 and b.encumbrance == (1.4,) * 7
    # each section's design is its own line's: B's droppers longer by the extra encumbrance
    da, db = R.design(a), R.design(b)
    ref = load_line("en50318").design()
    np.testing.assert_allclose(db.dropper_length[:9] - ref.dropper_length, 0.2, atol=TOL_M)
    assert np.all(da.dropper_tension[9:18] > 0)


def test_a_route_round_trips_through_its_toml_bit_for_bit(tmp_path):
    long = tmp_path / "r.toml"
    long.write_text(R._PRESET_TEXT["en50318-3sections"].replace(
        'name = "B"\nposition = 540.0\nspan_length = 60.0',
        'name = "B"\nposition = 540.0\nspan_length = [60.0, 60.0, 60.0, 57.5, 62.5, 60.0, 55.0, 65.0, 60.0, 60.0, 60.0, 60.0]'
    ) + '[route.section.stitch]\nlength = 18.0\ntension = 3500.0\nmass_per_length = 0.31\nsupports = [2, 5, 9]\n'
      '[route.section.line]\nbase = "highspeed-27kn-65m"\nspan_length = 60.0\nencumbrance = 1.2\n'
      'dropper_positions = [5.0, 10.5, 17.0, 23.5, 30.0, 36.5, 43.0, 49.5, 55.0]\n')
    for route in (R.load("en50318-3sections"), R.load(long)):
        back = R.load(route.to_toml())
        assert back == route and back.sources == route.sources
        for a, b in zip(route.sections, back.sections):
            assert np.array_equal(R.design(a).dropper_length, R.design(b).dropper_length)
    assert R.load(long).sections[2].stitch.supports == (2, 5, 9)


def test_route_errors_are_line_errors():
    # a caller that refuses bad lines in one line refuses bad routes the same way
    assert issubclass(R.RouteError, LineError)


def test_a_repeated_section_is_its_copies_written_out():
    t = reference_table()
    t["section"][1].update(repeat=3, pitch=540.0)
    t["section"][2]["position"] = 540.0 * 4
    route = R.from_table(t)
    assert [s.name for s in route.sections] == ["A", "B-1", "B-2", "B-3", "C"]
    assert [s.start for s in route.sections] == [0.0, 540.0, 1080.0, 1620.0, 2160.0]
    written = reference_table()
    b = written["section"][1]
    written["section"][1:2] = [{**b, "name": f"B-{i}", "position": 540.0 * i} for i in (1, 2, 3)]
    written["section"][-1]["position"] = 2160.0
    assert route == R.from_table(written)
    # a route file writes the copies out and reads back to the same route
    assert R.load(route.to_toml()) == route


def test_the_shipped_long_route_is_48_sections_of_21_spans_over_52_km():
    route = R.load("en50318-48sections")
    ref = R.load("en50318-3sections")
    assert len(route.sections) == 48 and (route.start, route.end) == (0.0, 52020.0)
    names = [s.name for s in route.sections]
    assert names == ["A"] + [f"B-{i}" for i in range(1, 47)] + ["C"]
    np.testing.assert_array_equal([s.start for s in route.sections], 1080.0 * np.arange(48))
    for s in route.sections:
        assert s.line == ref.sections[0].line and s.spans == (60.0,) * 21 and s.encumbrance == (1.2,) * 22
        assert 1000.0 <= s.end - s.start <= 1500.0
    # the overlaps of the reference route: 3 shared spans, out of running over the two supports at each end
    a, b, c = ref.sections
    assert route.sections[0].height_offset == (0.0,) * 11 + a.height_offset[-11:]
    for s in route.sections[1:-1]:
        assert s.height_offset == b.height_offset[:2] + (0.0,) * 18 + b.height_offset[-2:]
    assert route.sections[-1].height_offset == c.height_offset[:2] + (0.0,) * 20
    assert all(x1 - x0 == 180.0 for _, x0, x1 in route.overlaps())
    # ten minutes at 300 km/h from one span in stay off the last span
    assert 60.0 + 600.0 * 300 / 3.6 < route.end - 60.0
