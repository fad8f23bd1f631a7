"""Plots of runs (PNG): contact force and contact point displacement against position, 1/3-octave
band r.m.s. spectra (paper Figures 5-7), and the comparison of several result folders
(`catenary-hil compare`), with matplotlib (Agg backend, no display); the co-simulation modules never
import it, run.py loads this module only when a run plots.
"""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from fmus.common import ports  # noqa: E402

from ..analysis import results, schema, stats  # noqa: E402


def _fs(data):
    return 1.0 / float(np.median(np.diff(data[schema.TIME])))


SUPPORT = schema.SUPPORT  # the catenary's output: position of the support nearest the contact


def _read(folder: Path):
    meta = results.read_meta(folder)
    names = schema.columns_for_statistics(meta)
    if SUPPORT in {c["name"] for c in meta.get("columns", [])} and SUPPORT not in names:
        names = [*names, SUPPORT]
    return results.read(folder, names), meta


def _supports(ax, data, x_range) -> None:
    """Dotted vertical lines at the supports the run passed (the catenary's x_support output)."""
    if SUPPORT not in (data.dtype.names or ()):
        return
    xs = np.unique(np.asarray(data[SUPPORT], dtype=float))
    xs = xs[(xs >= x_range[0]) & (xs <= x_range[1])]
    for i, x in enumerate(xs):
        ax.axvline(x, color="0.35", lw=0.6, ls=":", zorder=1, label="support" if i == 0 else None)


def _mean_and_3_sigma(ax, sig, fs: float, meta) -> None:
    """The analysis section's mean and statistical max/min (mean +- 3 sigma) of the 20 Hz force."""
    if sig.mask.sum() < 2:
        return
    st = stats.force_stats(sig.force, fs, sig.mask)
    a, b = schema.section(meta)
    ax.hlines(st.mean_N, a, b, color="C3", lw=1.2, label=f"mean {st.mean_N:.1f} N")
    ax.hlines([st.stat_max_N, st.stat_min_N], a, b, color="C3", lw=1.0, ls="--",
              label=f"mean +- 3 sigma ({st.stat_min_N:.1f}, {st.stat_max_N:.1f} N)")


def _shade(ax, meta):
    a, b = schema.section(meta)
    ax.axvspan(a, b, color="0.92", zorder=0, label="analysis section")
    _route(ax, meta)


def _route(ax, meta) -> None:
    """On a route (run.json `route`): the overlaps shaded, every section's first and last support
    as a dashed line, and each section's name at its middle."""
    route = meta.get("route")
    if not route:
        return
    for i, ov in enumerate(route["overlaps"]):
        ax.axvspan(ov["x_from_m"], ov["x_to_m"], color="C1", alpha=0.15, zorder=0,
                   label="overlap" if i == 0 else None)
    ends = sorted({x for sec in route["sections"] for x in (sec["x_from_m"], sec["x_to_m"])})
    for i, x in enumerate(ends):
        ax.axvline(x, color="C1", lw=0.9, ls="--", zorder=1, label="section end" if i == 0 else None)
    for sec in route["sections"]:
        ax.text(0.5 * (sec["x_from_m"] + sec["x_to_m"]), 1.0, sec["name"], transform=ax.get_xaxis_transform(),
                ha="center", va="top", fontsize=8, color="C1")


