"""The master's stepping core: the coupling program and the recorder compiled into one numba loop.

`Stepper(exchange, scheme, recorder, reads)` lays the started system out as arrays (orchestrator.cosim.loop_kernels):
per FMU the addresses of its FMI get/set/doStep functions (fmpy's loaded functions) and its
instance; per block (the linked outputs of an FMU, its forward and feedback inputs, each recorded
read) its value references and, for a port map, its unit conversion; the scheme as a program
(coupling.program), and for a step that records the same program ending in the recorded reads and
the row (loop_kernels). `run(step0, n, out, row0)` then steps n communication steps without returning
to Python, the recorded rows written into `out`; the master calls it block by block, between blocks
checking for signals, writing the rows, pacing the clock. The loop keeps the GIL, so a pythonfmu
FMU runs its Python code inside it, its log messages reaching its session.Instance as ever.

The same FMI calls with the same values in the same order as the schemes' definition, so the
numbers are those of any other implementation of the scheme to the bit.
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fmus.common.numba_cache import load_kernels
from . import coupling

_FUNCTIONS2 = ("fmi2DoStep", "fmi2GetReal", "fmi2SetReal", "fmi2GetInteger", "fmi2GetBoolean")
_FUNCTIONS3 = ("fmi3DoStep", "fmi3GetFloat64", "fmi3SetFloat64", "fmi3GetInt32", "fmi3GetBoolean")
_KIND = {"Real": 0, "Integer": 1, "Boolean": 2}
_kernels = None


def kernels():
    """The compiled loop, loaded once through the per-user numba cache (before any FMU starts)."""
    global _kernels
    if _kernels is None:
        _kernels = load_kernels(Path(__file__).with_name("loop_kernels.py"))
        _warm_up(_kernels)
    return _kernels


def _clock_gettime() -> int:
    return ctypes.cast(ctypes.CDLL(None).clock_gettime, ctypes.c_void_p).value


def function_name(inst, call: int) -> str:
    """The FMI function of column `call` of an instance's function table."""
    return (_FUNCTIONS3 if inst.fmi3 else _FUNCTIONS2)[call]


@dataclass
class Failure:
    """Why a block of steps stopped early: an FMI status > 1 of `function` of `instance`, or
    non-finite values (`columns`)."""

    status: int
    instance: object = None
    function: str = ""
    columns: tuple = ()


class _Blocks:
    """The blocks of a Stepper in the order they are added, each (fmu index, names, kind, sources:
    the slot each name is copied from or -1, its first slot), and the slots they take."""

    def __init__(self):
        self.list = []
        self.slots = 0

    def add(self, f, names, kind, sources=None) -> int:
        self.list.append((f, list(names), kind, sources or [-1] * len(names), self.slots))
        self.slots += len(names)
        return len(self.list) - 1

    def slot_of(self, b) -> dict:
        """{name: slot} of block b."""
        return {n: self.list[b][4] + j for j, n in enumerate(self.list[b][1])}


