"""Tests of imubio.signals: filter gain, derivatives, resampling, lag estimation."""

import numpy as np
import pytest
from scipy import signal

from imubio.errors import DegenerateInputError
from imubio.signals import (
    derivative,
    estimate_lag,
    estimate_lag_multi,
    lowpass,
    resample,
    residual_analysis,
)


def _amplitude(y, t, f):
    """Least-squares amplitude of the f-Hz sinusoid in y (independent of the filter)."""
    A = np.stack([np.sin(2 * np.pi * f * t), np.cos(2 * np.pi * f * t)], axis=1)
    c, *_ = np.linalg.lstsq(A, y, rcond=None)
    return np.hypot(*c)


def _pulse(t, t0=3.0):
    return np.exp(-(((t - t0) / 0.3) ** 2)) * np.sin(2 * np.pi * 1.5 * t) + 0.5 * np.exp(
        -(((t - t0 - 0.4) / 0.5) ** 2)
    )


def test_lowpass_minus_3db_at_cutoff_with_two_pass_correction():
    fs, fc = 100.0, 6.0
    t = np.arange(2000) / fs
    y = lowpass(np.sin(2 * np.pi * fc * t), fs, fc)
    mid = slice(500, 1500)
    assert abs(_amplitude(y[mid], t[mid], fc) - 1 / np.sqrt(2)) < 1e-4


def test_lowpass_without_correction_is_minus_6db():
    fs, fc = 100.0, 6.0
    t = np.arange(2000) / fs
    y = lowpass(np.sin(2 * np.pi * fc * t), fs, fc, two_pass_correction=False)
    mid = slice(500, 1500)
    assert abs(_amplitude(y[mid], t[mid], fc) - 0.5) < 1e-4  # (1/sqrt 2)^2


def test_lowpass_zero_phase_and_multichannel():
    fs = 500.0
    t = np.arange(3000) / fs
    x = np.stack([_pulse(t), 2 * _pulse(t)], axis=1)
    y = lowpass(x, fs, 20.0, order=4)
    assert y.shape == x.shape
    # zero phase: the filtered signal's cross-correlation peak with the input is at lag 0
    c = signal.correlate(y[:, 0], x[:, 0], mode="full")
    assert np.argmax(c) == len(t) - 1
    assert np.allclose(y[:, 1], 2 * y[:, 0])


def test_lowpass_nan_raises_with_count():
    x = np.zeros((100, 3))
    x[10:12, 1] = np.nan
    with pytest.raises(DegenerateInputError, match="2 NaN"):
        lowpass(x, 100.0, 6.0)


def test_lowpass_bad_cutoff_and_short_input_raise():
    with pytest.raises(DegenerateInputError, match="Nyquist"):
        lowpass(np.zeros(100), 100.0, 50.0)
    with pytest.raises(DegenerateInputError, match="samples"):
        lowpass(np.zeros(5), 100.0, 6.0)


def test_derivative_exact_for_polynomials():
    fs = 50.0
    t = np.arange(20) / fs
    assert np.allclose(derivative(3 * t**2 - t, fs), 6 * t - 1, atol=1e-10)
    assert np.allclose(derivative(t**3, fs, order=2), 6 * t, atol=1e-8)


def test_derivative_sinusoid_error_second_order():
    fs = 100.0
    t = np.arange(300) / fs
    w = 2 * np.pi * 2.0
    d = derivative(np.sin(w * t), fs)
    # central-difference error: w^3 h^2 / 6 (interior)
    assert np.abs(d - w * np.cos(w * t))[1:-1].max() < 1.01 * w**3 / fs**2 / 6


def test_derivative_nan_neighbours_only():
    x = np.arange(10.0) ** 2
    x[5] = np.nan
    assert np.array_equal(np.flatnonzero(np.isnan(derivative(x, 1.0))), [4, 6])  # 5's neighbours
    assert np.array_equal(np.flatnonzero(np.isnan(derivative(x, 1.0, order=2))), [4, 5, 6])


