"""ctypes binding of the C step core (src/fewin.c) to an `FEWindowCatenary`'s assembled arrays.

`compile_library(out_dir)` builds src/fewin.c into a shared library with the host's C compiler
(fmus.common.compiler: $CC, else gcc, cc or zig; C99, warnings are errors). `NativeWindow(model, lib)`
points the C structs at the model's step data (the assembly's span blocks of M, beta K_wires and c,
its twisted factor of K_eff, the dropper influence and static design; nothing recomputed here) and
allocates the C side's state
and work arrays once, here; the C step never allocates. It starts from the model's state and
then steps on its own, so the two can be compared step by step.
"""

from __future__ import annotations

import ctypes
import subprocess
from pathlib import Path

import numpy as np

from ...common.compiler import CompilerError, host_compiler
from ...common.ports import MAX_CONTACTS

SRC = Path(__file__).resolve().parent / "src"
P = ctypes.c_void_p
I64 = ctypes.c_int64
F = ctypes.c_double


class NativeBuildError(RuntimeError):
    """The C core could not be compiled; the message has the compiler's output."""


class FewinData(ctypes.Structure):
    _fields_ = [(name, I64) for name in ("n", "nn", "nd", "nps", "ndps", "n_spans", "spans_behind",
                                         "max_start_span", "max_it", "nseg")] + \
               [(name, F) for name in ("span", "alpha", "wave_speed", "x_max", "step")] + \
               [("a", F * 6)] + \
               [(name, P) for name in ("xn", "drop_c", "drop_m", "kj", "eb", "Fb", "ks", "zs_w_full", "zs_t_full",
                                       "T0_full", "e0_full", "seg0_full")] + \
               [(name, P * 4) for name in ("rb_M", "rb_K", "rb_c", "rb_span")] + [("rb_n", I64 * 4)] + \
               [(name, P * 4) for name in ("tw_L", "tw_iface")] + [("tw_m", I64 * 4)] + \
               [(name, P * 4) for name in ("Z", "G", "z_lo", "z_hi", "dw", "dt")] + \
               [("pinned_ends", I64), ("dpn", I64), ("bw", I64), ("dm", P * 4), ("dead", P * 4), ("n_dead", I64 * 4)]


class Fewin(ctypes.Structure):
    _fields_ = [("d", FewinData), ("n_contacts", I64), ("offsets", F * MAX_CONTACTS), ("off_max", F),
                ("s0", I64), ("cfg", I64), ("shifts", I64), ("unconverged", I64),
                ("time", F), ("x_train", F), ("speed", F), ("forces", F * MAX_CONTACTS)] + \
               [(name, P) for name in ("u", "v", "acc", "seg", "zs_w", "zs_t", "T0", "e0", "seg0", "rhs", "p", "q",
                                       "wA", "wg", "widx")] + \
               [("xc", F * MAX_CONTACTS), ("nonfinite", I64)] + \
               [(name, P) for name in ("u0", "v0", "acc0")] + [("room", I64), ("slide", I64)]


MAX_OPEN = 4  # fewin_route.h: FEWIN_MAX_OPEN


class FewinRoute(ctypes.Structure):
    _fields_ = [("n_sections", I64), ("n_windows", I64), ("windows", P), ("sec_start", P), ("sec_end", P),
                ("sec_window", P), ("no_wire", F), ("n_contacts", I64), ("offsets", F * MAX_CONTACTS),
                ("off_max", F), ("x_train", F), ("time", F), ("speed", F), ("unconverged", I64), ("entries", I64),
                ("nonfinite", I64), ("status", P), ("first", I64), ("slot", Fewin * MAX_OPEN),
                ("slot_sec", I64 * MAX_OPEN), ("assign", (I64 * 2) * MAX_CONTACTS),
                ("per", (F * MAX_CONTACTS) * MAX_OPEN), ("warm_sec", I64), ("warm_done", ctypes.c_size_t),
                ("warm_sink", ctypes.c_uint), ("dirty", I64 * MAX_OPEN),
                ("warm_slot", I64), ("rest", I64 * MAX_OPEN)]


