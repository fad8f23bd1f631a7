"""The reference runs of tests/fixtures/reference_runs.json: today's default run and a short FE run,
and what a run is compared by.

A run is reproduced on another machine only up to its last bits: numba compiles for the host CPU
(the FE kernels and the FE static solve use plain double arithmetic, which gave the same bits for a
fresh and a cached compile, NUMBA_CPU_NAME=generic and three OpenBLAS core types on one machine),
and BLAS/LAPACK pick their kernels by CPU in the modal assembly and the eigensolvers. Every such difference is a round-off perturbation, so the reference carries, with the
record, the spread of the same run perturbed at round-off level (orchestrator.run.perturbed:
SPREAD_REPEATS repeats, 1 to 4 ulps in the start position and the speed): the tolerance of each
column and statistic is the largest deviation of a repeat from the nominal run, measured when the
reference was recorded. A statistic's tolerance is also at least what the column's tolerance can
move it by: a filtered value moves by at most the l1 norm of the filter's impulse response times
the change of its input (the mean +- 3 sigma values by four times that). The record is kept in the
clear every EVERY-th row."""

import hashlib

import numpy as np

from orchestrator import scenario
from orchestrator.analysis import stats as stats_mod

SAMPLES = (0, 1, 1000, 5000, -1)
EVERY = 40  # rows of the record kept in the clear (and the last one)
SPREAD_REPEATS = 4  # perturbed repeats behind the tolerances


def scenarios() -> dict:
    fe = scenario.load("default").with_changes(catenary="fe")
    fe.catenary_preset = None  # the FE catenary has no modal preset
    fe.name = "default-fe-short"
    fe.x_end_m, fe.analysis_from_m, fe.analysis_to_m = 114.0 + 20.0, 114.0, 134.0
    return {"default": scenario.load("default"), "fe_short": fe}


def rows(n: int) -> np.ndarray:
    """The rows of an n-row record kept in the clear."""
    return np.unique(np.r_[np.arange(0, n, EVERY), n - 1])


def column_sha256(values: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(values, dtype="<f8").tobytes()).hexdigest()


def stat_items(st: dict) -> dict:
    """{'pantograph1.mean_N': value, ..., 'uplift_at_support_max_mm': value} of a stats.json."""
    out = {}
    for k, v in st.items():
        if isinstance(v, dict) and "mean_N" in v:
            out.update({f"{k}.{s}": float(x) for s, x in v.items()})
        elif k == "uplift_at_support_max_mm":
            out[k] = float(v)
    return out


def filter_gain(fs: float, n: int = 8192) -> float:
    """The largest l1 norm of the impulse response of the statistics' zero-phase filters (the 20 Hz
    low-pass and the band-passes) at sampling frequency fs."""
    x = np.zeros(n)
    x[n // 2] = 1.0
    responses = [stats_mod.lowpass(x, fs)] + [stats_mod.bandpass(x, fs, lo, hi) for lo, hi in stats_mod.BANDS_HZ.values()]
    return float(max(np.sum(np.abs(h)) for h in responses))


def stat_floor(key: str, tol_col: dict, fs: float) -> float:
    """What the record's tolerance can move statistic `key` by (see the module docstring)."""
    if key == "uplift_at_support_max_mm":
        return 1e3 * tol_col["catenary.uplift_support"]
    if key.endswith("loss_of_contact_pct"):
        return 0.0
    force = max(v for c, v in tol_col.items() if c.endswith("].force"))
    return (4.0 if "stat_m" in key else 1.0) * filter_gain(fs) * force


def digest(data, columns, meta, stats_json, repeats: list) -> dict:
    """The reference of one run: its record every EVERY-th row, its statistics, and the tolerance
    of each (the largest deviation of a perturbed repeat, `repeats`: [(data, stats_json)])."""
    n = len(data)
    keep = rows(n)
    st = stat_items(stats_json)
    tol_col = {c: max(float(np.max(np.abs(np.asarray(d[c][:n], float) - np.asarray(data[c][:len(d)], float))))
                      for d, _ in repeats) for c in columns}
    fs = float(stats_json["analysis"]["fs_Hz"])
    tol_stat = {k: max(max(abs(stat_items(s)[k] - v) for _, s in repeats), stat_floor(k, tol_col, fs))
                for k, v in st.items()}
    return {"rows": n, "columns": list(columns), "units": [c["unit"] for c in meta["columns"]],
            "every": EVERY, "values": {c: [float(x) for x in np.asarray(data[c])[keep]] for c in columns},
            "stats": st, "spread_repeats": len(repeats),
            "tolerance": {"columns": tol_col, "stats": tol_stat}}
