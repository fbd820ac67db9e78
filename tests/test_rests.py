"""Tests of imubio.rests: still stretches found from the data alone."""

import numpy as np
import pytest

from imubio.errors import DegenerateInputError
from imubio.rests import find_rests
from tests._static_set import DEG, _simulate_static_set


# --------------------------------------------------------------------------------------
# rests
# --------------------------------------------------------------------------------------
def test_find_rests_recovers_static_stretches():
    rng = np.random.default_rng(200)
    acc, gyro, fs, _ = _simulate_static_set(rng, poses=("+z", "-x", "+y"), turn_axes="")
    rests = find_rests(acc, gyro, fs)
    # truth: rests at [0, 5), [7, 12), [14, 19) s (2 s moves between)
    true = [(0.0, 5.0), (7.0, 12.0), (14.0, 19.0)]
    assert len(rests) == 3
    for s, (t0, t1) in zip(rests, true, strict=True):
        assert t0 * fs <= s.start and s.stop <= t1 * fs  # inside the true rest
        assert (s.stop - s.start) / fs > (t1 - t0) - 1.2  # and most of it


def test_find_rests_rejects_slow_constant_rate_turn():
    # a 1 s long stretch of constant 20 °/s rate has a low moving std but is no rest
    rng = np.random.default_rng(201)
    fs = 500.0
    n = int(12 * fs)
    t = np.arange(n) / fs
    rate = np.interp(t, [0, 4, 4.5, 7.5, 8, 12], [0, 0, 20, 20, 0, 0]) * DEG
    gyro = 2.5 + 0.0125 / DEG * rate[:, None] * [0, 0, 1] + 0.005 * rng.normal(size=(n, 3))
    acc = 2.5 + 0.001 * rng.normal(size=(n, 3))
    rests = find_rests(acc, gyro, fs)
    assert len(rests) == 2
    assert rests[0].stop <= 4 * fs and rests[1].start >= 8 * fs


def test_find_rests_nan_raises():
    acc = np.full((1000, 3), 2.5)
    acc[10, 1] = np.nan
    with pytest.raises(DegenerateInputError, match="1 NaN"):
        find_rests(acc, np.full((1000, 3), 2.5), 500.0)
