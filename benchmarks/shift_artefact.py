"""The shift-forward artefact of the real-time modal catenary, measured through the master.

Issue 6 ("the shift forward leaves a 4-5 Hz artefact in the paper's spectra") and the paper's
section 4.2 (Figure 6): the 1/3-octave band r.m.s. of the contact point displacement and of the
contact force of a coupled run (C270, 3-mass pantograph '3mass-hs', 300 km/h, the paper study's
geometry: start two spans into the line, two lead-in spans, twelve analysed) with

- 'reference': the same modal catenary on a window that needs no shift (shift 'none', the whole
  20-span tension section of C270 from its first support, the preset's modes per metre:
  Nc = 767, Nm = 500 for 3s-75-115), so only the moving window and its shifts differ;
- 'classic': the preset as the paper runs it (shift_scheme 'classic');
- 'absorbing': the same preset with shift_scheme 'absorbing' (fmus/catenary_modal/README.md);
- with --five-spans also 5-span windows at the same modes per metre (Nc = 192, Nm = 125), both
  schemes: what a window whose ends stay two spans from the contact does.

Every run is a scenario through orchestrator.run.run_scenario (the FMUs loaded with fmpy,
Gauss-Seidel at 0.5 ms), independent runs in parallel processes. Writes into OUT (default
out/shift/): shift_artefact.png (both spectra, every case), shift_artefact.json (band centres,
band levels, banded r.m.s. of force and displacement, the 4 and 5 Hz bands relative to the
reference in dB) and prints the table the model's README quotes.

    python benchmarks/shift_artefact.py [--out out/shift] [--preset 3s-75-115] [--five-spans] [--jobs N]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
import warnings
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

SPEED_KMH = 300.0
LINE = "c270"
PANTOGRAPH = "3mass-hs"
F_MIN, F_MAX = 0.8, 25.0
ARTEFACT_BANDS_HZ = (3.98, 5.01)  # the 4 and 5 Hz 1/3-octave bands (base-10 centres)
# banded r.m.s.: paper Table 3's bands, and the 4-5 Hz pair of 1/3-octave bands as one band
BANDS = {"0-2 Hz": (0.0, 2.0), "4-5 Hz": (3.98 * 10 ** -0.05, 5.01 * 10 ** 0.05), "7-18 Hz": (7.0, 18.0),
         "0-20 Hz": (0.0, 20.0)}


def geometry(span: float = 57.0, start_spans: int = 2, lead_spans: int = 2, analysis_spans: int = 12) -> dict:
    """The paper study's run (orchestrator/study/paper.py): start, analysis section and end (m)."""
    x0 = start_spans * span
    a = x0 + lead_spans * span
    return {"x_start_m": x0, "x_from_m": a, "x_to_m": a + analysis_spans * span}


def cases(preset: str, five_spans: bool, line_spans: int = 20) -> dict[str, dict]:
    """label -> catenary FMU parameters of each run."""
    from fmus.catenary_modal.parameters import ModalParameters

    base = ModalParameters.preset(preset, line=LINE)
    out = {"reference": {"shift": "none", "n_spans": line_spans},
           "classic": {"shift_scheme": "classic"},
           "absorbing": {"shift_scheme": "absorbing"}}
    if five_spans:
        per_span_c = base.n_modes_contact / base.n_spans
        per_span_m = base.n_modes_messenger / base.n_spans
        dense5 = {"n_spans": 5, "n_modes_contact": int(round(5 * per_span_c)),
                  "n_modes_messenger": int(round(5 * per_span_m))}
        out["classic 5 spans"] = {**dense5, "shift_scheme": "classic"}
        out["absorbing 5 spans"] = {**dense5, "shift_scheme": "absorbing"}
    return out


def run_case(label: str, preset: str, parameters: dict, fmus: dict, out: str) -> dict:
    """One coupled run through the master; signals over the analysis section, spectra, bands."""
    from orchestrator.analysis import results, stats
    from orchestrator.run import run_scenario
    from orchestrator.scenario import Pantograph, Scenario

    g = geometry()
    sc = Scenario(name=f"shift-{label.replace(' ', '-')}", description=f"shift artefact study: {label}",
                  catenary_model="modal", line=LINE, catenary_preset=preset, catenary_parameters=dict(parameters),
                  pantographs=[Pantograph(preset=PANTOGRAPH, n_strips=1)], speed_kmh=SPEED_KMH,
                  x_start_m=g["x_start_m"], x_end_m=g["x_to_m"], analysis_from_m=g["x_from_m"],
                  analysis_to_m=g["x_to_m"], plots=False)
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = run_scenario(sc, out, plots=False, progress=False, fmus={k: Path(v) for k, v in fmus.items()})
    if not res.report.ok:
        raise RuntimeError(f"{label}: run {res.report.status}: {res.report.reason}")
    data = results.read(out)
    x = data["catenary.contact[1].x"]
    mask = (x >= g["x_from_m"]) & (x <= g["x_to_m"])
    fs = 1.0 / float(np.median(np.diff(data["time"])))
    z_mm = 1e3 * data["catenary.contact[1].z"]
    force = data["pantograph1.strip[1].force"]
    fc, zr = stats.third_octave_rms(z_mm[mask], fs, F_MIN, F_MAX)
    _, fr = stats.third_octave_rms(force[mask], fs, F_MIN, F_MAX)
    bands = {name: {"force_N": stats.band_rms(force, fs, lo, hi, mask), "z_mm": stats.band_rms(z_mm, fs, lo, hi, mask)}
             for name, (lo, hi) in BANDS.items()}
    return {"label": label, "parameters": parameters, "f_Hz": fc.tolist(), "z_mm": zr.tolist(), "force_N": fr.tolist(),
            "bands": bands, "stats": res.stats["pantograph1"], "wall_s": time.perf_counter() - t0,
            "steps": res.report.steps}


