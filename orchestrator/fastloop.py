"""The fast coupled loop for studies: the master's coupling compiled with numba, FMI called directly.

`run(scenario, fmus)` runs the coupled system of orchestrator.master.run and starts it the same
way (master.started: the results folder claimed, the FMUs loaded, checked, instantiated and
initialised through orchestrator.session, the first exchange), then steps it in a numba loop
(fastloop_kernels.run_block) that calls the FMUs' fmi2DoStep / fmi2GetReal / fmi2SetReal (or their
FMI 3.0 fmi3DoStep / fmi3GetFloat64 / fmi3SetFloat64) through
their function pointers, with fewer calls per step than the master (the constant speed is not set
again, the recorded catenary outputs come in the coupling's fmi2GetReal; the FMUs have no direct
feedthrough, so the order of those reads does not matter). The same inputs reach the FMUs in the
same order, so the numbers are the master's to the bit. The loop keeps the GIL, so a pythonfmu
FMU runs its Python code inside it as under the master; its log messages reach its
session.Instance as under the master.

It records only what the statistics need (schema.columns_for_statistics):

    time, x_train, catenary.contact[k].x, catenary.contact[k].z, catenary.uplift_support,
    pantograph<p>.strip[s].force

into one preallocated array, filled in blocks of `block_steps` steps. Between blocks Python
checks for SIGINT / SIGTERM (stop.StopRequest) and, with `out`, appends the block to the results
(results.ResultsWriter.append_columns: the master's format, run.json included, with `loop` =
`fast`). A run stopped by a signal keeps every completed step and run.json says so. No real-time
pacing, progress bar, per-FMU timing or inserted FMUs: for those, the master (`unsupported` says
which a call asks for). An FMU behind a port map (orchestrator.portmap) is converted to our
units inside the loop; an FMI 3.0 FMU is called by its fmi3DoStep / fmi3GetFloat64 /
fmi3SetFloat64 (`master_only` names what the loop cannot call: nothing of FMI 2.0 or 3.0).
"""

from __future__ import annotations

import ctypes
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from fmpy.fmi1 import FMICallException

from fmus.common import ports
from fmus.common.numba_cache import load_kernels
from . import master, results as results_mod, schema
from .scenario import Scenario
from .session import Instance, SessionError, describe
from .stop import StopRequest

_CALLS = ["fmi2DoStep", "fmi2GetReal", "fmi2SetReal"]
_CALLS3 = ["fmi3DoStep", "fmi3GetFloat64", "fmi3SetFloat64"]
LOOP = "fast"
_kernels = None


def kernels():
    """The compiled loop, loaded once through the per-user numba cache."""
    global _kernels
    if _kernels is None:
        _kernels = load_kernels(Path(__file__).with_name("fastloop_kernels.py"))
        _kernels.warm_up()
    return _kernels


@dataclass
class FastRun(master.RunReport):
    """The master's report of a run, with the recorded samples (`data`, a structured array, time
    first) and run.json's content (`meta`)."""

    data: np.ndarray | None = None
    meta: dict = field(default_factory=dict)
    cpu_s: float = 0.0  # CPU time of the stepping loop (this process, all threads)

    @property
    def per_step_us(self) -> float:
        return 1e6 * self.wall_s / max(self.steps, 1)

    def timing(self) -> dict:
        """Real-time factor and cost per step of the whole loop (no per-FMU split)."""
        return {"loop": LOOP, "steps": self.steps, "simulated_s": self.time_s, "wall_s": self.wall_s,
                "realtime_factor": self.wall_s / self.time_s if self.time_s > 0 else float("nan"),
                "per_step_us": self.per_step_us}


def unsupported(realtime: bool = False, progress: bool | None = None, inject=None, plan=None) -> str | None:
    """What of a master.run call the fast loop does not do, or None when it runs it."""
    if realtime:
        return "real-time pacing (--realtime)"
    if progress:
        return "a progress bar"
    if inject is not None:
        return "a call before every step (inject)"
    if plan is not None:
        return "a coupling plan of its own (an inserted FMU)"
    return None


