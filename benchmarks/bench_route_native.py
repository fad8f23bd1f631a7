"""The C route window (fmus/catenary_fe_window/native/src/fewin_route.c) per 0.5 ms step over a route:
a plain step (one section's window), a step in an overlap (two windows), a shifting step, the step at
which a section enters and the one at which a section leaves, as fractions of the 0.5 ms budget.

The goal is an entry step that costs no more than a shift step (entry / shift <= 1, medians). An
entering window is at rest and carries no force until the strip reaches its wire, and then it only
moves its clock (fewin_route.h: `rest`), so an entry step is a plain step plus the entry itself; the
ratio of what each adds to a plain step, (entry - plain) / (shift - plain), is printed beside it.

The C core is called through its ctypes binding (binding.NativeRouteWindow), one contact-output call
and one advance per step as the FMU's doStep does, at 300 km/h with 150 N on wire 1 and 40 N on wire 2
where it is within 50 mm; each step timed with perf_counter_ns (the ctypes calls' own cost, about
2 us, is in every figure). The route is the reference route (en50318-3sections) or, with --sections N,
N sections of its pattern (A's, B's and C's height offsets: first, middle, last) 540 m apart. With
--stitched: the stitched section en50318-stitched (5 dofs per node, half-bandwidth 6) and the same
section without its stitch wires, and the ratio of their median steps.

    python benchmarks/bench_route_native.py
    python benchmarks/bench_route_native.py --sections 12 --json out.json
    python benchmarks/bench_route_native.py --stitched
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time

import numpy as np

from fmus.catenary_fe_window.native import build
from fmus.catenary_fe_window.native.binding import NativeRouteWindow, compile_library, load_library
from fmus.catenary_fe_window.parameters import WindowParameters
from fmus.catenary_fe_window.route_model import FERouteWindowCatenary
from fmus.common import route as R
from fmus.common.ports import MAX_WIRE_HEIGHT

STEP = 0.5e-3
V = 300 / 3.6


def pattern_route(n: int) -> R.Route:
    """n sections with the reference route's pattern: the first as A, the last as C, the others as B."""
    ref = R.load("en50318-3sections")
    a, b, c = ref.sections
    step = b.position - a.position
    secs = [a] + [b] * (n - 2) + [c]
    secs = [R.Section(**{**s.__dict__, "name": f"S{i}", "position": a.position + i * step}) for i, s in enumerate(secs)]
    return R.Route(**{**ref.__dict__, "name": f"pattern-{n}", "sections": tuple(secs)})


def measure(route, window: WindowParameters, x0: float, x1: float):
    py = FERouteWindowCatenary(route, window=window, x_start=x0, speed=V)
    t = time.perf_counter()
    systems, index = build.route_windows(route, py.params, py.window)
    t_build = time.perf_counter() - t
    lib = load_library(compile_library(tempfile.mkdtemp()))
    c = NativeRouteWindow(route, py.params, py.window, systems, index, lib, x_start=x0, speed=V,
                          no_wire=MAX_WIRE_HEIGHT)
    kinds = {"plain": [], "overlap": [], "shift": [], "entry": [], "leave": []}
    c.contact_wires()  # the first section enters at the start, not in a step
    f1, f2 = [150.0], [0.0]
    n = int((x1 - x0) / V / STEP)
    for _ in range(n):
        entries, before = c.r.entries, len(c.open_sections())
        shifts = sum(c.r.slot[i].shifts for i in range(4) if c.r.slot_sec[i] >= 0)
        t0 = time.perf_counter_ns()
        z, _, z2, _, _ = c.contact_wires()
        f2[0] = 40.0 if z2[0] - z[0] < 0.05 else 0.0
        c.advance(STEP, V, f1, f2)
        dt = (time.perf_counter_ns() - t0) * 1e-6
        open_ = c.open_sections()
        shifted = sum(c.r.slot[i].shifts for i in range(4) if c.r.slot_sec[i] >= 0) > shifts
        kind = ("entry" if c.r.entries > entries else "shift" if shifted else "leave" if len(open_) < before
                else "overlap" if len(open_) > 1 else "plain")
        kinds[kind].append(dt)
    return kinds, t_build, len(systems), int(systems[0].n)