def fewin_data(sysw, fe, window, ptr, x_max: float = 1e300) -> FewinData:
    """The C step data of window system `sysw` (assembly.WindowSystem, its static design included):
    pointers to its arrays (`ptr(array, dtype)` keeps each alive), nothing recomputed."""
    d = FewinData()
    line = sysw.line
    d.n, d.nn, d.nd = sysw.n, sysw.mesh.n_nodes, window.window_spans * sysw.droppers_per_span
    d.nps, d.ndps = sysw.nodes_per_span, sysw.droppers_per_span
    d.n_spans, d.spans_behind, d.max_start_span = line.n_spans, window.spans_behind, sysw.max_start_span
    d.max_it, d.nseg = fe.max_slack_iterations, sysw.dropper_law.eb.size
    d.span, d.alpha, d.wave_speed, d.x_max, d.step = (line.span_length, line.damping_alpha, line.wave_speed(), x_max,
                                                      fe.step)
    law = sysw.dropper_law
    st = sysw.statics
    for name, a, t in (("xn", sysw.mesh.x, np.float64), ("drop_c", sysw.drop_c, np.int64),
                       ("drop_m", sysw.drop_m, np.int64), ("kj", sysw.dropper_k, np.float64),
                       ("eb", law.eb, np.float64), ("Fb", law.Fb, np.float64), ("ks", law.ks, np.float64),
                       ("zs_w_full", st.contact[:, 0], np.float64), ("zs_t_full", st.contact[:, 1], np.float64),
                       ("T0_full", st.dropper_tension, np.float64), ("e0_full", sysw.dropper_e0, np.float64),
                       ("seg0_full", sysw.dropper_seg0, np.int64)):
        setattr(d, name, ptr(a, t))
    for (left, right), cfg in sysw.configs.items():
        c, ig = 2 * int(left) + int(right), cfg.integ
        d.a[:] = list(ig.a)
        d.tw_m[c], d.rb_n[c], d.n_dead[c] = cfg.twisted.m, cfg.blocks.c.size, cfg.dead.size
        rb = cfg.blocks
        for name, a, t in (("rb_M", rb.M, np.float64), ("rb_K", rb.K, np.float64), ("rb_c", rb.c, np.float64),
                           ("rb_span", rb.span_of, np.int64), ("tw_L", cfg.twisted.L, np.float64),
                           ("tw_iface", cfg.twisted.iface, np.float64), ("Z", ig.Z, np.float64), ("G", ig.G, np.float64), ("z_lo", ig.z_lo, np.int64),
                           ("z_hi", ig.z_hi, np.int64), ("dw", cfg.dw, np.int64), ("dt", cfg.dt, np.int64),
                           ("dm", cfg.drop_m, np.int64), ("dead", np.append(cfg.dead, -1), np.int64)):
            getattr(d, name)[c] = ptr(a, t)
    d.pinned_ends = int(window.window_ends == "pinned")
    d.dpn, d.bw = sysw.dofs_per_node, cfg.twisted.L.shape[1] - 1
    return d


def compile_library(out_dir) -> Path:
    out = Path(out_dir) / "libfewin.so"
    out.parent.mkdir(parents=True, exist_ok=True)
    try:
        cc = host_compiler()
    except CompilerError as e:
        raise NativeBuildError(str(e)) from None
    cmd = [*cc, "-std=c99", "-O3", "-Wall", "-Wextra", "-Werror", "-pedantic", "-fPIC", "-shared",
           str(SRC / "fewin.c"), str(SRC / "fewin_route.c"), "-o", str(out), "-lm"]
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        raise NativeBuildError(f"{' '.join(cmd)} failed:\n{res.stderr.strip()}")
    return out


def load_library(path) -> ctypes.CDLL:
    lib = ctypes.CDLL(str(path))
    lib.fewin_advance.argtypes = [ctypes.POINTER(Fewin), I64, F, ctypes.POINTER(F)]
    lib.fewin_advance.restype = I64
    lib.fewin_contact_outputs.argtypes = [ctypes.POINTER(Fewin), ctypes.POINTER(F), ctypes.POINTER(F)]
    lib.fewin_contact_outputs.restype = None
    lib.fewin_place.argtypes = [ctypes.POINTER(Fewin), I64]
    lib.fewin_shift.argtypes = [ctypes.POINTER(Fewin)]
    lib.fewin_route_contact.argtypes = [ctypes.POINTER(FewinRoute)] + [ctypes.POINTER(F)] * 4
    lib.fewin_route_contact.restype = ctypes.c_int
    lib.fewin_route_advance.argtypes = [ctypes.POINTER(FewinRoute), I64, F, ctypes.POINTER(F), ctypes.POINTER(F)]
    lib.fewin_route_advance.restype = I64
    return lib


