"""The wall clock of a run: soft real-time pacing with its step-time statistics, and the
progress bar.

`RealTimeClock` paces the loop to one communication step of wall time per step. A step that
misses its deadline is counted and the schedule re-anchored to it (a soft real-time loop does not
race to catch up; the lag it had is reported). `NoClock` is the same interface doing nothing.
"""

from __future__ import annotations

import time

import numpy as np


class NoClock:
    def start(self) -> None:
        pass

    def begin_step(self) -> None:
        pass

    def end_step(self, step: int) -> None:
        pass

    def report(self, steps: int) -> dict | None:
        return None


class RealTimeClock:
    def __init__(self, h: float, n_steps: int):
        self.h = h
        self.step_s = np.empty(n_steps)
        self.overruns = 0
        self.lag_max_s = 0.0

    def start(self) -> None:
        self.deadline = time.perf_counter()

    def begin_step(self) -> None:
        self._t0 = time.perf_counter()

    def end_step(self, step: int) -> None:
        te = time.perf_counter()
        self.step_s[step] = te - self._t0
        self.deadline += self.h
        if te > self.deadline:
            self.overruns += 1
            self.lag_max_s = max(self.lag_max_s, te - self.deadline)
            self.deadline = te
        else:
            pace(self.deadline)

    def report(self, steps: int) -> dict:
        st = self.step_s[:steps] * 1e3
        q = (lambda p: float(np.percentile(st, p)) if st.size else None)
        return {"step_ms_p50": q(50), "step_ms_p90": q(90), "step_ms_p99": q(99),
                "step_ms_max": float(st.max()) if st.size else None, "deadline_ms": self.h * 1e3,
                "overruns": int(self.overruns), "lag_ms_max": 1e3 * self.lag_max_s, "steps": int(steps)}


def pace(deadline: float) -> None:
    """Wait for the wall-clock deadline: sleep most of it, spin the last 0.2 ms (sleep is coarse)."""
    while True:
        left = deadline - time.perf_counter()
        if left <= 0:
            return
        if left > 3e-4:
            time.sleep(left - 2e-4)


class Progress:
    """A tqdm bar of the distance run, updated every 200 steps (none for runs under 2 s simulated,
    when tqdm is missing, or when asked for none)."""

    def __init__(self, show: bool | None, name: str, speed_kmh: float, h: float, n_steps: int):
        self.bar = None
        self.v, self.h, self.n_steps, self.speed_kmh = speed_kmh / 3.6, h, n_steps, speed_kmh
        if show is False or (show is None and n_steps * h < 2.0):
            return
        try:
            from tqdm import tqdm
        except ImportError:
            return
        self.bar = tqdm(total=n_steps * h * self.v, unit="m", unit_scale=False, desc=name,
                        disable=None if show is None else False,
                        bar_format="{l_bar}{bar}| {n:.0f}/{total:.0f} m [{elapsed}<{remaining}{postfix}]")
        self.wall0 = time.perf_counter()

    def update(self, done: int) -> None:
        if self.bar is not None and (done % 200 == 0 or done == self.n_steps):
            self.bar.update(done * self.h * self.v - self.bar.n)
            rate = done * self.h / max(time.perf_counter() - self.wall0, 1e-9)
            self.bar.set_postfix_str(f"{self.speed_kmh:g} km/h, {rate:.2f} s simulated per s", refresh=False)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