def unstitched(route: R.Route) -> R.Route:
    """`route` with its sections' stitch wires taken off."""
    return R.Route(**{**route.__dict__, "name": f"{route.name}-unstitched",
                      "sections": tuple(R.Section(**{**s.__dict__, "stitch": None}) for s in route.sections)})


def report(route, window, x0, x1, kinds, t_build, n_win, n) -> dict:
    print(f"route {route.name}: {len(route.sections)} sections, {n_win} distinct section windows assembled in "
          f"{t_build:.2f} s; window {window.window_spans} spans ({window.spans_ahead} ahead), {n} dofs; "
          f"{x0:g}-{x1:g} m at 300 km/h")
    print(f"{'step':<9}{'count':>7}{'median ms':>11}{'p99 ms':>9}{'max ms':>9}{'median/0.5ms':>14}{'max/0.5ms':>11}")
    out = {}
    for k, v in kinds.items():
        if not v:
            continue
        v = np.asarray(v)
        row = {"count": int(v.size), "median_ms": float(np.median(v)), "p99_ms": float(np.percentile(v, 99)),
               "max_ms": float(v.max())}
        out[k] = row
        print(f"{k:<9}{v.size:>7}{row['median_ms']:>11.4f}{row['p99_ms']:>9.4f}{row['max_ms']:>9.4f}"
              f"{row['median_ms'] / 0.5:>14.3f}{row['max_ms'] / 0.5:>11.3f}")
    return out


def ratios_of(out: dict) -> dict:
    """Entry against shift (and each over the 0.5 ms budget) from report's medians, printed; {} without them."""
    ratios = {}
    if all(k in out for k in ("plain", "shift", "entry")):
        med = {k: out[k]["median_ms"] for k in out}
        ratios = {"entry_over_shift": med["entry"] / med["shift"],
                  "entry_added_over_shift_added": (med["entry"] - med["plain"]) / (med["shift"] - med["plain"]),
                  "entry_over_budget": med["entry"] / 0.5, "shift_over_budget": med["shift"] / 0.5}
        print(f"entry / shift {ratios['entry_over_shift']:.2f} (goal <= 1); what each adds to a plain step: "
              f"({med['entry']:.4f} - {med['plain']:.4f}) / ({med['shift']:.4f} - {med['plain']:.4f}) = "
              f"{ratios['entry_added_over_shift_added']:.2f}; over the 0.5 ms budget: entry "
              f"{ratios['entry_over_budget']:.3f}, shift {ratios['shift_over_budget']:.3f}")
    return ratios


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sections", type=int, default=0, help="a route of N sections of the reference pattern")
    ap.add_argument("--window-spans", type=int, default=WindowParameters.window_spans)
    ap.add_argument("--spans-ahead", type=int, default=WindowParameters.spans_ahead)
    ap.add_argument("--json", help="write the figures here")
    ap.add_argument("--stitched", action="store_true", help="the stitched section against the same unstitched")
    a = ap.parse_args(argv)
    window = WindowParameters(window_spans=a.window_spans, spans_ahead=a.spans_ahead)
    if a.stitched:
        medians = []
        for route in (unstitched(R.load("en50318-stitched")), R.load("en50318-stitched")):
            x0, x1 = route.start + 60.0, route.end - 60.0
            out = report(route, window, x0, x1, *measure(route, window, x0, x1))
            medians.append(out["plain"]["median_ms"])
        print(f"stitched / unstitched median plain step: {medians[1] / medians[0]:.2f}")
        return 0
    route = pattern_route(a.sections) if a.sections else R.load("en50318-3sections")
    x0, x1 = route.start + 60.0, route.end - 60.0
    out = report(route, window, x0, x1, *measure(route, window, x0, x1))
    ratios = ratios_of(out)
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"route": route.name, "sections": len(route.sections), "steps": out, "ratios": ratios}, f,
                      indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
