"""fmus/common/numba_cache.py: a kernels file loaded from a fresh unpacking compiles only once per user.

Each run is a fresh process, as an importer loading an FMU would be, with the kernels file copied
to a new folder with a new file time (what unpacking an FMU does). The check reads numba's own
cache statistics (hits and misses per dispatcher), not a timing.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

KERNELS = '''
import numpy as np
from numba import njit


@njit(cache=True)
def advance(x, v, k, h, n):
    for _ in range(n):
        v -= h * k * x
        x += h * v
    return x, v
'''

RUN = '''
import json, sys
sys.path.insert(0, {repo!r})
from fmus.common.numba_cache import load_kernels
k = load_kernels(sys.argv[1])
x, v = k.advance(1.0, 0.0, 4.0, 1e-3, 1000)
st = k.advance.stats
print(json.dumps({{"x": x, "module": k.__name__, "file": k.__file__,
                  "hits": sum(st.cache_hits.values()), "misses": sum(st.cache_misses.values())}}))
'''


def run(src: Path, cache: Path) -> dict:
    env = dict(os.environ, CATENARY_HIL_CACHE=str(cache))
    env.pop("NUMBA_CACHE_DIR", None)
    repo = str(Path(__file__).resolve().parents[1])
    res = subprocess.run([sys.executable, "-c", RUN.format(repo=repo), str(src)], env=env,
                         capture_output=True, text=True, cwd=src.parent)
    assert res.returncode == 0, res.stderr
    return json.loads(res.stdout.strip().splitlines()[-1])


def unpack(root: Path, name: str) -> Path:
    """A kernels.py in a new folder with a new mtime, as a fresh FMU unpacking leaves it."""
    d = root / name / "resources" / "pkg" / "model"
    d.mkdir(parents=True)
    (d / "kernels.py").write_text(KERNELS)
    return d / "kernels.py"


def test_second_fresh_process_loads_from_cache(tmp_path):
    cache = tmp_path / "cache"
    first = run(unpack(tmp_path, "unpack1"), cache)
    time.sleep(0.01)
    second = run(unpack(tmp_path, "unpack2"), cache)
    assert first["misses"] == 1 and first["hits"] == 0  # compiled once...
    assert second["misses"] == 0 and second["hits"] == 1  # ...and loaded, not compiled, afterwards
    assert first["x"] == second["x"]
    # both loaded the one per-user copy, under a content-derived unique module name
    assert first["file"] == second["file"] and Path(first["file"]).is_relative_to(cache)
    assert first["module"].startswith("cathil_kernels_kernels_")
    assert any(cache.rglob("*.nbi"))  # numba's index lives in the per-user cache, not in the unpacking
    assert not any((tmp_path / "unpack1").rglob("*.nbi"))


def test_changed_source_gets_its_own_module_and_compiles(tmp_path):
    cache = tmp_path / "cache"
    a = run(unpack(tmp_path, "a"), cache)
    src = unpack(tmp_path, "b")
    src.write_text(KERNELS.replace("v -= h * k * x", "v -= h * (k + 1.0) * x"))
    b = run(src, cache)
    assert b["module"] != a["module"] and b["misses"] == 1 and b["x"] != a["x"]


def test_missing_file_is_a_clear_error(tmp_path):
    from fmus.common.numba_cache import load_kernels

    try:
        load_kernels(tmp_path / "nope.py")
    except FileNotFoundError as e:
        assert "nope.py" in str(e)
    else:
        raise AssertionError("no error for a missing kernels file")


FMU_WITH_KERNELS = '''
from pathlib import Path
import numpy as np
from ..common.fmi import PortSlave
from ..common.numba_cache import load_kernels
from ..common.ports import Port


class Osc(PortSlave):
    PORTS = [Port("x", "output", "Real", "m", 1.0, "position"),
             Port("step", "parameter", "Real", "s", 1e-3, "internal step")]

    def setup(self):
        self.k = load_kernels(Path(__file__).with_name("kernels.py"))
        self.s = np.array([1.0, 0.0])

    def step(self, t, dt, n):
        self.s[0], self.s[1] = self.k.advance(self.s[0], self.s[1], 4.0, self.values["step"], n)
        self.values["x"] = self.s[0]
'''


def test_fmu_loading_cached_kernels_exits_cleanly(tmp_path):
    """Regression: an importer of an FMU running numba kernels from the cache exits cleanly. With
    pythonfmu's bare binary it aborted at exit in about half the runs ("corrupted double-linked
    list"): pythonfmu's library never unloads and its unload hook writes into state the exit
    handlers already freed; the guard layer (fmi2_guard.c, release_at_exit) releases it first."""
    from fmus.common.fmu_build import build_fmu

    d = tmp_path / "osc"
    d.mkdir()
    (d / "fmu.py").write_text(FMU_WITH_KERNELS)
    (d / "kernels.py").write_text(KERNELS)
    fmu = build_fmu(d, "Osc", tmp_path / "out")
    env = dict(os.environ, CATENARY_HIL_CACHE=str(tmp_path / "cache"))
    env.pop("NUMBA_CACHE_DIR", None)
    script = ("from fmpy import simulate_fmu; r = simulate_fmu(%r, stop_time=0.1, step_size=0.01, output_interval=0.01); "
              "print(float(r['x'][-1]))" % str(fmu))
    from concurrent.futures import ThreadPoolExecutor

    def importer(_=None) -> float:
        res = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, cwd=tmp_path)
        assert res.returncode == 0, f"importer exited with {res.returncode}: {res.stderr[-2000:]}"
        return float(res.stdout.strip().splitlines()[-1])

    xs = [importer()]  # the first run compiles and fills the cache, the other four load from it, two at a time
    with ThreadPoolExecutor(max_workers=2) as pool:
        xs += list(pool.map(importer, range(4)))
    assert len(set(xs)) == 1 and abs(xs[0] - np.cos(0.2)) < 1e-2  # x'' = -4 x: cos(2 t) at t = 0.1


def test_kernels_first_needed_after_the_fmus_first_folder_is_gone_still_load(fmu_cache, tmp_path):
    """An importer unpacks an FMU, runs it and removes the folder (fmpy's simulate_fmu); the one
    interpreter keeps the model's modules from that first folder. A later instance that needs kernels
    the first run never loaded (the FE statics of a line given as text, here) still gets them: a
    model's kernels file is copied to the per-user cache when its module is imported."""
    from fmus.build import ensure

    fmu = ensure(["catenary_modal"], fmu_cache)["catenary_modal"]
    script = f"""
import shutil, sys
from fmpy import extract, simulate_fmu
sys.path.insert(0, {str(Path(__file__).resolve().parents[1])!r})
from fmus.common.line import preset
first = extract({str(fmu)!r}, {str(tmp_path / "first")!r})
simulate_fmu(first, stop_time=0.001)  # the default line: no FE statics in this process yet
shutil.rmtree(first)
line = preset("en50318").with_overrides(n_spans=12, dropper_height_error_std=0.004, dropper_height_error_seed=11)
res = simulate_fmu({str(fmu)!r}, stop_time=0.001, output=["contact[1].z"],
                   start_values={{"line": line.to_toml(), "x_start": 5.5 * line.span_length, "speed": 0.0}})
print(float(res["contact[1].z"][0]))
"""
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    from fmus.catenary_modal.model import ModalCatenary
    from fmus.catenary_modal.parameters import ModalParameters
    from fmus.common.line import preset

    line = preset("en50318").with_overrides(n_spans=12, dropper_height_error_std=0.004, dropper_height_error_seed=11)
    model = ModalCatenary(ModalParameters.preset("3s-75-115", line=line, x_start=5.5 * line.span_length))
    assert float(proc.stdout.strip().splitlines()[-1]) == pytest.approx(float(model.outputs()["contact_z"][0]), abs=1e-12)
