"""Statistics against synthetic signals with known answers (orchestrator.analysis.stats)."""

import numpy as np
import pytest

from orchestrator.analysis import stats

FS = 2000.0  # the master's 0.5 ms communication step


def _t(duration=20.0, fs=FS):
    return np.arange(int(duration * fs)) / fs


@pytest.mark.parametrize("f, band_in", [(1.0, "rms_0_2_N"), (12.0, "rms_7_18_N"), (4.0, None)])
def test_sine_in_each_band(f, band_in):
    """A sine of amplitude A about a mean: band r.m.s. A/sqrt(2) in the bands holding f, ~0 elsewhere;
    the 20 Hz statistics are those of the unfiltered sine."""
    t = _t()
    A, mean = 30.0, 120.0
    F = mean + A * np.sin(2 * np.pi * f * t)
    s = stats.force_stats(F, FS)
    rms = A / np.sqrt(2)
    assert s.mean_N == pytest.approx(mean, abs=1e-6 * mean + 0.05)
    assert s.std_N == pytest.approx(rms, rel=1e-2)
    assert s.rms_0_20_N == pytest.approx(rms, rel=1e-2)
    assert s.max_N == pytest.approx(mean + A, rel=2e-3)
    assert s.min_N == pytest.approx(mean - A, rel=2e-3)
    assert s.stat_max_N == pytest.approx(mean + 3 * rms, rel=1e-2)
    assert s.stat_min_N == pytest.approx(mean - 3 * rms, rel=1e-2)
    assert s.loss_of_contact_pct == 0.0
    for key in ("rms_0_2_N", "rms_7_18_N"):
        if key == band_in:
            assert getattr(s, key) == pytest.approx(rms, rel=1e-2), key
        else:  # >= 4 Hz from an order-4 band edge, forward-backward: attenuation > 20 dB
            assert getattr(s, key) < 0.1 * rms, key


def test_lowpass_removes_above_20_Hz_and_keeps_phase():
    """Zero-phase 20 Hz low-pass: a 60 Hz component disappears from the statistics; a 5 Hz one keeps
    its amplitude and phase (no delay)."""
    t = _t(5.0)
    slow = 20 * np.sin(2 * np.pi * 5 * t)
    F = 100 + slow + 40 * np.sin(2 * np.pi * 60 * t)
    y = stats.lowpass(F, FS)
    core = slice(1000, -1000)
    assert np.max(np.abs(y[core] - 100 - slow[core])) < 0.02 * 20
    s = stats.force_stats(F, FS)
    assert s.max_N == pytest.approx(120.0, rel=5e-3)


def test_white_noise_of_known_variance():
    """Band-limited r.m.s. of white noise: variance sigma^2 spreads evenly over 0..fs/2, so the band
    [f1, f2] holds sigma^2 (f2 - f1)/(fs/2) (with the filter's equivalent noise bandwidth)."""
    rng = np.random.default_rng(1)
    sigma = 10.0
    x = 50.0 + sigma * rng.standard_normal(int(200 * FS))
    s = stats.force_stats(x, FS)
    from scipy import signal
    for key, band in {"rms_0_20_N": (0, 20.0), "rms_7_18_N": (7.0, 18.0)}.items():
        # noise bandwidth of the forward-backward filter: integral of |H|^4 over frequency
        if band[0] == 0:
            sos = signal.butter(stats.FILTER_ORDER, band[1], btype="lowpass", fs=FS, output="sos")
        else:
            sos = signal.butter(stats.FILTER_ORDER, band, btype="bandpass", fs=FS, output="sos")
        w, H = signal.sosfreqz(sos, worN=2**18, fs=FS)
        enbw = np.trapezoid(np.abs(H) ** 4, w)
        assert enbw == pytest.approx(band[1] - band[0], rel=0.08)  # close to the ideal band
        expected = sigma * np.sqrt(enbw / (FS / 2))
        assert getattr(s, key) == pytest.approx(expected, rel=0.03), key
    # the unfiltered spread of the noise is its sigma; the 1/3-octave spectrum sums to the band power
    centre, rms = stats.third_octave_rms(x - 50.0, FS, f_min=1.0, f_max=500.0)
    _, lo, hi = stats.third_octave_bands(1.0, 500.0)
    assert np.sqrt(np.sum(rms**2)) == pytest.approx(sigma * np.sqrt((hi[-1] - lo[0]) / (FS / 2)), rel=0.03)


def test_loss_of_contact_fraction():
    """A force that is zero on a known fraction of the samples: loss of contact is that fraction."""
    t = _t(10.0)
    F = 100 + 10 * np.sin(2 * np.pi * 1.3 * t)
    F[(t > 2.0) & (t <= 2.7)] = 0.0  # 0.7 s of 10 s
    s = stats.force_stats(F, FS)
    assert s.loss_of_contact_pct == pytest.approx(7.0, abs=0.02)
    # over an analysis section that excludes the loss: none
    mask = t > 4.0
    assert stats.force_stats(F, FS, mask).loss_of_contact_pct == 0.0


def test_analysis_mask_selects_samples():
    t = _t(10.0)
    F = np.where(t < 5, 80.0, 140.0) + 5 * np.sin(2 * np.pi * 1.0 * t)
    s = stats.force_stats(F, FS, t > 6)
    assert s.mean_N == pytest.approx(140.0, abs=0.1)


