"""What a section entering the numba FE window costs (fmus/catenary_fe_window/route_model.py), against
a shift, on en50318-3sections and en50318-48sections: time per 0.5 ms step, one run.

Each step is what the FMU's doStep does, one `advance` then one `outputs()`, at 300 km/h, 120 N on
wire 1 and 40 N on wire 2 where there is one (from the previous outputs), timed with perf_counter and
sorted by kind:
- entry: a section's window opens in the step (in its outputs: the second window of an overlap);
- after entry: the next step, the entering window's first advance;
- shift: a window moves one span forward (in sections' middles: one window);
- preparing: a piece of making the next section's window ready (route_model.Ready);
- plain, 1 window / plain, 2 windows: none of these (sections' middles / overlaps).
Stretches: 25 m before to 10 m after each entry, and 130-140 m in sections' middles (the model jumps
between stretches; the steps right after a jump are not counted). en50318-3sections: both entries
(B at 540 m, C at 1080 m) and B's middle, --repeats times from one saved state; en50318-48sections:
--entries sections (B's windows reused from section to section, the last one C's).

Printed per route: count, median and largest ms per kind, the median over the 0.5 ms budget, and the
ratio of each kind to the plain step of the windows it advances (entry, shift, preparing: one; after
entry: two), with its extra time as a fraction of the budget; an entry's whole extra is that of its
step and the next. On a shared machine the medians are the figures; the largest
values include waiting for a core.

    python benchmarks/bench_route_entry.py [--repeats R] [--entries N]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from fmus.catenary_fe_window.route_model import FERouteWindowCatenary

STEP = 0.5e-3
V = 300 / 3.6
KINDS = ("entry", "after entry", "shift", "preparing", "plain, 1 window", "plain, 2 windows")


def jump(m: FERouteWindowCatenary, x: float, settle: int = 40) -> None:
    """Move the train to x (the windows catch up by shifting in the next steps, not counted)."""
    m.x_train = x
    for j, w in m.windows.items():
        w.x_train = x - m.route.sections[j].start
    m.last = m.outputs()
    for _ in range(settle):
        step(m)


def step(m: FERouteWindowCatenary) -> None:
    """One doStep: advance with the forces of the last outputs, then the outputs."""
    m.advance(STEP, V, [120.0], [40.0 if m.last["contact[1].z2"] < 1.0 else 0.0])
    m.last = m.outputs()


def stretch(m: FERouteWindowCatenary, x_to: float, kinds: dict) -> None:
    """Step until the train reaches x_to, each step timed and sorted by kind."""
    entered = False
    while m.x_train < x_to:
        entries = len(m.entered)
        shifts = {j: w.shifts for j, w in m.windows.items()}
        prepared = getattr(m, "preparation_steps", 0)
        t = time.perf_counter()
        step(m)
        dt = time.perf_counter() - t
        if len(m.entered) > entries:
            kind = "entry"
        elif entered:
            kind = "after entry"
        elif any(j in m.windows and m.windows[j].shifts != s for j, s in shifts.items()):
            kind = "shift"
        elif getattr(m, "preparation_steps", 0) > prepared:
            kind = "preparing"
        else:
            kind = "plain, 1 window" if len(m.windows) == 1 else "plain, 2 windows"
        kinds[kind].append(dt)
        entered = kind == "entry"


def three_sections(repeats: int) -> dict:
    m = FERouteWindowCatenary("en50318-3sections", x_start=480.0, speed=V)
    m.last = m.outputs()
    for _ in range(20):
        step(m)
    saved = m.get_state()
    kinds = {k: [] for k in KINDS}
    for _ in range(repeats):
        m.set_state(saved)
        m.last = m.outputs()
        stretch(m, 550.0, kinds)  # B enters at 540 m
        jump(m, 830.0)
        stretch(m, 970.0, kinds)  # B's middle: its shifts at 840, 900, 960 m
        jump(m, 1055.0)
        stretch(m, 1090.0, kinds)  # C enters at 1080 m
    return kinds


def many_sections(entries: int) -> dict:
    m = FERouteWindowCatenary("en50318-48sections", x_start=1000.0, speed=V)
    m.last = m.outputs()
    n = len(m.route.sections)
    picks = sorted({int(round(k)) for k in np.linspace(1, n - 1, entries)})
    kinds = {k: [] for k in KINDS}
    for j in picks:
        start = m.route.sections[j].start
        jump(m, start - 25.0)
        stretch(m, start + 10.0, kinds)
        if j < n - 1:
            jump(m, start + 400.0)
            stretch(m, start + 530.0, kinds)  # the middle of section j: two shifts
    return kinds


def report(name: str, kinds: dict) -> None:
    med = {k: float(np.median(ts)) for k, ts in kinds.items() if ts}
    print(f"\n{name}")
    print(f"{'step kind':<20}{'count':>7}{'median ms':>11}{'max ms':>9}{'budget':>8}")
    for k, ts in kinds.items():
        if ts:
            print(f"{k:<20}{len(ts):>7}{med[k] * 1e3:>11.3f}{max(ts) * 1e3:>9.3f}{med[k] / STEP:>8.2f}")
    for k, plain in (("entry", "plain, 1 window"), ("after entry", "plain, 2 windows"), ("shift", "plain, 1 window"),
                     ("preparing", "plain, 1 window")):
        if k in med and plain in med:
            print(f"{k + ' / ' + plain:<36}{med[k] / med[plain]:>6.2f}   extra {(med[k] - med[plain]) / STEP:+.3f} "
                  "of the budget")
    if all(k in med for k in KINDS[:2] + KINDS[4:]):
        extra = med["entry"] + med["after entry"] - med["plain, 1 window"] - med["plain, 2 windows"]
        print(f"{'an entry in all (its step and the next)':<42}extra {extra / STEP:+.3f} of the budget")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=8, help="passes over en50318-3sections' two entries")
    ap.add_argument("--entries", type=int, default=16, help="entries on en50318-48sections")
    args = ap.parse_args(argv)
    report("en50318-3sections", three_sections(args.repeats))
    report("en50318-48sections", many_sections(args.entries))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