class NativeWindow:
    """The C core on the step data of `model` (an FEWindowCatenary), starting from its current state."""

    def __init__(self, model, lib: ctypes.CDLL, room: int = 0):
        """room: spans the state may slide through before a shift copies it back (fewin.h); 0: every shift
        copies."""
        self.lib, self.model = lib, model
        sysw, w = model.system, model.window
        keep = []  # every array the C side points at stays alive with this object

        def ptr(a, dtype):
            a = np.ascontiguousarray(a, dtype=dtype)
            keep.append(a)
            return a.ctypes.data

        d = fewin_data(sysw, model.params, w, ptr, x_max=model.x_max)
        m = Fewin()
        m.d = d
        m.n_contacts = model.n_contacts
        m.offsets[:model.n_contacts] = list(model.offsets)
        m.off_max = float(model.offsets.max())
        n, nn, nd = d.n, d.nn, d.nd
        slack = room * d.dpn * d.nps
        self.u, self.v, self.acc = (np.concatenate([a, np.zeros(slack)]) for a in (model.u, model.v, model.acc))
        self.seg = model.seg.astype(np.int64).copy()
        self._work = {name: np.zeros(size, dtype=t) for name, size, t in (
            ("zs_w", nn, np.float64), ("zs_t", nn, np.float64), ("T0", nd, np.float64), ("e0", nd, np.float64),
            ("seg0", nd, np.int64), ("rhs", n, np.float64), ("p", n, np.float64), ("q", n, np.float64),
            ("wA", nd * nd, np.float64), ("wg", nd, np.float64), ("widx", nd, np.int64))}
        for name in ("u", "v", "acc", "seg"):
            setattr(m, name, getattr(self, name).ctypes.data)
        m.u0, m.v0, m.acc0, m.room, m.slide = m.u, m.v, m.acc, room, 0
        for name, a in self._work.items():
            setattr(m, name, a.ctypes.data)
        m.time, m.x_train, m.speed = model.time, model.x_train, model.speed
        m.shifts, m.unconverged = model.shifts, model.unconverged_steps
        self._keep = keep
        self.m = m
        self.lib.fewin_place(ctypes.byref(m), model.s0)
        self._forces = (F * MAX_CONTACTS)()
        self._z, self._vz = (F * MAX_CONTACTS)(), (F * MAX_CONTACTS)()

    def advance(self, dt: float, speed: float, forces) -> int:
        n_sub = round(dt / self.m.d.step)
        for k, f in enumerate(forces):
            self._forces[k] = float(f)
        return int(self.lib.fewin_advance(ctypes.byref(self.m), n_sub, float(speed), self._forces))

    def contact_state(self) -> tuple[np.ndarray, np.ndarray]:
        self.lib.fewin_contact_outputs(ctypes.byref(self.m), self._z, self._vz)
        k = self.m.n_contacts
        return np.array(self._z[:k]), np.array(self._vz[:k])

    def state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The window's u, v, acc (copies), wherever they have slid to."""
        k = (self.m.u - self.m.u0) // 8
        n = self.m.d.n
        return tuple(a[k:k + n].copy() for a in (self.u, self.v, self.acc))

    @property
    def s0(self) -> int:
        return int(self.m.s0)

    @property
    def shifts(self) -> int:
        return int(self.m.shifts)


