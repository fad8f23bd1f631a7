"""Speed of the FE over a whole route (fmus/catenary_fe/route_model.py) and of the FE window over it
(fmus/catenary_fe_window/route_model.py, 7 spans, 3 ahead): time per 0.5 ms step.

The reference route en50318-3sections (3 sections of 11520 dofs at 0.25 m) with a 120 N force on
wire 1 and 40 N on wire 2 where there is one, at 300 km/h, one `outputs()` and one `advance` per
step (what the FMU's doStep does), best of several repeats (the machine is shared), in three
places: in section A alone before anything else was touched (1 section stepped), in overlap AB with
both wires loaded (2), and in section C after every section was touched (3: a section once touched
is stepped for the rest of the run; the window: the windows of the sections under the pantograph
only). Then a stitched section (en50318-stitched, half-bandwidth 6) against the same section
without its stitch wires. Printed as ms per step, the fraction of the 0.5 ms budget and
the process CPU time per step (on a loaded machine the wall time includes waiting for a core).

    python benchmarks/bench_route_fe.py [--steps N] [--repeats R]
"""

from __future__ import annotations

import argparse
import time

from fmus.catenary_fe.route_model import FERouteCatenary
from fmus.common import route as R
from fmus.catenary_fe_window.route_model import FERouteWindowCatenary

STEP = 0.5e-3
V = 300 / 3.6


def run(m, steps):
    for _ in range(steps):
        o = m.outputs()
        m.advance(STEP, V, [120.0], [40.0 if o["contact[1].z2"] < 1.0 else 0.0])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    t = time.perf_counter()
    base = FERouteCatenary("en50318-3sections", x_start=100.0, speed=V)
    print(f"FE: assembly and factorisation of {len(base.sections)} sections: {time.perf_counter() - t:.2f} s")
    cases = [("FE, section A alone (1 stepped)", 100.0, ()), ("FE, overlap AB, both wires (2 stepped)", 630.0, (0,)),
             ("FE, section C, all touched (3 stepped)", 1400.0, (0, 1))]
    state0 = base.get_state()
    print(f"{'case':<44}{'ms/step':>9}{'budget':>9}{'cpu ms':>9}")
    for label, x, touched in cases:
        best = (float("inf"), float("inf"))
        for _ in range(args.repeats):
            base.set_state(state0)
            base.x_train = x
            for j in touched:
                base.sections[j].live = True
            run(base, 10)  # warm
            w, c = time.perf_counter(), time.process_time()
            run(base, args.steps)
            best = min(best, ((time.perf_counter() - w) / args.steps, (time.process_time() - c) / args.steps))
        print(f"{label:<44}{best[0] * 1e3:>9.3f}{best[0] / STEP:>9.2f}{best[1] * 1e3:>9.3f}")
    for label, x in (("window, section A alone (1 window)", 100.0), ("window, overlap AB (2 windows)", 630.0)):
        best = (float("inf"), float("inf"))
        for _ in range(args.repeats):
            win = FERouteWindowCatenary("en50318-3sections", x_start=x, speed=V)
            run(win, 10)  # warm
            w, c = time.perf_counter(), time.process_time()
            run(win, args.steps)
            best = min(best, ((time.perf_counter() - w) / args.steps, (time.process_time() - c) / args.steps))
        print(f"{label:<44}{best[0] * 1e3:>9.3f}{best[0] / STEP:>9.2f}{best[1] * 1e3:>9.3f}")
    stitched = R.load("en50318-stitched")
    plain = R.Route(name="unstitched", sections=tuple(
        R.Section(name=s.name, line=s.line, position=s.position, spans=s.spans, height_offset=s.height_offset,
                  encumbrance=s.encumbrance) for s in stitched.sections))
    for label, route in (("FE, one section unstitched", plain), ("FE, the same section stitched", stitched)):
        best = (float("inf"), float("inf"))
        m = FERouteCatenary(route, x_start=290.0, speed=V)
        state0 = m.get_state()
        for _ in range(args.repeats):
            m.set_state(state0)
            run(m, 10)  # warm
            w, c = time.perf_counter(), time.process_time()
            run(m, args.steps)
            best = min(best, ((time.perf_counter() - w) / args.steps, (time.process_time() - c) / args.steps))
        print(f"{label:<44}{best[0] * 1e3:>9.3f}{best[0] / STEP:>9.2f}{best[1] * 1e3:>9.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
