"""numba kernel of the master's stepping loop: a coupling program run over FMI calls by address, no Python.

Self-contained (numpy, numba, llvmlite): loaded through fmus/common/numba_cache.py so the compiled
loop is cached per user. Each FMU's fmi2DoStep / fmi2GetReal / fmi2SetReal / fmi2GetInteger /
fmi2GetBoolean (FMI 3.0: fmi3DoStep / fmi3GetFloat64 / fmi3SetFloat64 / fmi3GetInt32 /
fmi3GetBoolean) is passed as an integer address with its instance pointer and called through small
intrinsics that cast the address to the C function type; nothing in the loop depends on where a
library was loaded, so one compiled loop serves every FMU, every plan and every process.

What one step does is a program (orchestrator.cosim.stepper builds it from the coupling plan, the scheme
and the recorder): rows (op, arg) of SET block, DO_STEP fmu, GET block (checked finite), READ block
(a recorded read), COPY block (a checked block's values from the slots `src` names), REC (the
recording's clock starts) and ROW (one row of `out`: the step's end time, then pool[rec_slot],
refused when not finite). A step that records runs the second program of `progs`, in which a GET
that a recorded read covers is that READ and a COPY (one FMI get for both: the stepper merges only
where no call reaches the FMU between the two), and the remaining reads and the ROW follow.
A block is a run of slots of one FMU and one type: value references, our SI values (`pool`), their
values (`raw`, `iraw`, `braw`) and, for a port map, ours = scale * theirs + shift; a SET block
first copies each slot's source (`src`, the linked output's slot).

The whole step is one function: numba counts references of the arrays handed to a called
function, atomic operations on every call, so the loop calls nothing but the FMUs and the clock.
"""

import math

from llvmlite import ir
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

_I8P = ir.IntType(8).as_pointer()
_I32 = ir.IntType(32)
_I64 = ir.IntType(64)
_F64 = ir.DoubleType()

# program ops
SET, DO_STEP, GET, READ, COPY, REC, ROW = 0, 1, 2, 3, 4, 5, 6
# function columns of `fn`, also the `call` a failure names
F_DO_STEP, F_GET_REAL, F_SET_REAL, F_GET_INTEGER, F_GET_BOOLEAN = 0, 1, 2, 3, 4
# block kinds
REAL, INTEGER, BOOLEAN = 0, 1, 2
# status codes of the loop besides the FMI ones (0 ok .. 4 fatal)
NON_FINITE = 100  # a checked block (its index in `block`)
NON_FINITE_ROW = 101  # a recorded row (not written)