class Stepper:
    def __init__(self, exchange: coupling.Exchange, scheme: str, recorder, reads: bool = True):
        self.k = kernels()
        self.instances = exchange.instances
        self.columns = recorder.columns
        plan = exchange.plan
        index = {inst.role: f for f, inst in enumerate(self.instances)}
        blocks = _Blocks()
        named = _coupling_blocks(blocks, exchange, index)
        reads = list(recorder.reads) if reads else []  # without reads a row holds only its time
        rec_slot, rec_blocks, once_blocks = self._read_blocks(blocks, named, plan, index, reads)
        self.blocks = blocks.list
        self._lay_out(blocks)
        self._programs(scheme, plan, index, named, rec_blocks, once_blocks, bool(reads))
        fn = np.array([[ctypes.cast(inst.fmu._functions[name], ctypes.c_void_p).value
                        for name in (_FUNCTIONS3 if inst.fmi3 else _FUNCTIONS2)] for inst in self.instances],
                      dtype=np.int64)
        self.fmus = (fn, np.array([int(i.fmu.component) for i in self.instances], dtype=np.int64),
                     np.array([i.fmi3 for i in self.instances], dtype=np.bool_))
        S = blocks.slots
        self.pool, self.raw = np.zeros(S), np.zeros(S)
        self.iraw, self.braw = np.zeros(S, np.int32), np.zeros(S, np.uint8)
        self.rec_slot = np.array(rec_slot, np.int64)
        self.clock = _clock_gettime()
        self.ts = np.zeros(2, np.int64)
        self.step_ns = np.zeros(len(self.instances), np.int64)
        self.rec_ns = np.zeros(1, np.int64)

    def _read_blocks(self, blocks: _Blocks, named: dict, plan, index: dict, reads: list) -> tuple:
        """Adds the blocks of the recorded reads; returns (the slot of each recorded column, the blocks
        read with every recorded row, the blocks read with the row at t = 0 only)."""
        # the catenary's x_train column is its Real read's x_train where it has one
        x_train_alias = len(reads) > 1 and reads[1][0] is reads[0][0] and reads[1][2] == "Real" and \
            "x_train" in reads[1][1]
        if x_train_alias:
            reads = reads[1:]
        # an input the loop sets is recorded as set (an FMU returns an input's value as it was set;
        # behind a port map it is read back, its conversion taken both ways); one it never sets (the
        # speed) is read with the row at t = 0 only
        set_slot = {}  # (fmu, input) -> slot of the set block's value
        for (r, part), b in named.items():
            if part != "outputs":
                f = index[r]
                for n, s in blocks.slot_of(b).items():
                    v = self.instances[f].vars[n]
                    if getattr(v, "scale", 1.0) == 1.0 and getattr(v, "shift", 0.0) == 0.0:
                        set_slot[(f, n)] = s
        linked = {(index[r], lk.input) for r in plan.order for lk in plan.inputs_of(r)}
        rec_slot, rec_blocks, once_blocks = [], [], []
        for inst, names, kind in reads:
            f = index[inst.role]
            start = [n for n in names if inst.vars[n].causality == "input" and (f, n) not in linked]
            read = [n for n in names if (f, n) not in set_slot and n not in start]
            at = {}
            for sel, to in ((read, rec_blocks), (start, once_blocks)):
                if sel:
                    b = blocks.add(f, sel, kind)
                    to.append(b)
                    at.update(blocks.slot_of(b))
            rec_slot += [at[n] if n in at else set_slot[(f, n)] for n in names]
            if x_train_alias and len(rec_slot) == len(names):  # the catenary's read: x_train first
                rec_slot.insert(0, at["x_train"])
        return rec_slot, rec_blocks, once_blocks

    def _lay_out(self, blocks: _Blocks) -> None:
        """The blocks as the loop's arrays: self.layout (per block its fmu, kind, first slot, size and
        whether it converts; per slot its value reference, scale and shift) and self.src."""
        S = blocks.slots
        vr, scale, shift, src = np.zeros(S, np.uint32), np.ones(S), np.zeros(S), np.full(S, -1, np.int64)
        conv = np.zeros(len(blocks.list), np.bool_)
        for b, (f, names, kind, sources, s0) in enumerate(blocks.list):
            inst = self.instances[f]
            for j, n in enumerate(names):
                v = inst.vars[n]
                vr[s0 + j] = v.valueReference
                if kind == "Real":
                    scale[s0 + j], shift[s0 + j] = getattr(v, "scale", 1.0), getattr(v, "shift", 0.0)
                src[s0 + j] = sources[j]
            conv[b] = bool(np.any(scale[s0:s0 + len(names)] != 1.0) or np.any(shift[s0:s0 + len(names)] != 0.0))
        bl = blocks.list
        self.layout = (np.array([b[0] for b in bl], np.int64), np.array([_KIND[b[2]] for b in bl], np.int64),
                       np.array([b[4] for b in bl], np.int64), np.array([len(b[1]) for b in bl], np.int64),
                       conv, vr, scale, shift)
        self.src = src

    def _programs(self, scheme, plan, index, named, rec_blocks, once_blocks, reads: bool) -> None:
        """The scheme as the loop's programs: self.progs (a plain step, then from self.n_plain a
        recording step) and self.first (the row at t = 0); a merged get's slots copy from self.src."""
        k = self.k
        ops = {"set": k.SET, "step": k.DO_STEP, "get": k.GET}
        program = coupling.program(scheme, plan)
        prog = [(ops[op], index[r] if op == "step" else named[(r, part)]) for op, r, part in program]
        merged = self._merged_gets(program, index, named, rec_blocks)
        recording = []
        for op, a in prog:
            recording += [(k.READ, merged[a]), (k.COPY, a)] if op == k.GET and a in merged else [(op, a)]
        recording += [(k.REC, 0)] + [(k.READ, rb) for rb in rec_blocks if rb not in merged.values()] + [(k.ROW, 0)]
        self.progs = np.array(prog + recording, dtype=np.int64).reshape(-1, 2)
        self.n_plain = len(prog)
        # the row at t = 0: every recorded read, the start inputs and the inputs the start exchange set
        # (read into their set blocks), then the row
        set_blocks = sorted({b for (r, part), b in named.items() if part != "outputs"}) if reads else []
        self.first = np.array([(k.REC, 0)] + [(k.READ, b) for b in rec_blocks + once_blocks + set_blocks]
                              + [(k.ROW, 0)], np.int64)

    def _merged_gets(self, program, index, named, rec_blocks) -> dict:
        """{program get block: recorded block} for a recording step, self.src pointing the get's slots
        at the recorded ones: an FMU's linked outputs come from its recorded Real read where nothing
        reaches the FMU between its get and the end of the step (the pantographs under Gauss-Seidel)."""
        blocks, src = self.blocks, self.src
        merged = {}
        for o, (op, r, part) in enumerate(program):
            if op != "get" or any(r2 == r for _, r2, _ in program[o + 1:]):
                continue
            b = named[(r, "outputs")]
            for rb in rec_blocks:
                names = blocks[rb][1]
                if blocks[rb][0] == index[r] and blocks[rb][2] == "Real" and set(blocks[b][1]) <= set(names):
                    merged[b] = rb
                    for j, n in enumerate(blocks[b][1]):
                        src[blocks[b][4] + j] = blocks[rb][4] + names.index(n)
                    break
        return merged

    @property
    def step_s(self) -> dict:
        """{role: wall time in doStep}."""
        return {i.role: 1e-9 * float(t) for i, t in zip(self.instances, self.step_ns)}

    @property
    def record_s(self) -> float:
        return 1e-9 * float(self.rec_ns[0])

    def record(self, out: np.ndarray, row: int) -> Failure | None:
        """Row `row` of out: the recorded values at t = 0 (after the first exchange)."""
        # one step of the program `first` as step -1: its row's time is (-1 + 1) h = 0
        done, rows, st, f, call, b = self._run(-1, 1, 0.0, 1, -1, self.first, 0, out, row)
        return self._failure(st, f, call, b, out, row + rows)

    def run(self, step0: int, n: int, h: float, record_every: int, last_step: int, out: np.ndarray,
            row0: int) -> tuple[int, int, Failure | None]:
        """Steps step0 .. step0 + n - 1; returns (steps done, rows written into out from row0, why it stopped
        early or None)."""
        done, rows, st, f, call, b = self._run(step0, n, h, record_every, last_step, self.progs, self.n_plain, out,
                                               row0)
        return done, rows, self._failure(st, f, call, b, out, row0 + rows)

    def _run(self, step0, n, h, record_every, last_step, progs, n_plain, out, row0):
        return self.k.run_block(step0, n, h, record_every, last_step, *self.fmus, progs, n_plain, *self.layout,
                                self.src, self.pool, self.raw, self.iraw, self.braw, self.rec_slot, self.clock,
                                self.ts, self.step_ns, self.rec_ns, out, row0)

    def _failure(self, st, f, call, b, out, row) -> Failure | None:
        if st == 0:
            return None
        if st == self.k.NON_FINITE_ROW:
            return Failure(st, columns=tuple(c for c, x in zip(self.columns[1:], out[row, 1:]) if not np.isfinite(x)))
        inst = self.instances[f]
        if st == self.k.NON_FINITE:
            names, s0 = self.blocks[b][1], self.blocks[b][4]
            return Failure(st, inst, columns=tuple(f"{inst.role}.{n}" for j, n in enumerate(names)
                                                   if not np.isfinite(self.pool[s0 + j])))
        return Failure(int(st), inst, function_name(inst, call))


