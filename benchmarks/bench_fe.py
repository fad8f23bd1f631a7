"""Speed of the FE reference catenary: time per 0.5 ms step and real-time factor.

Cases: the EN 50318 line (10 spans) at 0.25 m and 0.5 m elements, and a 20-span section
of it at 0.25 m. Each case runs a 120 N force at 300 km/h (droppers slacken, so the active-set
correction is part of the cost) and measures, best of several repeats (the machine is shared):
  kernel   one call advancing many steps (the numba kernel alone),
  model    FECatenary.advance called once per 0.5 ms step (what the FMU's doStep does),
  fmu      doStep of catenary_fe.fmu through fmpy, one 0.5 ms step per call (10 spans, 0.25 m only).
Printed as ms per step, the fraction of the 0.5 ms budget and the real-time factor
(wall time / simulated time; < 1 is faster than real time), and the process CPU time per step
beside it (on a loaded machine the wall time includes waiting for the core; CPU time is what one
core of our own costs).

    python benchmarks/bench_fe.py [--steps N] [--repeats R] [--no-fmu]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from fmus.catenary_fe.model import FECatenary
from fmus.common.fe.parameters import FEParameters
from fmus.common.line import preset

STEP = 0.5e-3
V = 300 / 3.6


def cases():
    line = preset("en50318")
    return [("en50318 10 spans, 0.25 m", line, 0.25),
            ("en50318 10 spans, 0.50 m", line, 0.5),
            ("en50318 20 spans, 0.25 m", line.with_overrides(n_spans=20), 0.25)]


def _timed(fn):
    w, c = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - w, time.process_time() - c


def bench_model(line, h, steps, repeats):
    m = FECatenary(line, FEParameters(element_length=h), x_start=60.0)
    m.advance(STEP, V, [120.0])  # compile / warm
    state = m.get_state()
    kernel, model = [], []

    def one_call():
        m.advance(steps * STEP, V, [120.0])

    def per_step():
        for _ in range(steps):
            m.advance(STEP, V, [120.0])

    for _ in range(repeats):
        m.set_state(state)
        kernel.append(_timed(one_call))
        m.set_state(state)
        model.append(_timed(per_step))
    best = lambda runs: tuple(min(r[i] for r in runs) / steps for i in (0, 1))  # noqa: E731
    return m, best(kernel), best(model)


def bench_fmu(steps, repeats):
    from fmus.build import ensure
    from orchestrator.cosim import steptime

    path = ensure(["catenary_fe"])["catenary_fe"]
    best = (np.inf, np.inf)
    for _ in range(repeats):  # a fresh instance each time
        with steptime.open_fmu(path, {"line": "en50318", "x_start": 60.0}, name="bench", step=STEP) as fmu:
            fmu.advance()
            w, c = fmu.block(steps, {"contact[1].force": 120.0}, ["contact[1].z", "contact[1].vz"])
        best = (min(best[0], w), min(best[1], c))
    return best


def row(name, t):
    wall, cpu = t
    return (f"  {name:<8}{wall * 1e3:9.4f} ms/step (wall) = {wall / STEP:6.3f} of the budget, real-time factor "
            f"{wall / STEP:6.3f};  CPU {cpu * 1e3:7.4f} ms/step = {cpu / STEP:6.3f} of the budget")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--no-fmu", action="store_true")
    args = ap.parse_args()
    print(f"FE catenary, 120 N at 300 km/h, step {STEP * 1e3:g} ms, best of {args.repeats} x {args.steps} steps")
    for name, line, h in cases():
        m, tk, tm = bench_model(line, h, args.steps, args.repeats)
        print(f"{name}: {m.system.n} dofs, {m.system.drop_c.size} droppers, slack droppers now {m.n_slack}")
        print(row("kernel", tk))
        print(row("model", tm))
        if not args.no_fmu and h == 0.25 and line.n_spans == 10:
            print(row("fmu", bench_fmu(args.steps, max(1, args.repeats // 2))))


if __name__ == "__main__":
    main()
