"""imubio._rows: reductions of (N, 3) arrays column by column, against numpy's own."""

import numpy as np

from imubio import _rows


def test_row_reductions_are_numpys_bit_for_bit():
    # the same additions and products in the same order: equal, not close
    rng = np.random.default_rng(0)
    a, b = rng.standard_normal((1000, 3)), rng.standard_normal((1000, 3))
    a[5, 1], b[7, 2] = np.nan, np.inf
    assert np.array_equal(_rows.rows_finite(a, b), np.isfinite(a).all(axis=1) & np.isfinite(b).all(axis=1))
    assert np.array_equal(_rows.row_norms(a), np.linalg.norm(a, axis=1), equal_nan=True)
    assert np.array_equal(_rows.row_squares(b), np.sum(b ** 2, axis=1), equal_nan=True)
    assert np.array_equal(_rows.row_cross(a, b), np.cross(a, b), equal_nan=True)
    q = rng.standard_normal((50, 4))
    assert np.array_equal(_rows.row_norms(q), np.linalg.norm(q, axis=1))


def test_column_sums_are_numpys_to_rounding():
    # pairwise sums of each column against numpy's row-by-row sums: n · eps of the |x| sum
    rng = np.random.default_rng(1)
    x = 1e3 + rng.standard_normal((8571, 3))
    tol = 8571 * np.finfo(float).eps * np.abs(x).sum(axis=0)
    assert (np.abs(_rows.column_sums(x) - x.sum(axis=0)) <= tol).all()
    assert (np.abs(_rows.column_means(x) - x.mean(axis=0)) <= tol / 8571).all()


def test_select_rows_is_boolean_indexing():
    rng = np.random.default_rng(2)
    x = rng.standard_normal((200, 3))
    for keep in (np.ones(200, bool), np.arange(200) > 3, (np.arange(200) > 3) & (np.arange(200) < 190),
                 rng.random(200) > 0.3, np.zeros(200, bool)):
        assert np.array_equal(_rows.select_rows(x, keep), x[keep])
