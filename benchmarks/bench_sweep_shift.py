"""The shift-forward artefact (paper sec. 4.2: real-time models overestimate 4-5 Hz, 'close to three
times the span passing'), measured: the spectrum of a coupled run with the paper's shift forward
against the same run on a window long enough to need none.

Both runs: plain models (no FMU; the master's Gauss-Seidel order), C270, 3-mass pantograph,
300 km/h, 8 analysis spans after 2 lead-in spans, 0.5 ms, the same coordinates per metre (the
preset's lambda_min, eq. 9). The no-shift window covers 26 spans from the line's first support (the
whole run fits; its rear end starts two spans behind the pantograph). It uses the modal model's shift 'none' when the model has it;
otherwise it lifts the 5-span limit of ModalParameters in this process only (a measurement, not
a configuration: a 24-span window is no real-time model).

Prints 1/3-octave band r.m.s. of the contact point displacement and of the contact force with and
without shifts, their ratio, and the banded force r.m.s.

Run: python benchmarks/bench_sweep_shift.py [PRESET ...]   (default 3s-75-115 5s-75-115-tum)
"""

from __future__ import annotations

import sys

import numpy as np

L = 57.0
H = 0.5e-3
V = 300 / 3.6
X0, A = 2 * L, 4 * L
B = A + 8 * L
WINDOW_SPANS = 26


def params(preset: str, shift: bool):
    from fmus.catenary_modal import parameters as mp

    if shift:
        return mp.ModalParameters.preset(preset, x_start=X0)
    base = mp.ModalParameters.preset(preset)
    scale = WINDOW_SPANS / base.n_spans
    nc, nm = int(round(base.n_modes_contact * scale)), int(round(base.n_modes_messenger * scale))
    if "none" in mp.SHIFTS:
        line = base.line.with_overrides(n_spans=max(base.line.n_spans, WINDOW_SPANS + 1))
        return mp.ModalParameters.preset(preset, line=line, shift="none", n_spans=WINDOW_SPANS, x_start=X0,
                                         n_modes_contact=nc, n_modes_messenger=nm)
    mp.MAX_SPANS = max(mp.MAX_SPANS, WINDOW_SPANS)  # this process only: see the module docstring
    return mp.ModalParameters.preset(preset, n_spans=WINDOW_SPANS, x_start=X0, n_modes_contact=nc,
                                     n_modes_messenger=nm)


def run(args) -> dict:
    preset, shift = args
    from fmus.catenary_modal.model import ModalCatenary
    from fmus.pantograph_lumped.model import LumpedPantograph
    from fmus.pantograph_lumped.parameters import preset as pan_preset
    from orchestrator.analysis import stats

    p = params(preset, shift)
    m = ModalCatenary(p)
    if not shift and m.params.shift != "none":
        m.xs[1] = 0.0  # the window from the first support, as shift "none" places it: no shift in the run
        m._update_outputs()
    m.set_speed(V)
    pan = LumpedPantograph(pan_preset("3mass-hs"), [m.contact_z[0]], V)
    n = int(round((B - X0) / V / H))
    x, z, f = np.empty(n), np.empty(n), np.empty(n)
    force = float(pan.force[0])
    for i in range(n):
        m.set_forces([force])
        m.advance_steps(1)
        pan.advance(1, [m.contact_z[0]], [m.contact_vz[0]], V)
        force = float(pan.force[0])
        x[i], z[i], f[i] = m.contact_x[0], m.contact_z[0], force
    mask = (x >= A) & (x <= B)
    fc, zr = stats.third_octave_rms(1e3 * z[mask], 1 / H, 1.0, 20.0)
    _, fr = stats.third_octave_rms(f[mask], 1 / H, 1.0, 20.0)
    bands = [stats.band_rms(f, 1 / H, lo, hi, mask) for lo, hi in ((0, 2), (7, 18), (0, 20))]
    return {"preset": preset, "shift": shift, "shifts": m.n_shifts, "f": fc, "z_mm": zr, "F_N": fr, "bands": bands,
            "window": f"{p.n_spans} spans, Nc {p.n_modes_contact}, Nm {p.n_modes_messenger}"}


def main(argv: list[str]) -> int:
    from concurrent.futures import ProcessPoolExecutor

    presets = argv or ["3s-75-115", "5s-75-115-tum"]
    with ProcessPoolExecutor() as pool:
        res = list(pool.map(run, [(p, s) for p in presets for s in (True, False)]))
    for i in range(0, len(res), 2):
        a, b = res[i], res[i + 1]
        print(f"\n{a['preset']}: with shifts ({a['window']}, {a['shifts']} shifts) / without ({b['window']}, "
              f"{b['shifts']} shifts)")
        print("  f (Hz)          " + "".join(f"{v:7.2f}" for v in a["f"]))
        for key, label in (("z_mm", "z (mm)"), ("F_N", "F (N)")):
            print(f"  {label:<7} shift  " + "".join(f"{v:7.3f}" for v in a[key]))
            print(f"  {label:<7} none   " + "".join(f"{v:7.3f}" for v in b[key]))
            print(f"  {label:<7} ratio  " + "".join(f"{u / v:7.2f}" if v > 0 else "      —" for u, v in zip(a[key], b[key])))
        print("  banded force r.m.s. (N) 0-2 / 7-18 / 0-20 Hz: shift " + " / ".join(f"{v:.2f}" for v in a["bands"])
              + ", none " + " / ".join(f"{v:.2f}" for v in b["bands"]))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
