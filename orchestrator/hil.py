"""`catenary-hil hil SCENARIO [--rig RIG.toml] [--out DIR]`: how far a HIL rig moves the result.

Runs one scenario three times on the same line, speed and pantograph (paper sections 2 and 5):

- (a) `ideal`: the numerical coupling, catenary and pantograph exchanging wire and force directly;
- (b) `uncompensated`: the virtual HIL rig (fmus/hil_rig) between them, its compensation off;
- (c) `compensated`: the same rig with its predictor, actuator inverse and inertia compensation on;

and writes the paper's Table 4 form (standard deviation and banded r.m.s. 0-2, 7-18, 0-20 Hz of
the contact force, each case in % to (a)) as `hil.md` and `hil.json`, and its Figures 8-9 form
(1/3-octave band r.m.s. of the contact point displacement and the contact force, (b) and (c)
against (a)) in `hil.json` and `hil_spectra.png`.

The rig's parameters come from the scenario's [rig] table, then from RIG.toml (a [rig] table or
top-level keys), by the hil_rig FMU's parameter names; `predictor`, `inverse` and
`inertia_compensation` are set by the case. `ramp_time` is 0 unless given: the ideal coupling
loads the catenary at once, and the lightly damped catenary remembers its start in the 0-2 Hz band
for the whole run, so a ramped rig would differ from (a) by its start, not by its dynamics. The
contact force is the pantograph's (what the line test measures on the pantograph), the contact
point displacement its strip 1 height.

`--robustness` adds the rig with its actuator bandwidth halved and its delays doubled (the
compensation's model updated, and not); `--against PRESET` runs another pantograph (the
hardware-like 3mass-hw) ideal and on the compensated rig; `--open-loop N` the paper's open-loop
HILS (section 1): the wire of the numerical run played to the pantograph on the rig, the force it
gives fed to the catenary offline, and again, N times.

The coupling (`couple`, orchestrator/hil_coupling.py): the co-simulation master
(orchestrator/master.py), Gauss-Seidel at the scenario's step, catenary first; with the rig the
master runs the scenario's plan with the rig inserted after the catenary (`Plan.insert`), spliced
into the catenary-pantograph links by `fmus.common.ports.rig_connections()`: order catenary, rig,
pantograph, the master knowing the rig by its ports alone.
"""

from __future__ import annotations

import copy
import json
import math
import sys
import tomllib
from pathlib import Path

import numpy as np

from . import stats
from .hil_coupling import RIG_FMU, HilError, Record, catenary_alone, check_rig, couple, pantograph_on_rig
from .scenario import Scenario, ScenarioError, check, check_out, load

CASES = ("ideal", "uncompensated", "compensated")
COMPENSATION = ("predictor", "inverse", "inertia_compensation")
TABLE_KEYS = (("std_N", "pct_std"), ("rms_0_2_N", "pct_0_2"), ("rms_7_18_N", "pct_7_18"), ("rms_0_20_N", "pct_0_20"))


# --- statistics ---------------------------------------------------------------------------------
def case_row(case: str, rec: Record, sc: Scenario) -> dict:
    """The Table 4 row of one case: std and banded r.m.s. of the contact force over the analysis section."""
    a, b = sc.analysis()
    mask = (rec.x >= a) & (rec.x <= b)
    fs = 1.0 / sc.step_s
    st = stats.force_stats(rec.force, fs, mask)
    row = {"case": case, "std_N": st.std_N, "rms_0_2_N": st.rms_0_2_N, "rms_7_18_N": st.rms_7_18_N,
           "rms_0_20_N": st.rms_0_20_N, "mean_N": st.mean_N}
    if math.isfinite(rec.cell_max_N):
        row["load_cell_max_N"], row["shoe_accel_max_m_s2"] = rec.cell_max_N, rec.accel_max
    return row


def add_percentages(rows: list[dict]) -> list[dict]:
    """Each row but the ideal gains pct_* = 100 (value / ideal - 1)."""
    ref = next(r for r in rows if r["case"] == "ideal")
    for r in rows:
        if r["case"] != "ideal":
            for key, pct in TABLE_KEYS:
                r[pct] = 100.0 * (r[key] / ref[key] - 1.0)
    return rows