def test_derivative_bad_input_raises():
    with pytest.raises(DegenerateInputError, match="at least 3"):
        derivative(np.zeros(2), 100.0)
    with pytest.raises(DegenerateInputError, match="order"):
        derivative(np.zeros(10), 100.0, order=3)


def test_resample_point_to_analog_rate_accuracy():
    t_in = np.arange(400) / 100.0
    t_out = np.arange(2000) / 500.0
    w = 2 * np.pi * 1.0
    x = np.stack([np.sin(w * t_in), np.cos(w * t_in)], axis=1)
    y = resample(t_in, x, t_out)
    inside = t_out <= t_in[-1]
    assert np.isnan(y[~inside]).all()  # beyond the last point sample: no extrapolation
    # cubic-spline error bound 5/384 h^4 max|f''''| (away from the not-a-knot ends)
    bound = 5 / 384 * 0.01**4 * w**4
    mid = inside & (t_out > 0.1) & (t_out < t_in[-1] - 0.1)
    assert np.abs(y[mid, 0] - np.sin(w * t_out[mid])).max() < bound
    assert np.abs(y[mid, 1] - np.cos(w * t_out[mid])).max() < bound


def test_resample_nan_only_in_intervals_touching_gap():
    t_in = np.arange(20.0)
    x = np.sin(t_in / 3)[:, None, None].repeat(2, axis=1)
    x[10, 0] = np.nan
    t_out = np.array([8.5, 9.5, 10.0, 10.5, 11.0, 11.5])
    y = resample(t_in, x, t_out)
    assert y.shape == (6, 2, 1)
    assert np.array_equal(np.isnan(y[:, 0, 0]), [False, True, True, True, False, False])
    assert np.isfinite(y[:, 1]).all()


def test_resampler_is_scipys_not_a_knot_spline_built_once():
    """Resampler (the splines once, evaluated at many times) against scipy's CubicSpline on
    each gap-free column: the same not-a-knot cubic, so equal to rounding (~1e-15 of the
    signal), NaN only in intervals touching a gap, and resample gives the same numbers."""
    from scipy.interpolate import CubicSpline

    from imubio.signals import Resampler

    rng = np.random.default_rng(3)
    t_in = np.cumsum(rng.uniform(0.8, 1.2, 300)) / 100.0  # uneven clock
    x = rng.standard_normal((300, 3)).cumsum(axis=0)
    x[120:125, 2] = np.nan
    spline = Resampler(t_in, x)
    for shift in (0.0, 0.0037, -0.0123):
        t_out = t_in[5:-5] + shift
        y = spline(t_out)
        assert np.array_equal(y, resample(t_in, x, t_out), equal_nan=True)
        for k in (0, 1):
            assert np.abs(y[:, k] - CubicSpline(t_in, x[:, k])(t_out)).max() < 1e-12 * np.nanmax(np.abs(x))
        ok = np.isfinite(x[:, 2])
        ref = CubicSpline(t_in[ok], x[ok, 2])(t_out)
        finite = np.isfinite(y[:, 2])
        assert np.abs(y[finite, 2] - ref[finite]).max() < 1e-12 * np.nanmax(np.abs(x))
        gap = (t_out > t_in[119]) & (t_out < t_in[125])
        assert np.array_equal(~finite, gap)


def _butter_two_pass(fs, fc, order=2):
    """scipy's Butterworth with the two-pass -3 dB correction written out (not imubio's)."""
    c = (np.sqrt(2.0) - 1.0) ** (1.0 / (2 * order))
    return signal.butter(order, fs / np.pi * np.arctan(np.tan(np.pi * fc / fs) / c), fs=fs, output="sos")


