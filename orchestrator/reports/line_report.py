"""`catenary-hil line FILE|PRESET`: what an engineer checks first about a line.

The static design (dropper lengths and static forces, steady-arm and messenger-support reactions,
from the line's string design and the FE's design with bending stiffness), the wave speeds of both
wires and the ratio of a train speed to them, the static stiffness along a span in the middle of
the section (FE and modal, paper Figure 4), the modal window's stability bound at the step, and
a plot of the static profile (contact wire and messenger over one span, droppers). Writes
line.json, stiffness.csv, profile.png and stiffness.png into --out.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from fmus.common.line import LineError, load


def report(line, speed_kmh: float = 300.0, force: float = 100.0, points: int = 58, preset: str = "3s-75-115",
           step: float = 0.5e-3) -> dict:
    from fmus.common.fe import static as fe_static
    from fmus.catenary_modal import static as modal_static

    d = line.design()
    fe = fe_static.design(line)
    mid = line.n_spans // 2
    span = fe.span(mid)
    v = speed_kmh / 3.6
    c_c, c_m = line.contact_wire.wave_speed(), line.messenger.wave_speed()
    s = np.linspace(0.0, line.span_length, points)
    x_fe = fe_static.middle_span(line) + s
    k_fe = fe_static.stiffness(line, x_fe, force)
    k_modal = modal_static.stiffness(line, 2 * line.span_length + s, force, preset=preset)
    h_max, omega = modal_static.stability_bound(line, preset)
    return {
        "line": line.name, "span_length_m": line.span_length, "n_spans": line.n_spans,
        "dropper_s_m": list(line.dropper_positions),
        "dropper_length_m": d.dropper_length.tolist(), "dropper_length_fe_m": span["dropper_length"].tolist(),
        "dropper_tension_N": d.dropper_tension.tolist(), "dropper_tension_fe_N": span["dropper_tension"].tolist(),
        "dropper_stiffness_N_per_m": line.dropper_k().tolist(),
        "messenger_height_m": d.messenger_height.tolist(),
        "steady_arm_force_N": d.steady_arm, "steady_arm_force_fe_N": span["steady_arm_force"],
        "messenger_support_force_N": d.messenger_support, "messenger_support_force_fe_N": span["messenger_support_force"],
        "wave_speed_contact_m_s": c_c, "wave_speed_messenger_m_s": c_m, "speed_kmh": speed_kmh,
        "speed_ratio_contact": v / c_c, "speed_ratio_messenger": v / c_m,
        "stiffness_force_N": force, "stiffness_s_m": s.tolist(), "stiffness_fe_N_per_m": k_fe.tolist(),
        "stiffness_modal_N_per_m": k_modal.tolist(), "modal_preset": preset,
        "modal_step_s": step, "modal_stability_bound_s": h_max, "modal_omega_max_rad_s": omega,
        "modal_step_stable": bool(step <= h_max),
    }


def format_report(r: dict) -> str:
    out = [f"line {r['line']}: {r['n_spans']} spans of {r['span_length_m']:g} m"]
    out.append("  dropper   s (m)   length (m)  FE length (m)   tension (N)  FE tension (N)   k (N/m)")
    for i, s in enumerate(r["dropper_s_m"]):
        out.append(f"  {i + 1:7d} {s:7.2f} {r['dropper_length_m'][i]:12.4f} {r['dropper_length_fe_m'][i]:14.4f} "
                   f"{r['dropper_tension_N'][i]:13.1f} {r['dropper_tension_fe_N'][i]:15.1f} {r['dropper_stiffness_N_per_m'][i]:9.0f}")
    out.append(f"  steady arm: {r['steady_arm_force_N']:.1f} N on the wire (FE, with the arm's weight: "
               f"{r['steady_arm_force_fe_N']:.1f} N); messenger support: {r['messenger_support_force_N']:.1f} N "
               f"(FE {r['messenger_support_force_fe_N']:.1f} N)")
    out.append(f"  wave speed: contact wire {r['wave_speed_contact_m_s']:.1f} m/s ({3.6 * r['wave_speed_contact_m_s']:.0f} km/h), "
               f"messenger {r['wave_speed_messenger_m_s']:.1f} m/s ({3.6 * r['wave_speed_messenger_m_s']:.0f} km/h); "
               f"{r['speed_kmh']:g} km/h is {100 * r['speed_ratio_contact']:.1f} % and {100 * r['speed_ratio_messenger']:.1f} % of them")
    kf, km = np.asarray(r["stiffness_fe_N_per_m"]), np.asarray(r["stiffness_modal_N_per_m"])
    out.append(f"  static stiffness at {r['stiffness_force_N']:g} N along a span: FE {kf.min():.0f} - {kf.max():.0f} N/m "
               f"(variation {100 * (kf.max() - kf.min()) / (kf.max() + kf.min()):.1f} %), modal {r['modal_preset']} "
               f"{km.min():.0f} - {km.max():.0f} N/m")
    out.append(f"  modal window {r['modal_preset']}: stability bound {1e3 * r['modal_stability_bound_s']:.3f} ms "
               f"(omega_max {r['modal_omega_max_rad_s']:.0f} rad/s): step {1e3 * r['modal_step_s']:g} ms is "
               f"{'stable' if r['modal_step_stable'] else 'UNSTABLE'}")
    return "\n".join(out)


def plot(line, r: dict, out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from fmus.common.fe import static as fe_static

    files = []

    def save(fig, ax, ylabel: str, title: str, name: str) -> None:
        ax.set_xlabel("s in span (m)")
        ax.set_ylabel(ylabel)
        ax.set_title(title)
        ax.legend()
        fig.tight_layout()
        files.append(out / name)
        fig.savefig(files[-1], dpi=120)
        plt.close(fig)

    s = np.linspace(0.0, line.span_length, 600)
    fig, ax = plt.subplots(figsize=(9, 4))
    xd = np.asarray(line.dropper_positions)
    hangers = fe_static.profile_hangers(line)  # the droppers' installed heights, with installation errors
    zc = line.static_height(s, hangers)
    ax.plot(s, 1e3 * zc, label="contact wire (static)")
    L, w, T = line.span_length, line.messenger.mass_per_length * 9.81, line.messenger.tension
    P = np.asarray(r["dropper_tension_N"]) + line.clamp_masses()[1] * 9.81
    ra = 0.5 * w * L + np.sum(P * (L - xd)) / L
    m = ra * s - 0.5 * w * s**2 - np.sum(P[None, :] * np.clip(s[:, None] - xd[None, :], 0, None), axis=1)
    ax.plot(s, 1e3 * (line.encumbrance - m / T), label="messenger")
    for x, zm in zip(xd, r["messenger_height_m"]):
        ax.plot([x, x], [1e3 * float(line.static_height(x, hangers)), 1e3 * zm], color="0.5", lw=0.8)
    save(fig, ax, "height above the nominal contact wire (mm)", f"Static profile of line {line.name} (droppers grey)",
         "profile.png")
    fig, ax = plt.subplots(figsize=(9, 4))
    ax.plot(r["stiffness_s_m"], r["stiffness_fe_N_per_m"], label="FE")
    ax.plot(r["stiffness_s_m"], r["stiffness_modal_N_per_m"], "--", label=f"modal {r['modal_preset']}")
    for x in xd:
        ax.axvline(x, color="0.85", lw=0.8, zorder=0)
    save(fig, ax, "static stiffness (N/m)",
         f"Static contact-wire stiffness at {r['stiffness_force_N']:g} N, line {line.name}", "stiffness.png")
    return files


def main(args) -> int:
    from orchestrator.scenario import ScenarioError, check_out, check_speed

    try:
        line = load(args.line)
        check_speed(args.speed, line, "--speed")  # the rule `run` applies to [run] speed_kmh
        if not (np.isfinite(args.force) and args.force > 0):
            raise LineError(f"--force = {args.force!r} N must be a positive number")
        if args.points < 2:
            raise LineError(f"--points = {args.points}: at least 2 points along the span are needed")
        out = check_out(args.out)
        r = report(line, args.speed, args.force, args.points, args.preset)
    except (LineError, ScenarioError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(format_report(r))
    (out / "line.json").write_text(json.dumps(r, indent=1))
    np.savetxt(out / "stiffness.csv", np.column_stack([r["stiffness_s_m"], r["stiffness_fe_N_per_m"],
                                                       r["stiffness_modal_N_per_m"]]),
               delimiter=",", header="s_m,stiffness_fe_N_per_m,stiffness_modal_N_per_m", comments="", fmt="%.6f")
    files = [] if args.no_plots else plot(line, r, out)
    print(f"wrote {out / 'line.json'}, {out / 'stiffness.csv'}" + "".join(f", {f}" for f in files))
    return 0