def spectra(rec: Record, sc: Scenario) -> dict:
    a, b = sc.analysis()
    mask = (rec.x >= a) & (rec.x <= b)
    fs = 1.0 / sc.step_s
    f, F = stats.third_octave_rms(rec.force[mask], fs)
    _, Z = stats.third_octave_rms(rec.z[mask], fs)
    return {"f_Hz": f.tolist(), "force_N": F.tolist(), "z_m": Z.tolist()}


def markdown(rows: list[dict], sc: Scenario, rig: dict) -> str:
    lines = [f"# HIL study: {sc.name}", "",
             f"{sc.catenary_model} catenary on line {sc.line}, pantograph {sc.pantographs[0].preset}, "
             f"{sc.speed_kmh:g} km/h; analysis {sc.analysis()[0]:g} - {sc.analysis()[1]:g} m. Contact force of the "
             f"pantograph, N; % to the ideal coupling (the paper's Table 4 form).", "",
             "| case | std | % | 0-2 Hz | % | 7-18 Hz | % | 0-20 Hz | % |", "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        cells = [r["case"]]
        for key, pct in TABLE_KEYS:
            cells += [f"{r[key]:.2f}", f"{r[pct]:+.2f}" if pct in r else ""]
        lines.append("| " + " | ".join(cells) + " |")
    if rig:
        lines += ["", "Rig parameters set: " + ", ".join(f"{k} = {v}" for k, v in sorted(rig.items()))]
    return "\n".join(lines) + "\n"


def study(sc: Scenario, fmus: dict[str, Path], rig: dict | None = None, extra: dict | None = None,
          against: str | None = None) -> dict:
    """The three cases (and any `extra` {name: rig overrides} run compensated and uncompensated):
    {"rows": [...], "spectra": {case: ...}, "status": {case: ...}, "extra": {name: rows}}.
    `against`: a pantograph preset (e.g. the hardware-like 3mass-hw) also run on the compensated
    rig, and its difference to the scenario's pantograph there ("against")."""
    rig = {"ramp_time": 0.0, **(rig or {})}
    bad = sorted(set(rig) & set(COMPENSATION))
    if bad:
        raise HilError(f"rig parameter(s) {bad} are set by the case (uncompensated / compensated); remove them")
    check_rig(fmus, rig)
    # a rig case first: rig parameters the FMU refuses stop the study before the other runs
    unc = couple(sc, fmus, {**rig, **{c: False for c in COMPENSATION}})
    recs = {"ideal": couple(sc, fmus, None), "uncompensated": unc,
            "compensated": couple(sc, fmus, {**rig, **{c: True for c in COMPENSATION}})}
    out = {"rows": [], "spectra": {}, "status": {}}
    for case, rec in recs.items():
        out["status"][case] = {"status": rec.status, "reason": rec.reason}
        if rec.status != "completed":
            raise HilError(f"case {case}: the run stopped: {rec.reason}")
        out["rows"].append(case_row(case, rec, sc))
        out["spectra"][case] = spectra(rec, sc)
    add_percentages(out["rows"])
    if extra:
        out["extra"] = {}
        ideal = out["rows"][0]
        for name, over in extra.items():
            rows = [dict(ideal)]
            stopped = {}
            for case, on in (("uncompensated", False), ("compensated", True)):
                rec = couple(sc, fmus, {**rig, **over, **{c: on for c in COMPENSATION}})
                if rec.status != "completed":  # a finding, not a failure of the study
                    stopped[case] = rec.reason
                    continue
                rows.append(case_row(case, rec, sc))
            out["extra"][name] = {"rig": over, "rows": add_percentages(rows)[1:], "stopped": stopped}
    if against:
        other = copy.deepcopy(sc)
        other.pantographs[0].preset = against
        comp = {**rig, **{c: True for c in COMPENSATION}}
        row = {}
        for case, r in (("ideal", None), ("compensated", comp)):
            rec = couple(other, fmus, r)
            if rec.status != "completed":
                raise HilError(f"pantograph {against}, {case}: the run stopped: {rec.reason}")
            row[case] = case_row(case, rec, other)
        base = {r["case"]: r for r in out["rows"]}
        out["against"] = {"preset": against, "rows": [
            {**row[c], **{pct: 100.0 * (row[c][key] / base[c][key] - 1.0) for key, pct in TABLE_KEYS}}
            for c in ("ideal", "compensated")],
            "description": f"pantograph {against} against {sc.pantographs[0].preset}, each in the same case: "
                           f"% of {against}'s value to {sc.pantographs[0].preset}'s"}
    return out

# --- open-loop HILS ----------------------------------------------------------------------------
def open_loop(sc: Scenario, fmus: dict[str, Path], rig: dict | None, iterations: int, ideal: dict) -> list[dict]:
    """The paper's open-loop HILS, iterated: the wire of a numerical run with the pantograph model is
    played to the pantograph on the rig, the force it gives is fed to the catenary offline, whose new
    wire is played again. Each iteration's Table 4 row (% to the ideal coupling)."""
    if int(sc.pantographs[0].n_strips) != 1:
        raise HilError("--open-loop plays one recorded wire: give the pantograph one strip")
    first = couple(sc, fmus, None)
    # the numerical run's wire, as the catenary reported it after each step
    force = first.force_catenary
    rows = []
    for i in range(1, iterations + 1):
        z, vz, x, xt = catenary_alone(sc, fmus, force)
        try:
            f_cat, f_pan, zc = pantograph_on_rig(sc, fmus, z, vz, xt, rig)
        except HilError as e:  # a finding of the open loop (its forces can run away), kept in the table
            rows.append({"case": f"open loop {i}", "iteration": i, "stopped": str(e).split("failed: ")[-1]})
            break
        rec = Record(np.arange(z.size) * sc.step_s, x, f_pan, zc, f_cat, "completed")
        row = case_row(f"open loop {i}", rec, sc)
        row.update({pct: 100.0 * (row[key] / ideal[key] - 1.0) for key, pct in TABLE_KEYS})
        row["iteration"] = i
        row["force_change_rms_N"] = float(np.sqrt(np.mean((f_cat - force) ** 2)))
        rows.append(row)
        force = f_cat
    return rows

def rig_table(sc: Scenario, rig_file: str | None) -> dict:
    rig = dict(sc.rig or {})
    if rig_file:
        try:
            d = tomllib.loads(Path(rig_file).read_text())
        except FileNotFoundError:
            raise ScenarioError(f"--rig {rig_file}: no such file") from None
        except tomllib.TOMLDecodeError as e:
            raise ScenarioError(f"--rig {rig_file}: not valid TOML: {e}") from None
        rig.update(d.get("rig", d))
    return rig


def ensure_fmus(sc: Scenario) -> dict[str, Path]:
    from .run import ensure_fmus as ensure_run, fmu_dir
    from fmus import build
    paths = ensure_run(sc)
    paths.update({k: Path(p) for k, p in build.ensure([RIG_FMU], fmu_dir()).items()})
    return paths


def plot(result: dict, path: Path, title: str) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 1, figsize=(7, 7), sharex=True)
    styles = {"ideal": ("k", "-"), "uncompensated": ("tab:red", "--"), "compensated": ("tab:blue", "-.")}
    for case, sp in result["spectra"].items():
        c, ls = styles[case]
        axes[0].loglog(sp["f_Hz"], 1e3 * np.asarray(sp["z_m"]), color=c, ls=ls, marker="o", ms=3, label=case)
        axes[1].loglog(sp["f_Hz"], sp["force_N"], color=c, ls=ls, marker="o", ms=3, label=case)
    axes[0].set_ylabel("contact point displacement zc (mm)")
    axes[1].set_ylabel("contact force Fc (N)")
    axes[1].set_xlabel("1/3-octave band centre f (Hz)")
    for ax in axes:
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
    axes[0].set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def main(args) -> int:
    """`catenary-hil hil SCENARIO [--rig RIG.toml] [--out DIR] [--robustness] [--against PRESET] [--open-loop N]`."""
    try:
        sc = load(args.scenario)
        for n in check(sc):
            print(f"note: {n}", file=sys.stderr)
        rig = rig_table(sc, getattr(args, "rig", None))
        out = check_out(Path(args.out) if args.out else Path("out") / f"hil-{sc.name}")
        extra = None
        if getattr(args, "robustness", False):
            p = {"actuator_frequency": 80.0, "transport_delay": 0.5e-3, "computation_delay": 1, **rig}
            extra = {"half bandwidth": {"actuator_frequency": p["actuator_frequency"] / 2},
                     "double delay": {"transport_delay": 2 * p["transport_delay"],
                                      "computation_delay": 2 * int(p["computation_delay"])},
                     "half bandwidth, model not updated": {"actuator_frequency": p["actuator_frequency"] / 2,
                                                           "nominal_frequency": p["actuator_frequency"]},
                     "double delay, model not updated": {"transport_delay": 2 * p["transport_delay"],
                                                         "nominal_delay": p["transport_delay"],
                                                         "computation_delay": 2 * int(p["computation_delay"])}}
        fmus = ensure_fmus(sc)
        res = study(sc, fmus, rig, extra, getattr(args, "against", None))
        n_open = getattr(args, "open_loop", None)
        if n_open:
            comp = {"ramp_time": 0.0, **rig, **{c: True for c in COMPENSATION}}
            res["open_loop"] = open_loop(sc, fmus, comp, int(n_open), res["rows"][0])
    except (ScenarioError, HilError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    out.mkdir(parents=True, exist_ok=True)
    doc = {"scenario": sc.name, "rig": rig, **res}
    (out / "hil.json").write_text(json.dumps(doc, indent=1))
    md = markdown(res["rows"], sc, rig)
    for name, ex in (res.get("extra") or {}).items():
        md += f"\n{name} ({', '.join(f'{k} = {v:g}' for k, v in ex['rig'].items())}):\n\n"
        md += "| case | std % | 0-2 Hz % | 7-18 Hz % | 0-20 Hz % |\n|---|---|---|---|---|\n"
        for r in ex["rows"]:
            md += f"| {r['case']} | " + " | ".join(f"{r[p]:+.2f}" for _, p in TABLE_KEYS) + " |\n"
        for case, why in ex.get("stopped", {}).items():
            md += f"| {case} | stopped: {why.split('failed: ')[-1]} | | | |\n"
    if "against" in res:
        ag = res["against"]
        md += f"\n{ag['description']}:\n\n| case | std % | 0-2 Hz % | 7-18 Hz % | 0-20 Hz % |\n|---|---|---|---|---|\n"
        for r in ag["rows"]:
            md += f"| {r['case']} | " + " | ".join(f"{r[p]:+.2f}" for _, p in TABLE_KEYS) + " |\n"
    if "open_loop" in res:
        md += ("\nopen-loop HILS (the numerical run's wire played to the pantograph on the compensated rig, its force "
               "fed to the catenary offline, iterated; force_change = r.m.s. change of the fed force):\n\n"
               "| iteration | std % | 0-2 Hz % | 7-18 Hz % | 0-20 Hz % | force change (N) |\n|---|---|---|---|---|---|\n")
        for r in res["open_loop"]:
            if "stopped" in r:
                md += f"| {r['iteration']} | stopped: {r['stopped']} | | | | |\n"
                continue
            md += f"| {r['iteration']} | " + " | ".join(f"{r[p]:+.2f}" for _, p in TABLE_KEYS) \
                + f" | {r['force_change_rms_N']:.2f} |\n"
    (out / "hil.md").write_text(md)
    plot(res, out / "hil_spectra.png", f"{sc.name}: 1/3-octave band r.m.s. (paper Figures 8-9 form)")
    print(md)
    print(f"results in {out}/ (hil.md, hil.json, hil_spectra.png)")
    return 0