def test_residual_analysis_residuals_are_those_of_the_endless_odd_extension():
    """The residual from the spectrum against the same residual computed in time: the
    trial extended oddly about both end samples for three periods (period 2(N − 1)),
    filtered by scipy's sosfiltfilt, the middle copy's residual. The transients of the
    outer copies die out long before the middle (order 2 at 1 Hz and 120 Hz: the impulse
    response decays by e^-1 in ~30 samples; one period is 5998), so rounding only."""
    rng = np.random.default_rng(8)
    fs = 120.0
    t = np.arange(3000) / fs
    x = np.stack([np.sin(2 * np.pi * 0.7 * t + k) + 0.1 * k * t for k in range(4)], axis=1)
    x += 1e-3 * rng.standard_normal(x.shape)
    grid = np.arange(1.0, 30.0, 0.5)
    _, res, _ = residual_analysis(x, fs, grid)
    n = len(x)
    period = np.concatenate([x, 2 * x[-1] - x[-2:0:-1]])  # odd about x[-1]; then odd about x[0]:
    drift = 2 * (x[-1] - x[0])  # each period climbs by twice the end-to-end change
    ext = np.concatenate([period - drift, period, period + drift, x[:1] + 2 * drift])
    mid = slice(len(period), len(period) + n)
    ref = [np.sqrt(np.mean((x - signal.sosfiltfilt(_butter_two_pass(fs, fc), ext, axis=0)[mid]) ** 2))
           for fc in grid]
    assert np.abs(res / ref - 1).max() < 1e-9


def test_residual_analysis_close_to_the_filtered_residual_away_from_the_ends():
    """Against rms(x − sosfiltfilt(x)) itself: the two differ only in how the ends are
    padded. On a trial that starts and ends still (the suite's recordings do) they agree
    to well below the 0.5 Hz grid's resolution; the chosen cut-off within 0.01 Hz."""
    rng = np.random.default_rng(3)
    fs = 100.0
    t = np.arange(1500) / fs
    clean = np.exp(-((t - 7.5) / 1.5) ** 2) * np.sin(2 * np.pi * 1.2 * t)
    x = np.stack([clean, 0.5 * clean ** 2], axis=1) + 2e-3 * rng.standard_normal((t.size, 2))
    grid = np.arange(1.0, 20.0 + 1e-9, 0.5)
    _, res, fc = residual_analysis(x, fs, grid)
    ref = np.array([np.sqrt(np.mean((x - signal.sosfiltfilt(_butter_two_pass(fs, f), x, axis=0)) ** 2))
                    for f in grid])
    # noise alone would differ by ~ its share in the padded ends: 2 x 9 samples of 1500
    assert np.abs(res / ref - 1).max() < 2 * 9 / 1500
    band = grid >= np.median(grid)
    slope, intercept = np.polyfit(grid[band], ref[band], 1)
    i = np.flatnonzero(ref <= intercept)[0]
    fc_ref = grid[i - 1] + (ref[i - 1] - intercept) * 0.5 / (ref[i - 1] - ref[i])
    assert abs(fc - fc_ref) < 0.01


@pytest.mark.parametrize("order", [1, 2, 3, 4])
def test_residual_stop_gain_is_scipys_frequency_response(order):
    """(1 − G)² with G = |H|² of the designed sections, from scipy's sosfreqz."""
    from imubio.signals.residuals import _stop_gain_squared

    fs, grid = 250.0, np.array([1.0, 6.0, 40.0])
    f = np.linspace(0.1, 124.0, 500)
    ours = _stop_gain_squared(1.0 / np.tan(np.pi * grid / fs) * (np.sqrt(2.0) - 1.0) ** (1 / (2 * order)),
                              np.tan(np.pi * f / fs), order)
    for row, fc in zip(ours, grid, strict=True):
        _, h = signal.sosfreqz(_butter_two_pass(fs, fc, order), worN=f, fs=fs)
        assert np.abs(row - (1.0 - np.abs(h) ** 2) ** 2).max() < 1e-12


