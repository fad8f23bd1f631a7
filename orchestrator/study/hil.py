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
`inertia_compensation` are set by the case. `[rig] model = "native"` runs the C rig
(fmus/hil_rig/native), built for each case's parameters. `ramp_time` is 0 unless given: the ideal coupling
loads the catenary at once, and the lightly damped catenary remembers its start in the 0-2 Hz band
for the whole run, so a ramped rig would differ from (a) by its start, not by its dynamics. The
contact force is the pantograph's (what the line test measures on the pantograph), the contact
point displacement its strip 1 height.

Every row carries the loss of contact, whether the rig's stability observer found the loop
stable, and for a case the rig's safety chain stopped (a sensor limit, a loop running away) the
reason: a stopped case is a finding, the other cases are kept, only the ideal coupling must run to
the end. Each rig row also carries the energy through the interface (`energy_figure`, drawn in
`hil_energy.png`), and each run keeps its results and run.json under `runs/`. `--each` adds each
compensation alone; `--identify` has the rig identify its actuators before each test and
compensate with what it found (identified values beside the actual ones in hil.md / hil.json).

`--robustness` adds the rig with its actuator bandwidth halved and its delays doubled (the
compensation's model updated, not updated, and identified); `--against PRESET` runs another pantograph (the
hardware-like 3mass-hw) ideal and on the compensated rig; `--open-loop N` the paper's open-loop
HILS (section 1): the wire of the numerical run played to the pantograph on the rig, the force it
gives fed to the catenary offline, and again, N times.

The coupling (`couple`, orchestrator/cosim/hil_coupling.py): the co-simulation master
(orchestrator/cosim/master.py), Gauss-Seidel at the scenario's step, catenary first; with the rig the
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

from fmus import registry

from ..analysis import stats
from ..cosim import hil_coupling
from ..cosim.hil_coupling import (HilError, Record, catenary_alone, check_pantograph, check_rig, check_sample_rate,
                                  pantograph_on_rig, rig_model)
from ..cosim.system import compile_system
from ..scenario import Scenario, ScenarioError, check, check_out, load

CASES = ("ideal", "uncompensated", "compensated")
COMPENSATION = ("predictor", "inverse", "inertia_compensation")
TABLE_KEYS = (("std_N", "pct_std"), ("rms_0_2_N", "pct_0_2"), ("rms_7_18_N", "pct_7_18"), ("rms_0_20_N", "pct_0_20"))


# --- statistics ---------------------------------------------------------------------------------
def case_row(case: str, rec: Record, sc: Scenario) -> dict:
    """The Table 4 row of one case: std and banded r.m.s. of the contact force over the analysis
    section, its loss of contact, whether the loop stayed stable and, for a run that stopped, why.
    A run stopped before the analysis section's end has no statistics, only its loss of contact
    over the analysed samples it has (or over all its samples when it has none)."""
    a, b = sc.analysis()
    mask = (rec.x >= a) & (rec.x <= b)
    row = {"case": case, "status": rec.status, "stable": bool(rec.stable)}
    if rec.status == "completed":
        st = stats.force_stats(rec.force, 1.0 / sc.step_s, mask)
        row.update({"std_N": st.std_N, "rms_0_2_N": st.rms_0_2_N, "rms_7_18_N": st.rms_7_18_N,
                    "rms_0_20_N": st.rms_0_20_N, "mean_N": st.mean_N, "loss_of_contact_pct": st.loss_of_contact_pct})
    else:
        row["stop_reason"] = rec.reason.split("failed: ")[-1]
        row["stopped_at_s"] = float(rec.time[-1]) if rec.time.size else 0.0
        part = rec.force[mask] if mask.any() else rec.force
        row["loss_of_contact_pct"] = 100.0 * float(np.mean(part <= 0.0)) if part.size else float("nan")
    if math.isfinite(rec.cell_max_N):
        row["load_cell_max_N"], row["shoe_accel_max_m_s2"] = rec.cell_max_N, rec.accel_max
    if rec.energy_real is not None:
        row["energy"] = energy_figure(rec)
    if rec.identified is not None:
        row["identified"] = rec.identified
    return row


