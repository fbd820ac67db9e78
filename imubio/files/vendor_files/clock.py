"""A vendor's clock: a rate from time stamps quantised to ticks, counters that wrap, dropped packets.

Every vendor's file passes here (text exports and APDM's HDF5 alike): each sample gets its
packet index on a uniform clock, a counter may fall back only by its period, and a short run
of dropped packets is filled by linear interpolation (with a warning) while a longer one stays
NaN for the chain to refuse.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from imubio.errors import CSVError, DegenerateGeometryWarning

__all__ = ["MAX_FILLED_PACKETS", "RATE_AGREEMENT", "rate_and_index", "check_wraps", "place_on_counter"]

#: Dropped packets up to this many in a row are filled by linear interpolation (with a
#: warning); a longer gap stays NaN and the chain refuses it, naming the time.
MAX_FILLED_PACKETS = 3
#: A rate from the header and one from the counter or time column may differ by this much
#: (relative): vendors round the nominal rate (60 Hz for 60.0006 Hz), a wrong rate is off by %.
RATE_AGREEMENT = 2e-3


def rate_and_index(t: np.ndarray) -> tuple[float, np.ndarray]:
    """The rate [Hz] of a clock quantised to its ticks (83 or 84 ticks of 100 µs at 120 Hz), and
    each sample's packet index: every step counted in whole samples, the rate from their sum."""
    step = np.diff(t)
    counts = np.maximum(np.round(step * (1.0 / float(np.median(step)))), 1)
    fs = float(counts.sum() / (t[-1] - t[0]))
    return fs, np.concatenate([[0.0], np.cumsum(counts)])


def check_wraps(path: Path, raw: np.ndarray, wrap: float, name: str, first: int) -> None:
    """A counter may fall back only by its period (a wrap); any other fall is refused."""
    step = np.diff(raw)
    back = np.flatnonzero(step < 0)
    for k in back:
        if not abs(step[k] + wrap) < 0.5 * wrap:
            raise CSVError(f"{path}: the counter {name!r} jumps back from {raw[k]:g} to {raw[k + 1]:g} on line "
                           f"{first + k + 1}, which is not a wrap at {wrap:g}: two recordings are joined, or "
                           "the file was edited; export each recording on its own")


def place_on_counter(path: Path, values: np.ndarray, index, time, fs):
    """Rows on a uniform clock: dropped packets as NaN rows, short runs of them interpolated."""
    if index is None:
        return values, 0
    idx = index.astype(np.int64)
    if (np.diff(idx) < 1).any():
        k = int(np.flatnonzero(np.diff(idx) < 1)[0])
        raise CSVError(f"{path}: two samples fall on one tick of the clock (data row {k + 2}); "
                       "the rate or clock unit does not fit the file")
    n = int(idx[-1]) + 1
    full = np.full((n, values.shape[1]), np.nan)
    full[idx] = values
    dropped = n - len(idx)
    if dropped:
        missing = np.ones(n, bool)
        missing[idx] = False
        # here, not at the top: imubio.signals brings scipy, which `import imubio.study` leaves out
        from imubio.signals import true_runs

        starts, stops = true_runs(missing)
        short = (stops - starts) <= MAX_FILLED_PACKETS
        k = np.arange(n)
        for a, b in zip(starts[short], stops[short], strict=True):
            for j in range(values.shape[1]):
                full[a:b, j] = np.interp(k[a:b], [a - 1, b], [full[a - 1, j], full[b, j]])
        longest = int((stops - starts).max())
        warnings.warn(f"{path}: {dropped} packet(s) dropped in {len(starts)} gap(s) (the longest "
                      f"{longest} packets, {longest / fs * 1e3:.3g} ms); gaps of up to {MAX_FILLED_PACKETS} "
                      "are filled linearly" + ("" if short.all() else ", longer ones stay empty and "
                                               "the chain names them"), DegenerateGeometryWarning, stacklevel=4)
    return full, dropped

