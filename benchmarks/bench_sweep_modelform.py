"""Why the modal catenary does not converge to the FE catenary as Nc and Nm grow (the paper sweep):
measures the model-form differences that more coordinates cannot remove.

Plain-model coupled runs (no FMU, no master; the master's Gauss-Seidel order: the catenary steps
with the force of time t, the pantograph with the wire of t + h) of the paper study's case: C270,
3-mass pantograph, 300 km/h, analysis over 6 spans after 2 lead-in spans, 0.5 ms. Banded r.m.s. of
the contact force (orchestrator.analysis.stats) for:

  FE                 the FE catenary as it is (fmus.catenary_fe), the reference;
  FE no clamps       the same without dropper clamp masses (the modal model has none);
  modal              5 spans, Nc 570, Nm 380 (lambda_min 1.0 / 1.5 m: converged, see sweep.md), as it is:
                     contact z on the static profile (Line.static_height: hanger chords plus the bay
                     sag -w (x - a)(b - x) / (2 T) of the wire's weight, about 2 mm in a 6 m bay at
                     30 kN), vz = dz/dt + V dz/dx as the FE's (since commit 62c81d2);
  modal, old vz      the same with vz = dw/dt, the material velocity the modal FMU gave before;
  modal, old vz+z    and z on the design height (no bay sag), the modal outputs before 62c81d2.

Found with this script before 62c81d2 (then the modal as it was against the FE): the two output
conventions were the modal catenary's largest difference to the FE, -15 % in 0-2 Hz and +21 % in
7-18 Hz on this run; with the FE's (then added here by hand) -0.5 % and +7.6 %.

Also the check behind the sag: the FE settled under a fixed force (heavy damping) has the state of
its static solution, and its contact z output differs from that state's displacement by the
bay sag.

Run: python benchmarks/bench_sweep_modelform.py   (about a minute on 2 cores)
"""

from __future__ import annotations

import sys
from concurrent.futures import ProcessPoolExecutor

import numpy as np

L = 57.0
H = 0.5e-3
V = 300 / 3.6
X0, A = 2 * L, 4 * L
B = A + 6 * L
BANDS = ((0.0, 2.0), (7.0, 18.0), (0.0, 20.0))


def bay_sag(x: float, line) -> tuple[float, float]:
    """(sag, slope) of the contact wire's own weight between consecutive hangers (m, 1)."""
    hang = np.concatenate(([0.0], np.asarray(line.dropper_positions), [line.span_length]))
    r = x % line.span_length
    j = int(np.searchsorted(hang, r, side="right") - 1)
    a, b = hang[j], hang[min(j + 1, hang.size - 1)]
    w = line.contact_wire.mass_per_length * 9.81 / line.contact_wire.tension
    return -0.5 * w * (r - a) * (b - r), -0.5 * w * ((b - r) - (r - a))


def coupled(case: str) -> tuple[str, list[float]]:
    from fmus.catenary_fe.model import FECatenary
    from fmus.common.fe.parameters import preset as fe_preset
    from fmus.catenary_modal.model import ModalCatenary
    from fmus.catenary_modal.parameters import ModalParameters
    from fmus.pantograph_lumped.model import LumpedPantograph
    from fmus.pantograph_lumped.parameters import preset as pan_preset
    from orchestrator.analysis import stats

    if case.startswith("FE"):
        line, params = fe_preset("c270")
        if "no clamps" in case:
            line = line.with_overrides(contact_clamp_mass=0.0, messenger_clamp_mass=0.0)
        cat = FECatenary(line, params, x_start=X0)

        def state():
            _, z, vz = cat.contact_state()
            return float(z[0]), float(vz[0])

        def step(f):
            cat.advance(H, V, [f])
    else:
        p = ModalParameters.preset("3s-75-115", x_start=X0, n_spans=5, n_modes_contact=570, n_modes_messenger=380)
        cat = ModalCatenary(p)
        cat.set_speed(V)
        line = p.line

        def state():
            x, z, vz = cat.contact_x[0], cat.contact_z[0], cat.contact_vz[0]
            if "old" in case:  # undo the convective part V dz/dx of the rate (static profile and wave)
                w = cat.wire_displacement([x - 0.05, x + 0.05])
                vz -= V * ((w[1] - w[0]) / 0.1 + float(line.static_slope(x)))
            if "old vz+z" in case:  # and the static profile: back to the design height
                z -= float(line.static_height(x) - line.design_height(x))
            return float(z), float(vz)

        def step(f):
            cat.set_forces([f])
            cat.advance_steps(1)

    z, vz = state()
    pan = LumpedPantograph(pan_preset("3mass-hs"), [z], V)
    n = int(round((B - X0) / V / H))
    x = X0 + V * H * np.arange(1, n + 1)
    force = np.empty(n)
    f = float(pan.force[0])
    for i in range(n):
        step(f)
        z, vz = state()
        pan.advance(1, [z], [vz], V)
        f = float(pan.force[0])
        force[i] = f
    mask = (x >= A) & (x <= B)
    return case, [stats.band_rms(force, 1 / H, lo, hi, mask) for lo, hi in BANDS]


def settled_fe_output() -> list[tuple[float, float, float]]:
    """(s, FE contact z output, displacement of the settled state) at points of a bay, 40 N held."""
    from fmus.catenary_fe.model import FECatenary
    from fmus.common.fe.parameters import preset as fe_preset

    line, params = fe_preset("c270")
    line = line.with_overrides(damping_alpha=8.0)  # settle in a few seconds
    rows = []
    for s in (4.5, 6.0, 7.5, 9.0):
        fe = FECatenary(line, params, x_start=10 * L + s)
        for _ in range(8000):
            fe.advance(H, 0.0, [40.0])
        _, z, _ = fe.contact_state()
        rows.append((s, float(z[0]), float(fe.wire_displacements([10 * L + s], "contact")[0]), bay_sag(s, line)[0]))
    return rows


def main() -> int:
    cases = ["FE", "FE no clamps", "modal", "modal, old vz", "modal, old vz+z"]
    with ProcessPoolExecutor() as pool:
        res = dict(pool.map(coupled, cases))
        settled = pool.submit(settled_fe_output).result()
    print("FE settled under 40 N (mm): s, contact z output, state displacement, output - state, bay sag")
    for s, z, u, sag in settled:
        print(f"  {s:5.2f}  {1e3 * z:8.3f}  {1e3 * u:8.3f}  {1e3 * (z - u):7.3f}  {1e3 * sag:7.3f}")
    ref, ref0 = res["FE"], res["FE no clamps"]
    print(f"\n{'case':<18}" + "".join(f"{f'{lo:g}-{hi:g} Hz (N)':>14}{'% FE':>8}" for lo, hi in BANDS) + f"{'% FE no clamps':>16}")
    for c in cases:
        r = res[c]
        cells = "".join(f"{v:14.2f}{100 * (v / q - 1):+8.1f}" for v, q in zip(r, ref))
        worst0 = max(abs(100 * (v / q - 1)) for v, q in zip(r, ref0))
        print(f"{c:<18}{cells}{worst0:16.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
