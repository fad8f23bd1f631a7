"""`catenary-hil paper --sweep`: convergence of the real-time modal catenary towards the FE reference
as the modal bases (Nc, Nm) and the window (number of spans) grow, past the paper's 190
coordinates (Facchinetti et al. 2013, sec. 4 and Table 2 were limited by their real-time board).

For each configuration (n_spans, Nc, Nm, shift) one coupled run of the paper study (orchestrator.study.paper:
C270, 3-mass pantograph, 300 km/h, same analysis section) goes through the master; its banded
r.m.s. of the contact force (0-2, 7-18, 0-20 Hz) is compared with the FE run's. Beside each, the
time per step of the modal catenary, measured serially after the pool so runs do not disturb each
other: the numba kernel alone (ModalCatenary.advance_steps, best of 3) and its shift step alone, the
pythonfmu FMU's doStep in a short coupled run through the master, and (series spans, limit,
absorbing) the native C FMU built for the configuration, its median doStep and its shift step
alone through fmpy. A configuration
whose semi-implicit step is beyond its stability bound at 0.5 ms is refused by the model and
reported as such (it cannot run in real time at the HIL rig's 2 kHz whatever the CPU).

Series (each varies one thing):
- "Nc": 3 spans, Nm = 75, Nc grows from the paper's 115;
- "Nm": 3 spans, Nc fixed, Nm grows from 50;
- "spans": 3, 4, 5 spans at two fixed coordinate densities (minimum wavelengths, eq. 9);
- "limit": 5 spans, Nc = Nm growing to the largest model stable at a 0.5 ms step (the
  semi-implicit step's bound, about Nc + Nm = 2600 here) and one beyond it; the shift step's
  O(N^2) projection leaves the 0.5 ms budget well before (sweep.md);
- "absorbing": 3, 4 and 5 spans at growing bases with the modal model's absorbing window ends
  (shift_scheme 'absorbing', in the pythonfmu and the native build), where rt-best is sought;
- "window": the FE moving-window catenary (fmus/catenary_fe_window: the FE reference's own
  discretisation on a window of whole spans) for a few (window spans, spans ahead, element length),
  its errors (and that of the force's standard deviation) and its native C build's doStep.

`rt-best` is chosen among the modal configurations that are stable at 0.5 ms and whose kernel and
FMU steps fit the 0.5 ms budget here, the shift step included (its projection costs O(N^2)), in the
numba kernel, the pythonfmu FMU and, where timed, the native C FMU: the smallest (Nc + Nm) whose
error to the FE is within the 2 % goal in every band; if none reaches it, the one with the smallest
largest band error (`goal_met` false, and the markdown says so). Output: DIR/sweep/sweep.json,
sweep.md, sweep.png.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from fmus import registry

from ..cosim import steptime
from . import executor, jobs, paper

BUDGET_US = 500.0  # the paper's 0.5 ms real-time step (2 kHz HIL rig)
NATIVE_SERIES = ("spans", "limit", "absorbing", "window")  # native build timed for these (a C build each, about 5 s)
# the native FMU of a catenary model (fmus/registry.py), by its word: modal, fe-window
NATIVE_FMUS = {m.word: registry.fmu_name("catenary", m.native) for m in registry.models("catenary")
               if m.native is not None and m.native != m.word}
MODAL_PRESET = "3s-75-115"  # the modal configurations' base preset (C270)
GOAL_PCT = 2.0  # rt-best: the largest error to the FE (%) in any band (0-2, 7-18, 0-20 Hz)


@dataclass(frozen=True)
class Config:
    series: str
    n_spans: int
    nc: int
    nm: int
    shift: str = "tum"
    scheme: str = "classic"  # the modal model's shift_scheme (classic, absorbing)
    model: str = "modal"  # the catenary model (orchestrator.scenario.CATENARY_FMUS): modal or fe-window
    ahead: int = 0  # fe-window: whole spans of the window ahead of the leading contact point's span
    element: float = 0.0  # fe-window: largest beam element (m)

    @property
    def preset(self) -> str | None:
        return MODAL_PRESET if self.model == "modal" else None

    @property
    def label(self) -> str:
        if self.model == "fe-window":
            return f"win{self.n_spans}-{self.ahead}-{self.element:g}m"
        return (f"{self.n_spans}s-{self.nm}-{self.nc}" + ("" if self.shift == "tum" else f"-{self.shift}")
                + ("" if self.scheme == "classic" else f"-{self.scheme}"))

    def parameters(self) -> dict:
        if self.model == "fe-window":
            return {"window_spans": self.n_spans, "spans_ahead": self.ahead, "element_length": self.element}
        p = {"window_spans": self.n_spans, "n_modes_contact": self.nc, "n_modes_messenger": self.nm, "shift": self.shift}
        if self.scheme != "classic":  # set only when asked: an FMU without the parameter still runs classic
            p["shift_scheme"] = self.scheme
        return p

    def wavelengths(self, span: float) -> tuple[float, float]:
        """(lambda_c_min, lambda_m_min) in m, paper eq. 9 (None for the FE window)."""
        if self.model != "modal":
            return None, None
        return 2 * self.n_spans * span / self.nc, 2 * self.n_spans * span / self.nm


def default_configs(span: float = 57.0, reduced: bool = False) -> list[Config]:
    cfgs = []
    ncs = (115, 171, 228, 342, 456, 570, 684) if not reduced else (115, 228, 456)
    cfgs += [Config("Nc", 3, nc, 75) for nc in ncs]
    nms = (50, 75, 114, 171, 228, 342) if not reduced else (50, 114, 228)
    cfgs += [Config("Nm", 3, 456, nm) for nm in nms]
    for lc, lm in ((2.97, 4.56), (1.0, 1.5)):  # the paper's 3s-75-115 densities, and a finer one
        for ns in (3, 4, 5):
            cfgs.append(Config("spans", ns, int(round(2 * ns * span / lc)), int(round(2 * ns * span / lm))))
    # towards the largest model stable at 0.5 ms: 5 spans, both wires at the same wavelength, up to the
    # semi-implicit step's bound (about lambda 0.44 m here); the shift step's time is measured on the way
    lams = (1.0, 0.75, 0.6, 0.5, 0.44) if not reduced else (1.0, 0.5)
    cfgs += [Config("limit", 5, int(round(10 * span / lam)), int(round(10 * span / lam))) for lam in lams]
    cfgs.append(Config("limit", 5, 1520, 1520))  # beyond the bound: reported as refused
    # the modal model's absorbing window ends (fmus/catenary_modal/README.md, "Shift schemes")
    absorbing = ((3, 115, 75), (3, 342, 228), (5, 570, 380)) if reduced else (
        (3, 115, 75), (3, 342, 228), (3, 456, 304), (4, 304, 203), (4, 456, 304), (4, 570, 380), (4, 684, 456),
        (5, 380, 253), (5, 570, 380))
    cfgs += [Config("absorbing", ns, nc, nm, scheme="absorbing") for ns, nc, nm in absorbing]
    # the FE moving window (benchmarks/bench_fe_window.py --sweep recommends 7 spans, 3 ahead, 0.25 m)
    cfgs += [Config("window", ns, 0, 0, model="fe-window", ahead=na, element=h)
             for ns, na, h in ((5, 2, 0.25), (7, 3, 0.25), (7, 3, 0.5))]
    return cfgs


def kernel_step_us(cfg: Config, line: str = "c270", steps: int = 2000, repeats: int = 3) -> dict:
    """Time per step (us) of the modal kernel alone, best of `repeats` runs of `steps` (shifts
    included, spread over the steps), and of the shift step alone (best of 5 from a saved state:
    the projection is O(N^2), the worst step a real-time loop must fit); or why it cannot step at 0.5 ms."""
    from fmus.catenary_modal.model import ModalCatenary
    from fmus.catenary_modal.parameters import ModalParameterError, ModalParameters

    try:
        m = ModalCatenary(ModalParameters.preset("3s-75-115", line=line, **cfg.parameters()))
    except ModalParameterError as e:
        return {"kernel_us": None, "shift_us": None, "stable": False, "reason": str(e)}
    m.set_speed(300 / 3.6)
    m.set_forces([150.0])
    m.advance_steps(10)  # compile / warm caches
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        m.advance_steps(steps)
        best = min(best, (time.perf_counter() - t0) / steps)
    shift = np.nan
    before = m.n_shifts
    for _ in range(int(2 * m.params.span / (m.params.step * 300 / 3.6)) + 2):  # at most two spans of steps
        state = m.get_state()
        m.advance_steps(1)
        if m.n_shifts != before:
            shift = np.inf
            for _ in range(5):
                m.set_state(state)
                t0 = time.perf_counter()
                m.advance_steps(1)
                shift = min(shift, time.perf_counter() - t0)
            break
    return {"kernel_us": 1e6 * best, "shift_us": 1e6 * shift if np.isfinite(shift) else None, "stable": True,
            "step_bound_ms": 1e3 * m.step_bound}


def fmu_step_us(cfg: Config, fmus: dict, out: Path, study: paper.Study) -> float | None:
    """doStep time (us) of the pythonfmu modal FMU in a short coupled run through the master, run
    alone (the pool's runs share the cores, so their doStep
    times are not the FMU's)."""
    short = replace(study, lead_spans=1, analysis_spans=2)
    sc = paper.scenario(short, cfg.label, cfg.model, cfg.preset, cfg.parameters())
    try:
        r = jobs.scenario_job(sc, str(out), fmus, loop="master")
    except RuntimeError:  # the run did not complete: no time to report
        return None
    return r["fmu_doStep_us"].get("catenary")


def native_step_us(cfg: Config, out: Path, line: str = "c270") -> dict:
    """doStep time (us) of the native C build of the configuration (catenary_modal_native.fmu, or
    catenary_fe_window_native.fmu for the FE window, built with it, `fmus.build.build_one`), through
    fmpy's ctypes calls, on the FMU's own default experiment (a contact force moving at 300 km/h):
    the median regular step up to the first shift, and the shift step alone (best of 5 from the FMU
    state saved just before it). The modal shift's step index comes from the numba model, which
    shifts on the same step; the window's is the step on which contact point 1 passes a support
    (found by a first run of the FMU, reading contact[1].x and x_support)."""
    from fmus import build

    try:
        path = build.build_one(NATIVE_FMUS[cfg.model], out, force=False, preset=cfg.preset,
                               overrides=cfg.parameters())
    except Exception as e:  # a configuration the native build refuses is reported, not fatal
        return {"native_median_us": None, "native_shift_us": None, "native_reason": f"{type(e).__name__}: {e}"}
    k = None
    if cfg.model == "modal":
        from fmus.catenary_modal.model import ModalCatenary
        from fmus.catenary_modal.parameters import ModalParameters

        m = ModalCatenary(ModalParameters.preset(MODAL_PRESET, line=line, **cfg.parameters()))
        m.set_speed(300 / 3.6)
        m.set_forces([120.0])
        k = 0
        while m.n_shifts == 0 and k < 10_000:
            m.advance_steps(1)
            k += 1
    fmu = steptime.open_fmu(path, name=cfg.label, unzip=Path(out) / "unzipped")
    try:
        if k is None:  # the first step on which contact point 1 passes a support
            x, xs = fmu.get(["contact[1].x", "x_support"])
            for i in range(1, 20_000):
                fmu.advance()
                x_new, xs_new = fmu.get(["contact[1].x", "x_support"])
                if x < xs <= x_new:
                    k = i
                    break
                x, xs = x_new, xs_new
            else:
                raise RuntimeError("contact point 1 passed no support in 10 s")
            fmu.reset()
        times = fmu.times(k - 1) if k > 1 else np.array([np.nan])
        shift = fmu.from_state(5)
    finally:
        fmu.close()
    return {"native_median_us": 1e6 * float(np.median(times)), "native_shift_us": 1e6 * shift}


STD_KEY = "std_N"  # the contact force's standard deviation (orchestrator.analysis.stats), compared beside the bands


def errors(stats: dict, ref: dict) -> dict:
    """% error to the FE per band, and of the standard deviation (`pct_std`) where both have it."""
    out = {paper.pct_key(k): 100.0 * (stats[k] - ref[k]) / ref[k] for k, _ in paper.BANDS}
    if STD_KEY in stats and STD_KEY in ref:
        out["pct_std"] = 100.0 * (stats[STD_KEY] - ref[STD_KEY]) / ref[STD_KEY]
    return out


def run_sweep(out: Path, jobs: int | None = None, configs: list[Config] | None = None,
              study: paper.Study | None = None, progress: bool = True, native: bool = True,
              scheduler: str | None = None) -> dict:
    study = study or paper.Study()
    configs = configs or default_configs(study.span())
    seen, uniq = set(), []
    for c in configs:  # the series share some configurations: run each once
        if replace(c, series="") not in seen:
            seen.add(replace(c, series=""))
            uniq.append(c)
    fmus = paper.build_fmus({"fe"} | {c.model for c in uniq}, study=study)
    configs_run = [("FEM", "fe", None, None)] + [(c.label, c.model, c.preset, c.parameters()) for c in uniq]
    outcomes = executor.execute(paper.run_jobs(study, configs_run, fmus, out / "runs"), workers=jobs,
                                scheduler=scheduler, progress=progress, desc="sweep")
    results = [paper.run_stats(o.value) if o.ok else {"status": o.status, "reason": o.reason} for o in outcomes]
    fe = results[0]
    if outcomes[0].status != "completed":
        raise RuntimeError(f"the FE reference run failed: {fe.get('reason')}")
    ref = fe["stats"]
    keep = [k for k, _ in paper.BANDS] + [STD_KEY]
    rows = []
    timing_dir = out / "timing"
    for c, r in zip(uniq, results[1:]):
        t = kernel_step_us(c, study.line) if c.model == "modal" else {}
        if r.get("status") == "completed":
            t["doStep_us"] = fmu_step_us(c, fmus, timing_dir / c.label, study)
            if native and c.series in NATIVE_SERIES:
                try:
                    t.update(native_step_us(c, timing_dir / c.label / "native"))
                except Exception as e:  # a timing that cannot be taken must not lose the sweep's runs
                    t.update(native_median_us=None, native_shift_us=None, native_reason=f"{type(e).__name__}: {e}")
        lc, lm = c.wavelengths(study.span())
        row = {**asdict(c), "label": c.label, "n_modes": c.nc + c.nm if c.model == "modal" else None,
               "lambda_c_min_m": lc, "lambda_m_min_m": lm, **t}
        if r.get("status") == "completed":
            row.update(stats={k: r["stats"][k] for k in keep if k in r["stats"]}, **errors(r["stats"], ref),
                       doStep_in_pool_us=r["catenary_doStep_us"], status="completed")
            row["max_abs_pct"] = max(abs(row[paper.pct_key(k)]) for k, _ in paper.BANDS)
        else:
            row.update(status=r.get("status", "error"), reason=r.get("reason", ""))
        rows.append(row)
    fits = [r for r in rows if r["model"] == "modal" and r.get("status") == "completed" and r.get("kernel_us") is not None
            and max(r["kernel_us"], r.get("shift_us") or 0.0, r.get("doStep_us") or 0.0,
                    r.get("native_shift_us") or 0.0) <= BUDGET_US]
    best = None
    if fits:
        within = [r for r in fits if r["max_abs_pct"] <= GOAL_PCT]
        if within:  # the goal met: coordinates beyond the smallest such model buy nothing the rig needs
            best = dict(min(within, key=lambda r: r["n_modes"]), goal_met=True)
        else:
            best = dict(min(fits, key=lambda r: r["max_abs_pct"]), goal_met=False)
    return {"study": asdict(study), "reference": {k: ref[k] for k in keep if k in ref}, "rows": rows,
            "series": {s: [r["label"] for r in rows if r["series"] == s] for s in dict.fromkeys(c.series for c in configs)},
            "configs": [asdict(c) | {"label": c.label} for c in configs], "rt_best": best, "budget_us": BUDGET_US}


def markdown(res: dict) -> str:
    ref = res["reference"]
    lines = ["# Convergence of the modal catenary towards FE (`catenary-hil paper --sweep`)", "",
             f"FE reference: 0-2 Hz {ref['rms_0_2_N']:.2f} N, 7-18 Hz {ref['rms_7_18_N']:.2f} N, "
             f"0-20 Hz {ref['rms_0_20_N']:.2f} N. Kernel time per step: numba kernel alone, best of 3; doStep: "
             f"pythonfmu FMU in a short coupled run through the master, alone (both measured after the pool). Budget {res['budget_us']:.0f} us.", "",
             "| series | config | spans | Nc | Nm | lambda_c (m) | lambda_m (m) | % 0-2 Hz | % 7-18 Hz | % 0-20 Hz | "
             "kernel (us) | shift step (us) | doStep (us) | native median (us) | native shift (us) | status |",
             "|" + "---|" * 16]

    def g(r, k, fmt="+.2f"):
        v = r.get(k)
        return "—" if v is None else format(v, fmt)

    rows = [r for r in res["rows"] if r.get("model", "modal") == "modal"]
    window = [r for r in res["rows"] if r.get("model") == "fe-window"]
    for r in rows:
        status = r["status"] if r.get("stable", True) else "unstable at 0.5 ms"
        lines.append(f"| {r['series']} | {r['label']} | {r['n_spans']} | {r['nc']} | {r['nm']} | {r['lambda_c_min_m']:.2f} | "
                     f"{r['lambda_m_min_m']:.2f} | {g(r, 'pct_0_2')} | {g(r, 'pct_7_18')} | {g(r, 'pct_0_20')} | "
                     f"{g(r, 'kernel_us', '.1f')} | {g(r, 'shift_us', '.1f')} | {g(r, 'doStep_us', '.1f')} | "
                     f"{g(r, 'native_median_us', '.1f')} | {g(r, 'native_shift_us', '.1f')} | {status} |")
    if window:
        lines += ["", "FE moving window (fmus/catenary_fe_window): the FE's own discretisation on a window of whole "
                  "spans; % to the FE per band and of the force's standard deviation; doStep: pythonfmu FMU as above; "
                  "native: its C build through fmpy, median regular step and the shift step alone.", "",
                  "| config | window spans | ahead | element (m) | % 0-2 Hz | % 7-18 Hz | % 0-20 Hz | % std | "
                  "doStep (us) | native median (us) | native shift (us) | status |", "|" + "---|" * 12]
        for r in window:
            lines.append(f"| {r['label']} | {r['n_spans']} | {r['ahead']} | {r['element']:g} | {g(r, 'pct_0_2')} | "
                         f"{g(r, 'pct_7_18')} | {g(r, 'pct_0_20')} | {g(r, 'pct_std')} | {g(r, 'doStep_us', '.1f')} | "
                         f"{g(r, 'native_median_us', '.1f')} | {g(r, 'native_shift_us', '.1f')} | {r['status']} |")
    b = res.get("rt_best")
    lines.append("")
    if b:
        lines.append(f"rt-best: {b['label']} (n_spans {b['n_spans']}, Nc {b['nc']}, Nm {b['nm']}, shift {b['shift']}, "
                     f"shift_scheme {b['scheme']}): "
                     f"{b['pct_0_2']:+.2f} % (0-2 Hz), {b['pct_7_18']:+.2f} % (7-18 Hz), {b['pct_0_20']:+.2f} % (0-20 Hz), "
                     f"kernel {b['kernel_us']:.1f} us per step; "
                     + (f"the smallest within the {GOAL_PCT:g} % goal in every band" if b.get("goal_met", True) else
                        f"no configuration within the budget reaches the {GOAL_PCT:g} % goal in every band: the one "
                        f"with the smallest largest band error ({b['max_abs_pct']:.2f} %)"))
    else:
        lines.append("rt-best: no modal configuration completed within the budget")
    return "\n".join(lines) + "\n"


# long function: matplotlib calls, one panel after the other, on the same axes and series
def plot(res: dict, path: Path) -> Path:
    """One panel per series: |error| per band (left, log) and time per step (right, log) against
    what the series varies; the 2 % goal and the 0.5 ms budget drawn on their axes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = {r["label"]: r for r in res["rows"]}
    series = [s for s, labels in res["series"].items() if labels]
    fig, axes = plt.subplots(1, len(series), figsize=(4.8 * len(series), 4.8), squeeze=False)
    colours = dict(zip((k for k, _ in paper.BANDS), ("C0", "C3", "k")))
    for ax, s in zip(axes[0], series):
        cfgs = [c for c in res["configs"] if c["series"] == s]
        if s == "spans":  # one line per coordinate density
            groups = {}
            for c in cfgs:
                groups.setdefault(round(2 * c["n_spans"] * 57.0 / c["nc"], 1), []).append(c)
            xkey = lambda c: c["n_spans"]  # noqa: E731
            xlabel = "spans in the window"
        elif s == "limit":
            groups = {None: cfgs}
            xkey = lambda c: c["nc"] + c["nm"]  # noqa: E731
            xlabel = "Nc + Nm (5 spans, Nc = Nm)"
        elif s == "window":  # one point per configuration, in the order of the series
            groups = {None: cfgs}
            order = {c["label"]: i for i, c in enumerate(cfgs)}
            xkey = lambda c: order[c["label"]]  # noqa: E731
            xlabel = "FE window: spans / ahead / element length"
        elif s == "absorbing":
            groups = {None: cfgs}
            xkey = lambda c: c["nc"] + c["nm"]  # noqa: E731
            xlabel = "Nc + Nm (3-5 spans), absorbing ends"
        else:
            groups = {None: cfgs}
            key = "nc" if s == "Nc" else "nm"
            xkey = lambda c, key=key: c[key]  # noqa: E731
            xlabel = {"Nc": "Nc (3 spans, Nm = 75)", "Nm": f"Nm (3 spans, Nc = {cfgs[0]['nc']})"}[s]
        tx = ax.twinx()
        for (g, members), ls in zip(groups.items(), ("-", "--", ":")):
            tag = "" if g is None else f", lambda_c {g:g} m"
            xs = [xkey(c) for c in members]
            for k, band in paper.BANDS:
                ys = [abs(rows[c["label"]][paper.pct_key(k)]) if paper.pct_key(k) in rows[c["label"]] else np.nan
                      for c in members]
                ax.plot(xs, ys, "o" + ls, color=colours[k], label=f"|error| {band}{tag}")
            if s == "window":
                ax.plot(xs, [abs(rows[c["label"]].get("pct_std", np.nan)) for c in members], "x" + ls, color="0.5",
                        label=f"|error| std{tag}")
            tx.plot(xs, [rows[c["label"]].get("kernel_us") or np.nan for c in members], "s" + ls, color="C2", ms=4,
                    mfc="none", label=f"kernel step{tag}")
            tx.plot(xs, [rows[c["label"]].get("shift_us") or np.nan for c in members], "v" + ls, color="C4", ms=4,
                    mfc="none", label=f"shift step{tag}")
            tx.plot(xs, [rows[c["label"]].get("doStep_us") or np.nan for c in members], "^" + ls, color="C1", ms=4,
                    mfc="none", label=f"FMU doStep{tag}")
            if any(rows[c["label"]].get("native_median_us") for c in members) and s == "window":
                tx.plot(xs, [rows[c["label"]].get("native_median_us") or np.nan for c in members], "P" + ls,
                        color="C6", ms=4, mfc="none", label=f"native doStep{tag}")
            if any(rows[c["label"]].get("native_shift_us") for c in members):
                tx.plot(xs, [rows[c["label"]].get("native_shift_us") or np.nan for c in members], "D" + ls, color="C5",
                        ms=4, mfc="none", label=f"native shift step{tag}")
        if s == "window":
            ax.set_xticks(range(len(cfgs)), [f"{c['n_spans']}/{c['ahead']}/{c['element']:g} m" for c in cfgs])
        ax.axhline(2.0, color="0.4", ls=":", lw=1.2, label="2 % goal")
        tx.axhline(res["budget_us"], color="C2", lw=1.0, ls="-.", label="0.5 ms budget")
        ax.set_ylim(0.3, 200.0)
        tx.set_ylim(3.0, 3000.0)
        ax.set_yscale("log")
        tx.set_yscale("log")
        ax.set_xlabel(xlabel)
        ax.set_ylabel("|banded force r.m.s. error to FE| (%)")
        tx.set_ylabel("time per step (us)")
        ax.grid(alpha=0.3, which="both")
        h1, l1 = ax.get_legend_handles_labels()
        h2, l2 = tx.get_legend_handles_labels()
        ax.legend(h1 + h2, l1 + l2, fontsize=6, loc="lower left", ncol=2)
        ax.set_title(f"series {s}", fontsize=10)
    fig.suptitle("Modal catenary and FE window vs FE: banded force r.m.s. error (left) and time per step (right)", fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def main(args) -> int:
    """`catenary-hil paper --sweep [--out DIR] [--jobs N] [--scheduler ADDRESS]`."""
    jobs = getattr(args, "jobs", None)
    if jobs is not None and jobs < 1:
        print(f"catenary-hil paper --sweep: --jobs = {jobs}: at least one worker is needed", file=sys.stderr)
        return 2
    from ..scenario import ScenarioError, check_out
    try:
        out = check_out(Path(getattr(args, "out", None) or "out/paper") / "sweep")
    except ScenarioError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    res = run_sweep(out, jobs, scheduler=getattr(args, "scheduler", None))
    (out / "sweep.json").write_text(json.dumps(res, indent=2, default=paper._json))
    (out / "sweep.md").write_text(markdown(res))
    plot(res, out / "sweep.png")
    print(markdown(res))
    print(f"wrote {out / 'sweep.md'}, {out / 'sweep.json'}, {out / 'sweep.png'} in {time.perf_counter() - t0:.0f} s",
          file=sys.stderr)
    return 0 if res.get("rt_best") else 1