def master_only(scenario: Scenario, fmus: dict[str, Path]) -> str | None:
    """What of the scenario's FMUs the fast loop cannot step (it calls FMI 2.0 and 3.0 by address), or None."""
    try:
        paths = master._fmu_paths(scenario, fmus)
    except master.MasterError:
        return None  # the master's own error, raised by the run
    for role, path in paths.items():
        try:
            version = describe(role, path).fmiVersion
        except SessionError:
            return None
        if not version.startswith(("2", "3")):
            return f"FMI {version} ({role}: {Path(path).name})"
    return None


def _addresses(inst: Instance) -> np.ndarray:
    """The addresses of an instance's fmi2DoStep, fmi2GetReal, fmi2SetReal (FMI 3.0: fmi3DoStep,
    fmi3GetFloat64, fmi3SetFloat64; fmpy's loaded functions)."""
    f = inst.fmu._functions
    return np.array([ctypes.cast(f[name], ctypes.c_void_p).value for name in (_CALLS3 if inst.fmi3 else _CALLS)],
                    dtype=np.int64)


# --- the run ---------------------------------------------------------------------------------

def columns(sc: Scenario) -> list[str]:
    """The recorded columns, time first."""
    K = len(sc.contacts())
    return ([schema.TIME, schema.X_TRAIN] + [schema.contact_column(k, "x") for k in range(1, K + 1)]
            + [schema.contact_column(k, "z") for k in range(1, K + 1)] + [schema.UPLIFT]
            + [schema.force_column(p, s) for p, s, _ in sc.contacts()])


def _units(system) -> tuple[list[str], list[str]]:
    by_role = {i.role: i for i in system.exchange.instances}
    names = columns(system.sc)
    units = ["s", "m"] + [by_role[c.split(".", 1)[0]].unit(c.split(".", 1)[1]) for c in names[2:]]
    return names, units


def run(scenario: Scenario, fmus: dict[str, Path], out: Path | None = None, block_steps: int = 4000,
        stop_at_step: int | None = None, overwrite: bool = False, notes: list[str] | tuple = ()) -> FastRun:
    """Run a scenario with the given FMU files ({fmu name: path}), its results into `out` when
    given (see the module docstring); errors as master.run. stop_at_step is for tests: stop as
    SIGINT would, before that step. `notes`: said in run.json besides the scenario check's.
    A system the loop cannot call by address (`master_only`) runs by the master instead, and
    run.json says so (the master's report then, without `data`)."""
    why = master_only(scenario, fmus)
    if why is not None:
        return master.run(scenario, fmus, out=out, progress=False, stop_at_step=stop_at_step, overwrite=overwrite,
                          notes=[*notes, f"run by the master, not the fast loop: it does not do {why}"])
    notes = master.checked_notes(scenario, notes)
    k = kernels()  # compiled (or loaded) before any FMU starts
    with master.started(scenario, fmus, out, overwrite, notes, columns=_units, meta={"loop": LOOP},
                        flush_every=block_steps) as (system, writer):
        return _run(system, k, writer, block_steps, StopRequest(stop_at_step), notes)


