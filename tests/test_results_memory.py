"""Post-processing memory of a 1,000-span run stays within twice its stepping memory.

Scaled so the test takes seconds, and why it still shows the property: stepping memory does not
depend on the run's length (the record streams to disk in batches; the test checks the resident
memory does not grow between two points of a run), so it is measured on a short run of the
default system (modal catenary, 3-mass pantograph, the FMUs through fmpy). Post-processing memory
grows with the record, so it is measured on a record of the full 1,000-span length (57 km at
300 km/h: 1,368,000 samples of the default run's 18 columns, 197 MB), written by the same writer
with span-passing and dropper-passing content, in the same process after the stepping, as
`catenary-hil run` does. Peak resident memory from getrusage in a subprocess of its own."""

import json
import subprocess
import sys

import pytest

SCRIPT = r"""
import json, resource, sys, tempfile
from pathlib import Path
import numpy as np
from orchestrator import scenario
from orchestrator.analysis import results, stats
from orchestrator.cosim import master
from orchestrator.run import ensure_fmus

def peak_mb():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024

def rss_mb():
    return int(open("/proc/self/statm").read().split()[1]) * resource.getpagesize() / 2**20

out = Path(sys.argv[1])
sc = scenario.load("default")
sc.x_end_m, sc.analysis_from_m, sc.analysis_to_m = 114.0 + 2 * 57.0, 171.0, 228.0
rss = {}
rep = master.run(sc, ensure_fmus(sc), out=out / "short", progress=False,
                 inject=lambda step, _: rss.__setitem__(step, rss_mb()) if step in (500, 2700) else None)
assert rep.ok, rep.reason
stepping = peak_mb()

meta = results.read_meta(out / "short")
columns, units = [c["name"] for c in meta["columns"]], [c["unit"] for c in meta["columns"]]
n, h, v = 1_368_000, 0.5e-3, 300 / 3.6
meta["scenario"]["analysis"] = {"x_from_m": 228.0, "x_to_m": 114.0 + v * h * (n - 1)}
for key in ("columns", "status", "rows", "started"):
    meta.pop(key)
writer = results.ResultsWriter(results.Claim(out / "long"), columns, units, meta, flush_every=50_000,
                               export_csv=False)
for i0 in range(0, n, 50_000):
    t = np.arange(i0, min(i0 + 50_000, n)) * h
    x = 114.0 + v * t
    cols = np.zeros((len(columns), t.size))
    for j, c in enumerate(columns):
        if c in ("time",):
            cols[j] = t
        elif c == "x_train" or c.endswith(".x"):
            cols[j] = x
        elif c.endswith("force"):
            cols[j] = 157.0 + 34.0 * np.sin(2 * np.pi * x / 57.0) + 10.0 * np.sin(2 * np.pi * x / 6.3)
        elif c.endswith(".z") or c.endswith("uplift_support"):
            cols[j] = 0.05 + 0.01 * np.sin(2 * np.pi * x / 57.0)
    writer.append_columns(cols)
writer.finish("completed")
st, sp = stats.of_folder(out / "long")
print(json.dumps({"stepping_mb": stepping, "post_mb": peak_mb(), "rss_mb": rss,
                  "rows": results.read_meta(out / "long")["rows"], "stats": st["pantograph1"]}))
"""


def test_post_processing_of_a_1000_span_record_within_twice_the_stepping_memory(tmp_path):
    proc = subprocess.run([sys.executable, "-c", SCRIPT, str(tmp_path)], capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr
    r = json.loads(proc.stdout.strip().splitlines()[-1])
    assert r["rows"] == 1_368_000
    steps = r["rss_mb"]
    assert abs(steps["2700"] - steps["500"]) < 5.0, steps  # stepping memory is flat along the run
    assert r["post_mb"] <= 2.0 * r["stepping_mb"], r
    # the statistics are those of the record: mean 157 N, the 57 m span term (34 N amplitude,
    # 1.46 Hz) in 0-2 Hz, the 6.3 m dropper term (10 N, 13.2 Hz) in 7-18 Hz
    assert r["stats"]["mean_N"] == pytest.approx(157.0, abs=0.05)
    assert r["stats"]["rms_0_2_N"] == pytest.approx(34.0 / 2**0.5, rel=0.01)
    assert r["stats"]["rms_7_18_N"] == pytest.approx(10.0 / 2**0.5, rel=0.02)