def energy_figure(rec: Record) -> dict:
    """Energy consistency of the rig's interface (after the impedance-controlled rig of Schirrer et
    al., Mechatronics 41, 2017, which keeps the energy exchanged between real pantograph and virtual
    catenary consistent): W_real the work the pantograph did on the shoe, W_virtual the work the
    rig's force did on the catenary, their difference at the end and at most, each against the
    gross work through the interface (the sum of |dW_real|)."""
    wr, wv = np.asarray(rec.energy_real), np.asarray(rec.energy_virtual)
    gross = float(np.sum(np.abs(np.diff(wr)))) if wr.size > 1 else 0.0
    d = wv - wr
    big = float(np.max(np.abs(d))) if d.size else 0.0
    return {"real_J": float(wr[-1]) if wr.size else 0.0, "virtual_J": float(wv[-1]) if wv.size else 0.0,
            "generated_J": float(d[-1]) if d.size else 0.0, "max_mismatch_J": big, "gross_J": gross,
            "generated_pct": 100.0 * float(d[-1]) / gross if gross > 0 else 0.0,
            "max_mismatch_pct": 100.0 * big / gross if gross > 0 else 0.0}


def add_percentages(rows: list[dict], ref: dict | None = None) -> list[dict]:
    """Each completed row but the ideal gains pct_* = 100 (value / ideal - 1)."""
    ref = ref or next(r for r in rows if r["case"] == "ideal")
    for r in rows:
        if r["case"] != "ideal" and "std_N" in r:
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


def _cells(r: dict) -> list[str]:
    """The percentage, loss-of-contact, stability and note cells of one row."""
    if "std_N" not in r:
        cells = ["stopped"] + [""] * (len(TABLE_KEYS) - 1)
    else:
        cells = [f"{r[p]:+.2f}" if p in r else "" for _, p in TABLE_KEYS]
    note = f"stopped at {r['stopped_at_s']:.3g} s: {r['stop_reason']}" if "stop_reason" in r else ""
    ide = r.get("identified")
    if ide:
        note += (("; " if note else "") + f"identified {ide['frequency']:.3g} +- {ide['frequency_std']:.2g} Hz, "
                 f"{ide['damping']:.3g} +- {ide['damping_std']:.2g}, {1e3 * ide['delay']:.3g} +- "
                 f"{1e3 * ide['delay_std']:.2g} ms")
    loc = r.get("loss_of_contact_pct", float("nan"))
    return cells + [f"{loc:.2f}" if math.isfinite(loc) else "", "yes" if r.get("stable", True) else "**no**", note]