def plot_run(folder: str | Path, data: np.ndarray | None = None, meta: dict | None = None) -> list[Path]:
    """Draw a run's plots into its folder; return the files written."""
    folder = Path(folder)
    if data is None or meta is None:
        data, meta = _read(folder)
    name = meta["scenario"]["name"]
    files = []
    pans = schema.pantographs(meta)

    fig, axes = plt.subplots(len(pans), 1, figsize=(11, 3.6 * len(pans)), squeeze=False)
    for ax, p in zip(axes[:, 0], pans):
        sig = schema.pantograph_signals(data, meta, p)
        _shade(ax, meta)
        ax.plot(sig.x, sig.force, lw=0.4, color="0.6", label="raw")
        ax.plot(sig.x, stats.lowpass(sig.force, _fs(data)), lw=1.0, color="C0",
                label=f"low-pass {stats.LOWPASS_HZ:g} Hz")
        if sig.force2 is not None:  # on a route: each wire's force (wire 1 the lower at the contact point)
            ax.plot(sig.x, sig.force1, lw=0.5, color="C2", label="wire 1 (raw)")
            ax.plot(sig.x, sig.force2, lw=0.5, color="C4", label="wire 2 (raw)")
        _supports(ax, data, (float(np.min(sig.x)), float(np.max(sig.x))))
        _mean_and_3_sigma(ax, sig, _fs(data), meta)
        ax.set_ylabel(f"contact force, pantograph {p} (N)")
        ax.legend(loc="lower right", bbox_to_anchor=(1.0, 1.0), fontsize=7, ncol=6, frameon=False)  # above the data
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("position of the contact point along the line (m)")
    fig.suptitle(f"{name}: contact force")
    fig.tight_layout()
    files.append(_save(fig, folder / "force.png"))

    fig, axes = plt.subplots(len(pans), 1, figsize=(11, 3.6 * len(pans)), squeeze=False)
    for ax, p in zip(axes[:, 0], pans):
        sig = schema.pantograph_signals(data, meta, p)
        _shade(ax, meta)
        ax.plot(sig.x, 1000 * sig.z, lw=0.8, label="wire 1" if sig.wires is not None else None)
        if sig.wires is not None:
            z2 = np.where(sig.wires["z2"] < ports.MAX_WIRE_HEIGHT, sig.wires["z2"], np.nan)  # none in reach: a gap
            ax.plot(sig.x, 1000 * z2, lw=0.8, color="C4", label="wire 2")
            ax.legend(loc="lower right", bbox_to_anchor=(1.0, 1.0), fontsize=7, ncol=6, frameon=False)
        _supports(ax, data, (float(np.min(sig.x)), float(np.max(sig.x))))
        ax.set_ylabel(f"wire height at pantograph {p} (mm)")
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("position of the contact point along the line (m)")
    fig.suptitle(f"{name}: contact wire height at the contact point (from its nominal height, upward)")
    fig.tight_layout()
    files.append(_save(fig, folder / "displacement.png"))

    files.append(_spectra_plot({name: (data, meta)}, folder / "spectra.png", f"{name}: 1/3-octave band r.m.s."))
    return files


def _spectra_plot(runs: dict, path: Path, title: str) -> Path:
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 4.5))
    for label, (data, meta) in runs.items():
        sp = stats.spectra(data, meta)
        for p, s in sp.items():
            lab = label if len(sp) == 1 else f"{label} {p}"
            a1.step(s["f_Hz"], 1000 * s["z_m"], where="mid", label=lab)
            a2.step(s["f_Hz"], s["force_N"], where="mid", label=lab)
    for ax, yl in ((a1, "contact wire height at the contact point, r.m.s. (mm)"),
                   (a2, "contact force r.m.s. (N)")):
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("1/3-octave band centre frequency (Hz)")
        ax.set_ylabel(yl)
        ax.grid(alpha=0.3, which="both")
        if len(ax.get_lines()) > 1:  # one line needs no legend: the title names the run
            ax.legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)


def _save(fig, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def compare(folders: list[str | Path], out: str | Path) -> list[Path]:
    """Comparison plots of several result folders (force and displacement vs position, spectra)."""
    out = Path(out)
    runs = {}
    for f in folders:
        f = Path(f)
        meta = results.read_meta(f)
        label = f.name if f.name != meta["scenario"]["name"] else meta["scenario"]["name"]
        if label in runs:
            label = str(f)
        runs[label] = (_read(f)[0], meta)
    files = []
    for what, ylabel, fname in (("force", "contact force, low-pass 20 Hz (N)", "compare_force.png"),
                                ("z", "contact point height z (mm)", "compare_displacement.png")):
        fig, ax = plt.subplots(figsize=(11, 4))
        for label, (data, meta) in runs.items():
            sig = schema.pantograph_signals(data, meta, 1)
            y = stats.lowpass(sig.force, _fs(data)) if what == "force" else 1000 * sig.z
            ax.plot(sig.x, y, lw=0.9, label=label)
        ax.set_xlabel("position of pantograph 1's contact point (m)")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        files.append(_save(fig, out / fname))
    files.append(_spectra_plot(runs, out / "compare_spectra.png", "1/3-octave band r.m.s."))
    return files


def main(args) -> int:
    """`catenary-hil compare FOLDER... [--out DIR]`: comparison plots and a side-by-side table."""
    files = compare(args.folders, args.out)
    rows = {}
    for f in args.folders:
        sj = Path(f) / "stats.json"
        if sj.is_file():
            rows[Path(f).name] = json.loads(sj.read_text())
    if rows:
        keys = stats.STAT_KEYS + ("uplift_at_support_max_mm",)
        print(f"{'':<28}" + "".join(f"{n[:16]:>18}" for n in rows))
        for key in keys:
            vals = [r.get(key, r.get("pantograph1", {}).get(key)) for r in rows.values()]
            print(f"{key:<28}" + "".join(f"{v:>18.2f}" if isinstance(v, (int, float)) else f"{'-':>18}"
                                         for v in vals))
    for f in files:
        print(f"wrote {f}")
    return 0
