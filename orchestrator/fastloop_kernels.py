"""numba kernel of the fast coupled loop: FMI 2.0 and 3.0 calls through raw function pointers, no Python.

Self-contained (numpy, numba, llvmlite): loaded through fmus/common/numba_cache.py so the compiled
loop is cached per user. The FMUs' fmi2DoStep / fmi2GetReal / fmi2SetReal are passed as integer
addresses (with the instance pointer) and called through two small intrinsics that cast the
address to the C function type; nothing in the loop depends on where a library was loaded, so
one compiled loop serves every FMU and every process.

Coupling as orchestrator/master.py (see its docstring): Gauss-Seidel, catenary first (the
pantographs get the wire of t+h), or Jacobi (both sides from the outputs of t). Per recorded step
one row: x_train, contact[k].x, contact[k].z (k = 1..K), uplift_support, then the strip forces of
contact k = 1..K.
"""

import math

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

_I8P = ir.IntType(8).as_pointer()
_I32 = ir.IntType(32)
_I64 = ir.IntType(64)
_F64 = ir.DoubleType()


@intrinsic
def do_step(typingctx, fn, comp, t, h):
    """fmi2DoStep(comp, t, h, noSetFMUStatePriorToCurrentPoint = true) at address fn."""
    sig = types.int32(types.int64, types.int64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        fnty = ir.FunctionType(_I32, [_I8P, _F64, _F64, _I32])
        f = builder.inttoptr(args[0], fnty.as_pointer())
        c = builder.inttoptr(args[1], _I8P)
        return builder.call(f, [c, args[2], args[3], ir.Constant(_I32, 1)])

    return sig, codegen


@intrinsic
def real_values(typingctx, fn, comp, vr, n, values):
    """fmi2GetReal or fmi2SetReal(comp, vr, n, values) at address fn (the same C signature); the
    caller keeps n within both arrays."""
    sig = types.int32(types.int64, types.int64, vr, types.int64, values)

    def codegen(context, builder, signature, args):
        vr_a = context.make_array(signature.args[2])(context, builder, args[2])
        val_a = context.make_array(signature.args[4])(context, builder, args[4])
        n = args[3]
        fnty = ir.FunctionType(_I32, [_I8P, _I32.as_pointer(), _I64, _F64.as_pointer()])
        f = builder.inttoptr(args[0], fnty.as_pointer())
        c = builder.inttoptr(args[1], _I8P)
        return builder.call(f, [c, builder.bitcast(vr_a.data, _I32.as_pointer()), n, val_a.data])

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
def real_values3(typingctx, fn, comp, vr, n, values):
    """fmi3GetFloat64 or fmi3SetFloat64(instance, vr, n, values, n) at address fn."""
    sig = types.int32(types.int64, types.int64, vr, types.int64, values)

    def codegen(context, builder, signature, args):
        vr_a = context.make_array(signature.args[2])(context, builder, args[2])
        val_a = context.make_array(signature.args[4])(context, builder, args[4])
        n = args[3]
        fnty = ir.FunctionType(_I32, [_I8P, _I32.as_pointer(), _I64, _F64.as_pointer(), _I64])
        f = builder.inttoptr(args[0], fnty.as_pointer())
        c = builder.inttoptr(args[1], _I8P)
        return builder.call(f, [c, builder.bitcast(vr_a.data, _I32.as_pointer()), n, val_a.data, n])

    return sig, codegen


@njit(cache=True)
def step_fmu(fmi3, fn, comp, t, h):
    """doStep of an FMI 2.0 or (fmi3) FMI 3.0 FMU."""
    if fmi3:
        return do_step3(fn, comp, t, h)
    return do_step(fn, comp, t, h)


@njit(cache=True)
def reals(fmi3, fn, comp, vr, n, values):
    """Get or set (by fn) n Real / Float64 values of an FMI 2.0 or (fmi3) FMI 3.0 FMU."""
    if fmi3:
        return real_values3(fn, comp, vr, n, values)
    return real_values(fn, comp, vr, n, values)


# status codes of the loop besides the FMI ones (0 ok .. 4 fatal)
NON_FINITE = 100
# FMI calls: which one failed
CALL_DO_STEP, CALL_GET, CALL_SET = 0, 1, 2


@njit(cache=True)
def set_strip_inputs(p, pan_fn, pan_comp, pan_in_vr, pan_in, contact_of, n_strips, zv, pan_conv, pan_in_conv,
                     pan_in_raw, pan3):
    """Copies the catenary's contact height and vertical speed under each strip of pantograph p
    into pan_in[p] and sets them on it through fmi2SetReal (in its own units where pan_conv[p]:
    theirs = (ours - shift) / scale); returns that call's status."""
    for s in range(n_strips[p]):
        k = contact_of[p, s]
        pan_in[p, 2 * s] = zv[2 * k]
        pan_in[p, 2 * s + 1] = zv[2 * k + 1]
    if pan_conv[p]:
        for j in range(2 * n_strips[p]):
            pan_in_raw[p, j] = (pan_in[p, j] - pan_in_conv[p, 1, j]) / pan_in_conv[p, 0, j]
        return reals(pan3[p], pan_fn[p, 2], pan_comp[p], pan_in_vr[p], 2 * n_strips[p], pan_in_raw[p])
    return reals(pan3[p], pan_fn[p, 2], pan_comp[p], pan_in_vr[p], 2 * n_strips[p], pan_in[p])


@njit(cache=True)
def run_block(step0, n_steps, h, jacobi, record_every, last_step,
              cat_fn, cat_comp, zv_vr, zv, force_vr, forces,
              pan_fn, pan_comp, pan_in_vr, pan_in, pan_force_vr, pan_force, contact_of, n_strips,
              cat_conv, zv_conv, zv_raw, force_conv, force_raw,
              pan_conv, pan_in_conv, pan_in_raw, pan_force_conv, pan_force_raw, cat3, pan3,
              out, row0):
    """Steps step0 .. step0 + n_steps - 1. cat_fn / pan_fn[p]: addresses of fmi2DoStep, fmi2GetReal,
    fmi2SetReal. zv_vr / zv: the catenary's contact[k].z, contact[k].vz (k = 1..K), then the recorded
    x_train, contact[k].x, uplift_support, read with them in one call on a recorded step.
    contact_of[p, s]: the catenary contact index of pantograph p's strip s.
    An FMU behind a port map with units of its own (cat_conv, pan_conv[p]) is read into and set
    from the *_raw buffers, converted by the *_conv rows (ours = scale * theirs + shift: row 0 the
    scale, row 1 the shift). cat3 / pan3[p]: the FMU is FMI 3.0 (fn: fmi3DoStep, fmi3GetFloat64,
    fmi3SetFloat64).
    Writes recorded rows into out from row0. Returns (steps done, rows written, status, who, call):
    status 0 or the FMI status > 1 / NON_FINITE; who -1 for the catenary, p for pantograph p."""
    P = pan_comp.shape[0]
    K = forces.shape[0]
    row = row0
    for i in range(n_steps):
        step = step0 + i
        t = step * h
        recording = (step + 1) % record_every == 0 or step == last_step
        if jacobi:
            for p in range(P):
                st = set_strip_inputs(p, pan_fn, pan_comp, pan_in_vr, pan_in, contact_of, n_strips, zv,
                                      pan_conv, pan_in_conv, pan_in_raw, pan3)
                if st > 1:
                    return i, row - row0, st, p, CALL_SET
        st = step_fmu(cat3, cat_fn[0], cat_comp, t, h)
        if st > 1:
            return i, row - row0, st, -1, CALL_DO_STEP
        n_zv = zv.shape[0] if recording else 2 * K
        if cat_conv:
            st = reals(cat3, cat_fn[1], cat_comp, zv_vr, n_zv, zv_raw)
            for j in range(n_zv):
                zv[j] = zv_conv[0, j] * zv_raw[j] + zv_conv[1, j]
        else:
            st = reals(cat3, cat_fn[1], cat_comp, zv_vr, n_zv, zv)
        if st > 1:
            return i, row - row0, st, -1, CALL_GET
        for j in range(2 * K):
            if not math.isfinite(zv[j]):
                return i, row - row0, NON_FINITE, -1, CALL_GET
        for p in range(P):
            if not jacobi:
                st = set_strip_inputs(p, pan_fn, pan_comp, pan_in_vr, pan_in, contact_of, n_strips, zv,
                                      pan_conv, pan_in_conv, pan_in_raw, pan3)
                if st > 1:
                    return i, row - row0, st, p, CALL_SET
            st = step_fmu(pan3[p], pan_fn[p, 0], pan_comp[p], t, h)
            if st > 1:
                return i, row - row0, st, p, CALL_DO_STEP
            if pan_conv[p]:
                st = reals(pan3[p], pan_fn[p, 1], pan_comp[p], pan_force_vr[p], n_strips[p], pan_force_raw[p])
                for s in range(n_strips[p]):
                    pan_force[p, s] = pan_force_conv[p, 0, s] * pan_force_raw[p, s] + pan_force_conv[p, 1, s]
            else:
                st = reals(pan3[p], pan_fn[p, 1], pan_comp[p], pan_force_vr[p], n_strips[p], pan_force[p])
            if st > 1:
                return i, row - row0, st, p, CALL_GET
            for s in range(n_strips[p]):
                f = pan_force[p, s]
                if not math.isfinite(f):
                    return i, row - row0, NON_FINITE, p, CALL_GET
                forces[contact_of[p, s]] = f
        if cat_conv:
            for k in range(K):
                force_raw[k] = (forces[k] - force_conv[1, k]) / force_conv[0, k]
            st = reals(cat3, cat_fn[2], cat_comp, force_vr, K, force_raw)
        else:
            st = reals(cat3, cat_fn[2], cat_comp, force_vr, K, forces)
        if st > 1:
            return i, row - row0, st, -1, CALL_SET
        if recording:
            r = 2 * K  # x_train, contact[k].x (k = 1..K), uplift_support
            out[row, 0] = zv[r]
            for k in range(K):
                out[row, 1 + k] = zv[r + 1 + k]
                out[row, 1 + K + k] = zv[2 * k]
                out[row, 2 + 2 * K + k] = forces[k]
            out[row, 1 + 2 * K] = zv[r + 1 + K]
            row += 1
    return n_steps, row - row0, 0, 0, 0


def warm_up():
    """Compile (or load from the cache) the loop for the argument types fastloop passes."""
    u = np.zeros(1, dtype=np.uint32)
    f = np.zeros(1)
    a = np.zeros((1, 2), dtype=np.uint32)
    b = np.zeros((1, 2))
    c = np.zeros((1, 2, 2))
    run_block(0, 0, 0.0005, False, 1, 0, np.zeros(3, dtype=np.int64), 0, u, f, u, f,
              np.zeros((1, 3), dtype=np.int64), np.zeros(1, dtype=np.int64), a, b, a, b,
              np.zeros((1, 2), dtype=np.int64), np.zeros(1, dtype=np.int64),
              False, np.zeros((2, 1)), f, np.zeros((2, 1)), f, np.zeros(1, dtype=np.bool_), c, b, c, b,
              False, np.zeros(1, dtype=np.bool_), np.zeros((1, 4)), 0)
