"""The chain for a study aligned from motion: no static poses, any segment, any lab.

When a recording has no static poses (and perhaps no characterisation set), R_B_S and
the lag come from the movement itself (:func:`imubio.alignment.align_from_motion`).
One public function a step, and :func:`run`:

    study file → IMU rates ω_S, f_S in SI (:func:`imu_rates`)
               → segment orientation q_G_B and ω_B from the optical system
                 (:func:`segment_orientation`, in :mod:`~imubio.chains.optical_segment`: markers →
                 segment frame, or a rigid body)
               → lag, R_B_S and gyro offset from the paired ω (:func:`align`)
               → RMSE and r per axis and of |ω|, in four stages (:func:`compare`)

The stages of :class:`MotionComparison` say what each number includes:

* ``"as shipped"`` — the gyro's ω_S against the optical ω_B at the same time stamps, in
  the frames the files give (no lag, no rotation, no offset, no filter);
* ``"aligned"`` — the measured lag and R_B_S applied;
* ``"bias removed"`` — the gyro offset found with R_B_S taken out too (the residual of
  eq. 1–5 on the motion; :attr:`MotionAlignment.residual_rms <imubio.alignment.MotionAlignment>`);
* ``"low-pass"`` — both signals through the same zero-phase low-pass (each at its own
  rate, before the gyro is put on the optical samples).

Arrays are time-first; ω in rad/s inside, °/s in the metrics tables. Nothing here
writes files.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import pandas as pd

from imubio import alignment, metrics, motion_checks, rotations, sensor, signals
from imubio.chains import checks
from imubio.chains.clocks import trial_imu
from imubio.chains.optical_segment import LANDMARK_ROLES, choose_cutoff, segment_orientation
from imubio.chains.unit import calibration_note, characterise_sensor
from imubio.contract import ChainResult, Comparison, ImuTrial, SegmentTrial, clock_figures, peak_norm
from imubio.errors import DegenerateInputError, StudyError, warnings_kept_on_failure
from imubio.study import Recording, Study
from imubio.study.recordings import sensor_specs
from imubio.units import RAW_UNITS

__all__ = ["MotionComparison", "MotionStudyResult", "STAGES",
           "LANDMARK_ROLES", "imu_rates", "segment_orientation", "choose_cutoff", "align",
           "compare", "run"]

#: Metric stages of :class:`MotionComparison`, in order (see the module docstring).
STAGES = ("as shipped", "aligned", "bias removed", "low-pass")


# ------------------------------------------------------------------------- IMU
def _sensor_calibration(study: Study):
    """The study's characterisation (its set or its calibration file), or None without one."""
    calibrated = bool(study.characterisation) or study.calibration_file is not None
    return characterise_sensor(study) if calibrated else None


