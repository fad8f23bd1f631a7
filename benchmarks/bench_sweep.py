"""Time per step of the modal catenary over the configurations of `catenary-hil paper --sweep`, as a
fraction of the 0.5 ms real-time budget, and the largest one that steps at 0.5 ms.

The numba kernel alone (fmus.catenary_modal.model.ModalCatenary.advance_steps, best of 3 runs of
2000 steps, one contact point at 300 km/h under 150 N, shifts included), and the shift step alone
(best of 5 from a saved state: its projection is O(N^2), so it is the step that decides whether a
configuration holds the 0.5 ms deadline); configurations beyond the semi-implicit step's stability
bound at 0.5 ms are listed as refused. The pythonfmu FMU's
doStep inside the coupled run is in out/paper/sweep/sweep.md (it adds the Python layer, about
50-150 us a step here); the native C FMU's is in benchmarks/bench_native.py.

Run: python benchmarks/bench_sweep.py
"""

from __future__ import annotations

import sys

from orchestrator.study.paper_sweep import BUDGET_US, default_configs, kernel_step_us


def main() -> int:
    rows = []
    print(f"{'series':<10}{'config':<16}{'Nc+Nm':>7}{'kernel us':>11}{'/ 0.5 ms':>10}{'shift us':>10}{'/ 0.5 ms':>10}"
          f"{'bound ms':>10}")
    seen = set()
    for c in default_configs():
        if c.label in seen:
            continue
        seen.add(c.label)
        r = kernel_step_us(c)
        if r["stable"]:
            rows.append((c, r))
            sh = r["shift_us"] or float("nan")
            print(f"{c.series:<10}{c.label:<16}{c.nc + c.nm:>7}{r['kernel_us']:>11.1f}{r['kernel_us'] / BUDGET_US:>10.3f}"
                  f"{sh:>10.1f}{sh / BUDGET_US:>10.3f}{r['step_bound_ms']:>10.3f}")
        else:
            print(f"{c.series:<10}{c.label:<16}{c.nc + c.nm:>7}{'—':>11}{'—':>10}   refused: {r['reason'][:70]}")
    fits = [(c, r) for c, r in rows if max(r["kernel_us"], r["shift_us"] or 0.0) <= BUDGET_US]
    if fits:
        c, r = max(fits, key=lambda cr: cr[0].nc + cr[0].nm)
        print(f"largest configuration whose every step (shift included) fits 0.5 ms: {c.label} (Nc + Nm = "
              f"{c.nc + c.nm}), kernel {r['kernel_us']:.1f} us, shift step {r['shift_us']:.1f} us = "
              f"{r['shift_us'] / BUDGET_US:.2f} of the budget; stability bound {r['step_bound_ms']:.3f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
