"""Speed of the FE over a whole route (fmus/catenary_fe/route_model.py) and of the FE window over it
(fmus/catenary_fe_window/route_model.py, 7 spans, 3 ahead): time per 0.5 ms step.

The reference route en50318-3sections (3 sections of 11520 dofs at 0.25 m) with a 120 N force on
wire 1 and 40 N on wire 2 where there is one, at 300 km/h, one `outputs()` and one `advance` per
step (what the FMU's doStep does), best of several repeats (the machine is shared), in three
places: in section A alone before anything else was touched (1 section stepped), in overlap AB with
both wires loaded (2), and in section C after every section was touched (3: a section once touched
is stepped for the rest of the run; the window: the windows of the sections under the pantograph
only). Then a stitched section (en50318-stitched, half-bandwidth 6; the window's 5 dofs per node)
against the same section without its stitch wires, in the FE and the window (their ratio of CPU
time per step). Printed as ms per step, the fraction of the 0.5 ms budget and
the process CPU time per step (on a loaded machine the wall time includes waiting for a core).

Then the FE window on the long route en50318-48sections (48 sections, 3 distinct geometries): the
model's construction (every distinct section window assembled), and what a section entering the
window costs against a shift: the calls alone (a new window on a shared system, a window reused
by `reset`, a `shift`), each best of --repeats x 50, and whole steps over six stretches of 70 m
(four entries, shifts in sections' middles), each step timed and sorted as an entry step, a shift
step or a plain one with one or two windows (median and largest per kind).

    python benchmarks/bench_route_fe.py [--steps N] [--repeats R] [--long-only | --stitched-only]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from fmus.catenary_fe.route_model import FERouteCatenary
from fmus.common import route as R
from fmus.catenary_fe_window.model import FEWindowCatenary
from fmus.catenary_fe_window.route_model import FERouteWindowCatenary, reset

STEP = 0.5e-3
V = 300 / 3.6


def run(m, steps):
    for _ in range(steps):
        o = m.outputs()
        m.advance(STEP, V, [120.0], [40.0 if o["contact[1].z2"] < 1.0 else 0.0])


def best_call(f, repeats, n=50):
    """Best time of one call of f, over repeats x n calls."""
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        for _ in range(n):
            f()
        best = min(best, (time.perf_counter() - t) / n)
    return best


def long_route(repeats: int) -> None:
    t = time.perf_counter()
    m = FERouteWindowCatenary("en50318-48sections", x_start=1050.0, speed=V)
    n_geo = len({id(s) for s in m._systems.values()})
    print(f"\nwindow on en50318-48sections: construction with {n_geo} distinct section windows assembled "
          f"({len(m.route.sections)} sections): {time.perf_counter() - t:.2f} s")
    sysw = m._systems[1]
    w = FEWindowCatenary(sysw.line, m.params, m.window, x_start=0.0, speed=V, system=sysw)
    calls = [("a new window on the shared system (at init)", lambda: FEWindowCatenary(sysw.line, m.params, m.window, x_start=0.0,
                                                                          speed=V, system=sysw)),
             ("a window reused (reset to rest)", lambda: reset(w, 0.0, V)),
             ("a shift", lambda: (reset(w, 0.0, V), w.shift())),
             ("  of which the reset", lambda: reset(w, 0.0, V))]
    print(f"{'call':<44}{'ms':>9}{'budget':>9}")
    for label, f in calls:
        b = best_call(f, repeats)
        print(f"{label:<44}{b * 1e3:>9.3f}{b / STEP:>9.2f}")
    kinds = {"entry (2 windows stepped)": [], "shift": [], "plain, 1 window": [], "plain, 2 windows (overlap)": []}
    # entries at 1080, 2160, 3240, 4320 m; shifts in the middle of a section
    for x0 in (1050.0, 1500.0, 2130.0, 3210.0, 3650.0, 4290.0):
        m.x_train = x0
        for j, win in m.windows.items():
            win.x_train = x0 - m.route.sections[j].start
        run(m, 20)  # the windows catch up (shift) after the jump
        while m.x_train < x0 + 70.0:
            before = {j: win.s0 for j, win in m.windows.items()}
            t = time.perf_counter()
            run(m, 1)
            dt = time.perf_counter() - t
            if any(j not in before for j in m.windows):
                kinds["entry (2 windows stepped)"].append(dt)
            elif any(m.windows[j].s0 != s0 for j, s0 in before.items() if j in m.windows):
                kinds["shift"].append(dt)
            else:
                kinds["plain, 1 window" if len(m.windows) == 1 else "plain, 2 windows (overlap)"].append(dt)
    kept = len(m.windows) + sum(len(v) for v in m._spare.values())
    print(f"{'step kind (6 stretches of 70 m)':<44}{'count':>6}{'median ms':>11}{'max ms':>9}{'budget':>9}")
    for label, ts in kinds.items():
        if ts:
            print(f"{label:<44}{len(ts):>6}{np.median(ts) * 1e3:>11.3f}{max(ts) * 1e3:>9.3f}"
                  f"{np.median(ts) / STEP:>9.2f}")
    print(f"windows kept after {len(m.entered)} entries: {kept} (open and waiting; built with the model)")


def stitched_section(steps: int, repeats: int) -> None:
    """The stitched section against the same section without its stitch wires, in the FE and the window."""
    stitched = R.load("en50318-stitched")
    plain = R.Route(name="unstitched", sections=tuple(
        R.Section(name=s.name, line=s.line, position=s.position, spans=s.spans, height_offset=s.height_offset,
                  encumbrance=s.encumbrance) for s in stitched.sections))
    ratio = {}
    for label, model, route in (("FE, one section unstitched", FERouteCatenary, plain),
                                ("FE, the same section stitched", FERouteCatenary, stitched),
                                ("window, one section unstitched", FERouteWindowCatenary, plain),
                                ("window, the same section stitched", FERouteWindowCatenary, stitched)):
        best = (float("inf"), float("inf"))
        m = model(route, x_start=290.0, speed=V)
        state0 = m.get_state()
        for _ in range(repeats):
            m.set_state(state0)
            run(m, 10)  # warm
            w, c = time.perf_counter(), time.process_time()
            run(m, steps)
            best = min(best, ((time.perf_counter() - w) / steps, (time.process_time() - c) / steps))
        ratio.setdefault(label.split(",")[0], []).append(best[1])
        print(f"{label:<44}{best[0] * 1e3:>9.3f}{best[0] / STEP:>9.2f}{best[1] * 1e3:>9.3f}")
    for kind, (a, b) in ratio.items():
        print(f"{kind}: stitched / unstitched step (cpu) {b / a:.2f}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--long-only", action="store_true", help="only the long route")
    ap.add_argument("--stitched-only", action="store_true", help="only the stitched section against the unstitched")
    args = ap.parse_args(argv)
    if args.stitched_only:
        print(f"{'case':<44}{'ms/step':>9}{'budget':>9}{'cpu ms':>9}")
        stitched_section(args.steps, args.repeats)
        return 0
    if args.long_only:
        long_route(args.repeats)
        return 0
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
    stitched_section(args.steps, args.repeats)
    long_route(args.repeats)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
