"""Per-doStep overhead of a pythonfmu FMU called through fmpy, against the 0.5 ms real-time budget.

Trivial models (the step copies an input to an output), so what is measured is the FMI path:
fmpy's ctypes call -> pythonfmu's C++ wrapper -> the Python slave, for
  bare      a plain pythonfmu Fmi2Slave (stock pythonfmu binary),
  stock     our PortSlave base (fmus/common/fmi.py) on the stock pythonfmu binary,
  guarded   our PortSlave base behind the fmi2_guard layer (what `catenary-hil build` ships),
and the real pantograph_lumped FMU. Per communication step: doStep alone, and a coupling step
(set 1 or 4 Reals, doStep, get 1 or 4 Reals) as the master does. Last, the pantograph's kernel
called directly, compiled by numba and as plain Python (does numba pay for a 3-body chain?).

    python benchmarks/bench_fmu_overhead.py [--steps 20000]

Prints microseconds per step and the ratio to the 0.5 ms budget. Not a test.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import textwrap
import time
import zipfile
from pathlib import Path

BUDGET = 0.5e-3

BARE = '''
from pythonfmu import Fmi2Slave, Fmi2Causality, Real


class Bare(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.0
        self.y = 0.0
        self.register_variable(Real("u", causality=Fmi2Causality.input, start=0.0))
        self.register_variable(Real("y", causality=Fmi2Causality.output))

    def do_step(self, t, dt):
        self.y = self.u
        return True
'''

PORT = '''
from ..common.fmi import PortSlave
from ..common.ports import Port


class Copy(PortSlave):
    PORTS = [Port("u", "input", "Real", "", 0.0, "input"), Port("y", "output", "Real", "", 0.0, "output"),
             Port("step", "parameter", "Real", "s", 0.5e-3, "internal step")]

    def step(self, t, dt, n):
        self.values["y"] = self.values["u"]
'''


def stock_copy(fmu: Path, dest: Path) -> Path:
    """The same FMU with the guard layer removed (pythonfmu's binary in its place)."""
    with zipfile.ZipFile(fmu) as zin, zipfile.ZipFile(dest, "w") as zout:
        ident = next(n for n in zin.namelist() if n.startswith("binaries/linux64/") and "pythonfmu-export" not in n)
        for item in zin.infolist():
            if item.filename == ident:
                zout.writestr(item.filename, zin.read("binaries/linux64/pythonfmu-export.so"))
            elif "pythonfmu-export" not in item.filename:
                zout.writestr(item, zin.read(item.filename))
    return dest


def timed(path: Path, steps: int, inputs: list[str], outputs: list[str], set_get: bool) -> float:
    from orchestrator.cosim import steptime

    with steptime.open_fmu(path, name="bench", step=BUDGET) as fmu:
        io = ({n: 0.0 for n in inputs}, outputs) if set_get else (None, None)
        return min(fmu.block(steps, *io)[0] for _ in range(3))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20000)
    args = ap.parse_args(argv)
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from pythonfmu import FmuBuilder

    from fmus import build
    from fmus.common.fmu_build import build_fmu

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        (tmp / "bare").mkdir()
        (tmp / "bare" / "bare_slave.py").write_text(textwrap.dedent(BARE))
        bare = FmuBuilder.build_FMU(tmp / "bare" / "bare_slave.py", dest=tmp / "bare.fmu")
        (tmp / "copy").mkdir()
        (tmp / "copy" / "fmu.py").write_text(PORT)
        guarded = build_fmu(tmp / "copy", "Copy", tmp, fmu_name="copy")
        stock = stock_copy(guarded, tmp / "copy_stock.fmu")
        panto = build.ensure(["pantograph_lumped"], tmp)["pantograph_lumped"]
        strips = ["strip[1].z_wire", "strip[1].vz_wire", "strip[2].z_wire", "speed"]
        outs = ["strip[1].force", "strip[1].z", "strip[2].force", "z_head"]
        rows = [
            ("bare pythonfmu slave", bare, ["u"], ["y"]),
            ("PortSlave, stock binary", stock, ["u"], ["y"]),
            ("PortSlave, guarded (shipped)", guarded, ["u"], ["y"]),
            ("pantograph_lumped (4 in, 4 out)", panto, strips, outs),
        ]
        print(f"per communication step through fmpy, best of 3 x {args.steps} steps; budget 0.5 ms")
        print(f"{'FMU':34s} {'doStep us':>10s} {'ratio':>7s} {'set+doStep+get us':>18s} {'ratio':>7s}")
        for label, path, i, o in rows:
            a = timed(path, args.steps, i, o, set_get=False)
            b = timed(path, args.steps, i, o, set_get=True)
            print(f"{label:34s} {a * 1e6:10.1f} {a / BUDGET:7.3f} {b * 1e6:18.1f} {b / BUDGET:7.3f}")
    kernel_speed(args.steps)
    return 0


def kernel_speed(steps: int) -> None:
    import numpy as np

    from fmus.pantograph_lumped.model import LumpedPantograph, kernels
    from fmus.pantograph_lumped.parameters import preset

    m = LumpedPantograph(preset("3mass-hs"), [0.0], 83.3)
    k, p, zw = kernels(), m.params, np.zeros(1)
    print("pantograph kernel, one 0.5 ms step per call (3mass-hs)")
    res = {}
    for label, f in (("numba", k.advance), ("plain Python", k.advance.py_func)):
        best = float("inf")
        for _ in range(3):
            t0 = time.perf_counter()
            for _ in range(steps):
                f(m.x, m.v, m.minv, m.K, m.C, m.f_ref, m.f_ref, m.z_head0, p.contact_stiffness, zw, zw, p.step, 1,
                  m.force, m.contact, m.events, m.t_off)
            best = min(best, (time.perf_counter() - t0) / steps)
        res[label] = best
        print(f"  {label:14s} {best * 1e6:8.2f} us  ratio to budget {best / BUDGET:.4f}")
    print(f"  numba / plain Python: {res['numba'] / res['plain Python']:.2f}")


if __name__ == "__main__":
    sys.exit(main())
