"""Zero-phase Butterworth low-pass (:func:`lowpass`), also across gaps (:func:`lowpass_runs`).

``cutoff`` is the -3 dB point of the whole two-pass filter. The designed sections are cached
(designing costs more than filtering a trial); scipy.signal is imported on first use.
"""

from __future__ import annotations

import functools

import numpy as np
from numpy.typing import ArrayLike, NDArray

from imubio.errors import DegenerateInputError
from imubio.signals.sampling import _check_fs, true_runs

__all__ = ["lowpass", "lowpass_runs"]


def _butter_sos(fs: float, cutoff: float, order: int, two_pass_correction: bool) -> tuple[NDArray, NDArray]:
    """(sos, zi) of the low-pass: its sections and ``signal.sosfilt_zi`` of them, read-only."""
    return _design(float(fs), float(cutoff), order, bool(two_pass_correction))


@functools.lru_cache(maxsize=512)
def _design(fs: float, cutoff: float, order, two_pass_correction: bool) -> tuple[NDArray, NDArray]:
    """(sos, zi): the Butterworth sections and ``signal.sosfilt_zi`` of them, both read-only.

    Cached: a residual analysis or a study's trials ask for the same few filters again and
    again, and designing one (``signal.butter``) costs more than running it on a trial.
    """
    nyq = fs / 2.0
    cutoff = float(cutoff)
    if not (0 < cutoff < nyq):
        raise DegenerateInputError(
            f"cutoff = {cutoff!r} Hz at fs = {fs:.6g} Hz; expected 0 < cutoff < {nyq:.6g} Hz (Nyquist)."
        )
    if int(order) != order or order < 1:
        raise DegenerateInputError(f"order = {order!r}; expected a positive integer.")
    order = int(order)
    design = cutoff
    if two_pass_correction:
        # Two passes square the gain: |H|^2 = 1 / (1 + (tan(pi f/fs)/tan(pi fd/fs))^(2n))^2.
        # That is 1/2 at f = cutoff when tan(pi fd/fs) = tan(pi cutoff/fs) / (sqrt2 - 1)^(1/(2n)).
        c = (np.sqrt(2.0) - 1.0) ** (1.0 / (2 * order))
        design = fs / np.pi * np.arctan(np.tan(np.pi * cutoff / fs) / c)
    # here, not at the top: scipy.signal brings scipy.stats, ~0.5 s CPU of the start of a
    # kernel that only reads the shared chain (docs/speed.md)
    from scipy import signal

    sos = signal.butter(order, design, btype="low", fs=fs, output="sos")
    zi = signal.sosfilt_zi(sos)
    sos.setflags(write=False)
    zi.setflags(write=False)
    return sos, zi


def _filtfilt(sos: NDArray, zi: NDArray, x: NDArray) -> NDArray:
    """``signal.sosfiltfilt(sos, x, axis=0)`` with its default odd padding, given ``zi =
    signal.sosfilt_zi(sos)`` (from the design cache): the same passes with the same initial
    conditions, without solving for them at every call."""
    pad = _padlen(sos)
    return _two_passes(sos, zi, _odd_extension(x, pad))[pad:-pad]


def _odd_extension(x: NDArray, pad: int) -> NDArray:
    """``x`` extended at both ends by ``pad`` samples, odd about its end samples (sosfiltfilt's)."""
    return np.concatenate([2.0 * x[:1] - x[pad:0:-1], x, 2.0 * x[-1:] - x[-2:-pad - 2:-1]], axis=0)


def _two_passes(sos: NDArray, zi: NDArray, ext: NDArray) -> NDArray:
    """Forward and backward pass of ``sos`` over the extended signal ``ext`` (axis 0)."""
    from scipy import signal  # on first use: ~0.5 s CPU to import (see _design)

    if len(sos) == 1:  # one biquad (order <= 2): lfilter runs it about twice as fast as
        # sosfilt, the same recursion (direct form II transposed), equal to ~1e-15 relative
        b, a = sos[0, :3], sos[0, 3:]
        zi = zi[0].reshape((2,) + (1,) * (ext.ndim - 1))
        y, _ = signal.lfilter(b, a, ext, axis=0, zi=zi * ext[:1])
        y, _ = signal.lfilter(b, a, y[::-1], axis=0, zi=zi * y[-1:])
        return y[::-1]
    sos = np.array(sos)  # a writable copy (scipy's sosfilt wants one; the cache's are read-only)
    zi = zi.reshape((len(sos), 2) + (1,) * (ext.ndim - 1))
    y, _ = signal.sosfilt(sos, ext, axis=0, zi=zi * ext[:1])
    y, _ = signal.sosfilt(sos, y[::-1], axis=0, zi=zi * y[-1:])
    return y[::-1]


def _padlen(sos: NDArray) -> int:
    """The edge padding ``scipy.signal.sosfiltfilt`` uses by default for ``sos`` [samples]."""
    return 3 * (2 * len(sos) + 1 - min((sos[:, 2] == 0).sum(), (sos[:, 5] == 0).sum()))