def markdown(rows: list[dict], sc: Scenario, rig: dict) -> str:
    lines = [f"# HIL study: {sc.name}", "",
             f"{sc.catenary_model} catenary on line {sc.line}, pantograph {sc.pantographs[0].preset}, "
             f"{sc.speed_kmh:g} km/h; analysis {sc.analysis()[0]:g} - {sc.analysis()[1]:g} m. Contact force of the "
             f"pantograph, N; % to the ideal coupling (the paper's Table 4 form); loss of contact in % of the "
             f"analysed samples; stable: the rig's stability observer did not find the loop running away.", "",
             "| case | std | % | 0-2 Hz | % | 7-18 Hz | % | 0-20 Hz | % | loss of contact % | stable | note |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        cells = [r["case"]]
        pct = _cells(r)
        for n, (key, _) in enumerate(TABLE_KEYS):
            cells += [f"{r[key]:.2f}" if key in r else "", pct[n]]
        lines.append("| " + " | ".join(cells + pct[len(TABLE_KEYS):]) + " |")
    en = [r for r in rows if "energy" in r]
    if en:
        lines += ["", "Energy at the interface (W_real: work of the pantograph on the shoe; W_virtual: work of the rig's "
                  "force on the catenary; generated = W_virtual - W_real; % of the gross work through the interface):",
                  "", "| case | W_real (J) | W_virtual (J) | generated (J) | % | largest mismatch (J) | % |",
                  "|---|---|---|---|---|---|---|"]
        for r in en:
            e = r["energy"]
            lines.append(f"| {r['case']} | {e['real_J']:.3f} | {e['virtual_J']:.3f} | {e['generated_J']:+.3f} | "
                         f"{e['generated_pct']:+.2f} | {e['max_mismatch_J']:.3f} | {e['max_mismatch_pct']:.2f} |")
    if rig:
        lines += ["", "Rig parameters set: " + ", ".join(f"{k} = {v}" for k, v in sorted(rig.items()))]
    return "\n".join(lines) + "\n"


def _progress(total: int):
    try:
        from tqdm import tqdm
    except ImportError:  # no bar without tqdm
        return None
    # on a terminal only: an error or a warning stays one line where stderr is read by a program
    return tqdm(total=total, unit="run", desc="hil", file=sys.stderr, leave=False, disable=not sys.stderr.isatty())


def couple(sc: Scenario, fmus: dict[str, Path], rig: dict | None = None, out: Path | None = None) -> Record:
    """One case of scenario `sc` (hil_coupling.couple): checked (its notes go into run.json) and
    compiled into the system to run (orchestrator.cosim.system)."""
    notes = check(sc)
    return hil_coupling.couple(compile_system(sc, fmus), fmus, rig, out=out, notes=notes)


class _Runs:
    """The study's runs one after the other, with a progress bar of the runs."""

    def __init__(self, sc: Scenario, fmus: dict[str, Path], total: int, out: Path | None):
        self.sc, self.fmus, self.out, self.n = sc, fmus, out, 0
        self.bar = _progress(total)

    def __call__(self, name: str, rig: dict | None, sc: Scenario | None = None) -> Record:
        if self.bar is not None:
            self.bar.set_postfix_str(name)
        self.n += 1
        folder = None if self.out is None else self.out / "runs" / f"{self.n:02d}-{_slug(name)}"
        rec = couple(sc or self.sc, self.fmus, rig, out=folder)
        if self.bar is not None:
            self.bar.update()
        return rec

    def close(self):
        if self.bar is not None:
            self.bar.close()


def _slug(name: str) -> str:
    return "".join(c if c.isalnum() else "-" for c in name).strip("-")


def study(sc: Scenario, fmus: dict[str, Path], rig: dict | None = None, extra: dict | None = None,
          against: str | None = None, each: bool = False, out: Path | None = None) -> dict:
    """The three cases (and any `extra` {name: rig overrides} run compensated and uncompensated;
    with `each`, each compensation alone): {"rows": [...], "spectra": {case: ...}, "status":
    {case: ...}, "extra": {name: rows}}. A rig case that stops (its safety chain, a run-away loop)
    is a finding: its row says why and the others are kept; only the ideal coupling must complete.
    `against`: a pantograph preset (e.g. the hardware-like 3mass-hw) also run on the compensated
    rig, and its difference to the scenario's pantograph there ("against"). `out`: each run's
    results (and run.json) kept under out/runs/."""
    rig = {"ramp_time": 0.0, **(rig or {})}
    bad = sorted(set(rig) & set(COMPENSATION))
    if bad:
        raise HilError(f"rig parameter(s) {bad} are set by the case (uncompensated / compensated); remove them")
    system = compile_system(sc, fmus)
    check_rig(system, fmus, rig)
    check_sample_rate(system.clock.step_s, rig)
    check_pantograph(system)
    cases = {"uncompensated": {c: False for c in COMPENSATION}, "compensated": {c: True for c in COMPENSATION}}
    if each:
        cases.update({f"{c.replace('_', ' ')} alone": {d: d == c for d in COMPENSATION} for c in COMPENSATION})
    total = 1 + len(cases) + 2 * len(extra or {}) + (2 if against else 0)
    run = _Runs(sc, fmus, total, out)
    try:
        # a rig case first: rig parameters the FMU refuses stop the study before the other runs
        first = next(iter(cases))
        recs = {first: run(first, {**rig, **cases[first]})}
        recs = {"ideal": run("ideal", None), **recs}
        for case, over in list(cases.items())[1:]:
            recs[case] = run(case, {**rig, **over})
        if recs["ideal"].status != "completed":
            raise HilError(f"the ideal coupling stopped: {recs['ideal'].reason}")
        res = {"rows": [], "spectra": {}, "status": {}, "energy_curves": {}}
        for case, rec in recs.items():
            if rec.energy_real is not None:
                res["energy_curves"][case] = {"t_s": rec.time[::20].tolist(), "real_J": rec.energy_real[::20].tolist(),
                                              "virtual_J": rec.energy_virtual[::20].tolist()}
            res["status"][case] = {"status": rec.status, "reason": rec.reason, "stable": rec.stable}
            res["rows"].append(case_row(case, rec, sc))
            if rec.status == "completed":
                res["spectra"][case] = spectra(rec, sc)
        add_percentages(res["rows"])
        ideal = res["rows"][0]
        if extra:
            res["extra"] = {}
            for name, over in extra.items():
                rows = [case_row(case, run(f"{name}, {case}", {**rig, **over, **{c: on for c in COMPENSATION}}), sc)
                        for case, on in (("uncompensated", False), ("compensated", True))]
                stopped = {r["case"]: r["stop_reason"] for r in rows if "stop_reason" in r}
                res["extra"][name] = {"rig": over, "rows": add_percentages(rows, ideal), "stopped": stopped}
        if against:
            res["against"] = _against(sc, rig, against, res["rows"], run)
    finally:
        run.close()
    return res


def _against(sc: Scenario, rig: dict, against: str, base_rows: list[dict], run) -> dict:
    other = copy.deepcopy(sc)
    other.pantographs[0].preset = against
    comp = {**rig, **{c: True for c in COMPENSATION}}
    row = {}
    for case, r in (("ideal", None), ("compensated", comp)):
        rec = run(f"{against} {case}", r, other)
        if rec.status != "completed":
            raise HilError(f"pantograph {against}, {case}: the run stopped: {rec.reason}")
        row[case] = case_row(case, rec, other)
    base = {r["case"]: r for r in base_rows}
    if "std_N" not in base.get("compensated", {}):
        raise HilError(f"pantograph {against}: the scenario's own pantograph stopped on the compensated rig")
    return {"preset": against, "rows": [
        {**row[c], **{pct: 100.0 * (row[c][key] / base[c][key] - 1.0) for key, pct in TABLE_KEYS}}
        for c in ("ideal", "compensated")],
        "description": f"pantograph {against} against {sc.pantographs[0].preset}, each in the same case: "
                       f"% of {against}'s value to {sc.pantographs[0].preset}'s"}

# --- open-loop HILS ----------------------------------------------------------------------------
def open_loop(sc: Scenario, fmus: dict[str, Path], rig: dict | None, iterations: int, ideal: dict) -> list[dict]:
    """The paper's open-loop HILS, iterated: the wire of a numerical run with the pantograph model is
    played to the pantograph on the rig, the force it gives is fed to the catenary offline, whose new
    wire is played again. Each iteration's Table 4 row (% to the ideal coupling)."""
    if int(sc.pantographs[0].n_strips) != 1:
        raise HilError("--open-loop plays one recorded wire: give the pantograph one strip")
    system = compile_system(sc, fmus)
    check_pantograph(system)
    first = couple(sc, fmus, None)
    # the numerical run's wire, as the catenary reported it after each step
    force = first.force_catenary
    rows = []
    for i in range(1, iterations + 1):
        z, vz, x, xt = catenary_alone(system, force)
        try:
            f_cat, f_pan, zc = pantograph_on_rig(system, fmus, z, vz, xt, rig)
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
    """The scenario's [rig] table updated by RIG.toml's ([rig] table or top-level keys); a `model`
    there picks the rig model (sc.rig_model, a rig word of fmus/registry.py)."""
    rig = dict(sc.rig or {})
    if rig_file:
        where = f"--rig {rig_file}"
        try:
            d = tomllib.loads(Path(rig_file).read_bytes().decode("utf-8"))
        except FileNotFoundError:
            raise ScenarioError(f"{where}: no such file") from None
        except IsADirectoryError:
            raise ScenarioError(f"{where}: is a folder, not a TOML file") from None
        except UnicodeDecodeError as e:
            raise ScenarioError(f"{where}: not UTF-8 text (byte {e.start}): a rig file is TOML text") from None
        except OSError as e:
            raise ScenarioError(f"{where}: cannot be read: {e.strerror or e}") from None
        except tomllib.TOMLDecodeError as e:
            raise ScenarioError(f"{where}: not valid TOML: {e}") from None
        table = d.get("rig", d)
        if not isinstance(table, dict):
            raise ScenarioError(f"{where}: rig = {table!r} must be a table of rig parameters ([rig] with "
                                f"name = value lines)")
        table = dict(table)
        if "model" in table:
            model = table.pop("model")
            if model not in registry.words("rig"):
                raise ScenarioError(f"{where}: rig.model = {model!r}: one of {', '.join(registry.words('rig'))}")
            sc.rig_model = model
        for k, v in table.items():
            if isinstance(v, dict | list):
                raise ScenarioError(f"{where}: rig.{k} = {v!r} must be one number or true / false")
        rig.update(table)
    return rig


def ensure_fmus(sc: Scenario) -> dict[str, Path]:
    """The scenario's FMU files and the rig's (orchestrator.study.jobs.fmus_for)."""
    from .jobs import fmus_for
    return {k: Path(p) for k, p in fmus_for([sc], rig=True)[0].items()}


def plot(result: dict, path: Path, title: str) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 1, figsize=(7, 7), sharex=True)
    styles = {"ideal": ("k", "-"), "uncompensated": ("tab:red", "--"), "compensated": ("tab:blue", "-.")}
    for case, sp in result["spectra"].items():
        c, ls = styles.get(case, (None, ":"))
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


