"""Current-collection statistics of a pantograph-catenary run: pure functions on arrays.

What the quality of current collection is judged by (EN 50317 / EN 50367 / EN 50318, and the
reference paper's section 4.2 and Table 3):

- the contact force low-pass filtered at 20 Hz over the analysis section: mean, standard
  deviation, statistical max/min (mean +- 3 sigma), actual max/min;
- loss of contact: percentage of the analysis section's samples with zero raw (unfiltered) force;
- maximum uplift of the contact wire at the supports (the catenary's `uplift_support` output);
- banded r.m.s. of the force in 0-2 Hz (span passing), 7-18 Hz (dropper passing) and 0-20 Hz: the
  r.m.s. of the band-pass filtered fluctuation about the mean (paper Table 3: "r.m.s. of the
  pass-band filtered signal"; the mean is excluded, so the 0-20 Hz value is the standard deviation
  of the 20 Hz filtered force);
- 1/3-octave band r.m.s. spectra (paper Figures 6, 7) of the force and of the contact point
  displacement.

The signals are sampled in time (the master's communication step), the bands are in Hz: every
function takes the sampling frequency `fs` (Hz). Filters are applied to the whole record and the
analysis section is cut afterwards, so the filters' start and end transients fall outside it.

Parts of a route. Each `[[analysis.window]]` gets the same statistics over its own section (each
pantograph's contact point 1 inside it), its `uplift_at_support_max_mm` the largest support uplift
over every support inside it, ends included (the samples whose `x_support` lies in the window).
With the second contact wire linked (an overlap: wire 1 the lower of the two wires at the contact
point, wire 2 the other) the contact force is the total on both wires, loss of contact counts the
samples where that total is 0, and each section adds the force on each wire (raw, unfiltered: a
wire's force starts and stops within a span). In each overlap the wires are named by their section
(`overlap_stats`, `outgoing_is_wire1`): outgoing and incoming, and the handover is the first position where the incoming
wire's force exceeds the outgoing one's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import fft as sp_fft, signal

from . import schema

LOWPASS_HZ = 20.0  # EN 50317/50318 contact force filter
# Butterworth order per pass; filtfilt squares the magnitude and cancels the phase. Order 8 keeps the
# dropper-passing band intact under the 20 Hz low-pass (-0.2 % amplitude at 15 Hz; order 4 would take 7 %)
FILTER_ORDER = 8
BANDS_HZ = {"rms_0_2_N": (0.0, 2.0), "rms_7_18_N": (7.0, 18.0), "rms_0_20_N": (0.0, 20.0)}



def filter_description(order: int = FILTER_ORDER) -> str:
    return (f"Butterworth low-pass {LOWPASS_HZ:g} Hz, order {order}, zero-phase (scipy.signal.sosfiltfilt, "
            f"forward-backward: effective order {2 * order}, no phase shift), applied to the whole record "
            f"before cutting the analysis section; banded r.m.s. = r.m.s. of the zero-phase Butterworth "
            f"band-pass (order {order}) of the force minus its mean (low-pass for bands starting at 0 Hz)")


FILTER_DESCRIPTION = filter_description()

STAT_KEYS = ("mean_N", "std_N", "stat_max_N", "stat_min_N", "max_N", "min_N", "loss_of_contact_pct",
             "rms_0_2_N", "rms_7_18_N", "rms_0_20_N")


class StatsError(ValueError):
    """Input that the statistics cannot be computed from; the message says which and why."""


def _check_fs(fs: float, f_high: float) -> None:
    if not (np.isfinite(fs) and fs > 0):
        raise StatsError(f"sampling frequency fs = {fs!r} Hz must be a finite positive number")
    if f_high >= fs / 2:
        raise StatsError(f"filter frequency {f_high} Hz must be below the Nyquist frequency fs/2 = {fs / 2} Hz")


def _check_order(order) -> None:
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or not 1 <= order <= 20:
        raise StatsError(f"filter order = {order!r} must be a whole number 1..20")


def _filtfilt(sos: np.ndarray, x: np.ndarray, fs: float, f_edge: float) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    # odd (point-symmetric) padding over a few periods of the lowest band edge keeps the start and
    # end transients of the filter short; a record shorter than that is padded with what there is
    padlen = min(int(round(4 * fs / f_edge)), max(x.size - 1, 0))
    return signal.sosfiltfilt(sos, x, padtype="odd", padlen=padlen)


def lowpass(x: np.ndarray, fs: float, f_cut: float = LOWPASS_HZ, order: int = FILTER_ORDER) -> np.ndarray:
    """Zero-phase Butterworth low-pass of x (sampled at fs Hz) at f_cut Hz."""
    _check_fs(fs, f_cut)
    sos = signal.butter(order, f_cut, btype="lowpass", fs=fs, output="sos")
    return _filtfilt(sos, x, fs, f_cut)


def bandpass(x: np.ndarray, fs: float, f_low: float, f_high: float, order: int = FILTER_ORDER) -> np.ndarray:
    """Zero-phase Butterworth band-pass of x in [f_low, f_high] Hz; a low-pass when f_low == 0."""
    if not (0 <= f_low < f_high):
        raise StatsError(f"band [{f_low}, {f_high}] Hz: need 0 <= low < high")
    if f_low == 0:
        return lowpass(x, fs, f_high, order)
    _check_fs(fs, f_high)
    sos = signal.butter(order, [f_low, f_high], btype="bandpass", fs=fs, output="sos")
    return _filtfilt(sos, x, fs, f_low)


def band_rms(x: np.ndarray, fs: float, f_low: float, f_high: float, mask: np.ndarray | None = None,
             order: int = FILTER_ORDER) -> float:
    """r.m.s. of the band-pass filtered fluctuation of x (mean removed) over the samples in mask."""
    x = np.asarray(x, dtype=float)
    sel = slice(None) if mask is None else mask
    y = bandpass(x - np.mean(x[sel]), fs, f_low, f_high, order)[sel]
    return float(np.sqrt(np.mean(y**2)))


def third_octave_bands(f_min: float = 0.5, f_max: float = 50.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Base-10 1/3-octave bands (IEC 61260): centres 10^(n/10) Hz with edges at centre * 10^(+-1/20),
    for the bands whose centre lies in [f_min, f_max]. Returns (centre, lower, upper) in Hz."""
    n = np.arange(np.ceil(10 * np.log10(f_min) - 1e-9), np.floor(10 * np.log10(f_max) + 1e-9) + 1)
    centre = 10.0 ** (n / 10.0)
    return centre, centre * 10 ** (-1 / 20), centre * 10 ** (1 / 20)


