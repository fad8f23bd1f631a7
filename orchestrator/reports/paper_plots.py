"""Figures of `catenary-hil paper` in the reference paper's form (Facchinetti et al. 2013, Figures 4-7),
and the sweep's error/time plot. The only paper module that imports matplotlib (Agg, no display).

- Figure 4: static stiffness along one span; above 100 N, below 200 N; FE and the Table 2 presets.
- Figure 5: contact point vertical displacement along four spans (x from the analysis start),
  each run's fluctuation about its own mean over the analysis section (the mean uplift is in paper.json).
- Figure 6 / 7: 1/3-octave band r.m.s. of the contact point displacement (mm) / contact force (N);
  above FE with the 3-span presets, below FE with the 5-span presets; log-log as in the paper.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

STYLE = {"FEM": dict(color="k", lw=1.8), "3s-75-115": dict(color="C0"), "3s-50-135": dict(color="C3"),
         "5s-75-115": dict(color="C2"), "5s-75-115-TUM": dict(color="C2"), "5s-75-115-TMS": dict(color="C1"),
         "5s-50-135": dict(color="C4")}


def _style(label):
    return {"lw": 1.1, **STYLE.get(label, {})}


def figure4(study, stiffness: dict, path: Path) -> Path:
    fig, axes = plt.subplots(len(study.forces_N), 1, figsize=(8, 4.2 * len(study.forces_N)), squeeze=False)
    L = study.span()
    from fmus.common.line import preset
    drops = preset(study.line).dropper_positions
    for ax, F in zip(axes[:, 0], study.forces_N):
        for label, by_force in stiffness.items():
            r = by_force.get(float(F))
            if r is None:
                continue
            ax.plot(r["s_m"], r["stiffness_N_per_m"], label=label, **_style(label))
        for xd in drops:
            ax.axvline(xd, color="0.88", lw=0.7, zorder=0)
        ax.set_xlim(0, L)
        ax.set_xticks(np.linspace(0, L, 5))
        ax.set_xlabel("x (m)")
        ax.set_ylabel("Stiffness (N/m)")
        ax.set_title(f"contact load {F:g} N", fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper center", ncol=3)
    fig.suptitle(f"Figure 4: spatial variation of the contact wire stiffness ({study.line}; droppers grey)", fontsize=11)
    return _save(fig, path)


def figure5(study, runs: dict, path: Path) -> Path:
    L = study.span()
    a = study.geometry()["x_from_m"]
    n = min(4, study.analysis_spans)
    fig, ax = plt.subplots(figsize=(10, 4.5))
    for label, r in runs.items():
        x = np.asarray(r["x_m"]) - a
        z = 1e3 * (np.asarray(r["z_m"]) - np.mean(r["z_m"]))
        m = x <= n * L
        ax.plot(x[m], z[m], label=label, **_style(label))
    ax.set_xlim(0, n * L)
    ax.set_xticks(np.arange(n + 1) * L)
    ax.set_xlabel("x (m), from the start of the analysis section (supports at the ticks)")
    ax.set_ylabel("zc - mean (mm)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"Figure 5: contact point vertical displacement along {n} spans "
                 f"({study.pantograph}, {study.speed_kmh:g} km/h)", fontsize=11)
    return _save(fig, path)


def _split(runs):
    upper = {k: v for k, v in runs.items() if k == "FEM" or k.startswith("3s")}
    lower = {k: v for k, v in runs.items() if k == "FEM" or k.startswith("5s")}
    return upper, lower


def figure_spectra(study, spectra: dict, key: str, ylabel: str, title: str, path: Path) -> Path:
    up, low = _split(spectra)
    fig, axes = plt.subplots(2, 1, figsize=(8, 8.5))
    for ax, group in zip(axes, (up, low)):
        for label, sp in group.items():
            f, v = np.asarray(sp["f_Hz"]), np.asarray(sp[key])
            ok = v > 0  # an empty band (shorter than the record's resolution) has no value on a log axis
            ax.loglog(f[ok], v[ok], marker="o", ms=3, label=label, **_style(label))
        ax.set_xlabel("f (Hz)")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
        for lo, hi, c in ((0, 2, "0.93"), (7, 18, "0.96")):
            ax.axvspan(max(lo, study.f_min_Hz * 0.9), hi, color=c, zorder=0)
    fig.suptitle(title, fontsize=11)
    return _save(fig, path)


def figures(study, res: dict, summary: dict, out: Path) -> list[Path]:
    files = []
    if res["stiffness"]:
        files.append(figure4(study, res["stiffness"], out / "figure4_stiffness.png"))
    if res["runs"]:
        files.append(figure5(study, res["runs"], out / "figure5_displacement.png"))
        sp = {k: v["spectra"] for k, v in summary["runs"].items()}
        files.append(figure_spectra(study, sp, "z_mm", "zc (mm)", "Figure 6: 1/3 octave band r.m.s. of the contact "
                                    "point vertical displacement", out / "figure6_spectra_displacement.png"))
        files.append(figure_spectra(study, sp, "force_N", "Fc (N)", "Figure 7: 1/3 octave band r.m.s. of the "
                                    "contact force", out / "figure7_spectra_force.png"))
    return files


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