@intrinsic
def do_step2(typingctx, fn, comp, t, h):
    """fmi2DoStep(comp, t, h, noSetFMUStatePriorToCurrentPoint = true) at address fn."""
    sig = types.int32(types.int64, types.int64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        fnty = ir.FunctionType(_I32, [_I8P, _F64, _F64, _I32])
        f = builder.inttoptr(args[0], fnty.as_pointer())
        c = builder.inttoptr(args[1], _I8P)
        return builder.call(f, [c, args[2], args[3], ir.Constant(_I32, 1)])

    return sig, codegen


@intrinsic
def do_step3(typingctx, fn, comp, t, h):
    """fmi3DoStep(instance, t, h, noSetFMUStatePriorToCurrentPoint = true, &eventHandlingNeeded,
    &terminateSimulation, &earlyReturn, &lastSuccessfulTime) at address fn; a request to terminate
    is returned as fmi3Error (3)."""
    sig = types.int32(types.int64, types.int64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        i8 = ir.IntType(8)
        # fmi3Boolean is C's bool: passed as an int 1 (the callee reads its low byte), returned in bytes
        fnty = ir.FunctionType(_I32, [_I8P, _F64, _F64, _I32, i8.as_pointer(), i8.as_pointer(), i8.as_pointer(),
                                      _F64.as_pointer()])
        f = builder.inttoptr(args[0], fnty.as_pointer())
        c = builder.inttoptr(args[1], _I8P)
        flags = [cgutils.alloca_once_value(builder, ir.Constant(i8, 0)) for _ in range(3)]
        last = cgutils.alloca_once(builder, _F64)
        st = builder.call(f, [c, args[2], args[3], ir.Constant(_I32, 1), *flags, last])
        terminate = builder.icmp_unsigned("!=", builder.load(flags[1]), ir.Constant(i8, 0))
        return builder.select(terminate, builder.select(builder.icmp_signed(">", st, ir.Constant(_I32, 3)), st,
                                                        ir.Constant(_I32, 3)), st)

    return sig, codegen


@intrinsic
def values2(typingctx, fn, comp, vr, start, n, values):
    """fmi2Get<T> or fmi2Set<T>(comp, vr + start, n, values + start) at address fn (one C signature
    for every T: the values as a pointer of their array's type); the caller keeps start + n within
    both arrays."""
    sig = types.int32(types.int64, types.int64, vr, types.int64, types.int64, values)

    def codegen(context, builder, signature, args):
        vr_a = context.make_array(signature.args[2])(context, builder, args[2])
        val_a = context.make_array(signature.args[5])(context, builder, args[5])
        fnty = ir.FunctionType(_I32, [_I8P, _I32.as_pointer(), _I64, _I8P])
        f = builder.inttoptr(args[0], fnty.as_pointer())
        c = builder.inttoptr(args[1], _I8P)
        vrp = builder.gep(vr_a.data, [args[3]])
        valp = builder.bitcast(builder.gep(val_a.data, [args[3]]), _I8P)
        return builder.call(f, [c, builder.bitcast(vrp, _I32.as_pointer()), args[4], valp])

    return sig, codegen


@intrinsic
def values3(typingctx, fn, comp, vr, start, n, values):
    """fmi3Get<T> or fmi3Set<T>(instance, vr + start, n, values + start, n) at address fn."""
    sig = types.int32(types.int64, types.int64, vr, types.int64, types.int64, values)

    def codegen(context, builder, signature, args):
        vr_a = context.make_array(signature.args[2])(context, builder, args[2])
        val_a = context.make_array(signature.args[5])(context, builder, args[5])
        fnty = ir.FunctionType(_I32, [_I8P, _I32.as_pointer(), _I64, _I8P, _I64])
        f = builder.inttoptr(args[0], fnty.as_pointer())
        c = builder.inttoptr(args[1], _I8P)
        vrp = builder.gep(vr_a.data, [args[3]])
        valp = builder.bitcast(builder.gep(val_a.data, [args[3]]), _I8P)
        return builder.call(f, [c, builder.bitcast(vrp, _I32.as_pointer()), args[4], valp, args[4]])

    return sig, codegen


@intrinsic
def now_ns(typingctx, fn, ts):
    """clock_gettime(CLOCK_MONOTONIC, ts) at address fn; returns ts as nanoseconds (ts: two int64)."""
    sig = types.int64(types.int64, ts)

    def codegen(context, builder, signature, args):
        ts_a = context.make_array(signature.args[1])(context, builder, args[1])
        fnty = ir.FunctionType(_I32, [_I32, _I8P])
        f = builder.inttoptr(args[0], fnty.as_pointer())
        builder.call(f, [ir.Constant(_I32, 1), builder.bitcast(ts_a.data, _I8P)])
        sec = builder.load(ts_a.data)
        nsec = builder.load(builder.gep(ts_a.data, [ir.Constant(_I64, 1)]))
        return builder.add(builder.mul(sec, ir.Constant(_I64, 1000000000)), nsec)

    return sig, codegen


# long function: a numba kernel, the hot loop of every run, one function so no array is handed to a call
@njit(cache=True)
def run_block(step0, n_steps, h, record_every, last_step, fn, comp, fmi3, progs, n_plain,
              blk_fmu, blk_kind, blk_start, blk_n, blk_conv, vr, scale, shift, src, pool, raw, iraw, braw,
              rec_slot, clock_fn, ts, step_ns, rec_ns, out, row0):
    """Steps step0 .. step0 + n_steps - 1, each by progs[:n_plain] or, after every record_every-th
    step and after last_step, by progs[n_plain:], which writes a row into out (from row0). step_ns[f]
    adds FMU f's time in doStep, rec_ns[0] the recording's (REC to ROW). Returns (steps done, rows
    written, status, fmu, function, block): status 0, an FMI status > 1 (of `function` of `fmu`),
    NON_FINITE (block `block`) or NON_FINITE_ROW."""
    row = row0
    t_rec = 0
    for i in range(n_steps):
        step = step0 + i
        t = step * h
        recording = (step + 1) % record_every == 0 or step == last_step
        for o in range(n_plain if recording else 0, progs.shape[0] if recording else n_plain):
            op, a = progs[o, 0], progs[o, 1]
            if op == DO_STEP:
                t0 = now_ns(clock_fn, ts)
                st = do_step3(fn[a, F_DO_STEP], comp[a], t, h) if fmi3[a] else do_step2(fn[a, F_DO_STEP], comp[a], t, h)
                step_ns[a] += now_ns(clock_fn, ts) - t0
                if st > 1:
                    return i, row - row0, st, a, F_DO_STEP, -1
            elif op == GET or op == READ:  # block a into pool, in our units
                f, s0, n, kind = blk_fmu[a], blk_start[a], blk_n[a], blk_kind[a]
                if kind == REAL:
                    call = F_GET_REAL
                    if fmi3[f]:
                        st = values3(fn[f, call], comp[f], vr, s0, n, raw)
                    else:
                        st = values2(fn[f, call], comp[f], vr, s0, n, raw)
                    if blk_conv[a]:
                        for j in range(s0, s0 + n):
                            pool[j] = scale[j] * raw[j] + shift[j]
                    else:
                        for j in range(s0, s0 + n):
                            pool[j] = raw[j]
                elif kind == INTEGER:
                    call = F_GET_INTEGER
                    if fmi3[f]:
                        st = values3(fn[f, call], comp[f], vr, s0, n, iraw)
                    else:
                        st = values2(fn[f, call], comp[f], vr, s0, n, iraw)
                    for j in range(s0, s0 + n):
                        pool[j] = iraw[j]
                else:
                    call = F_GET_BOOLEAN
                    if fmi3[f]:
                        st = values3(fn[f, call], comp[f], vr, s0, n, braw)
                        for j in range(s0, s0 + n):
                            pool[j] = braw[j]
                    else:
                        st = values2(fn[f, call], comp[f], vr, s0, n, iraw)
                        for j in range(s0, s0 + n):
                            pool[j] = iraw[j]
                if st > 1:
                    return i, row - row0, st, f, call, a
                if op == GET:
                    for j in range(s0, s0 + n):
                        if not math.isfinite(pool[j]):
                            return i, row - row0, NON_FINITE, f, F_GET_REAL, a
            elif op == COPY:  # a checked block's values from a recorded read
                for j in range(blk_start[a], blk_start[a] + blk_n[a]):
                    pool[j] = pool[src[j]]
                for j in range(blk_start[a], blk_start[a] + blk_n[a]):
                    if not math.isfinite(pool[j]):
                        return i, row - row0, NON_FINITE, blk_fmu[a], F_GET_REAL, a
            elif op == SET:  # the sources' values, in their units where the block converts
                s0, n = blk_start[a], blk_n[a]
                for j in range(s0, s0 + n):
                    if src[j] >= 0:
                        pool[j] = pool[src[j]]
                if blk_conv[a]:
                    for j in range(s0, s0 + n):
                        raw[j] = (pool[j] - shift[j]) / scale[j]
                else:
                    for j in range(s0, s0 + n):
                        raw[j] = pool[j]
                f = blk_fmu[a]
                st = values3(fn[f, F_SET_REAL], comp[f], vr, s0, n, raw) if fmi3[f] else \
                    values2(fn[f, F_SET_REAL], comp[f], vr, s0, n, raw)
                if st > 1:
                    return i, row - row0, st, f, F_SET_REAL, a
            elif op == REC:
                t_rec = now_ns(clock_fn, ts)
            else:  # ROW
                out[row, 0] = (step + 1) * h
                bad = False
                for c in range(rec_slot.shape[0]):
                    x = pool[rec_slot[c]]
                    out[row, 1 + c] = x
                    if not math.isfinite(x):
                        bad = True
                rec_ns[0] += now_ns(clock_fn, ts) - t_rec
                if bad:
                    return i, row - row0, NON_FINITE_ROW, -1, 0, -1
                row += 1
    return n_steps, row - row0, 0, 0, 0, 0