def third_octave_rms(x: np.ndarray, fs: float, f_min: float = 0.5, f_max: float = 50.0
                     ) -> tuple[np.ndarray, np.ndarray]:
    """1/3-octave band r.m.s. spectrum of x (mean removed): (band centres Hz, r.m.s. per band).

    Band r.m.s. = sqrt of the power spectral density integrated over the band (Parseval), from a
    Hann-windowed periodogram of the whole record, zero-padded so that even the narrowest band
    spans several frequency points (a record of a few seconds resolves only fs/N ~ 0.2 Hz, wider
    than the lowest bands: padding interpolates the spectrum, it cannot sharpen it).
    """
    x = np.asarray(x, dtype=float)
    if x.size < 8:
        raise StatsError(f"1/3-octave spectrum needs at least 8 samples, got {x.size}")
    _check_fs(fs, f_max * 10 ** (1 / 20))
    narrowest = f_min * (10 ** (1 / 20) - 10 ** (-1 / 20))
    # a length with small prime factors only (the same as max(x.size, 2^k) up to 2^k samples): an
    # FFT of a length with large prime factors takes several times the memory and time
    nfft = sp_fft.next_fast_len(max(x.size, 1 << int(np.ceil(np.log2(8 * fs / narrowest)))), real=True)
    f, pxx = signal.periodogram(x, fs=fs, window="hann", nfft=nfft, detrend="constant", scaling="density")
    df = f[1] - f[0]
    centre, lo, hi = third_octave_bands(f_min, f_max)
    rms = np.array([np.sqrt(np.sum(pxx[(f >= a) & (f < b)]) * df) for a, b in zip(lo, hi)])
    return centre, rms