def lowpass(
    x: ArrayLike,
    fs: float,
    cutoff: float,
    order: int = 2,
    *,
    two_pass_correction: bool = True,
) -> NDArray[np.float64]:
    """Zero-phase Butterworth low-pass along axis 0 (``sosfiltfilt``).

    Cut-off convention: by default ``cutoff`` is the -3 dB frequency of the
    *whole* zero-phase filter (forward and backward pass together): the
    single-pass design frequency is raised (Winter's correction, done exactly
    for the bilinear-transform Butterworth) so that a sinusoid at ``cutoff``
    comes out at 1/sqrt(2) of its amplitude. With
    ``two_pass_correction=False`` ``cutoff`` is the single-pass design
    frequency, and the two-pass filter is at -6 dB there (its -3 dB point is
    then 0.80 x cutoff for order 2). The effective order is ``2 * order``.

    Parameters
    ----------
    x : array_like, shape (N, ...)
        Signal, time-first, any unit (the output has the same unit). No NaN.
    fs : float
        Sampling rate [Hz].
    cutoff : float
        -3 dB frequency [Hz], 0 < cutoff < fs / 2 (see above).
    order : int, default 2
        Order of the single-pass Butterworth.
    two_pass_correction : bool, default True
        See the cut-off convention above.

    Returns
    -------
    y : ndarray, shape (N, ...)
        Filtered signal, no phase shift.

    Raises
    ------
    DegenerateInputError
        If ``x`` has NaN (fill gaps first, e.g. :func:`imubio.markers.fill_gaps`),
        is too short for the filter's edge padding, or the cut-off is out of range.

    Examples
    --------
    >>> import numpy as np
    >>> fs = 100.0
    >>> t = np.arange(1000) / fs
    >>> y = lowpass(np.sin(2 * np.pi * 6.0 * t), fs, cutoff=6.0)
    >>> float(np.round(np.sqrt(2) * y[300:700].std(), 4))  # amplitude 1/sqrt(2) at the cut-off
    0.7071
    """
    fs = _check_fs(fs)
    x = np.asarray(x, dtype=float)
    nan = int(np.isnan(x).sum())
    if nan:
        raise DegenerateInputError(
            f"x has {nan} NaN values out of {x.size}; the Butterworth filter cannot "
            "pass through gaps. Fill them first (imubio.markers.fill_gaps) or filter "
            "each gap-free stretch on its own."
        )
    sos, zi = _butter_sos(fs, cutoff, order, two_pass_correction)
    _check_length(x, sos)
    return _filtfilt(sos, zi, x)


def _check_length(x: NDArray, sos: NDArray) -> None:
    padlen = _padlen(sos)
    if x.shape[0] <= padlen:
        raise DegenerateInputError(
            f"x has {x.shape[0]} samples; this filter needs more than {padlen} "
            "(its edge padding). Give a longer recording or a lower order."
        )


def lowpass_runs(x: ArrayLike, fs: float, cutoff: float, order: int = 2) -> NDArray[np.float64]:
    """:func:`lowpass` for data with gaps: each gap-free stretch of each column on its own.

    Marker data keep NaN where a gap was too long to fill; filtering stops at the gap
    instead of smearing it. Stretches too short for the filter's edge padding are left
    NaN (too little data to filter honestly).

    Parameters
    ----------
    x : array_like, shape (N, ...)
        Signal, time-first; NaN marks missing samples.
    fs, cutoff, order
        As :func:`lowpass`.

    Returns
    -------
    y : ndarray, shape (N, ...)
        Filtered signal with NaN where ``x`` had NaN (and in too-short stretches).

    Examples
    --------
    >>> import numpy as np
    >>> x = np.sin(np.linspace(0, 6, 300))
    >>> x[140:160] = np.nan
    >>> y = lowpass_runs(x, 100.0, 6.0)
    >>> int(np.isnan(y).sum()), float(np.round(np.nanmax(np.abs(y - x)), 3))
    (20, 0.003)
    """
    x = np.asarray(x, dtype=float)
    flat = x.reshape(x.shape[0], -1)
    out = np.full_like(flat, np.nan)
    sos, zi = _butter_sos(_check_fs(fs), cutoff, order, True)
    padlen = _padlen(sos)
    finite = np.isfinite(flat)
    groups: dict[bytes, list[int]] = {}  # channels with the same gaps are filtered together
    for j in range(flat.shape[1]):
        groups.setdefault(np.packbits(finite[:, j]).tobytes(), []).append(j)
    for cols in groups.values():  # loops over channel groups and gaps, never over samples
        for start, stop in zip(*true_runs(finite[:, cols[0]]), strict=True):
            if stop - start > padlen:
                out[start:stop, cols] = _filtfilt(sos, zi, flat[start:stop, cols])
    return out.reshape(x.shape)