def energy_plot(result: dict, path: Path, title: str) -> Path | None:
    """W_real and W_virtual over time for each rig case (the energy-consistency figure)."""
    curves = result.get("energy_curves") or {}
    if not curves:
        return None
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 1, figsize=(7, 7), sharex=True)
    for case, c in curves.items():
        t = np.asarray(c["t_s"])
        line, = axes[0].plot(t, c["real_J"], lw=1, label=f"{case}: W_real")
        axes[0].plot(t, c["virtual_J"], lw=1, ls="--", color=line.get_color(), label=f"{case}: W_virtual")
        axes[1].plot(t, np.asarray(c["virtual_J"]) - np.asarray(c["real_J"]), lw=1, color=line.get_color(), label=case)
    axes[0].set_ylabel("work through the interface (J)")
    axes[1].set_ylabel("W_virtual - W_real (J)")
    axes[1].set_xlabel("t (s)")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    axes[0].set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _table(rows: list[dict]) -> str:
    md = "| case | std % | 0-2 Hz % | 7-18 Hz % | 0-20 Hz % | loss of contact % | stable | note |\n" \
         "|---|---|---|---|---|---|---|---|\n"
    for r in rows:
        md += f"| {r['case']} | " + " | ".join(_cells(r)) + " |\n"
    return md