@dataclass(frozen=True)
class ForceStats:
    mean_N: float
    std_N: float
    stat_max_N: float
    stat_min_N: float
    max_N: float
    min_N: float
    loss_of_contact_pct: float
    rms_0_2_N: float
    rms_7_18_N: float
    rms_0_20_N: float

    def as_dict(self) -> dict:
        return {k: float(getattr(self, k)) for k in STAT_KEYS}


def force_stats(force: np.ndarray, fs: float, mask: np.ndarray | None = None, order: int = FILTER_ORDER
                ) -> ForceStats:
    """Statistics of one pantograph's contact force (N, raw, sampled at fs Hz) over the samples in mask
    (the analysis section; None = all), with Butterworth filters of `order` per pass."""
    force = np.asarray(force, dtype=float)
    if force.ndim != 1 or force.size < 2:
        raise StatsError(f"contact force must be a 1-d record of at least 2 samples, got shape {force.shape}")
    if not np.all(np.isfinite(force)):
        raise StatsError("contact force contains NaN or inf samples")
    if mask is None:
        mask = np.ones(force.size, dtype=bool)
    mask = np.asarray(mask, dtype=bool)
    if mask.shape != force.shape:
        raise StatsError(f"mask shape {mask.shape} differs from the force record's {force.shape}")
    if mask.sum() < 2:
        raise StatsError(f"the analysis section holds {int(mask.sum())} samples; it needs at least 2")
    _check_order(order)
    filt = lowpass(force, fs, order=order)[mask]
    mean, std = float(np.mean(filt)), float(np.std(filt))
    raw = force[mask]
    loss = 100.0 * float(np.mean(raw <= 0.0))
    bands = {key: band_rms(force, fs, lo, hi, mask, order) for key, (lo, hi) in BANDS_HZ.items()}
    return ForceStats(mean_N=mean, std_N=std, stat_max_N=mean + 3 * std, stat_min_N=mean - 3 * std,
                      max_N=float(np.max(filt)), min_N=float(np.min(filt)), loss_of_contact_pct=loss, **bands)


def uplift_max_mm(uplift_support: np.ndarray, mask: np.ndarray | None = None) -> float:
    """Maximum uplift of the contact wire at the supports (mm) from the catenary's uplift_support (m)."""
    u = np.asarray(uplift_support, dtype=float)
    u = u if mask is None else u[np.asarray(mask, dtype=bool)]
    if u.size == 0:
        raise StatsError("no uplift samples in the analysis section")
    return 1000.0 * float(np.max(u))


# --- the spread of a statistic over runs perturbed at round-off level ---------------------------

UPLIFT_KEY = "uplift_at_support_max_mm"


def spread(runs: list[dict]) -> dict:
    """The spread of every statistic over the stats.json dicts of runs that differ only at round-off
    level (`catenary-hil run --spread N`): {pantograph: {key: {min, max, std, half_range}}, and
    uplift_at_support_max_mm: {...}, 'runs': N}. half_range = (max - min) / 2: the digits of the
    statistic below it carry no information."""
    if not runs:
        raise StatsError("the spread needs at least one run")

    def of(values) -> dict:
        v = np.asarray(values, dtype=float)
        return {"min": float(v.min()), "max": float(v.max()), "std": float(v.std(ddof=1)) if v.size > 1 else 0.0,
                "half_range": float(0.5 * (v.max() - v.min()))}

    panto = [k for k in runs[0] if isinstance(runs[0][k], dict) and "mean_N" in runs[0][k]]
    out = {p: {k: of([r[p][k] for r in runs]) for k in STAT_KEYS} for p in panto}
    if all(UPLIFT_KEY in r for r in runs):
        out[UPLIFT_KEY] = of([r[UPLIFT_KEY] for r in runs])
    out["runs"] = len(runs)
    return out


