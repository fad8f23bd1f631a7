"""A full disk or a file-size limit at any moment of a run: run.json always ends with the run's
final status (never a stale `running`), the rows written before are kept and read back, and no
temporary file is left; a run whose end could not be recorded is refused before it starts.
Each run in a process of its own (the limit and the mount are the process's or the test's)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from orchestrator.analysis import results
from test_orchestrator_doubles import long_scenario

sys.path.insert(0, str(Path(__file__).parent))


def _scenario(tmp_path) -> Path:
    return long_scenario(tmp_path)  # 120,000 steps: megabytes of record, far more than the space given


def _left(out: Path) -> set[str]:
    return {p.name for p in out.iterdir()} if out.exists() else set()


@pytest.fixture
def small_tmpfs(tmp_path):
    mnt = tmp_path / "tmpfs"
    mnt.mkdir()
    res = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=512k", "tmpfs", str(mnt)], capture_output=True, text=True)
    if res.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {res.stderr.strip()}")
    yield mnt
    subprocess.run(["umount", str(mnt)], check=False)


def test_a_full_tmpfs_ends_with_the_final_status_in_run_json(tmp_path, small_tmpfs):
    out = small_tmpfs / "out"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.run([sys.executable, "-m", "orchestrator.cli", "run", str(_scenario(tmp_path)), "--out", str(out),
                           "--no-plots"], capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert "run error: cannot write the results" in proc.stderr and "ENOSPC" in proc.stderr, proc.stderr
    meta = results.read_meta(out)  # before: status running, rows 0, and an empty run.json.tmp beside it
    assert meta["status"] == "error" and "ENOSPC" in meta["reason"], meta
    assert meta["reason"].count("ENOSPC") == 1  # said once
    d = results.read(out)
    assert 0 < len(d) == meta["rows"] == meta["stopped_at"]["step"] // 500 * 500
    assert results.RESERVE not in _left(out) and results.META + ".tmp" not in _left(out), _left(out)


SCRIPT = """
import json, resource, sys
sys.path.insert(0, {tests!r})
from pathlib import Path
from orchestrator import scenario
from orchestrator.analysis import results
from orchestrator.cosim import master, session
sc = scenario.load({toml!r})
for fmu in (sc.catenary_fmu, sc.pantographs[0].fmu):  # unpacked before the limit
    session.PROCESS_UNZIP_CACHE.folder(fmu)
resource.setrlimit(resource.RLIMIT_FSIZE, ({limit}, {limit}))
try:
    rep = master.run(sc, {{}}, out=Path({out!r}), progress=False)
    print(json.dumps(["ran", rep.status, rep.steps]))
except results.WriteError as e:
    print(json.dumps(["refused", str(e), 0]))
"""


@pytest.mark.parametrize("limit", [2_000, 4_096, 6_000, 100_000])
def test_a_file_size_limit_never_leaves_a_running_run_json(tmp_path, limit):
    """Below the final run.json's size the run is refused before it starts (its end could not be
    recorded); above it, the run ends with status error and run.json says so."""
    out = tmp_path / "out"
    script = SCRIPT.format(tests=str(Path(__file__).parent), toml=str(_scenario(tmp_path)), limit=limit, out=str(out))
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    what, text, steps = json.loads(proc.stdout.strip().splitlines()[-1])
    if what == "refused":
        assert "EFBIG" in text and not (out / results.META).exists(), (text, _left(out))
        assert _left(out) <= {results.LOCK}, _left(out)
    else:
        meta = results.read_meta(out)
        assert what == "ran" and text == "error" and meta["status"] == "error" and "EFBIG" in meta["reason"], meta
        assert len(results.read(out)) == meta["rows"] > 0
    assert results.RESERVE not in _left(out) and results.META + ".tmp" not in _left(out), _left(out)