@dataclass
class _Kernel:
    """The started system as the kernel sees it: FMI addresses, value references, buffers."""

    cat_fn: np.ndarray  # catenary fmi2DoStep, fmi2GetReal, fmi2SetReal addresses
    cat_comp: int
    zv_vr: np.ndarray  # contact[k].z, contact[k].vz, then the recorded x_train, contact[k].x, uplift_support
    zv: np.ndarray
    force_vr: np.ndarray  # contact[k].force
    forces: np.ndarray
    pan_fn: np.ndarray  # (P, 3)
    pan_comp: np.ndarray
    pan_in_vr: np.ndarray  # (P, 2 S): strip[s].z_wire, strip[s].vz_wire
    pan_in: np.ndarray
    pan_force_vr: np.ndarray  # (P, S): strip[s].force
    pan_force: np.ndarray
    contact_of: np.ndarray  # (P, S): catenary contact index of each strip
    n_strips: np.ndarray
    # units of an FMU behind a port map (orchestrator.portmap): ours = scale * theirs + shift,
    # [0] the scales, [1] the shifts, and the buffers in their units; flags False for our FMUs
    cat_conv: bool = False
    zv_conv: np.ndarray = None  # (2, len(zv))
    zv_raw: np.ndarray = None
    force_conv: np.ndarray = None  # (2, K)
    force_raw: np.ndarray = None
    pan_conv: np.ndarray = None  # (P,) bool
    pan_in_conv: np.ndarray = None  # (P, 2, 2 S)
    pan_in_raw: np.ndarray = None
    pan_force_conv: np.ndarray = None  # (P, 2, S)
    pan_force_raw: np.ndarray = None
    cat3: bool = False  # FMI 3.0 FMUs
    pan3: np.ndarray = None  # (P,) bool

    def args(self) -> tuple:
        return (self.cat_fn, self.cat_comp, self.zv_vr, self.zv, self.force_vr, self.forces, self.pan_fn,
                self.pan_comp, self.pan_in_vr, self.pan_in, self.pan_force_vr, self.pan_force, self.contact_of,
                self.n_strips, self.cat_conv, self.zv_conv, self.zv_raw, self.force_conv, self.force_raw,
                self.pan_conv, self.pan_in_conv, self.pan_in_raw, self.pan_force_conv, self.pan_force_raw, self.cat3,
                self.pan3)

    def first_row(self, K: int) -> np.ndarray:
        """The recorded values after initialisation and the first exchange (all columns but time)."""
        r = self.zv[2 * K:]
        return np.concatenate([r[:1], r[1:1 + K], self.zv[0:2 * K:2], r[1 + K:2 + K], self.forces])

    @classmethod
    def of(cls, sc: Scenario, cat: Instance, pans: list[Instance]) -> "_Kernel":
        """Value references and current values of the started system (after the first exchange)."""
        contacts = sc.contacts()
        K, P = len(contacts), len(pans)

        def vr(inst, names):
            return np.array([inst.vars[n].valueReference for n in names], dtype=np.uint32)

        def conv(inst, names, width):  # rows: scale, shift (identity past the names)
            c = np.zeros((2, width))
            c[0] = 1.0
            for j, n in enumerate(names):
                c[:, j] = getattr(inst.vars[n], "scale", 1.0), getattr(inst.vars[n], "shift", 0.0)
            return c

        n_strips = np.array([sum(1 for p, _, _ in contacts if p == q) for q in range(1, P + 1)], dtype=np.int64)
        S = int(n_strips.max())
        contact_of = np.zeros((P, S), dtype=np.int64)
        pan_in_vr = np.zeros((P, 2 * S), dtype=np.uint32)
        pan_force_vr = np.zeros((P, S), dtype=np.uint32)
        pan_in_conv, pan_force_conv = np.zeros((P, 2, 2 * S)), np.zeros((P, 2, S))
        forces = np.zeros(K)
        for p, s in enumerate(pans):
            ks = [i for i, (q, _, _) in enumerate(contacts) if q == p + 1]
            ns = len(ks)
            contact_of[p, :ns] = ks
            names_in = [ports.strip(j, f) for j in range(1, ns + 1) for f in ("z_wire", "vz_wire")]
            names_f = [ports.strip(j, "force") for j in range(1, ns + 1)]
            pan_in_vr[p, :2 * ns] = vr(s, names_in)
            pan_force_vr[p, :ns] = vr(s, names_f)
            pan_in_conv[p], pan_force_conv[p] = conv(s, names_in, 2 * S), conv(s, names_f, S)
            forces[ks] = s.block(names_f, timed=False).get()  # in our units
        zv_names = ([ports.contact(i, f) for i in range(1, K + 1) for f in ("z", "vz")]
                    + ["x_train"] + [ports.contact(i, "x") for i in range(1, K + 1)] + ["uplift_support"])
        force_names = [ports.contact(i, "force") for i in range(1, K + 1)]
        zv_vr = vr(cat, zv_names)
        zv_conv, force_conv = conv(cat, zv_names, len(zv_names)), conv(cat, force_names, K)
        identity = np.array([[1.0], [0.0]])
        return cls(cat_fn=_addresses(cat), cat_comp=int(cat.fmu.component), zv_vr=zv_vr,
                   zv=np.array(cat.block(zv_names, timed=False).get()),
                   force_vr=vr(cat, force_names), forces=forces,
                   cat_conv=bool(np.any(zv_conv != identity) or np.any(force_conv != identity)),
                   zv_conv=zv_conv, zv_raw=np.zeros(len(zv_names)), force_conv=force_conv, force_raw=np.zeros(K),
                   pan_conv=np.array([bool(np.any(pan_in_conv[p] != identity) or np.any(pan_force_conv[p] != identity))
                                      for p in range(P)], dtype=np.bool_),
                   pan_in_conv=pan_in_conv, pan_in_raw=np.zeros((P, 2 * S)), pan_force_conv=pan_force_conv,
                   pan_force_raw=np.zeros((P, S)), cat3=cat.fmi3, pan3=np.array([s.fmi3 for s in pans], dtype=np.bool_),
                   pan_fn=np.array([_addresses(s) for s in pans], dtype=np.int64).reshape(P, 3),
                   pan_comp=np.array([int(s.fmu.component) for s in pans], dtype=np.int64),
                   pan_in_vr=pan_in_vr, pan_in=np.zeros((P, 2 * S)), pan_force_vr=pan_force_vr,
                   pan_force=np.zeros((P, S)), contact_of=contact_of, n_strips=n_strips)