def with_spread(value: float, half_range: float | None, width: int = 14) -> str:
    """`value` to two decimals, and `+- half_range` (two significant digits) when there is a spread."""
    if half_range is None:
        return f"{value:>{width}.2f}"
    return f"{value:>{width}.2f} +- {half_range:<8.2g}"


LABELS = {"mean_N": "mean (N)", "std_N": "std dev (N)", "stat_max_N": "stat. max m+3s (N)",
          "stat_min_N": "stat. min m-3s (N)", "max_N": "actual max (N)", "min_N": "actual min (N)",
          "loss_of_contact_pct": "loss of contact (%)", "rms_0_2_N": "r.m.s. 0-2 Hz (N)",
          "rms_7_18_N": "r.m.s. 7-18 Hz (N)", "rms_0_20_N": "r.m.s. 0-20 Hz (N)"}


def format_table(stats: dict) -> str:
    """The statistics of stats.json as a text table: one column per pantograph; with a `spread`
    entry (run --spread N) each value followed by +- half the range over the perturbed runs."""
    panto = [k for k in stats if isinstance(stats[k], dict) and "mean_N" in stats[k]]
    sp = stats.get("spread")

    def half(p, key):
        entry = (sp or {}).get(p, {}).get(key) if p else (sp or {}).get(UPLIFT_KEY)
        return None if entry is None else entry["half_range"]

    w = len("max uplift at support (mm)") + 2
    cw = 26 if sp else 14
    lines = ["".join([f"{'':<{w}}"] + [f"{p:>14}" + " " * (cw - 14) for p in panto])]
    for key, label in LABELS.items():
        lines.append("".join([f"{label:<{w}}"] + [with_spread(stats[p][key], half(p, key)).ljust(cw)
                                                  for p in panto]).rstrip())
    for key in WIRE_KEYS:  # with the second wire
        if panto and all(key in stats[p] for p in panto):
            lines.append("".join([f"{WIRE_LABELS[key]:<{w}}"] + [f"{stats[p][key]:>14.2f}".ljust(cw)
                                                                 for p in panto]).rstrip())
    if UPLIFT_KEY in stats:
        lines.append(f"{'max uplift at support (mm)':<{w}}{with_spread(stats[UPLIFT_KEY], half(None, None))}"
                     .rstrip())
    if sp:
        lines.append(f"+-: half the range over {sp['runs']} runs perturbed at round-off level "
                     f"({sp.get('perturbation', 'the initial state and a parameter in its last bits')})")
    lines += _parts_table(stats, panto, w)
    if "analysis" in stats:
        a = stats["analysis"]
        lines.append(f"analysis section {a['x_from_m']:.1f} - {a['x_to_m']:.1f} m of pantograph 1, "
                     f"{a['samples']} samples at {a['fs_Hz']:g} Hz")
    if "filter" in stats:
        lines.append(f"filter: {stats['filter']}")
    return "\n".join(lines)


WINDOW_ROWS = ("mean_N", "std_N", "max_N", "min_N", "loss_of_contact_pct", "rms_0_2_N", "rms_7_18_N", "rms_0_20_N")


def _parts_table(stats: dict, panto: list[str], w: int) -> list[str]:
    """The lines of the analysis windows (a column per pantograph) and of each overlap's handover."""
    lines = []
    names = list(dict.fromkeys(n for p in panto for n in stats[p].get("windows", {})))
    for name in names:
        per = [stats[p].get("windows", {}).get(name) for p in panto]
        lines.append(f"window {name} ({per[0]['samples'] if per[0] else 0} samples of pantograph 1):")
        keys = [k for k in WINDOW_ROWS + WIRE_KEYS + (UPLIFT_KEY,) if any(d is not None and k in d for d in per)]
        for key in keys:
            label = LABELS.get(key) or WIRE_LABELS[key]
            cells = [f"{d[key]:>14.2f}" if d is not None and d.get(key) is not None else f"{'-':>14}" for d in per]
            lines.append(f"  {label:<{w - 2}}" + "".join(cells))
    for p in panto:
        for ov in stats[p].get("overlaps", []):
            at = "none" if ov["handover_m"] is None else f"{ov['handover_m']:.2f} m"
            lines.append(f"{p}: overlap {ov['outgoing']} -> {ov['incoming']} "
                         f"({ov['x_from_m']:g} - {ov['x_to_m']:g} m): "
                         f"handover at {at}; mean force on {ov['outgoing']} {ov['outgoing_mean_N']:.1f} N, on "
                         f"{ov['incoming']} {ov['incoming_mean_N']:.1f} N")
    return lines


