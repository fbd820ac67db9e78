"""figures: one style, byte-identical files, and the paper's Fig. 3 layout."""

import hashlib

import numpy as np
import pytest

from imubio.chains.pipeline import TrialComparison
from imubio.report import figures
from imubio.report.figures.traces import trace


def _comparison(saturated_from=None):
    rng = np.random.default_rng(31)
    t = np.arange(0, 3, 0.002)
    omega = np.column_stack([np.sin(t), np.cos(t), -2 * np.exp(-(t - 1.5) ** 2 / 0.05)])
    force = np.column_stack([9.8 * np.cos(t / 3), 9.8 * np.sin(t / 3), 0.1 * np.sin(5 * t)])
    saturated = np.zeros(t.size, bool)
    excluded = np.zeros(t.size, bool)
    if saturated_from is not None:
        saturated[saturated_from:saturated_from + 50] = True
        excluded[saturated_from - 25:saturated_from + 75] = True  # a 25-sample guard band
    return TrialComparison("trial", t, omega + rng.normal(scale=1e-3, size=omega.shape), omega,
                           force, force, ~excluded, saturated, excluded)


def test_fig3_has_three_axes_and_shades_saturation():
    plain = figures.fig3(_comparison(), "b", "right thigh")
    shaded = figures.fig3(_comparison(saturated_from=600), "b", "right thigh")
    assert len(plain.axes) == 3 and plain._suptitle.get_text().startswith("Fig. 3b")
    # saturated samples and the guard band shaded, in two tones; none without saturation
    assert len(shaded.axes[0].collections) == 2 and len(plain.axes[0].collections) == 0
    # the sensor's line is broken where it clipped and over the guard band (drawn faint there)
    solid = shaded.axes[2].lines[0].get_ydata()
    assert np.isnan(solid[575:675]).all() and np.isfinite(solid[:575]).all()
    faint = shaded.axes[2].lines[1].get_ydata()
    assert np.isfinite(faint[575:600]).all() and np.isnan(faint[600:650]).all()
    with pytest.raises(ValueError, match="quantity"):
        figures.fig3(_comparison(), "c")


def test_save_is_byte_identical_on_rerun(tmp_path):
    digests = []
    for run in range(2):
        figures.apply_style()
        fig = figures.fig3(_comparison(saturated_from=600), "a", "right thigh")
        paths = figures.save(fig, f"fig3a_run{run}", folder=tmp_path, formats=("png", "pdf", "svg"))
        digests.append([hashlib.sha256(p.read_bytes()).hexdigest() for p in paths])
    assert digests[0] == digests[1]


def _png(fig) -> bytes:
    import io

    import matplotlib.pyplot as plt

    buffer = io.BytesIO()
    fig.savefig(buffer, format="png")
    plt.close(fig)
    return buffer.getvalue()


def _long_trace(noise: float):
    """400 s at 500 Hz (200 000 samples, 190 a pixel column of a 7-inch figure at 150 dpi): a
    slow sine with white noise of ``noise``, a 1 s gap and a one-sample spike."""
    rng = np.random.default_rng(7)
    t = np.arange(0, 400, 1 / 500)
    y = np.sin(2 * np.pi * 0.05 * t) + rng.normal(scale=noise, size=t.size)
    y[60000:60500] = np.nan
    y[100000] = 3.0
    return t, y


def _drawn(t, y, plot):
    import matplotlib.pyplot as plt

    from imubio.run import publish

    figures.apply_style()
    fig, ax = plt.subplots(figsize=(7.0, 3.0))
    plot(ax, t, y, lw=0.8)
    return publish._pixels(_png(fig))


def _full(ax, t, y, **kwargs):
    return ax.plot(t, y, **kwargs)


@pytest.mark.parametrize("noise", [0.0, 0.05])
def test_decimated_trace_looks_like_the_full_one(noise):
    # The same figure drawn from all 200 000 samples and from the decimated ones (M4, four bins a
    # pixel column); 472 500 pixels. A smooth line: anti-aliasing of the same curve through fewer
    # vertices moves edge pixels by a few levels of 255; more than 25 only at the spike's foot,
    # where the full line goes up and down two coincident segments (2 pixels seen; at most 10).
    # A band of noise: anti-aliased coverage builds up where hundreds of segments overlap in one
    # column, differently from a few, so single edge pixels move; at most 0.5 % of the pixels by
    # more than 25 levels (seen 0.36 %). Stride decimation, below, fails the same check.
    t, y = _long_trace(noise)
    full, decimated = _drawn(t, y, _full), _drawn(t, y, trace)
    assert full.shape == decimated.shape
    allowed = 10 if noise == 0 else 0.005 * full.shape[0] * full.shape[1]

    def moved(image):
        return int((np.abs(full - image).max(axis=2) > 25).sum())

    assert moved(decimated) <= allowed, moved(decimated)
    # every 50th sample (4000 of them, as many as M4 keeps) drops the spike: the check can fail
    stride = _drawn(t, y, lambda ax, t, y, **kw: ax.plot(t[::50], y[::50], **kw))
    assert moved(stride) > allowed


def test_decimated_keeps_ends_extremes_and_gaps():
    t, y = _long_trace(0.05)
    keep = figures.decimated(t, y, columns=1000)
    assert len(keep) < 0.03 * len(t)                   # 4 a bin at most, the gap's NaNs and edges
    assert keep[0] == 0 and keep[-1] == len(t) - 1 and np.all(np.diff(keep) > 0)
    assert 100000 in keep                               # the spike
    assert set(range(59999, 60501)) <= set(keep)        # the gap and its two neighbours
    assert np.nanmax(y[keep]) == np.nanmax(y) and np.nanmin(y[keep]) == np.nanmin(y)
    short = figures.decimated(t[:4000], y[:4000], columns=1000)  # 4 a bin or fewer: untouched
    assert np.array_equal(short, np.arange(4000))


def test_trials_overview_draws_every_trial_once_and_names_the_featured():
    from imubio.chains.chain_cache import chain_result
    from imubio.study import load_study

    result = chain_result(load_study())
    fig = figures.trials_overview(result)
    rmse_ax, peak_ax = fig.axes
    every, saturated = rmse_ax.lines[0], rmse_ax.lines[1]
    assert len(every.get_xdata()) == len(result.trial_names)
    expected = [result.trial_figures()[n]["omega_B_rmse_deg_s"] for n in result.trial_names]
    np.testing.assert_array_equal(every.get_ydata(), expected)
    # the twin's one fast trial clips the gyro; its four trials are all featured (≤ 4 shown)
    assert len(saturated.get_xdata()) == 1
    assert {t.get_text() for t in rmse_ax.texts} == set(result.featured_trials())
    assert len(peak_ax.texts) == len(result.featured_trials())