def compare(runs: dict[str, dict]) -> dict:
    """Levels of the 4 and 5 Hz bands and of the banded r.m.s. relative to the reference, in dB."""
    ref = runs["reference"]
    f = np.asarray(ref["f_Hz"])
    idx = [int(np.argmin(np.abs(f - c))) for c in ARTEFACT_BANDS_HZ]
    out = {}
    for label, r in runs.items():
        row = {}
        for key in ("z_mm", "force_N"):
            for i in idx:
                row[f"{key}@{f[i]:.2f}Hz"] = r[key][i]
                row[f"{key}@{f[i]:.2f}Hz_dB_to_ref"] = 20 * math.log10(r[key][i] / ref[key][i])
            for band in BANDS:
                row[f"{key} rms {band}"] = r["bands"][band][key]
                row[f"{key} rms {band} %_to_ref"] = 100 * (r["bands"][band][key] / ref["bands"][band][key] - 1)
        out[label] = row
    return out


def table(runs: dict[str, dict], cmp: dict) -> str:
    ref = runs["reference"]
    f = np.asarray(ref["f_Hz"])
    idx = [int(np.argmin(np.abs(f - c))) for c in ARTEFACT_BANDS_HZ]
    head = "| case | " + " | ".join(f"z {f[i]:.0f} Hz (mm, dB)" for i in idx) + " | " + \
           " | ".join(f"F {f[i]:.0f} Hz (N, dB)" for i in idx) + " | " + \
           " | ".join(f"F rms {b} (N, %)" for b in BANDS) + " | z rms 4-5 Hz (mm, %) |"
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for label, r in runs.items():
        c = cmp[label]
        cells = [label]
        for key in ("z_mm", "force_N"):
            for i in idx:
                cells.append(f"{r[key][i]:.3f} ({c[f'{key}@{f[i]:.2f}Hz_dB_to_ref']:+.1f})")
        for b in BANDS:
            cells.append(f"{r['bands'][b]['force_N']:.2f} ({c[f'force_N rms {b} %_to_ref']:+.1f})")
        cells.append(f"{r['bands']['4-5 Hz']['z_mm']:.3f} ({c['z_mm rms 4-5 Hz %_to_ref']:+.1f})")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def plot(runs: dict[str, dict], path: Path, preset: str) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    style = {"reference": dict(color="k", lw=2.2, marker="o", ms=4),
             "classic": dict(color="tab:red", lw=1.5, marker="s", ms=3),
             "absorbing": dict(color="tab:blue", lw=1.5, marker="^", ms=3),
             "classic 5 spans": dict(color="tab:red", lw=1.0, ls="--"),
             "absorbing 5 spans": dict(color="tab:blue", lw=1.0, ls="--")}
    fig, axes = plt.subplots(2, 1, figsize=(8, 8), sharex=True)
    for ax, key, unit in ((axes[0], "z_mm", "contact point displacement (mm)"), (axes[1], "force_N", "contact force (N)")):
        for label, r in runs.items():
            name = "reference (no shift, 20 spans)" if label == "reference" else \
                f"{label.split(' ')[0]} shift" + (", 5 spans" if "5 spans" in label else ", 3 spans")
            ax.loglog(r["f_Hz"], r[key], label=name, **style.get(label, {}))
        lo, hi = BANDS["4-5 Hz"]
        ax.axvspan(lo, hi, color="0.9", zorder=0)
        ax.set_ylabel(f"1/3-octave r.m.s., {unit}")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_title(f"Shift-forward artefact: {preset} on {LINE}, {PANTOGRAPH}, {SPEED_KMH:g} km/h "
                      f"(grey: 4 and 5 Hz bands)", fontsize=10)
    axes[1].set_xlabel("frequency (Hz)")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/shift")
    ap.add_argument("--preset", default="3s-75-115")
    ap.add_argument("--five-spans", action="store_true", help="also 5-span windows at the preset's modes per metre")
    ap.add_argument("--jobs", type=int, default=2)
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    from fmus import build

    fmus = {k: str(v) for k, v in build.ensure(["catenary_modal", "pantograph_lumped"], out / "fmus").items()}
    todo = cases(args.preset, args.five_spans)
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        futs = {label: pool.submit(run_case, label, args.preset, params, fmus, str(out / "runs" / label.replace(" ", "-")))
                for label, params in todo.items()}
        runs = {label: fut.result() for label, fut in futs.items()}
    cmp = compare(runs)
    plot(runs, out / "shift_artefact.png", args.preset)
    (out / "shift_artefact.json").write_text(json.dumps(
        {"preset": args.preset, "line": LINE, "pantograph": PANTOGRAPH, "speed_kmh": SPEED_KMH, "geometry": geometry(),
         "bands_Hz": BANDS, "runs": runs, "relative_to_reference": cmp}, indent=1))
    print(table(runs, cmp))
    print(f"\n{len(runs)} runs in {time.perf_counter() - t0:.0f} s; wrote {out / 'shift_artefact.png'}, "
          f"{out / 'shift_artefact.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