WIRE_LABELS = {"wire1_mean_N": "wire 1 mean, raw (N)", "wire1_max_N": "wire 1 max, raw (N)",
               "wire2_mean_N": "wire 2 mean, raw (N)", "wire2_max_N": "wire 2 max, raw (N)",
               UPLIFT_KEY: "max uplift at support (mm)"}


# --- statistics of a run --------------------------------------------------------------------

def sampling_frequency(t: np.ndarray) -> float:
    """fs (Hz) of a record sampled at a fixed step, or StatsError."""
    if t.size < 3:
        raise StatsError(f"the run holds {t.size} samples; too short for statistics")
    dt = np.diff(t)
    fs = 1.0 / float(np.median(dt))
    if np.max(np.abs(dt - 1 / fs)) > 1e-6 / fs:
        raise StatsError("samples are not equally spaced in time; the filters need a fixed step")
    return fs


# --- parts of a route: windows, the force on each wire, the handover ---------------------------

WIRE_KEYS = ("wire1_mean_N", "wire1_max_N", "wire2_mean_N", "wire2_max_N")


def wire_stats(force1: np.ndarray, force2: np.ndarray, mask: np.ndarray) -> dict:
    """Mean and largest raw force on wire 1 (the lower at the contact point) and wire 2 over mask (N)."""
    f1, f2 = np.asarray(force1, dtype=float)[mask], np.asarray(force2, dtype=float)[mask]
    return {"wire1_mean_N": float(np.mean(f1)), "wire1_max_N": float(np.max(f1)),
            "wire2_mean_N": float(np.mean(f2)), "wire2_max_N": float(np.max(f2))}


def window_uplift_mm(uplift_support: np.ndarray, x_support: np.ndarray, x_from: float, x_to: float,
                     tol: float = 1e-3) -> float | None:  # tol: fmus/common/route.MAST_TOLERANCE
    """Largest support uplift (mm) over every support in [x_from, x_to], ends included (within tol m):
    the catenary's uplift_support over the samples whose x_support lies there; None for a window
    with no support inside (shorter than a span)."""
    xs = np.asarray(x_support, dtype=float)
    sel = (xs >= x_from - tol) & (xs <= x_to + tol)
    return uplift_max_mm(uplift_support, sel) if sel.any() else None


def outgoing_is_wire1(wires: dict, sel: np.ndarray, outgoing_lower_at_entry: bool, dt: float) -> np.ndarray:
    """Per sample of sel (in time order), whether wire 1 (the lower) is the outgoing section's wire.

    The two wires of an overlap cross once their heights meet; the catenary's outputs name them
    lower and other, so the sections are followed through the crossing: at the overlap's entry by
    the route's design (`outgoing_lower_at_entry`), then at each sample the assignment whose heights
    are nearer the ones each wire had a sample before moved on by its velocity (vz, vz2)."""
    idx = np.flatnonzero(sel)
    z, z2, vz, vz2 = (np.asarray(wires[n], dtype=float)[idx] for n in ("z", "z2", "vz", "vz2"))
    out = np.empty(idx.size, dtype=bool)
    if idx.size == 0:
        return out
    first = bool(outgoing_lower_at_entry)
    out[0] = first
    zo, vo, zi, vi = (z[0], vz[0], z2[0], vz2[0]) if first else (z2[0], vz2[0], z[0], vz[0])
    for j in range(1, idx.size):
        po, pi = zo + vo * dt, zi + vi * dt
        keep = abs(z[j] - po) + abs(z2[j] - pi) <= abs(z2[j] - po) + abs(z[j] - pi)
        out[j] = keep
        zo, vo, zi, vi = (z[j], vz[j], z2[j], vz2[j]) if keep else (z2[j], vz2[j], z[j], vz[j])
    return out


