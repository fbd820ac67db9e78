"""What to read before trusting a C3D file: ``python -m imubio inspect FILE``."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from imubio.files.c3d.codecs import PROCESSOR_NAMES
from imubio.files.c3d.reader import read_with_meta
from imubio.signals import true_runs

__all__ = ["inspect_report"]


def _gap_stats(points: np.ndarray, rate: float) -> tuple[np.ndarray, np.ndarray]:
    """Gap percentage and longest gap [s] per marker, from (N, M, 3)."""
    missing = np.isnan(points).any(axis=2)  # (N, M)
    n, m = missing.shape
    if n == 0:
        return np.zeros(m), np.zeros(m)
    pct = 100.0 * missing.mean(axis=0)
    longest = np.zeros(m)
    for k in range(m):
        starts, stops = true_runs(missing[:, k])
        if starts.size:
            longest[k] = (stops - starts).max() / rate
    return pct, longest


def inspect_report(path: str | os.PathLike) -> str:
    """What to read before trusting a C3D file (``python -m imubio inspect FILE``).

    Parameters
    ----------
    path : str or path-like
        The ``.c3d`` file.

    Returns
    -------
    str
        Deterministic text: system that wrote it, processor format and
        storage, rates, frame count and duration, every marker with its gap
        percentage and longest gap, every analog channel with unit and range,
        events, and every defect found while reading.

    Raises
    ------
    C3DError
        The file cannot be read.

    Examples
    --------
    >>> import tempfile, numpy as np
    >>> from pathlib import Path
    >>> from imubio.files.c3d import Trial, write_c3d
    >>> rng = np.random.default_rng(3)
    >>> pts = rng.normal(size=(100, 1, 3)); pts[10:20] = np.nan
    >>> trial = Trial(pts, ["RTC1"], 100.0, np.full((500, 1), 2.5), ["IMU_AX"], ["V"], 500.0)
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     text = inspect_report(write_c3d(Path(tmp) / "x.c3d", trial))
    >>> print(text.split("Markers")[1].splitlines()[2])
      RTC1                    10.0 %       0.100 s
    """
    trial, meta = read_with_meta(Path(path))
    n = trial.n_frames
    dur = n / trial.point_rate
    lines = [
        f"File:        {path}",
        f"Size:        {meta.file_size} bytes",
        f"System:      {trial.manufacturer or 'unknown (no MANUFACTURER group)'}",
        f"Format:      {PROCESSOR_NAMES[meta.processor]}, "
        + ("float32 storage" if meta.is_float else f"int16 storage, POINT:SCALE {meta.point_scale:g}"),
        f"Point rate:  {trial.point_rate:g} Hz, POINT:UNITS {meta.units!r} (read as metres)",
        f"Frames:      {n} (first frame {trial.first_frame}), duration {dur:.3f} s, "
        f"time {trial.point_time[0] if n else 0.0:.3f} to "
        f"{trial.point_time[-1] if n else 0.0:.3f} s",
        f"Analog:      {len(trial.analog_labels)} channels at {trial.analog_rate:g} Hz, "
        f"{trial.analogs.shape[0]} samples each",
    ]
    if meta.notes:
        lines.append("Defects:")
        lines += [f"  - {note}" for note in meta.notes]
    else:
        lines.append("Defects:     none found")
    pct, longest = _gap_stats(trial.points, trial.point_rate)
    width = max([len(s) for s in trial.point_labels] + [20])
    lines += ["", f"Markers ({len(trial.point_labels)}):",
              f"  {'label':<{width}}  {'gaps':>8}  {'longest gap':>12}"]
    for lab, p, lg in zip(trial.point_labels, pct, longest, strict=True):
        lines.append(f"  {lab:<{width}}  {p:6.1f} %  {lg:10.3f} s")
    width = max([len(s) for s in trial.analog_labels] + [20])
    lines += ["", f"Analog channels ({len(trial.analog_labels)}):",
              f"  {'label':<{width}}  {'unit':<6}  {'min':>12}  {'max':>12}"]
    for k, lab in enumerate(trial.analog_labels):
        col = trial.analogs[:, k]
        lo = f"{np.nanmin(col):12.6g}" if np.isfinite(col).any() else f"{'-':>12}"
        hi = f"{np.nanmax(col):12.6g}" if np.isfinite(col).any() else f"{'-':>12}"
        lines.append(f"  {lab:<{width}}  {trial.analog_units[k]:<6}  {lo}  {hi}")
    lines += ["", f"Events ({len(trial.events)}):"]
    lines += [f"  {t:9.3f} s  {lab}" for lab, t in trial.events] or ["  none"]
    return "\n".join(lines)
