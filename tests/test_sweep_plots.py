"""A study's plots (orchestrator/reports/sweep_plots.py): one figure per statistic, and one per
statistic over every analysis window (a row of panels per window), never one file per window."""

from __future__ import annotations

from types import SimpleNamespace

import matplotlib
import pytest

matplotlib.use("Agg")

from orchestrator.reports import sweep_plots  # noqa: E402


def test_the_windows_of_a_statistic_share_one_figure_a_row_each(tmp_path):
    windows = ("overlap-AB", "section-B", "overlap-BC")
    table = [{"run": i, "run.speed_kmh": v, "pantograph1.std_N": 30.0 + i,
              **{f"pantograph1.windows.{w}.{s}": 100.0 + k + i for k, w in enumerate(windows)
                 for s in ("mean_N", "std_N")}} for i, v in enumerate((250.0, 300.0, 320.0))]
    study = SimpleNamespace(name="route", varied=["run.speed_kmh"], grid={"run.speed_kmh": [250.0, 300.0, 320.0]},
                            samples=1, acceptance=None)
    files = sweep_plots.plot_all(study, table, tmp_path)
    assert sorted(f.name for f in files) == ["pantograph1.std_N.png", "pantograph1.windows.mean_N.png",
                                             "pantograph1.windows.std_N.png"]
    import matplotlib.image as mpimg

    one, three = (mpimg.imread(tmp_path / n) for n in ("pantograph1.std_N.png", "pantograph1.windows.std_N.png"))
    assert three.shape[0] / one.shape[0] == pytest.approx((0.4 + 3 * 3.2) / (0.4 + 3.2), rel=0.01)  # a row per window
    assert sweep_plots.words("pantograph1.windows.overlap-AB.std_N").endswith("pantograph 1, window overlap-AB (N)")
