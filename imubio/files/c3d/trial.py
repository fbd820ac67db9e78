"""The :class:`Trial` record: marker trajectories and analog channels of one recording.

Every array is time-first. Marker positions are in metres in the lab frame G
of the optical system, shape ``(N, M, 3)``; a missing marker sample is NaN.
Analog channels are in the physical units the file states (volts for the
suite's own files), shape ``(N_a, C)``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from imubio.errors import C3DError, LabelError

__all__ = ["Trial"]


@dataclass(repr=False, eq=False)
class Trial:
    """One recording: marker trajectories and analog channels of a C3D file.

    Parameters
    ----------
    points : ndarray, shape (N, M, 3)
        Marker positions in the lab frame G [m]; NaN where a marker is not seen.
    point_labels : list of str, length M
        Marker labels (stripped).
    point_rate : float
        Marker sampling rate [Hz].
    analogs : ndarray, shape (N_a, C), optional
        Analog samples in the physical units of ``analog_units`` (after the
        file's offset, scale and general scale); none (shape (0, 0)) by default.
    analog_labels : list of str, length C, optional
        Analog channel labels (stripped).
    analog_units : list of str, length C, optional
        Unit of each analog channel as the file states it (``"V"``, ``"N"``, ...).
    analog_rate : float, default 0.0
        Analog sampling rate [Hz], an integer multiple of ``point_rate`` when
        there are analog channels.
    first_frame : int, default 1
        Number of the first frame, 1-based as in C3D.
    events : list of (str, float), optional
        Event label and time [s], on the same time base as :attr:`point_time`.
    manufacturer : str, optional
        The system that wrote the file (MANUFACTURER group), "" when unknown.
    source : str, optional
        Path the trial was read from, "" when built in memory.

    Notes
    -----
    A trial may have zero markers (M = 0, analog-only) or zero analog channels
    (C = 0). With analog channels, ``N_a = N * analog_rate / point_rate``.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> trial = Trial(points=rng.normal(size=(4, 2, 3)), point_labels=["A", "B"],
    ...               point_rate=100.0, analogs=np.zeros((20, 1)), analog_labels=["EMG"],
    ...               analog_units=["V"], analog_rate=500.0)
    >>> trial.marker("B").shape, trial.analog_time[:3]
    ((4, 3), array([0.   , 0.002, 0.004]))

    Markers only, in one line:

    >>> Trial(rng.normal(size=(4, 2, 3)), ["A", "B"], 100.0)
    Trial(4 frames, 2 markers at 100 Hz, 0 analog channels at 0 Hz, source='')
    """

    points: np.ndarray
    point_labels: list[str]
    point_rate: float
    analogs: np.ndarray | None = None
    analog_labels: list[str] = field(default_factory=list)
    analog_units: list[str] = field(default_factory=list)
    analog_rate: float = 0.0
    first_frame: int = 1
    events: list[tuple[str, float]] = field(default_factory=list)
    manufacturer: str = ""
    source: str = ""

    def __post_init__(self) -> None:
        self.points = np.asarray(self.points, dtype=np.float64)
        if self.analogs is None:
            self.analogs = np.zeros((0, 0))
        self.analogs = np.asarray(self.analogs, dtype=np.float64)
        if self.points.ndim != 3 or self.points.shape[2] != 3:
            raise C3DError(
                f"Trial: points has shape {self.points.shape}, expected (N, M, 3) "
                "(time, marker, xyz in metres)"
            )
        if self.analogs.ndim != 2:
            raise C3DError(
                f"Trial: analogs has shape {self.analogs.shape}, expected (N_a, C) "
                "(time, channel)"
            )
        self.point_labels = [str(s).strip() for s in self.point_labels]
        self.analog_labels = [str(s).strip() for s in self.analog_labels]
        self.analog_units = [str(s).strip() for s in self.analog_units]
        if len(self.point_labels) != self.points.shape[1]:
            raise LabelError(
                f"Trial: {len(self.point_labels)} point labels for "
                f"{self.points.shape[1]} markers; give one label per marker"
            )
        n_ch = self.analogs.shape[1]
        if len(self.analog_labels) != n_ch or len(self.analog_units) != n_ch:
            raise LabelError(
                f"Trial: {len(self.analog_labels)} analog labels and "
                f"{len(self.analog_units)} units for {n_ch} channels; give one of each per channel"
            )
        self.point_rate = float(self.point_rate)
        self.analog_rate = float(self.analog_rate)
        self.first_frame = int(self.first_frame)
        self.events = [(str(lab), float(t)) for lab, t in self.events]

    @classmethod
    def from_points(cls, points: np.ndarray, labels: Sequence[str], rate: float, *,
                    first_frame: int = 1, events: Sequence[tuple[str, float]] = (),
                    source: str = "") -> Trial:
        """A markers-only trial (no analog channels).

        Parameters
        ----------
        points : array_like, shape (N, M, 3)
            Marker positions in G [m], NaN where not seen.
        labels : sequence of str, length M
            Marker labels.
        rate : float
            Marker sampling rate [Hz].
        first_frame : int, default 1
            Number of the first frame (1-based).
        events : sequence of (str, float), optional
            Event label and time [s].
        source : str, optional
            Where the points came from.

        Returns
        -------
        Trial
            ``analogs`` of shape (0, 0) and ``analog_rate`` 0.

        Examples
        --------
        >>> import numpy as np
        >>> t = Trial.from_points(np.zeros((3, 1, 3)), ["RTH1"], 120.0)
        >>> t.point_time, t.analogs.shape
        (array([0.        , 0.00833333, 0.01666667]), (0, 0))
        """
        return cls(points, list(labels), rate, first_frame=first_frame, events=list(events),
                   source=source)

    def __repr__(self) -> str:
        return (
            f"Trial({self.points.shape[0]} frames, {len(self.point_labels)} markers at "
            f"{self.point_rate:g} Hz, {len(self.analog_labels)} analog channels at "
            f"{self.analog_rate:g} Hz, source={self.source!r})"
        )

    @property
    def n_frames(self) -> int:
        """Number of marker frames N."""
        return int(self.points.shape[0])

    @property
    def point_time(self) -> np.ndarray:
        """Time of each marker frame [s], shape (N,), from ``(first_frame - 1) / point_rate``."""
        return (self.first_frame - 1 + np.arange(self.points.shape[0])) / self.point_rate

    @property
    def analog_time(self) -> np.ndarray:
        """Time of each analog sample [s], shape (N_a,), from ``(first_frame - 1) / point_rate``."""
        t0 = (self.first_frame - 1) / self.point_rate
        if self.analogs.shape[0] == 0:
            return np.zeros(0)
        return t0 + np.arange(self.analogs.shape[0]) / self.analog_rate

    def _index(self, label: str, labels: list[str], kind: str) -> int:
        try:
            return labels.index(label)
        except ValueError:
            pass
        where = self.source or "this trial"
        have = ", ".join(labels) if labels else "none"
        hint = [s for s in labels if s.lower() == str(label).strip().lower()]
        extra = f" (did you mean {hint[0]!r}? labels are case-sensitive)" if hint else ""
        raise LabelError(
            f"{kind} {label!r} not in {where}{extra}; it has {len(labels)} {kind}s: {have}"
        ) from None

    def marker(self, label: str) -> np.ndarray:
        """Trajectory of one marker.

        Parameters
        ----------
        label : str
            Marker label, exactly as in :attr:`point_labels`.

        Returns
        -------
        ndarray, shape (N, 3)
            Position in G [m]; NaN where the marker is not seen.

        Raises
        ------
        LabelError
            The trial has no such marker; the message lists those it has.
        """
        return self.points[:, self._index(label, self.point_labels, "marker"), :]

    def markers(self, labels: Sequence[str]) -> np.ndarray:
        """Trajectories of several markers, shape (N, K, 3) [m], in the order asked."""
        idx = [self._index(lab, self.point_labels, "marker") for lab in labels]
        return self.points[:, idx, :]

    def analog(self, label: str) -> np.ndarray:
        """One analog channel, shape (N_a,), in its unit (see :attr:`analog_units`).

        Raises
        ------
        LabelError
            The trial has no such channel; the message lists those it has.
        """
        return self.analogs[:, self._index(label, self.analog_labels, "analog channel")]

    def analogs_of(self, labels: Sequence[str]) -> np.ndarray:
        """Several analog channels, shape (N_a, K), in the order asked."""
        idx = [self._index(lab, self.analog_labels, "analog channel") for lab in labels]
        return self.analogs[:, idx]
