"""Speed of the real-time modal catenary against the 0.5 ms real-time budget (not a test).

Prints, as a fraction of the 0.5 ms budget of one step:
1. the numba kernel (kernels.advance) per step, batched (the pure compute cost), for the paper's
   Table 2 presets, with shift_scheme 'classic' and 'absorbing' (kernels.advance_absorbing); the cost of the shift-forward step alone (O(N^2) dense projection, once per
   span); the model's per-step Python call (ModalCatenary.advance_steps(1));
2. doStep of catenary_modal.fmu through fmpy, one 0.5 ms step per call (what a master pays);
3. growing Nc + Nm (ratio 115:75, 3 and 5 spans) up to several thousand coordinates: per-step
   cost, shift cost, and whether a 0.5 ms step is still stable (the highest mode's bound);
4. the largest Nc + Nm whose mean step fits in 0.5 ms, the largest whose shift step fits too, and
   the largest for which a 0.5 ms step is stable at all.

Usage: python benchmarks/bench_modal.py [--quick] [--no-fmu]
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from fmus.catenary_modal.assembly import assemble, stability_bound
from fmus.catenary_modal.model import ModalCatenary, kernels
from fmus.catenary_modal.parameters import MAX_MODES, PRESETS, ModalParameters

BUDGET = 0.5e-3  # s
V = 300 / 3.6


def model_for(p: ModalParameters) -> ModalCatenary:
    """A model at p, with the step reduced below the stability bound if 0.5 ms is not stable
    (the cost of a step does not depend on h)."""
    data = assemble(p)
    h_max, _ = stability_bound(data, p.line.damping_alpha, p.line.damping_beta)
    if p.step > h_max:
        p = p.with_(step=0.9 * h_max)
    m = ModalCatenary(p, data)
    m.set_speed(min(V, 0.4 * m.wave_speed))
    m.set_forces([120.0] * p.n_contacts)
    return m


def kernel_step_time(m: ModalCatenary, n_steps: int) -> float:
    """Mean wall time of one kernel step, batched (includes the shifts that occur)."""
    m.advance_steps(10)  # compile / warm
    best = math.inf
    for _ in range(3):
        t0 = time.perf_counter()
        m.advance_steps(n_steps)
        best = min(best, (time.perf_counter() - t0) / n_steps)
    return best


def shift_time(m: ModalCatenary, repeat: int = 5) -> float:
    """Wall time of the dense projections (q and v, both wires) of one shift forward."""
    k, d = kernels(), m.data
    q, v, w, f = m.q.copy(), m.v.copy(), m._work, m._f.copy()
    pt_c, pt_m = d.shift_ct, d.shift_mt
    k._project_pair(pt_c, q, v, 0, d.nc, w, f)  # warm
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        k._project_pair(pt_c, q, v, 0, d.nc, w, f)
        k._project_pair(pt_m, q, v, d.nc, d.nm, w, f)
        best = min(best, time.perf_counter() - t0)
    return best


def call_step_times(m: ModalCatenary, n: int) -> np.ndarray:
    """Wall time of each Python call advance_steps(1) (what the FMU slave does per 0.5 ms)."""
    out = np.empty(n)
    for i in range(n):
        t0 = time.perf_counter()
        m.advance_steps(1)
        out[i] = time.perf_counter() - t0
    return out


def fmu_dostep_times(presets, n: int) -> dict[str, float]:
    from fmus.build import ensure
    from orchestrator.cosim import steptime

    path = ensure(["catenary_modal"], "build/fmus")["catenary_modal"]
    out = {}
    for name in presets:
        with steptime.open_fmu(path, {"preset": name}, name=name, step=BUDGET) as fmu:
            fmu.advance(20)
            out[name] = fmu.times(n, {"contact[1].force": 120.0}, ["contact[1].z"])
    return out


def largest_stable(n_spans: int, lo: int = 190) -> int:
    """Largest Nc + Nm (ratio 115:75) whose stability bound admits a 0.5 ms step (bisection), at most
    the largest the parameters take (MAX_MODES per wire)."""
    hi = int(MAX_MODES * 190 / 115)

    def stable(n):
        nc = int(round(n * 115 / 190))
        p = ModalParameters.preset("3s-75-115", n_spans=n_spans, n_modes_contact=nc, n_modes_messenger=n - nc)
        return stability_bound(assemble(p), p.line.damping_alpha, p.line.damping_beta)[0] >= BUDGET

    if not stable(lo):
        return 0
    if stable(hi):
        return hi
    while hi - lo > 10:
        mid = (lo + hi) // 2
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return lo


def frac(t: float) -> str:
    return f"{t / BUDGET:8.4f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer sizes and steps")
    ap.add_argument("--no-fmu", action="store_true", help="skip the fmpy doStep timing")
    a = ap.parse_args()
    n_steps = 4000 if a.quick else 20000

    print(f"budget: {BUDGET * 1e3:.1f} ms per step; numbers are fractions of it (1.0 = the whole budget)\n")
    print("1. Table 2 presets, numba kernel")
    print(f"{'preset':16s} {'scheme':>9s} {'N':>5s} {'kernel/step':>11s} {'shift step':>10s} {'call mean':>9s} "
          f"{'call p99':>8s} {'call max':>8s}  {'step bound (ms)':>15s}")
    for name in PRESETS:
        for scheme in ("classic", "absorbing"):
            m = model_for(ModalParameters.preset(name, shift_scheme=scheme))
            tk = kernel_step_time(m, n_steps)
            ts = shift_time(m)
            tc = call_step_times(m, 2000 if a.quick else 10000)
            print(f"{name:16s} {scheme:>9s} {m.data.n:5d} {frac(tk):>11s} {frac(tk + ts):>10s} {frac(tc.mean()):>9s} "
                  f"{frac(np.percentile(tc, 99)):>8s} {frac(tc.max()):>8s}  {m.step_bound * 1e3:15.3f}")

    if not a.no_fmu:
        print("\n2. catenary_modal.fmu through fmpy: setReal + doStep(0.5 ms) + getReal per call")
        res = fmu_dostep_times(list(PRESETS), 1000 if a.quick else 4000)
        print(f"{'preset':16s} {'mean':>8s} {'p50':>8s} {'p99':>8s} {'max':>8s}")
        for name, t in res.items():
            print(f"{name:16s} {frac(t.mean())} {frac(np.median(t))} {frac(np.percentile(t, 99))} {frac(t.max())}")

    print("\n3. growing Nc + Nm (Nc : Nm = 115 : 75), numba kernel")
    sizes = [190, 500, 1000, 2000, 4000] if a.quick else [190, 380, 760, 1000, 1500, 2000, 3000, 4000, 6000]
    print(f"{'spans':>5s} {'Nc+Nm':>6s} {'kernel/step':>11s} {'shift step':>10s} {'0.5 ms stable':>13s} "
          f"{'step bound (ms)':>15s}")
    fits = {}
    for n_spans in (3, 5):
        for n in sizes:
            nc = int(round(n * 115 / 190))
            if max(nc, n - nc) > MAX_MODES:
                continue  # beyond what the model takes (parameters.MAX_MODES per wire)
            p = ModalParameters.preset("3s-75-115", n_spans=n_spans, n_modes_contact=nc, n_modes_messenger=n - nc)
            m = model_for(p)
            steps = max(200, int(n_steps * 190 / n))
            tk = kernel_step_time(m, steps)
            ts = shift_time(m, 3)
            stable = m.step_bound >= BUDGET
            print(f"{n_spans:5d} {n:6d} {frac(tk):>11s} {frac(tk + ts):>10s} {str(stable):>13s} "
                  f"{m.step_bound * 1e3:15.3f}")
            fits.setdefault(n_spans, []).append((n, tk, tk + ts, stable))

    print("\n4. largest Nc + Nm in 0.5 ms (interpolated in log-log between measured sizes)")
    for n_spans, rows in fits.items():
        n = np.array([r[0] for r in rows], float)
        for label, col in (("mean step", 1), ("shift step too", 2)):
            t = np.array([r[col] for r in rows])
            if t.max() < BUDGET:
                print(f"  {n_spans} spans, {label}: more than {int(n.max())} (largest measured)")
                continue
            i = int(np.argmax(t >= BUDGET))
            if i == 0:
                print(f"  {n_spans} spans, {label}: fewer than {int(n[0])}")
                continue
            x = np.interp(np.log(BUDGET), np.log(t[i - 1:i + 1]), np.log(n[i - 1:i + 1]))
            print(f"  {n_spans} spans, {label}: about {int(np.exp(x))} coordinates")
        n_stable = largest_stable(n_spans)
        limit = " (the parameters' limit, MAX_MODES per wire)" if n_stable == int(MAX_MODES * 190 / 115) else ""
        print(f"  {n_spans} spans: a 0.5 ms step is stable up to {n_stable} coordinates{limit} "
              f"(semi-implicit Euler bound of the highest mode)")


if __name__ == "__main__":
    main()