def test_third_octave_of_a_pure_tone():
    """A pure tone puts its r.m.s. in the one 1/3-octave band that holds its frequency."""
    t = _t(10.0)
    f0, A = 12.5, 3.0  # 12.5 Hz is a base-10 band centre
    centre, rms = stats.third_octave_rms(A * np.sin(2 * np.pi * f0 * t), FS)
    i = int(np.argmin(np.abs(centre - f0)))
    assert centre[i] == pytest.approx(12.589, rel=1e-3)
    assert rms[i] == pytest.approx(A / np.sqrt(2), rel=0.01)
    others = np.delete(rms, i)
    assert np.sqrt(np.sum(others**2)) < 0.05 * A / np.sqrt(2)


def test_third_octave_bands_are_iec():
    centre, lo, hi = stats.third_octave_bands(1.0, 20.0)
    assert centre[0] == pytest.approx(1.0) and centre[-1] == pytest.approx(19.95, rel=1e-3)
    assert len(centre) == 14
    assert np.allclose(hi / lo, 10 ** 0.1)
    assert np.allclose(lo[1:], hi[:-1])


def test_uplift_in_mm():
    u = np.array([0.0, 0.01, 0.052, 0.03])
    assert stats.uplift_max_mm(u) == pytest.approx(52.0)
    assert stats.uplift_max_mm(u, np.array([1, 1, 0, 1], bool)) == pytest.approx(30.0)


def test_bad_input_is_named():
    with pytest.raises(stats.StatsError, match="NaN"):
        stats.force_stats(np.array([1.0, np.nan, 2.0]), FS)
    with pytest.raises(stats.StatsError, match="Nyquist"):
        stats.lowpass(np.ones(100), 30.0)
    with pytest.raises(stats.StatsError, match="analysis section"):
        stats.force_stats(np.ones(100), FS, np.zeros(100, bool))


@pytest.mark.parametrize("order", [2, 4, 8])
def test_filter_order_sets_the_attenuation_near_the_cut(order):
    """A 15 Hz sine under the 20 Hz zero-phase low-pass of `order` per pass: its amplitude is scaled
    by the squared Butterworth magnitude 1 / (1 + (f / fc)^(2 order)) (forward-backward)."""
    t = _t(20.0)
    A, f = 30.0, 15.0
    s = stats.force_stats(100.0 + A * np.sin(2 * np.pi * f * t), FS, order=order)
    gain = 1.0 / (1.0 + (f / stats.LOWPASS_HZ) ** (2 * order))
    assert s.std_N == pytest.approx(gain * A / np.sqrt(2), rel=5e-3)
    assert f"order {order}," in stats.filter_description(order)


@pytest.mark.parametrize("order", [0, 2.5, True, "8"])
def test_a_bad_filter_order_is_refused(order):
    with pytest.raises(stats.StatsError, match=r"filter order = .* must be a whole number 1..20"):
        stats.force_stats(np.ones(1000), FS, order=order)


def test_the_results_schema_names_columns_and_finds_a_pantographs_signals():
    import doctest

    from orchestrator.analysis import schema
    assert doctest.testmod(schema).failed == 0
    meta = {"contacts": [{"k": 1, "pantograph": 1, "strip": 1}, {"k": 2, "pantograph": 1, "strip": 2},
                         {"k": 3, "pantograph": 2, "strip": 1}],
            "scenario": {"analysis": {"x_from_m": 1.0, "x_to_m": 2.0}}}
    x = np.array([0.5, 1.0, 1.5, 2.0, 2.5])
    data = {"catenary.contact[1].x": x, "catenary.contact[1].z": 0.1 * x, "pantograph1.strip[1].force": x,
            "pantograph1.strip[2].force": 2 * x}
    sig = schema.pantograph_signals(data, meta, 1)
    assert np.array_equal(sig.force, 3 * x) and np.array_equal(sig.mask, [False, True, True, True, False])
    assert schema.pantograph_columns(meta, 2) == {"force": ["pantograph2.strip[1].force"],
                                                  "x": "catenary.contact[3].x", "z": "catenary.contact[3].z"}
    assert set(schema.columns_for_statistics(meta)) == {
        "time", "x_train", "catenary.uplift_support", "pantograph1.strip[1].force", "pantograph1.strip[2].force",
        "pantograph2.strip[1].force", "catenary.contact[1].x", "catenary.contact[1].z", "catenary.contact[3].x",
        "catenary.contact[3].z"}


def test_a_force_below_zero_is_no_contact_and_no_handover():
    """A measured force dips below 0 where contact is lost: a wire that has lost contact (f < 0)
    never 'exceeds' one that has too, so the handover is where the incoming wire really takes over."""
    from orchestrator.analysis.stats import handover

    x = np.arange(10.0)
    f_out = np.array([100.0, 0.0, -0.5, 80.0, 60.0, 40.0, 20.0, 10.0, 0.0, 0.0])
    f_in = np.array([0.0, -0.03, -0.2, 0.0, 20.0, 40.0, 60.0, 80.0, 90.0, 100.0])
    assert handover(x, f_out, f_in) == pytest.approx(5.0)  # not at 1 or 2, where both are out of contact
