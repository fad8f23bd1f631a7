"""`catenary-hil route FILE|NAME`: the static design of a route (fmus/common/route.py).

Per section its supports, steady-arm and messenger-support heights and forces, dropper lengths and
tensions and its stitch wires; per overlap its masts and the static handover point (where the
incoming contact wire comes down to the outgoing one). Writes route.json (the design) and
profile.png (both wires of every section along the route, the droppers, the masts, the overlaps
shaded, and each overlap's contact wires magnified) into --out. With --stiffness FORCE also the FE
static stiffness of every section's contact wire along the route at that force, every
STIFFNESS_STEP m (fmus/catenary_fe/route.py): stiffness.csv and stiffness.png.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from fmus.common.line import GRAVITY
from fmus.common.route import RouteError, design, design_table, load, sag_profile

OVERLAPS_PER_ROW = 3  # magnified overlaps under the route's profile
STIFFNESS_STEP = 2.0  # m between the points of --stiffness (about three per dropper bay)


def format_report(t: dict) -> str:
    out = [f"route {t['route']}: {len(t['sections'])} sections, x = {t['start_m']:g} ... {t['end_m']:g} m, "
           f"{len(t['masts_m'])} masts"]
    for s in t["sections"]:
        lengths, tension = np.asarray(s["dropper_length_m"]), np.asarray(s["dropper_tension_N"])
        arm = np.asarray(s["steady_arm_force_N"])[1:-1]
        raised = [f"{i}: +{h:g}" for i, h in enumerate(s["height_offset_m"]) if h != 0]
        out.append(f"  section {s['name']} (line {s['line']}): x = {s['position_m']:g} ... {s['end_m']:g} m, "
                   f"{len(s['span_length_m'])} spans of {min(s['span_length_m']):g}"
                   + (f" ... {max(s['span_length_m']):g}" if max(s['span_length_m']) != min(s['span_length_m']) else "")
                   + f" m; raised supports (m) {', '.join(raised) or 'none'}")
        out.append(f"    droppers {lengths.min():.3f} ... {lengths.max():.3f} m, {tension.min():.1f} ... "
                   f"{tension.max():.1f} N; steady arms {arm.min():.1f} ... {arm.max():.1f} N on the wire"
                   if arm.size else f"    droppers {lengths.min():.3f} ... {lengths.max():.3f} m")
        if s["stitch"] is not None:
            st = s["stitch"]
            carried = [lengths[w["droppers"]] for w in st["wires"]]
            out.append(f"    stitch wires {st['length_m']:g} m at {st['tension_N']:g} N at {len(st['wires'])} supports; "
                       f"their droppers {min(c.min() for c in carried):.3f} ... {max(c.max() for c in carried):.3f} m")
    for o in t["overlaps"]:
        hand = ("wires at the same height throughout" if o["handover_x_m"] is None else
                f"static handover at x = {o['handover_x_m']:.2f} m, +{1e3 * o['handover_height_m']:.1f} mm")
        out.append(f"  overlap {o['outgoing']} -> {o['incoming']}: x = {o['from_m']:g} ... {o['to_m']:g} m; {hand}")
    return "\n".join(out)


def plot(route, t: dict, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    designs = [design(s) for s in route.sections]
    n_ov = len(t["overlaps"])
    cols = min(max(n_ov, 1), OVERLAPS_PER_ROW)
    rows = -(-n_ov // cols)
    fig = plt.figure(figsize=(13, 4.5 + 3.0 * rows))
    grid = fig.add_gridspec(1 + rows, cols, height_ratios=[1.5] + [1] * rows)
    top = fig.add_subplot(grid[0, :])
    for x in t["masts_m"]:
        top.axvline(x, color="0.88", lw=0.6, zorder=0)
    for o in t["overlaps"]:
        top.axvspan(o["from_m"], o["to_m"], color="C1", alpha=0.08, zorder=0)
    for k, d in enumerate(designs):
        c = f"C{k % 10}"
        sec = d.section
        x = np.linspace(sec.start, sec.end, max(200, int(4 * (sec.end - sec.start))))
        top.plot(x, d.contact_static_height(x), color=c, lw=1.2, label=f"section {sec.name}")
        top.plot(x, d.messenger_static_height(x), color=c, lw=0.9, ls="--")
        top.vlines(d.dropper_x, d.contact_height, d.upper_height, color="0.6", lw=0.4)
        for st in d.stitches:
            xs = np.linspace(st.x[0], st.x[-1], 60)
            curv = sec.stitch.mass_per_length * GRAVITY / sec.stitch.tension
            top.plot(xs, sag_profile(st.x, st.z, curv, xs), color=c, lw=0.7, ls=":")
    top.set_xlabel("position along the route (m)")
    top.set_ylabel("height above operating height (m)")
    top.set_title(f"Static profile of route {t['route']}: contact wires solid, messengers dashed, stitch wires "
                  "dotted, droppers grey, overlaps shaded", fontsize=10)
    lo, hi = top.get_ylim()
    top.set_ylim(lo, hi + 0.3 * (hi - lo))  # room for the legend above the wires
    top.legend(fontsize=7, ncol=min(len(designs), 8), loc="upper right")
    for j, o in enumerate(t["overlaps"]):
        ax = fig.add_subplot(grid[1 + j // cols, j % cols])
        a, b = designs[j], designs[j + 1]
        x = np.linspace(o["from_m"], o["to_m"], 800)
        for k, d in ((j, a), (j + 1, b)):
            ax.plot(x, 1e3 * d.contact_static_height(x), color=f"C{k % 10}", label=f"{d.section.name}")
        for m in t["masts_m"]:
            if o["from_m"] - 1e-6 <= m <= o["to_m"] + 1e-6:
                ax.axvline(m, color="0.85", lw=0.6, zorder=0)
        if o["handover_x_m"] is not None:
            ax.plot([o["handover_x_m"]], [1e3 * o["handover_height_m"]], "kx", label="handover")
        ax.set_title(f"overlap {o['outgoing']} -> {o['incoming']}: contact wires", fontsize=9)
        ax.set_xlabel("position (m)")
        ax.set_ylabel("height (mm)")
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def stiffness(route, force: float) -> tuple[np.ndarray, np.ndarray]:
    """Route positions and the FE static stiffness (N/m, NaN outside) of each section's contact wire."""
    from fmus.catenary_fe.route import stiffness as fe_stiffness

    x = np.arange(route.start, route.end + 1e-9, STIFFNESS_STEP)
    return x, fe_stiffness(route, x, force)


