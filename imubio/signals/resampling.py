"""Cubic-spline resampling between rates (:func:`resample`), its splines built once
(:class:`Resampler`); never across a gap, never beyond the ends.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from imubio.errors import DegenerateInputError

__all__ = ["resample", "Resampler"]


def resample(t_in: ArrayLike, x: ArrayLike, t_out: ArrayLike) -> NDArray[np.float64]:
    """Cubic-spline resampling of a time series onto other time stamps.

    Use it between the point rate and the analog rate (e.g. marker-derived
    ``omega_B`` at 100 Hz onto the gyro's 500 Hz time stamps). A not-a-knot
    cubic spline through the valid samples of each channel is evaluated at
    ``t_out``. Output is NaN where ``t_out`` lies outside ``[t_in[0], t_in[-1]]``
    (no extrapolation; a tolerance of 1e-9 sample intervals absorbs rounding)
    and in every input interval that has a NaN sample at either end (no
    interpolation across gaps). Going down in rate does not anti-alias:
    low-pass first.

    Parameters
    ----------
    t_in : array_like, shape (N,)
        Strictly increasing sample times [s].
    x : array_like, shape (N, ...)
        Samples at ``t_in`` (unit U); NaN = missing.
    t_out : array_like, shape (K,)
        Times to evaluate at [s], any order.

    Returns
    -------
    x_out : ndarray, shape (K, ...)
        Resampled signal [U].

    Examples
    --------
    >>> import numpy as np
    >>> t_in = np.arange(6) / 100.0
    >>> x = np.sin(t_in)
    >>> t_out = np.array([0.012, 0.031, 0.07])
    >>> np.round(resample(t_in, x, t_out), 6)
    array([0.012   , 0.030995,      nan])
    """
    return Resampler(t_in, x)(t_out)


class Resampler:
    """:func:`resample` in two steps: the splines built once, evaluated at any times.

    ``Resampler(t_in, x)(t_out)`` is ``resample(t_in, x, t_out)``, number for number; use it
    when one signal is put on several time bases (e.g. the gyro at the optical times with
    and without a lag), so its splines are built once. One not-a-knot cubic spline serves
    every channel with the same missing samples (``make_interp_spline(k=3)`` with ``axis=0``:
    the spline of ``CubicSpline``, equal to it to ~1e-15 relative, built about twice as fast).

    Parameters
    ----------
    t_in : array_like, shape (N,)
        Strictly increasing sample times [s].
    x : array_like, shape (N, ...)
        Samples at ``t_in``; NaN = missing.

    Examples
    --------
    >>> import numpy as np
    >>> t_in = np.arange(6) / 100.0
    >>> spline = Resampler(t_in, np.sin(t_in))
    >>> bool(np.array_equal(spline([0.012, 0.031]), resample(t_in, np.sin(t_in), [0.012, 0.031])))
    True
    """

    def __init__(self, t_in: ArrayLike, x: ArrayLike):
        t_in = np.asarray(t_in, dtype=float)
        x = np.asarray(x, dtype=float)
        if t_in.ndim != 1 or x.shape[:1] != t_in.shape:
            raise DegenerateInputError(
                f"t_in has shape {t_in.shape} and x {x.shape}; expected t_in (N,) and x (N, ...)."
            )
        if t_in.size < 2:
            raise DegenerateInputError(f"t_in has {t_in.size} samples; resampling needs at least 2.")
        dt = np.diff(t_in)
        if not (np.isfinite(t_in).all() and (dt > 0).all()):
            raise DegenerateInputError(
                "t_in must be finite and strictly increasing; sort it or drop repeated times."
            )
        self.t_in, self.tail, self.tol = t_in, x.shape[1:], 1e-9 * dt.min()
        X = x.reshape(x.shape[0], -1)
        self.width = X.shape[1]
        nanmask = np.isnan(X)
        groups: dict[bytes, list[int]] = {}
        for c in range(X.shape[1]):
            groups.setdefault(np.packbits(nanmask[:, c]).tobytes(), []).append(c)
        # on first use: scipy.interpolate costs ~0.2 s CPU to import, which a kernel that
        # only reads the shared chain does not pay (as scipy.signal, filters._design)
        from scipy import interpolate

        self.groups = []  # (columns, missing mask, evaluator or None when < 2 samples)
        for cols in groups.values():
            miss = nanmask[:, cols[0]]
            ok = ~miss
            if ok.sum() < 2:
                continue
            if ok.sum() == 2:
                t2, X2 = t_in[ok], X[ok][:, cols]

                def f(te, t2=t2, X2=X2):
                    return np.stack([np.interp(te, t2, X2[:, k]) for k in range(X2.shape[1])], axis=1)
            elif ok.sum() == 3:  # not-a-knot through three points: the parabola
                f = interpolate.CubicSpline(t_in[ok], X[ok][:, cols], axis=0)
            else:  # the same not-a-knot cubic as a B-spline: built in about half the time
                f = interpolate.make_interp_spline(t_in[ok], X[ok][:, cols], k=3, axis=0)
            self.groups.append((cols, miss, f))

    def __call__(self, t_out: ArrayLike) -> NDArray[np.float64]:
        """The signal at ``t_out`` (shape (K,), any order): shape (K, ...), NaN as :func:`resample`."""
        t_out = np.asarray(t_out, dtype=float)
        if t_out.ndim != 1:
            raise DegenerateInputError(f"t_out has shape {t_out.shape}; expected (K,).")
        t_in, tol = self.t_in, self.tol
        out = np.full((t_out.size, self.width), np.nan)
        inside = (t_out >= t_in[0] - tol) & (t_out <= t_in[-1] + tol)
        te = np.clip(t_out[inside], t_in[0], t_in[-1])
        every = inside.all()
        j = None
        for cols, miss, f in self.groups:
            vals = f(te)
            if miss.any():  # NaN in every output interval with a missing sample at either end
                if j is None:  # interval index of each output time: t_in[j] <= te <= t_in[j+1]
                    j = np.clip(np.searchsorted(t_in, te, side="right") - 1, 0, t_in.size - 2)
                    on_knot = t_in[j] == te  # exactly on a knot: only that sample matters
                    on_knot_next = t_in[j + 1] == te
                bad = np.where(on_knot, miss[j], np.where(on_knot_next, miss[j + 1], miss[j] | miss[j + 1]))
                vals[bad] = np.nan
            if every:
                out[:, cols] = vals
            else:
                sub = out[inside]
                sub[:, cols] = vals
                out[inside] = sub
        return out.reshape((t_out.size,) + self.tail)
