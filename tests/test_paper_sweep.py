"""`catenary-hil paper --sweep` with its FE moving-window series, on a fake study (no coupled run,
no build): the configuration list holds the window series beside the modal ones, each window run
is a coupled job of the fe-window model with its parameters, its errors to the FE are those of its
statistics (bands and standard deviation), its native doStep is reported, rt-best stays a modal
configuration, and the markdown and the plot show the window series."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from orchestrator.study import executor, paper, paper_sweep as ps

WINDOW = [(5, 2, 0.25), (7, 3, 0.25), (7, 3, 0.5)]
REF = {"rms_0_2_N": 15.0, "rms_7_18_N": 20.0, "rms_0_20_N": 25.0, "std_N": 30.0}


def test_default_configs_hold_the_window_series_beside_the_modal_ones():
    for reduced in (False, True):
        cfgs = ps.default_configs(57.0, reduced=reduced)
        win = [c for c in cfgs if c.series == "window"]
        assert [(c.n_spans, c.ahead, c.element) for c in win] == WINDOW
        assert all(c.model == "fe-window" and c.preset is None for c in win)
        assert win[1].parameters() == {"window_spans": 7, "spans_ahead": 3, "element_length": 0.25}
        assert {c.series for c in cfgs} == {"Nc", "Nm", "spans", "limit", "absorbing", "window"}
        assert all(c.model == "modal" and c.preset == "3s-75-115" for c in cfgs if c.series != "window")
        assert len({c.label for c in cfgs if c.series in ("window", "absorbing", "limit")}) == \
            len([c for c in cfgs if c.series in ("window", "absorbing", "limit")])


@pytest.fixture()
def fake_sweep(monkeypatch, tmp_path):
    """run_sweep on a modal config and the window series: run i has stats REF * (1 + 0.01 * (i + 1))
    (the FE: REF); the modal config is the most accurate but the window series is asked first."""
    cfgs = [ps.Config("window", ns, 0, 0, model="fe-window", ahead=na, element=h) for ns, na, h in WINDOW]
    cfgs.append(ps.Config("Nc", 3, 115, 75))
    asked = {}

    def run_jobs(study, configs, fmus, root):
        asked["configs"] = configs
        return configs

    def execute(jobs, **kw):
        out = []
        for i, (label, model, preset, params) in enumerate(jobs):
            f = 1.0 if model == "fe" else (1.005 if model == "modal" else 1.0 + 0.01 * i)
            stats = {k: v * f for k, v in REF.items()}
            out.append(SimpleNamespace(ok=True, status="completed", reason="",  # orchestrator.study.jobs.summary
                                       value={"status": "completed", "stats": {"pantograph1": stats},
                                              "fmu_doStep_us": {"catenary": 50.0}}))
        return out

    monkeypatch.setattr(paper, "build_fmus", lambda models, **kw: asked.setdefault("models", set(models)) and {})
    monkeypatch.setattr(paper, "run_jobs", run_jobs)
    monkeypatch.setattr(executor, "execute", execute)
    monkeypatch.setattr(ps, "kernel_step_us", lambda c, line: {"kernel_us": 20.0, "shift_us": 100.0, "stable": True})
    monkeypatch.setattr(ps, "fmu_step_us", lambda c, fmus, out, study: 60.0)
    monkeypatch.setattr(ps, "native_step_us", lambda c, out: {"native_median_us": 7.0 * c.n_spans,
                                                              "native_shift_us": 9.0 * c.n_spans})
    res = ps.run_sweep(tmp_path, jobs=1, configs=cfgs, progress=False)
    return res, asked


def test_window_runs_are_fe_window_jobs_with_their_errors_and_native_times(fake_sweep):
    res, asked = fake_sweep
    assert asked["models"] == {"fe", "fe-window", "modal"}
    jobs = asked["configs"]
    assert jobs[0] == ("FEM", "fe", None, None)
    assert jobs[1:4] == [(f"win{ns}-{na}-{h:g}m", "fe-window", None,
                          {"window_spans": ns, "spans_ahead": na, "element_length": h}) for ns, na, h in WINDOW]
    assert jobs[4] == ("3s-75-115", "modal", "3s-75-115",
                       {"window_spans": 3, "n_modes_contact": 115, "n_modes_messenger": 75, "shift": "tum"})
    win = [r for r in res["rows"] if r["series"] == "window"]
    for i, r in enumerate(win, start=1):  # stats REF * (1 + 0.01 i): every error is +i %
        for key in ("pct_0_2", "pct_7_18", "pct_0_20", "pct_std"):
            assert r[key] == pytest.approx(float(i)), key
        assert r["native_median_us"] == 7.0 * r["n_spans"] and r["native_shift_us"] == 9.0 * r["n_spans"]
        assert r["n_modes"] is None and r.get("kernel_us") is None and r["doStep_us"] == 60.0
    assert res["series"]["window"] == [r["label"] for r in win]
    assert res["reference"]["std_N"] == REF["std_N"]
    assert res["rt_best"]["label"] == "3s-75-115"  # rt-best is among the modal configurations


def test_markdown_and_plot_show_the_window_series(fake_sweep, tmp_path):
    res, _ = fake_sweep
    md = ps.markdown(res)
    assert "| config | window spans | ahead | element (m) | % 0-2 Hz | % 7-18 Hz | % 0-20 Hz | % std |" in md
    assert "| win7-3-0.25m | 7 | 3 | 0.25 | +2.00 | +2.00 | +2.00 | +2.00 | 60.0 | 49.0 | 63.0 | completed |" in md
    assert "| win7-3-0.5m | 7 | 3 | 0.5 | +3.00 |" in md
    modal_table = md.split("FE moving window")[0]
    assert "win5-2" not in modal_table and "| Nc | 3s-75-115 |" in modal_table
    png = ps.plot(res, tmp_path / "sweep.png")
    assert png.stat().st_size > 10_000