def test_residual_analysis_with_gaps_pools_the_stretches():
    """With NaN gaps each gap-free stretch of each column counts on its own, stretches too
    short for the filter's edge padding (9 samples at order 2) not at all: the residuals
    equal the sums over the stretches analysed one by one."""
    rng = np.random.default_rng(4)
    fs = 100.0
    t = np.arange(2000) / fs
    x = np.stack([np.sin(2 * np.pi * 0.4 * t), np.cos(2 * np.pi * 0.9 * t)], axis=1)
    x += 1e-3 * rng.standard_normal(x.shape)
    x[700:720, 0] = np.nan          # column 0: stretches 0-700, 720-1500, 1505-2000
    x[1500:1505, 0] = np.nan
    x[1200:1230, 1] = np.nan        # column 1: 0-1200, 1230-1236 (too short), 1240-2000
    x[1236:1240, 1] = np.nan
    grid = np.arange(1.0, 40.0, 0.5)
    _, res, _ = residual_analysis(x, fs, grid)
    pieces = [x[0:700, 0], x[720:1500, 0], x[1505:, 0], x[0:1200, 1], x[1240:, 1]]
    squares = sum(residual_analysis(p, fs, grid)[1] ** 2 * len(p) for p in pieces)
    count = sum(len(p) for p in pieces)
    assert np.abs(res / np.sqrt(squares / count) - 1).max() < 1e-12


def test_residual_analysis_too_short_raises():
    with pytest.raises(DegenerateInputError, match="samples"):
        residual_analysis(np.ones(8), 100.0, [1.0, 2.0, 3.0, 4.0])
    x = np.ones(100)
    x[::5] = np.nan  # no stretch longer than 4 samples
    with pytest.raises(DegenerateInputError, match="no gap-free stretch"):
        residual_analysis(x, 100.0, [1.0, 2.0, 3.0, 4.0])


def test_resample_bad_times_raise():
    with pytest.raises(DegenerateInputError, match="increasing"):
        resample([0.0, 1.0, 1.0], np.zeros(3), [0.5])


@pytest.mark.parametrize("lag", [0.0043, -0.0071, 0.0, 0.01234])
def test_estimate_lag_subsample_shift_of_analytic_signal(lag):
    fs = 500.0
    t = np.arange(3000) / fs
    x = _pulse(t)
    y = _pulse(t - lag)  # y(t) = x(t - lag): y lags x by `lag`
    # noise-free: limited only by the spline peak interpolation, << 1e-3 sample
    assert abs(estimate_lag(x, y, fs) - lag) < 1e-3 / fs


def test_estimate_lag_sign_integer_shift():
    fs = 100.0
    rng = np.random.default_rng(1)
    x = signal.sosfiltfilt(signal.butter(2, 5.0, fs=fs, output="sos"), rng.normal(size=1000))
    y = np.concatenate([np.zeros(3), x[:-3]])  # y[k] = x[k - 3]
    assert abs(estimate_lag(x, y, fs) - 0.03) < 0.05 / fs


def test_estimate_lag_noise_tolerance_from_crlb():
    rng = np.random.default_rng(2)
    fs, sigma, lag = 500.0, 0.02, 0.0037
    t = np.arange(3000) / fs
    x = _pulse(t)
    y = _pulse(t - lag) + rng.normal(scale=sigma, size=t.size)
    # Cramér–Rao bound for a delay with noise on one signal: sd = sigma / sqrt(sum x'^2)
    dx = np.gradient(x, 1 / fs)
    sd = sigma / np.sqrt(np.sum(dx**2))
    assert abs(estimate_lag(x, y, fs) - lag) < 4 * sd


def test_estimate_lag_ignores_nan_samples_and_pools_channels():
    rng = np.random.default_rng(3)
    fs, lag = 500.0, -0.0052
    t = np.arange(3000) / fs
    x = np.stack([_pulse(t), _pulse(t, 3.3)], axis=1)
    y = np.stack([_pulse(t - lag), _pulse(t - lag, 3.3)], axis=1)
    x[rng.random(x.shape) < 0.05] = np.nan
    y[rng.random(y.shape) < 0.05] = np.nan
    # NaN samples are dropped, not guessed: the estimate stays near exact
    assert abs(estimate_lag(x, y, fs) - lag) < 0.01 / fs