def handover(x: np.ndarray, f_out: np.ndarray, f_in: np.ndarray) -> float | None:
    """First position where the incoming wire's force exceeds the outgoing one's (m, linear between
    the two samples around it), or None when it never does. A force below 0 (a measured force where
    contact is lost) counts as 0: no contact is no handover."""
    d = np.maximum(np.asarray(f_in, dtype=float), 0.0) - np.maximum(np.asarray(f_out, dtype=float), 0.0)
    above = np.flatnonzero(d > 0)
    if above.size == 0:
        return None
    j = int(above[0])
    if j == 0:
        return float(x[0])
    return float(x[j - 1] + (x[j] - x[j - 1]) * (0.0 - d[j - 1]) / (d[j] - d[j - 1]))


def _lower_at(section: dict, x: float) -> float:
    """A section's contact-wire design height offset at x (linear between its supports)."""
    return float(np.interp(x, section["supports_m"], section["height_offset_m"]))


def overlap_stats(sig: schema.Signals, route: dict, dt: float) -> list[dict]:
    """Per overlap of the route that the pantograph's first strip passed: the outgoing and incoming
    sections, the handover position, and the mean and largest raw force of that strip on each."""
    secs = {s["name"]: s for s in route["sections"]}
    w, out = sig.wires, []
    for ov in route["overlaps"]:
        a, b = ov["x_from_m"], ov["x_to_m"]
        sel = (sig.x >= a) & (sig.x <= b)
        if sel.sum() < 2:
            continue
        entry = float(sig.x[sel][0])
        lower = _lower_at(secs[ov["outgoing"]], entry) <= _lower_at(secs[ov["incoming"]], entry)
        o1 = outgoing_is_wire1(w, sel, lower, dt)
        f1, f2 = w["f1"][sel], w["f2"][sel]
        f_out, f_in = np.where(o1, f1, f2), np.where(o1, f2, f1)
        out.append({**ov, "samples": int(sel.sum()), "handover_m": handover(sig.x[sel], f_out, f_in),
                    "outgoing_mean_N": float(np.mean(f_out)), "outgoing_max_N": float(np.max(f_out)),
                    "incoming_mean_N": float(np.mean(f_in)), "incoming_max_N": float(np.max(f_in))})
    return out


def _section_stats(sig: schema.Signals, fs: float, mask: np.ndarray, order: int) -> dict:
    st = force_stats(sig.force, fs, mask, order).as_dict()
    if sig.force2 is not None:
        st.update(wire_stats(sig.force1, sig.force2, mask))
    return st


def analyse(data, meta: dict, order: int = FILTER_ORDER) -> dict:
    """Statistics of a run (data: orchestrator.analysis.results.read or read_columns, with at least the
    columns of schema.columns_for_statistics; meta: read_meta): the stats.json content.

    Per pantograph p (keys 'pantograph1', ...): its contact force is the sum of its strips'
    forces; the analysis section is where its own first strip's contact point lies inside
    [x_from_m, x_to_m]. The support uplift is the line's, over pantograph 1's section.
    """
    fs = sampling_frequency(np.asarray(data[schema.TIME]))
    support = _support(data, meta)
    per = {p: _pantograph(schema.pantograph_signals(data, meta, p), meta, p, fs, order, data[schema.UPLIFT], support)
           for p in schema.pantographs(meta)}
    return _assemble(per, data[schema.UPLIFT], meta, fs, order)


def _support(data, meta: dict):
    """The catenary's x_support where the windows need it, else None."""
    return np.asarray(data[schema.SUPPORT], dtype=float) if schema.windows(meta) else None


