"""Nightly-size FMI fuzz: at least 300 random call sequences per FMU and per kind, with crashes and
hangs counted (tests/fmi_fuzz_driver.py; tests/test_fmi_fuzz.py runs a CI-size subset).

    python benchmarks/fuzz_nightly.py [--sequences 300] [--calls 60] [--seed 2026] [--batch 25]
                                      [--out build/fuzz-nightly] [--only NAME ...]

Targets: every pythonfmu FMU (FMI 2.0 sequences and instantiate's arguments) and every native model
of the registry as FMI 2.0, FMI 3.0 and embedded builds (sequences and instantiate's arguments). The
sequences run in batches of --batch, each sequence on a fresh instance, each batch in its own
process; a batch that crashes or hangs is counted against the sequence it ended in and the rest
of the batch runs on in a new process. Prints one line per target
and writes `fuzz.json` with every problem and the command that reproduces it; the exit status
is 1 if any sequence crashed or hung.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
DRIVER = ROOT / "tests" / "fmi_fuzz_driver.py"
TIMEOUT = 90.0  # s per sequence: a hang, not a slow machine

from fmus import build, registry  # noqa: E402

# target: (registry name, build options, driver flags): every native model of the registry, its
# default build, its FMI 3.0 build and its embedded build
NATIVE_BUILDS = {}
for _m in registry.MODELS:
    if _m.is_native:
        NATIVE_BUILDS[_m.fmu] = (_m.fmu, {}, [])
        NATIVE_BUILDS[f"{_m.fmu} fmi3"] = (_m.fmu, {"fmi_version": 3, "platforms": ["linux64"]}, ["--fmi3"])
        NATIVE_BUILDS[f"{_m.fmu} embedded"] = (_m.fmu, {"embedded": True, "platforms": ["linux64"]}, [])


def run_batch(folder: str, first: int, count: int, calls: int, flags: list[str]) -> list[dict]:
    """`count` sequences from seed `first`; a crash or hang ends the batch's process and is a
    problem of the sequence it ended in; the batch goes on from the next seed."""
    results: list[dict] = []
    seed, end = first, first + count
    while seed < end:
        n = end - seed
        cmd = [sys.executable, str(DRIVER), folder, str(seed), str(calls), *flags, "--count", str(n)]
        try:
            res = subprocess.run(cmd, capture_output=True, text=True, timeout=TIMEOUT * n)
            out, code, err = res.stdout, res.returncode, res.stderr
        except subprocess.TimeoutExpired as e:
            out = e.stdout.decode() if isinstance(e.stdout, bytes) else (e.stdout or "")
            code, err = None, ""
        done = [json.loads(line) for line in out.splitlines() if line.startswith("{")]
        for r in done:
            if r.get("dead"):
                r["problem"] = f"instance reported dead: {r['dead'][0]}"
        results += done
        seed = (done[-1]["seed"] + 1) if done else seed
        if seed < end:  # the process ended early: a crash or a hang in sequence `seed`
            kind = "hang" if code is None else "crash"
            results.append({"seed": seed, "kind": kind, "problem": f"{kind} (exit {code}) in sequence {seed}",
                            "stderr": err[-1500:], "command": " ".join([*map(str, cmd[:3]), str(seed), str(calls), *flags])})
            seed += 1
    return results


def fuzz_target(name: str, folder: str, flags: list[str], n: int, calls: int, seed: int, batch: int) -> dict:
    t = time.perf_counter()
    batches = [(s, min(batch, seed + n - s)) for s in range(seed, seed + n, batch)]
    with ThreadPoolExecutor(max_workers=2) as pool:
        parts = list(pool.map(lambda b: run_batch(folder, b[0], b[1], calls, flags), batches))
    results = [r for p in parts for r in p]
    problems = [r for r in results if "problem" in r]
    return {"target": name, "flags": flags, "sequences": len(results),
            "crashes": sum(r.get("kind") == "crash" for r in problems),
            "hangs": sum(r.get("kind") == "hang" for r in problems),
            "other problems": sum("kind" not in r for r in problems),
            "instantiated": sum(bool(r.get("instantiated")) for r in results),
            "calls": sum(r.get("calls", 0) for r in results), "seconds": round(time.perf_counter() - t, 1),
            "problems": problems[:20]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sequences", type=int, default=300)
    ap.add_argument("--calls", type=int, default=60)
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--batch", type=int, default=25)
    ap.add_argument("--out", default="build/fuzz-nightly")
    ap.add_argument("--only", nargs="*", help="targets whose name starts with one of these")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    targets = []  # (name, folder, flags, batch)
    from fmpy import extract

    for name, entry in build.REGISTRY.items():
        if isinstance(entry, build.PythonFmu) and entry.missing() is None:
            folder = extract(str(build.ensure([name], out / "fmus")[name]), str(out / "unzipped" / name))
            targets += [(name, folder, [], args.batch), (f"{name} instantiate", folder, ["--instantiate"], args.batch)]
    for name, (reg, opts, flags) in NATIVE_BUILDS.items():
        if build.REGISTRY[reg].missing() is None:
            fmu = build.ensure([reg], out / "fmus", opts)[reg]
            folder = extract(str(fmu), str(out / "unzipped" / name.replace(" ", "-")))
            targets += [(name, folder, flags, args.batch), (f"{name} instantiate", folder, flags + ["--instantiate"],
                                                              args.batch)]
    if args.only:
        targets = [t for t in targets if any(t[0].startswith(o) for o in args.only)]
    report = []
    for name, folder, flags, batch in targets:
        r = fuzz_target(name, folder, flags, args.sequences, args.calls, args.seed, batch)
        report.append(r)
        print(f"{name:45s} {r['sequences']:5d} sequences {r['calls']:7d} calls  crashes {r['crashes']}  hangs "
              f"{r['hangs']}  other {r['other problems']}  ({r['seconds']:.0f} s)", flush=True)
    (out / "fuzz.json").write_text(json.dumps(report, indent=1))
    bad = sum(r["crashes"] + r["hangs"] + r["other problems"] for r in report)
    print(f"{len(report)} targets, {sum(r['sequences'] for r in report)} sequences: "
          f"{sum(r['crashes'] for r in report)} crashes, {sum(r['hangs'] for r in report)} hangs, "
          f"{bad - sum(r['crashes'] + r['hangs'] for r in report)} other problems; details in {out / 'fuzz.json'}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
