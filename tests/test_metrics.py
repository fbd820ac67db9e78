"""Tests of imubio.metrics against numpy/scipy on the valid subset."""

import numpy as np
import pytest
from scipy import stats

from imubio.errors import DegenerateInputError
from imubio.metrics import bland_altman, pearson_r, rmse


def _with_nans(rng, shape, frac=0.1):
    a = rng.normal(size=shape)
    b = a + 0.3 * rng.normal(size=shape) + 0.1
    a[rng.random(shape) < frac] = np.nan
    b[rng.random(shape) < frac] = np.nan
    return a, b


def test_rmse_ignores_nan_pairs_per_axis():
    rng = np.random.default_rng(1)
    a, b = _with_nans(rng, (500, 3))
    got = rmse(a, b)
    assert got.shape == (3,)
    for k in range(3):
        ok = np.isfinite(a[:, k]) & np.isfinite(b[:, k])
        assert np.isclose(got[k], np.sqrt(np.mean((a[ok, k] - b[ok, k]) ** 2)), rtol=1e-13)


def test_rmse_axis_none_pools_everything():
    rng = np.random.default_rng(2)
    a, b = _with_nans(rng, (100, 3))
    ok = np.isfinite(a) & np.isfinite(b)
    assert np.isclose(rmse(a, b, axis=None), np.sqrt(np.mean((a[ok] - b[ok]) ** 2)))


def test_pearson_r_matches_scipy_on_valid_subset():
    rng = np.random.default_rng(3)
    a, b = _with_nans(rng, (400, 3))
    got = pearson_r(a, b)
    for k in range(3):
        ok = np.isfinite(a[:, k]) & np.isfinite(b[:, k])
        assert np.isclose(got[k], stats.pearsonr(a[ok, k], b[ok, k]).statistic, rtol=1e-12)


def test_pearson_r_constant_input_raises():
    with pytest.raises(DegenerateInputError, match="constant"):
        pearson_r(np.ones(10), np.arange(10.0))


def test_bland_altman_matches_manual():
    rng = np.random.default_rng(4)
    a, b = _with_nans(rng, (300,))
    ok = np.isfinite(a) & np.isfinite(b)
    d = a[ok] - b[ok]
    bias, lo, hi = bland_altman(a, b)
    assert np.isclose(bias, d.mean())
    assert np.isclose(hi - bias, 1.96 * d.std(ddof=1))
    assert np.isclose(bias - lo, 1.96 * d.std(ddof=1))


def test_bland_altman_per_axis_and_k():
    rng = np.random.default_rng(5)
    a, b = _with_nans(rng, (200, 2), frac=0.0)
    bias, lo, hi = bland_altman(a, b, k=2.0)
    d = a - b
    assert np.allclose(hi - lo, 4.0 * d.std(axis=0, ddof=1))


@pytest.mark.parametrize("func", [rmse, pearson_r, bland_altman])
def test_metrics_all_nan_raise(func):
    a = np.array([np.nan, 1.0, np.nan])
    b = np.array([1.0, np.nan, np.nan])
    with pytest.raises(DegenerateInputError, match="fewer than"):
        func(a, b)


@pytest.mark.parametrize("func", [rmse, pearson_r, bland_altman])
def test_metrics_empty_raise(func):
    with pytest.raises(DegenerateInputError):
        func(np.array([]), np.array([]))


def test_metrics_one_empty_column_raises():
    a = np.ones((5, 2))
    a[:, 1] = np.nan
    with pytest.raises(DegenerateInputError):
        rmse(a, np.zeros((5, 2)))


def test_metrics_shape_mismatch_raises():
    with pytest.raises(DegenerateInputError, match="same shape"):
        rmse(np.ones(3), np.ones(4))
