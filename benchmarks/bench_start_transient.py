"""The start transient of a coupled run: from rest (the uplift switched on at t = 0 on the wire at
its static design) and from the static equilibrium of the pantograph pressed on the line
([run] start = "equilibrium").

For each shipped scenario given (default: `default` and `en50318-300`) both starts are run and
compared: the contact force at t = 0, its largest deviation from the analysis section's mean over
each of the first spans after the start, and the statistics of the analysis section (stats.json).

    python benchmarks/bench_start_transient.py [SCENARIO ...] [--spans N]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

from orchestrator import scenario
from orchestrator.analysis import results
from orchestrator.run import run_scenario
from orchestrator.analysis.stats import lowpass, sampling_frequency


def measure(sc, spans: int) -> dict:
    """F(0), and per span after the start: the largest deviation of the 20 Hz low-passed force from the
    analysis section's mean, and the r.m.s. difference of the raw force from that of the last whole
    span of the run at the same place in the span (the line is periodic: what differs is transient)."""
    with tempfile.TemporaryDirectory(prefix="cathil-start-") as d:
        res = run_scenario(sc, Path(d), plots=False, progress=False)
        if not res.report.ok:
            raise SystemExit(f"error: {sc.name} start {sc.start}: {res.report.reason}")
        data = results.read(d)
        stats = json.loads((Path(d) / "stats.json").read_text())
    x, t = data["x_train"], data["time"]
    force = sum(data[c] for c in data.dtype.names if c.startswith("pantograph1.strip[") and c.endswith("].force"))
    low = lowpass(force, sampling_frequency(t))
    a, b = sc.analysis()
    mean = float(force[(x >= a) & (x <= b)].mean())
    L = sc.line_obj().span_length
    n_span = round(L / (sc.speed * sc.step_s))  # samples per span
    last = int((x[-1] - sc.x_start_m) // L) - 1  # last whole span after the start
    ref = force[last * n_span:(last + 1) * n_span]
    dev, per = [], []
    for i in range(spans):
        seg = slice(i * n_span, (i + 1) * n_span)
        dev.append(float(np.abs(low[seg] - mean).max()))
        per.append(float(np.sqrt(np.mean((force[seg] - ref) ** 2))))
    return {"force_t0": float(force[0]), "mean_analysis": mean, "lowpass_max_dev_per_span": dev,
            "rms_diff_to_last_span": per, "last_span": last,
            "stats": stats["pantograph1"] if "pantograph1" in stats else stats}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenarios", nargs="*", default=["default", "en50318-300"])
    ap.add_argument("--spans", type=int, default=4, help="spans after the start to measure the deviation over")
    args = ap.parse_args(argv)
    out = {}
    for name in args.scenarios:
        base = scenario.load(name)
        for start in ("rest", "equilibrium"):
            sc = scenario.load(name)
            sc.start = start
            r = measure(sc, args.spans)
            out[f"{name}/{start}"] = r
            print(f"{name:14s} {start:12s} F(0) = {r['force_t0']:8.2f} N, analysis mean {r['mean_analysis']:8.2f} N\n"
                  f"  max |F_20Hz - mean| per span: {', '.join(f'{v:7.2f}' for v in r['lowpass_max_dev_per_span'])} N\n"
                  f"  r.m.s. of F - F(last span {r['last_span'] + 1}) per span: "
                  f"{', '.join(f'{v:7.2f}' for v in r['rms_diff_to_last_span'])} N", flush=True)
        rest, eq = out[f"{name}/rest"], out[f"{name}/equilibrium"]
        ratio = [e / r for e, r in zip(eq["rms_diff_to_last_span"], rest["rms_diff_to_last_span"])]
        print(f"{name:14s} equilibrium / rest, r.m.s. difference to the last span, per span: "
              f"{', '.join(f'{v:.3f}' for v in ratio)}; analysis section x = {base.analysis()} m")
        keys = ("mean_N", "std_N", "stat_max_N", "stat_min_N", "max_N", "min_N", "loss_of_contact_pct")
        for k in keys:
            print(f"  {k:20s} rest {rest['stats'][k]:10.4f}  equilibrium {eq['stats'][k]:10.4f}  "
                  f"difference {eq['stats'][k] - rest['stats'][k]:+.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