class NativeRouteWindow:
    """The C route window (src/fewin_route.c) on the step data of `windows` (build.route_windows: the
    distinct section window systems and each section's index into them), from rest at x_start."""

    def __init__(self, route, fe, window, windows, sec_window, lib: ctypes.CDLL, *, n_contacts: int = 1,
                 offsets=None, x_start: float, speed: float, no_wire: float):
        self.lib = lib
        keep, seen = [], {}

        def ptr(a, dtype):  # equal arrays of the section windows (their matrices) held once: one copy in the cache
            a = np.ascontiguousarray(a, dtype=dtype)
            key = (a.dtype.str, a.shape, a.tobytes())
            if key not in seen:
                seen[key] = a
                keep.append(a)
            return seen[key].ctypes.data

        # each system's own window (grown behind for the contact points' spread: build.route_windows)
        datas = (FewinData * len(windows))(*[fewin_data(s, fe, s.window, ptr) for s in windows])
        r = FewinRoute()
        r.n_sections, r.n_windows = len(route.sections), len(windows)
        r.windows = ctypes.addressof(datas)
        r.sec_start = ptr([s.start for s in route.sections], np.float64)
        r.sec_end = ptr([s.end for s in route.sections], np.float64)
        r.sec_window = ptr(sec_window, np.int64)
        r.no_wire = no_wire
        offsets = np.zeros(n_contacts) if offsets is None else np.asarray(offsets, dtype=float)
        r.n_contacts = n_contacts
        r.offsets[:n_contacts] = list(offsets)
        r.off_max = float(offsets.max())
        r.x_train, r.speed, r.warm_sec = x_start, speed, -1
        self.status = np.zeros(len(route.sections), dtype=np.int64)
        r.status = self.status.ctypes.data
        n = max(s.n for s in windows)
        nn = max(s.mesh.n_nodes for s in windows)
        nd = max(s.window.window_spans * s.droppers_per_span for s in windows)
        room = max(s.max_start_span for s in windows)
        dps = max(s.dofs_per_node * s.nodes_per_span for s in windows)  # dofs per span
        # scratch of a step (rhs, p, q and the slack system) shared: the windows step one after the other
        shared = {name: np.zeros(size, dtype=t) for name, size, t in (
            ("rhs", n, np.float64), ("p", n, np.float64), ("q", n, np.float64), ("wA", nd * nd, np.float64),
            ("wg", nd, np.float64), ("widx", nd, np.int64))}
        self._work = []
        for i in range(MAX_OPEN):
            w = r.slot[i]
            r.slot_sec[i] = -1
            arrays = {name: np.zeros(size, dtype=t) for name, size, t in (
                ("u0", n + room * dps, np.float64), ("v0", n + room * dps, np.float64),
                ("acc0", n + room * dps, np.float64), ("seg", nd, np.int64), ("zs_w", nn, np.float64),
                ("zs_t", nn, np.float64), ("T0", nd, np.float64), ("e0", nd, np.float64), ("seg0", nd, np.int64))}
            arrays.update(shared)
            for name, a in arrays.items():
                a.fill(0)  # its pages mapped now, not in the step
                setattr(w, name, a.ctypes.data)
            w.u, w.v, w.acc, w.room = w.u0, w.v0, w.acc0, room
            self._work.append(arrays)
        self._keep, self._datas, self.r = keep, datas, r
        self._out = [(F * MAX_CONTACTS)() for _ in range(4)]
        self._f1, self._f2 = (F * MAX_CONTACTS)(), (F * MAX_CONTACTS)()

    def contact_wires(self):
        """(z, vz, z2, vz2, assign) as FERouteWindowCatenary.contact_wires (assign: section indices)."""
        if self.lib.fewin_route_contact(ctypes.byref(self.r), *self._out):
            raise RuntimeError(f"more than {MAX_OPEN} sections under the contact points")
        k = self.r.n_contacts
        z, vz, z2, vz2 = (np.array(o[:k]) for o in self._out)
        assign = np.array([[self.r.assign[i][0], self.r.assign[i][1]] for i in range(k)], dtype=np.int64)
        return z, vz, z2, vz2, assign

    def advance(self, dt: float, speed: float, forces, forces2) -> int:
        n_sub = round(dt / self._datas[0].step)
        for k in range(self.r.n_contacts):
            self._f1[k], self._f2[k] = float(forces[k]), float(forces2[k])
        return int(self.lib.fewin_route_advance(ctypes.byref(self.r), n_sub, float(speed), self._f1, self._f2))

    def open_sections(self) -> list[int]:
        return sorted(int(j) for j in self.r.slot_sec if j >= 0)

    def state(self, j: int):
        """Section j's window: (s0, u, v, acc) copies."""
        i = list(self.r.slot_sec).index(j)
        w, a = self.r.slot[i], self._work[i]
        k = (w.u - w.u0) // 8
        n = w.d.n
        return int(w.s0), a["u0"][k:k + n].copy(), a["v0"][k:k + n].copy(), a["acc0"][k:k + n].copy()