def plot_stiffness(route, t: dict, x: np.ndarray, k: np.ndarray, force: float, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(13, 4.5))
    for m in t["masts_m"]:
        ax.axvline(m, color="0.88", lw=0.6, zorder=0)
    for o in t["overlaps"]:
        ax.axvspan(o["from_m"], o["to_m"], color="C1", alpha=0.08, zorder=0)
    for j, sec in enumerate(route.sections):
        ax.plot(x, k[j], color=f"C{j % 10}", lw=1.0, label=f"section {sec.name}")
    ax.set_xlabel("position along the route (m)")
    ax.set_ylabel("static stiffness (N/m)")
    ax.set_title(f"FE static stiffness of each contact wire at {force:g} N, route {t['route']} (overlaps shaded)",
                 fontsize=10)
    ax.legend(fontsize=7, ncol=min(len(route.sections), 8), loc="upper right")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def main(args) -> int:
    from orchestrator.scenario import ScenarioError, check_out

    force = getattr(args, "stiffness", None)
    try:
        if force is not None and not (np.isfinite(force) and force > 0):
            raise RouteError(f"--stiffness = {force!r} N must be a positive number (the static contact force)")
        route = load(args.route)
        out = check_out(args.out)
        t = design_table(route)
    except (RouteError, ScenarioError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(format_report(t))
    files = [out / "route.json"]
    if force is not None:
        x, k = stiffness(route, force)
        t["stiffness"] = {"force_N": force, "x_m": x.tolist(),
                          "sections": {s.name: [None if np.isnan(v) else float(v) for v in row]
                                       for s, row in zip(route.sections, k)}}
        np.savetxt(out / "stiffness.csv", np.column_stack([x, k.T]), delimiter=",", comments="", fmt="%.6f",
                   header=",".join(["x_m"] + [f"stiffness_{s.name}_N_per_m" for s in route.sections]))
        files.append(out / "stiffness.csv")
        for s, row in zip(route.sections, k):
            print(f"  section {s.name}: static stiffness at {force:g} N {np.nanmin(row):.0f} ... {np.nanmax(row):.0f} N/m")
    (out / "route.json").write_text(json.dumps(t, indent=1))
    if not args.no_plots:
        files.append(plot(route, t, out / "profile.png"))
        if force is not None:
            files.append(plot_stiffness(route, t, x, k, force, out / "stiffness.png"))
    print("wrote " + ", ".join(str(f) for f in files))
    return 0