def _failure(k, kern: _Kernel, st: int, who: int, call: int, step: int, h: float, insts: list[Instance],
             K: int) -> "master.End":
    """How the loop ended on a kernel status: the master's message for the same failure."""
    if st == k.NON_FINITE:
        if who < 0:
            names = [schema.contact_column(i, f) for i in range(1, K + 1) for f in ("z", "vz")]
            bad = [n for n, x in zip(names, kern.zv[:2 * K]) if not np.isfinite(x)]
        else:
            bad = [schema.force_column(who + 1, s + 1) for s in range(int(kern.n_strips[who]))
                   if not np.isfinite(kern.pan_force[who, s])]
        return master.End.non_finite(bad, step, h)
    inst = insts[who + 1]
    return master.End.fmi_error(FMICallException(function=(_CALLS3 if inst.fmi3 else _CALLS)[call], status=st), inst,
                                step, h)


def _run(system, k, writer, block_steps: int, stop: StopRequest, notes: list) -> FastRun:
    sc = system.sc
    insts = system.exchange.instances  # catenary, then the pantographs (the plan's order)
    h, n_steps, every = sc.step_s, sc.n_steps, sc.record_every
    K = len(sc.contacts())
    kern = _Kernel.of(sc, insts[0], insts[1:])
    cols = columns(sc)
    rec_steps = np.array([s for s in range(1, n_steps + 1) if s % every == 0 or s == n_steps], dtype=np.int64)
    body = np.empty((1 + rec_steps.size, len(cols) - 1))  # the kernel's rows: every column but time
    body[0] = kern.first_row(K)
    times = np.concatenate([[0.0], rec_steps * h])
    end, step, row, written = master.End("completed", "", n_steps), 0, 1, 0
    wall0, cpu0 = time.perf_counter(), time.process_time()
    with stop:
        while True:
            if writer is not None and written < row:  # the rows of the last block (the first row at first)
                try:
                    writer.append_columns(np.vstack([times[written:row], body[written:row].T]))
                except results_mod.WriteError as e:
                    end = master.End.write_error(e, step, h)
                    break
                written = row
            if step >= n_steps or end.status != "completed":
                break
            why = stop.requested(step)
            if why:
                end = master.End.interrupted(why, step, h, stop.exit_code)
                break
            n = min(block_steps, n_steps - step)
            if stop.stop_at_step is not None:
                n = min(n, stop.stop_at_step - step)
            done, rows, st, who, call = k.run_block(step, n, h, sc.coupling == "jacobi", every, n_steps - 1,
                                                    *kern.args(), body, row)
            row += rows
            step += done
            if st:
                end = _failure(k, kern, st, who, call, step, h, insts, K)
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    data = np.rec.fromarrays(np.column_stack([times[:row], body[:row]]).T, names=cols)
    report = FastRun(status=end.status, steps=step,
                     time_s=step * h, x_train_m=float(sc.x_start_m + sc.speed * step * h), wall_s=wall,
                     reason=end.reason, out=writer.folder if writer is not None else None, notes=notes,
                     exit_code=end.exit_code, data=data, meta=system.meta(notes) | {"loop": LOOP}, cpu_s=cpu,
                     fmu_warnings={i.role: list(i.warnings) for i in insts if i.warnings})
    if writer is not None:
        master.record_end(writer, report)
    return report