def _warm_up(k) -> None:
    """Compile (or load from the cache) the loop for the argument types the Stepper passes."""
    i64, u32, f64 = np.zeros(1, np.int64), np.zeros(1, np.uint32), np.zeros(1)
    fmus = (np.zeros((1, 5), np.int64), i64, np.zeros(1, np.bool_))
    layout = (i64, i64, i64, i64, np.zeros(1, np.bool_), u32, f64, f64)
    bufs = (f64, f64, np.zeros(1, np.int32), np.zeros(1, np.uint8))
    k.run_block(0, 0, 0.0005, 1, 0, *fmus, np.zeros((1, 2), np.int64), 0, *layout, i64, *bufs, i64, 0,
                np.zeros(2, np.int64), i64, i64, np.zeros((1, 2)), 0)


def _coupling_blocks(blocks: _Blocks, exchange: coupling.Exchange, index: dict) -> dict:
    """Adds the coupling's blocks: per FMU in the plan's order its linked outputs, then per FMU its
    forward inputs (from an FMU before it) and its feedback inputs, each slot naming the output slot
    it is set from; returns {(role, "outputs" | "forward" | "feedback"): block}."""
    plan = exchange.plan
    named = {}
    where = {}  # (role, output) -> slot of the linked outputs
    for r in plan.order:
        if r in exchange.outputs:
            b = named[(r, "outputs")] = blocks.add(index[r], exchange.outputs[r].block.names, "Real")
            where.update({(r, n): s for n, s in blocks.slot_of(b).items()})
    for r in plan.order:
        for part in ("forward", "feedback"):
            links = [lk for lk in plan.inputs_of(r) if plan.before(lk.source, r) == (part == "forward")]
            if links:
                named[(r, part)] = blocks.add(index[r], [lk.input for lk in links], "Real",
                                              [where[(lk.source, lk.output)] for lk in links])
    return named