def imu_rates(study: Study, rec: Recording, sensor_cal=None) -> ImuTrial:
    """The IMU of ``rec`` in SI: ω_S [rad/s] and f_S [m/s²], through the study's units.

    The signals go through the characterisation set, or the calibration file
    (``characterisation.calibration``), when the study has one (as notebook 01,
    ``unit.characterise_sensor``); without one that step is skipped: volts and counts
    go through the datasheet model or the nominal scale (``ImuTrial.calibration`` says
    so), and °/s, rad/s, g and m/s² are converted by their factor, the logger's own
    calibration taken as it is. Nothing is rotated into B here (``omega_B``, ``f_sensor_B``
    and ``excluded`` are None): R_B_S is each trial's own, found later (:func:`align`).

    Parameters
    ----------
    study : Study
    rec : Recording
    sensor_cal : SensorCalibration, optional
        The study's characterisation, when the caller has it (the chain computes it once for
        every trial); computed here when the study has one and none is given.

    Returns
    -------
    imubio.contract.ImuTrial

    Raises
    ------
    StudyError
        Unknown units or source, a file the recording lacks, samples not uniform in
        time, or an empty / non-finite sample (the IMU must be complete).

    Examples
    --------
    >>> from imubio.study import load_study
    >>> study = load_study()
    >>> rates = imu_rates(study, study.sit_to_stand[0])
    >>> round(rates.fs, 6), rates.omega_S.shape[1], rates.calibration.startswith("characterisation")
    (500.0, 3, True)
    """
    cal = sensor_cal if sensor_cal is not None else _sensor_calibration(study)
    sig = trial_imu(study, rec, cal)  # checks the channels, on the optical clock; g and °/s in SI, volts as volts
    time, acc, gyr = sig.time, sig.accel_raw, sig.gyro_raw
    fs = sig.fs  # uniform: tables.uniform_rate checked it (C3D: the analog rate)
    au, gu = study.imu.accel_units, study.imu.gyro_units
    if (au in RAW_UNITS) != (gu in RAW_UNITS):
        raise StudyError(f"imu.accel_units is {au!r} and imu.gyro_units {gu!r}; raw outputs (volts, "
                         "counts) go through one calibration, so give both raw or neither")
    if cal is not None:
        f_S, omega_S = cal.apply(acc, gyr)
        how = calibration_note(study)
    elif au in RAW_UNITS:
        specs = sensor_specs(study.imu)
        f_S, omega_S = ((x - s.nominal_zero) / s.nominal_sensitivity for x, s in zip((acc, gyr), specs, strict=True))
        model = "datasheet model" if au == "V" else "nominal scale"
        how = (f"characterisation skipped (no characterisation set): the {model} of "
               f"{specs[0].name} and {specs[1].name} (nominal zero and sensitivity) stands in")
    else:
        f_S, omega_S = acc, gyr
        how = (f"logged in {au} and {gu}, converted to SI; the logger's own calibration stands "
               "(characterisation skipped)")
    saturated = None
    if au == "V" or (study.imu.accel_rails is not None and study.imu.gyro_rails is not None):
        saturated = sensor.saturated_samples(acc, gyr, *sensor_specs(study.imu), fs)
    return ImuTrial(rec.name, np.asarray(time, float), fs, np.asarray(omega_S, float),
                    np.asarray(f_S, float), how, saturated, sig.clock, sig.clock_offset_s)


# -------------------------------------------------------------------- alignment
def align(study: Study, segment: SegmentTrial, imu: ImuTrial,
          gyro: signals.Resampler | None = None) -> alignment.MotionAlignment:
    """Lag, R_B_S and the gyro offset of one trial from its paired angular velocities.

    :func:`imubio.alignment.align_from_motion` on the optical ω_B (as given: pass the
    unfiltered :class:`SegmentTrial` to align on the signals as recorded) and the gyro's
    ω_S, lag searched within ``filters.max_delay_s``. ``gyro``: the gyro's
    ``signals.Resampler(imu.time, imu.omega_S)`` if built already (:func:`run` shares it
    with :func:`compare`).
    """
    return alignment.align_from_motion(segment.time, segment.omega_B, imu.time, imu.omega_S,
                                       max_lag_s=study.max_delay_s, imu_spline=gyro)