def main(args) -> int:
    """`catenary-hil hil SCENARIO [--rig RIG.toml] [--out DIR] [--robustness] [--each] [--identify]
    [--against PRESET] [--open-loop N]`."""
    try:
        sc = load(args.scenario)
        for n in check(sc):
            print(f"note: {n}", file=sys.stderr)
        rig = rig_table(sc, getattr(args, "rig", None))
        if getattr(args, "identify", False):
            rig["identify"] = True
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
                                                         "computation_delay": 2 * int(p["computation_delay"])},
                     "half bandwidth, model not updated, identified": {
                         "actuator_frequency": p["actuator_frequency"] / 2, "nominal_frequency": p["actuator_frequency"],
                         "identify": True}}
        fmus = ensure_fmus(sc)
        out.mkdir(parents=True, exist_ok=True)
        res = study(sc, fmus, rig, extra, getattr(args, "against", None), each=getattr(args, "each", False), out=out)
        n_open = getattr(args, "open_loop", None)
        if n_open:
            comp = {"ramp_time": 0.0, **rig, **{c: True for c in COMPENSATION}}
            res["open_loop"] = open_loop(sc, fmus, comp, int(n_open), res["rows"][0])
    except (ScenarioError, HilError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    curves = res.pop("energy_curves", {})
    doc = {"scenario": sc.name, "rig": rig, "actual": _actual(rig), **res}
    (out / "hil.json").write_text(json.dumps(doc, indent=1))
    md = markdown(res["rows"], sc, rig)
    for name, ex in (res.get("extra") or {}).items():
        said = ", ".join(f"{k} = {str(v).lower() if isinstance(v, bool) else f'{v:g}'}" for k, v in ex["rig"].items())
        md += f"\n{name} ({said}):\n\n" + _table(ex["rows"])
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
    energy_plot({"energy_curves": curves}, out / "hil_energy.png", f"{sc.name}: energy through the rig's interface")
    print(md)
    every = res["rows"] + [r for ex in (res.get("extra") or {}).values() for r in ex["rows"]]
    for r in every:
        if not r.get("stable", True) or "stop_reason" in r:
            print(f"warning: case {r['case']}: " + ("loop unstable; " if not r.get("stable", True) else "")
                  + (f"stopped: {r['stop_reason']}" if "stop_reason" in r else "ran to the end"), file=sys.stderr)
    print(f"results in {out}/ (hil.md, hil.json, hil_spectra.png, hil_energy.png, runs/)")
    return 0


def _actual(rig: dict) -> dict:
    """The rig's actual servo (beside what an identification found)."""
    return {"frequency": rig.get("actuator_frequency", 80.0), "damping": rig.get("actuator_damping", 0.7),
            "delay": rig.get("transport_delay", 0.5e-3)}