def test_estimate_lag_multi_one_offset_over_trials():
    rng = np.random.default_rng(4)
    fs, lag, sigma = 500.0, 0.0061, 0.05
    pairs = []
    for t0, n in ((2.0, 2500), (3.0, 3500), (2.5, 3000)):
        t = np.arange(n) / fs
        pairs.append((_pulse(t, t0), _pulse(t - lag, t0) + rng.normal(scale=sigma, size=n)))
    # CRLB of the pooled estimate: sigma / sqrt(sum over trials of sum x'^2)
    energy = sum(np.sum(np.gradient(x, 1 / fs) ** 2) for x, _ in pairs)
    sd = sigma / np.sqrt(energy)
    assert abs(estimate_lag_multi(pairs, fs) - lag) < 4 * sd
    single = [abs(estimate_lag(x, y, fs) - lag) for x, y in pairs]
    assert max(single) < 4 * sigma / np.sqrt(min(np.sum(np.gradient(x, 1 / fs) ** 2) for x, _ in pairs))


def test_estimate_lag_peak_outside_window_raises():
    fs = 500.0
    t = np.arange(3000) / fs
    with pytest.raises(DegenerateInputError, match="edge"):
        estimate_lag(_pulse(t), _pulse(t - 0.2), fs, max_lag_s=0.05)


def test_estimate_lag_degenerate_inputs_raise():
    with pytest.raises(DegenerateInputError, match="flat|undefined"):
        estimate_lag(np.ones(1000), np.ones(1000), 500.0)
    with pytest.raises(DegenerateInputError, match="same shape"):
        estimate_lag(np.ones(1000), np.ones(999), 500.0)
    with pytest.raises(DegenerateInputError, match="no finite"):
        estimate_lag(np.full(1000, np.nan), np.ones(1000), 500.0)
    with pytest.raises(DegenerateInputError, match="empty"):
        estimate_lag_multi([], 500.0)


def test_residual_analysis_cutoff_between_signal_and_noise():
    rng = np.random.default_rng(5)
    fs = 100.0
    t = np.arange(2000) / fs
    clean = np.sin(2 * np.pi * 0.5 * t) + 0.3 * np.sin(2 * np.pi * 2.0 * t)
    grid = np.arange(1.0, 45.0, 0.5)
    cut = []
    for sigma in (1e-4, 1e-2):
        g, res, fc = residual_analysis(clean + sigma * rng.normal(size=t.size), fs, grid)
        assert np.array_equal(g, grid) and res.shape == grid.shape
        # the residual at the top of the grid is nearly all noise: ~ sigma * sqrt(1 - fc/fn)
        assert 0.2 * sigma < res[-1] < sigma
        cut.append(fc)
    assert 2.0 < cut[1] < cut[0] < 20.0  # above the 2 Hz content; more noise -> lower cut-off


def test_residual_analysis_bad_grid_raises():
    with pytest.raises(DegenerateInputError, match="increasing"):
        residual_analysis(np.zeros(500), 100.0, [5.0, 4.0, 3.0, 2.0])


def test_lowpass_runs_matches_lowpass_on_each_stretch():
    from imubio import signals

    # Each gap-free stretch must be filtered exactly as lowpass would filter it alone,
    # NaN must stay where the gap was, and a stretch too short to pad stays NaN.
    rng = np.random.default_rng(7)
    fs = 100.0
    x = np.cumsum(rng.normal(size=(400, 2)), axis=0)
    x[150:170, 0] = np.nan
    x[395:, 1] = np.nan
    x[200:203, 1] = np.nan
    x[203:208, 1] = 1.0  # 5 samples between two gaps: too short for the edge padding
    x[208:210, 1] = np.nan
    y = signals.lowpass_runs(x, fs, 6.0)
    np.testing.assert_allclose(y[:150, 0], signals.lowpass(x[:150, 0], fs, 6.0), atol=1e-12)
    np.testing.assert_allclose(y[170:, 0], signals.lowpass(x[170:, 0], fs, 6.0), atol=1e-12)
    assert np.isnan(y[150:170, 0]).all() and np.isnan(y[395:, 1]).all()
    assert np.isnan(y[203:208, 1]).all()
    np.testing.assert_allclose(y[210:395, 1], signals.lowpass(x[210:395, 1], fs, 6.0), atol=1e-12)