# ------------------------------------------------------------------- comparison
@dataclass(frozen=True)
class MotionComparison(Comparison):
    """The gyro against the optical ω_B on the optical samples, in the four :data:`STAGES`: the
    motion chain's :class:`imubio.contract.Comparison`.

    Attributes
    ----------
    name : str
    time : ndarray, shape (N,) — optical clock [s]
    lag_s : float — lag of the IMU behind the optical system [s] (IMU time = time + lag_s)
    cutoff_hz : float — the common low-pass [Hz]
    omega_imu_B : dict of str → ndarray (N, 3) — the gyro at each stage [rad/s] (in S for
        ``"as shipped"``, else in B)
    omega_ref_B : dict of str → ndarray (N, 3) — the optical ω_B at each stage [rad/s]
    """

    name: str
    time: np.ndarray
    lag_s: float
    cutoff_hz: float
    omega_imu_B: dict
    omega_ref_B: dict

    def imu_window(self, starts_s, stops_s) -> np.ndarray:
        """Samples inside intervals given on the IMU clock (e.g. events in IMU samples / rate).

        Returns a bool mask, shape (N,), on :attr:`time` (the intervals moved by the lag).
        """
        t = self.time + self.lag_s
        starts, stops = np.atleast_1d(np.asarray(starts_s, float)), np.atleast_1d(np.asarray(stops_s, float))
        if starts.shape != stops.shape or (stops < starts).any():
            raise DegenerateInputError("starts_s and stops_s must pair up, each stop after its start")
        return ((t[:, None] >= starts[None]) & (t[:, None] <= stops[None])).any(axis=1)

    def peak_window(self, width_s: float = 2.0, stage: str = "low-pass") -> tuple[float, float]:
        """``width_s`` seconds of :attr:`time` centred on the optical |ω_B| peak at ``stage``
        (within the recording): the stretch a report shows."""
        norm = np.linalg.norm(self.omega_ref_B[stage], axis=1)
        t_peak = self.time[int(np.nanargmax(norm))] if np.isfinite(norm).any() else self.time[len(self.time) // 2]
        start = float(np.clip(t_peak - width_s / 2, self.time[0], max(self.time[0], self.time[-1] - width_s)))
        return start, start + width_s

    def scale(self, stage: str = "low-pass") -> np.ndarray:
        """Least-squares gain of the gyro on the optical ω_B per axis of B at ``stage``.

        ``Σ a b / Σ b²`` with a the gyro, b the optical ω over the samples both have: 1
        when the two agree in scale; above 1 when the gyro reads high.
        """
        a, b = self.omega_imu_B[stage], self.omega_ref_B[stage]
        ok = np.isfinite(a).all(axis=1) & np.isfinite(b).all(axis=1)
        return np.sum(a[ok] * b[ok], axis=0) / np.sum(b[ok] ** 2, axis=0)

    def metrics(self, within: np.ndarray | None = None) -> pd.DataFrame:
        """RMSE [°/s] and Pearson r per axis and of |ω|, one row a stage.

        Parameters
        ----------
        within : ndarray of bool, shape (N,), optional
            Samples to score (e.g. :meth:`imu_window`); default all with both finite.
        """
        rows = {}
        deg = np.degrees(1.0)
        for stage in STAGES:
            a, b = self.omega_imu_B[stage] * deg, self.omega_ref_B[stage] * deg
            ok = np.isfinite(a).all(axis=1) & np.isfinite(b).all(axis=1)
            if within is not None:
                ok &= np.asarray(within, bool)
            a, b = a[ok], b[ok]
            na, nb = np.linalg.norm(a, axis=1), np.linalg.norm(b, axis=1)
            rmse, r = metrics.rmse(a, b), metrics.pearson_r(a, b)
            rows[stage] = {**{f"rmse_{k} [°/s]": float(v) for k, v in zip("xyz", rmse, strict=True)},
                           "rmse_|ω| [°/s]": float(metrics.rmse(na, nb, axis=None)),
                           **{f"r_{k}": float(v) for k, v in zip("xyz", r, strict=True)},
                           "r_|ω|": float(metrics.pearson_r(na, nb, axis=None)), "n": int(ok.sum())}
        return pd.DataFrame(rows).T.rename_axis("stage").astype({"n": int})

    def metric_rows(self) -> pd.DataFrame:
        """The same figures as :meth:`metrics`, one row a stage and axis (``"norm"`` for |ω|),
        with the columns of :data:`imubio.contract.METRIC_COLUMNS`."""
        rows = []
        for stage, m in self.metrics().iterrows():
            for axis, key in (("x", "x"), ("y", "y"), ("z", "z"), ("norm", "|ω|")):
                rows.append({"trial": self.name, "stage": stage, "quantity": "omega_B", "axis": axis,
                             "unit": "deg/s", "rmse": m[f"rmse_{key} [°/s]"], "r": m[f"r_{key}"],
                             "n": int(m["n"])})
        return pd.DataFrame(rows)

    def compared_series(self, stage: str = "low-pass") -> tuple[dict[str, tuple[np.ndarray, str]], np.ndarray]:
        """The gyro's and the optical ω_B at ``stage`` (both low-passed at the headline stage)
        [rad/s], and ``used``: the samples where both are finite."""
        a, b = self.omega_imu_B[stage], self.omega_ref_B[stage]
        used = np.isfinite(a).all(axis=1) & np.isfinite(b).all(axis=1)
        return {"omega_B_imu": (a, "rad/s"), "omega_B_optical": (b, "rad/s")}, used

    def figures(self, stage: str = "low-pass") -> dict:
        """The headline figures at ``stage`` (:data:`imubio.contract.TRIAL_KEYS` but the
        saturation): ω_B RMSE [°/s] and r over the three axes pooled, samples compared,
        peak |ω_B| by each system [°/s], the lag [s] and the duration [s]."""
        deg = np.degrees(1.0)
        a, b = self.omega_imu_B[stage] * deg, self.omega_ref_B[stage] * deg
        ok = np.isfinite(a).all(axis=1) & np.isfinite(b).all(axis=1)
        return {"omega_B_rmse_deg_s": float(metrics.rmse(a[ok].ravel(), b[ok].ravel())),
                "omega_B_r": float(metrics.pearson_r(a[ok].ravel(), b[ok].ravel())),
                "samples_compared": int(ok.sum()),
                "omega_B_peak_imu_deg_s": peak_norm(a[ok]), "omega_B_peak_markers_deg_s": peak_norm(b[ok]),
                "delay_gyro_s": float(self.lag_s), "duration_s": float(self.time[-1] - self.time[0])}


def compare(segment: SegmentTrial, imu: ImuTrial, aligned: alignment.MotionAlignment,
            cutoff_hz: float, gyro: signals.Resampler | None = None) -> MotionComparison:
    """The gyro against the optical ω_B at every stage (:data:`STAGES`).

    The gyro is put on the optical samples by cubic spline (``signals.resample``) at the
    optical time + lag (no lag ``"as shipped"``); ``R_B_S`` and ``bias_S`` are the
    alignment's. The ``"low-pass"`` stage filters the optical ω_B (gap by gap) and the
    offset-free gyro at ``cutoff_hz``, each at its own rate, before the gyro is resampled.

    Parameters
    ----------
    segment : SegmentTrial
        The optical side, as recorded (``cutoff_hz=None``).
    imu : ImuTrial
    aligned : MotionAlignment
        From :func:`align`.
    cutoff_hz : float
        The common low-pass [Hz], below half of both rates.
    gyro : signals.Resampler, optional
        ``signals.Resampler(imu.time, imu.omega_S)`` if built already (as :func:`align`'s).

    Returns
    -------
    MotionComparison
    """
    t, R, bias = segment.time, aligned.R_B_S, aligned.bias_S
    t_imu = t + aligned.lag_s
    w_ref = segment.omega_B
    gyro = signals.Resampler(imu.time, imu.omega_S) if gyro is None else gyro
    shipped, at_lag = gyro(t), gyro(t_imu)
    filtered = signals.lowpass(imu.omega_S - bias, imu.fs, cutoff_hz)
    imu_B = {"as shipped": shipped, "aligned": at_lag @ R.T, "bias removed": (at_lag - bias) @ R.T,
             "low-pass": signals.resample(imu.time, filtered, t_imu) @ R.T}
    ref_low = signals.lowpass_runs(w_ref, segment.fs, cutoff_hz)
    ref_B = {"as shipped": w_ref, "aligned": w_ref, "bias removed": w_ref, "low-pass": ref_low}
    return MotionComparison(segment.name, t, float(aligned.lag_s), float(cutoff_hz), imu_B, ref_B)


# --------------------------------------------------------------------- the chain
@dataclass(frozen=True)
class MotionStudyResult(ChainResult):
    """Everything :func:`run` computes on a study aligned from motion, keyed by trial name.

    The result interface both chains share (:class:`imubio.contract.ChainResult`), with
    ``alignment = "motion"``; its headline stage is ``"low-pass"`` (:data:`STAGES`).

    Attributes
    ----------
    study : Study
    notes : tuple of str — the steps skipped and what stands in for them
    imu : dict of str → ImuTrial
    segments : dict of str → SegmentTrial — the optical side as recorded
    alignments : dict of str → MotionAlignment — lag, R_B_S, offset per trial
    cutoff_hz : dict of str → float — the common low-pass per trial [Hz]
    comparisons : dict of str → MotionComparison
    warnings : tuple of str — every warning the chain raised, as text, in order
    """

    study: Study
    notes: tuple
    imu: dict
    segments: dict
    alignments: dict
    cutoff_hz: dict
    comparisons: dict
    warnings: tuple

    alignment: ClassVar[str] = "motion"
    headline_stage: ClassVar[str] = "low-pass"

    def stage_table(self) -> pd.DataFrame:
        """RMSE and r per trial and stage, one row each (:meth:`MotionComparison.metrics`)."""
        return pd.concat({n: c.metrics() for n, c in self.comparisons.items()}, names=["trial"])

    def trial_figures(self) -> dict[str, dict]:
        """Per trial: the alignment (R_B_S, lags, its predicted error and split halves, gyro
        offset), the common low-pass, every stage's metrics and the headline figures."""
        return copy.deepcopy(self._memo("trial_figures", self._trial_figures))

    def _trial_figures(self) -> dict[str, dict]:
        table, out = self.stage_table(), {}
        for name, a in self.alignments.items():
            stages = {}
            for stage, row in table.loc[name].iterrows():
                stages[stage] = {"omega_B_rmse_xyz_deg_s": [row[f"rmse_{k} [°/s]"] for k in "xyz"],
                                 "omega_norm_rmse_deg_s": row["rmse_|ω| [°/s]"],
                                 "omega_B_r_xyz": [row[f"r_{k}"] for k in "xyz"],
                                 "omega_norm_r": row["r_|ω|"], "samples_compared": int(row["n"])}
            saturated = self.imu[name].saturated
            out[name] = {"R_B_S": a.R_B_S, "lag_s": a.lag_s, "lag_magnitude_s": a.lag_magnitude_s,
                         "R_B_S_predicted_error_deg": a.predicted_error_deg,
                         "R_B_S_split_halves_deg": a.split_half_deg, "gyro_bias_S_rad_s": a.bias_S,
                         "lowpass_cutoff_hz": self.cutoff_hz[name], "stages": stages,
                         **self.comparisons[name].figures(self.headline_stage),
                         "saturated_samples": None if saturated is None else int(saturated.sum()),
                         **clock_figures(self.imu[name])}
        return out

    def R_B_S_of(self, name: str) -> np.ndarray:
        return self.alignments[name].R_B_S

    def lag_s_of(self, name: str) -> float:
        return self.alignments[name].lag_s

    def study_figures(self) -> dict:
        """The steps skipped and what stood in for them (``notes``)."""
        return {"notes": list(self.notes)}

    def alignment_table(self) -> pd.DataFrame:
        """Per trial: lags [ms], R_B_S angle and its predicted error [°], split halves [°]."""
        rows = {n: {"lag |ω| [ms]": a.lag_magnitude_s * 1e3, "lag [ms]": a.lag_s * 1e3,
                    "R_B_S angle [°]": float(np.degrees(rotations.rotation_angle(a.R_B_S))),
                    "predicted error [°]": a.predicted_error_deg, "split halves [°]": a.split_half_deg,
                    "|bias| [°/s]": float(np.degrees(np.linalg.norm(a.bias_S)))}
                for n, a in self.alignments.items()}
        return pd.DataFrame(rows).T.rename_axis("trial")


def run(study: Study) -> MotionStudyResult:
    """The chain for a study aligned from motion, once, in order, on every trial.

    :func:`imu_rates`, :func:`segment_orientation` (as recorded), :func:`align`,
    :func:`choose_cutoff` and :func:`compare` for each trial of ``study.sit_to_stand``.
    Steps that need a set the study lacks say so in ``notes``; warnings are passed on and
    kept as text in ``warnings``.

    Examples
    --------
    >>> from imubio.study import load_study
    >>> result = run(load_study("data/real/broad/study_24.toml"))
    >>> al = result.alignments["24_disturbed_tapping_A"]
    >>> print(f"lag {al.lag_s * 1e3:.1f} ms; |ω| RMSE after the common low-pass "
    ...       f"{result.stage_table().loc[('24_disturbed_tapping_A', 'low-pass'), 'rmse_|ω| [°/s]']:.1f} °/s")
    lag 4.2 ms; |ω| RMSE after the common low-pass 2.0 °/s
    """
    notes = []
    if not study.poses:
        notes.append("static poses: none — R_B_S and the lag come from the motion "
                     "(alignment.align_from_motion); the lab's vertical is not needed")
    out = {k: {} for k in ("imu", "segments", "alignments", "cutoff_hz", "comparisons")}
    with warnings_kept_on_failure() as caught:
        sensor_cal = _sensor_calibration(study)  # once for every trial
        for rec in study.sit_to_stand:
            imu = imu_rates(study, rec, sensor_cal)
            seg = segment_orientation(study, rec)
            files = (rec.pose or rec.c3d, rec.csv or rec.hdf5 or rec.c3d)
            motion_checks.imu_plausible(rec.name, files[1], imu.f_S, imu.omega_S, study.imu.accel_units)
            motion_checks.motion_matches(rec.name, *files, seg.time, seg.omega_B, seg.fs, imu.time, imu.omega_S,
                                         study.max_delay_s)
            gyro = signals.Resampler(imu.time, imu.omega_S)  # its splines built once for both steps
            try:
                al = align(study, seg, imu, gyro)
            except DegenerateInputError as err:
                raise motion_checks.reword(err, rec.name, *files) from None
            fc, whence = choose_cutoff(study, seg)
            out["imu"][rec.name], out["segments"][rec.name], out["alignments"][rec.name] = imu, seg, al
            out["cutoff_hz"][rec.name] = fc
            out["comparisons"][rec.name] = cmp = compare(seg, imu, al, fc, gyro)
            if rec.pose:
                motion_checks.quaternion_order(rec.name, rec.pose, seg.q_G_B, seg.fs, seg.omega_B,
                                               cmp.omega_imu_B["bias removed"] @ al.R_B_S, study.optical.scalar_last)
            motion_checks.alignment_sound(rec.name, *files, cmp.omega_ref_B["low-pass"],
                                          cmp.omega_imu_B["low-pass"] @ al.R_B_S, al.R_B_S, al.predicted_error_deg)
            for note in (f"IMU: {imu.calibration}", f"segment: {seg.frame}",
                         f"common low-pass: {whence}"):
                if note not in notes:
                    notes.append(note)
        if study.segment.kind in LANDMARK_ROLES:  # the trials are any motion: only the long axis is checked
            poses = {n: s.R_G_B for n, s in out["segments"].items()}
            checks.anatomy_from_motion(study.segment, poses, study.lab_up, sit_to_stand=False)
    return MotionStudyResult(study, tuple(notes), **out,
                             warnings=tuple(dict.fromkeys(str(w.message) for w in caught)))