def _pantograph(sig: schema.Signals, meta: dict, p: int, fs: float, order: int, uplift=None,
                x_support=None) -> dict:
    if sig.mask.sum() < 2:
        a, b = schema.section(meta)
        raise StatsError(f"pantograph {p} has {int(sig.mask.sum())} samples in the analysis section {a} - {b} m "
                         f"(run stopped with its contact point at x = {float(sig.x[-1]):.1f} m)")
    st = _section_stats(sig, fs, sig.mask, order)
    wins = {}
    for name, a, b in schema.windows(meta):
        mask = (sig.x >= a) & (sig.x <= b)
        if mask.sum() < 2:
            raise StatsError(f"pantograph {p} has {int(mask.sum())} samples in analysis window {name!r} {a:g} - "
                             f"{b:g} m (run stopped with its contact point at x = {float(sig.x[-1]):.1f} m)")
        wins[name] = {**_section_stats(sig, fs, mask, order), "samples": int(mask.sum())}
        if p == 1:  # the catenary's support uplift follows contact point 1, pantograph 1's first strip
            wins[name][UPLIFT_KEY] = window_uplift_mm(uplift, x_support, a, b)
    if wins:
        st["windows"] = wins
    if sig.wires is not None and meta.get("route"):
        st["overlaps"] = overlap_stats(sig, meta["route"], 1.0 / fs)
    return {"stats": st, "mask": sig.mask}


def _assemble(per: dict, uplift, meta: dict, fs: float, order: int) -> dict:
    a, b = schema.section(meta)
    first = per[min(per)]["mask"]
    out = {schema.role("pantograph", p): r["stats"] for p, r in per.items()}
    out["uplift_at_support_max_mm"] = uplift_max_mm(uplift, first)
    out["analysis"] = {"x_from_m": a, "x_to_m": b, "samples": int(first.sum()), "fs_Hz": fs}
    out["filter"] = filter_description(order)
    return out


def _spectrum(sig: schema.Signals, fs: float, f_min: float, f_max: float) -> dict:
    fc, force = third_octave_rms(sig.force[sig.mask], fs, f_min, f_max)
    _, z = third_octave_rms(sig.z[sig.mask], fs, f_min, f_max)
    return {"f_Hz": fc, "force_N": force, "z_m": z}


def spectra(data, meta: dict, f_min: float = 0.5, f_max: float = 50.0) -> dict:
    """1/3-octave band r.m.s. spectra over the analysis section, per pantograph: contact force (N)
    and contact point displacement (m, the wire height at its first strip)."""
    fs = 1.0 / float(np.median(np.diff(data[schema.TIME])))
    return {schema.role("pantograph", p): _spectrum(schema.pantograph_signals(data, meta, p), fs, f_min, f_max)
            for p in schema.pantographs(meta)}


def of_folder(folder, order: int = FILTER_ORDER, f_min: float = 0.5, f_max: float = 50.0) -> tuple[dict, dict]:
    """(statistics, spectra) of a results folder, as analyse() and spectra() give them, reading
    from its record one pantograph's columns at a time: post-processing holds a few columns,
    never the record."""
    from . import results
    meta = results.read_meta(folder)
    fs = sampling_frequency(results.read_columns(folder, [schema.TIME])[schema.TIME])
    per, spec = {}, {}
    uplift = results.read_columns(folder, [schema.UPLIFT])[schema.UPLIFT]
    support = _support(results.read_columns(folder, [schema.SUPPORT]), meta) if schema.windows(meta) else None
    for p in schema.pantographs(meta):
        c = schema.pantograph_columns(meta, p)
        sig = schema.pantograph_signals(results.read_columns(folder, c["force"] + [c["x"], c["z"]] +
                                                             schema.wire_columns(c)), meta, p)
        per[p] = _pantograph(sig, meta, p, fs, order, uplift, support)
        spec[schema.role("pantograph", p)] = _spectrum(sig, fs, f_min, f_max)
        del sig
    return _assemble(per, uplift, meta, fs, order), spec
