"""The paper's processing chain on a study: one public function a step, and :func:`run`.

Each notebook calls one or two of these steps and shows it; :func:`run` is the same chain
at once, in the one order it has, and returns a :class:`StudyResult` whose per-trial
results are keyed by trial name. Each step calls the tested math in ``alignment``,
``characterisation``, ``markers``, ``kinematics`` and ``signals`` and adds no maths of its
own. The steps that take the study live here; those that take only values, by job, in
:mod:`~imubio.chains.unit` (01), :mod:`~imubio.chains.poses` (02: the result of the poses, the
subsets of them) and :mod:`~imubio.chains.delays` (04: the saturation guard, one delay over the
trials), all importable from here. Data flow one way::

    study file → recordings → sensor characterisation (01)
               → five-pose calibration R_B_S, cluster → segment (02)
               → marker reference ω_B and COM specific force (03)
               → IMU ω_B and sensor force, delays, lever arm, COM force by eq. 6, metrics (04)

Nothing here writes files: results are returned to the caller.
"""

from __future__ import annotations

import copy
import warnings
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation

from imubio import alignment, characterisation, kinematics, markers, rotations, sensor, signals
from imubio.chains import checks, motion, validation
from imubio.chains.clocks import trial_imu
from imubio.chains.delays import (  # noqa: F401 (04, the steps notebook 04 calls)
    SATURATION_GUARD_S,
    _bridge,
    _paired,
    estimate_delay,
    saturation_guard_s,
)
from imubio.chains.poses import (  # noqa: F401 (02, the steps notebook 02 calls)
    AUTO_VERTICAL_MIN_POSES,
    POSE_RESIDUAL_WARN_DEG,
    POSE_SWAY_MAX_DPS,
    SegmentCalibration,
    _exact_axis,
    _still_frames,
    pose_subsets,
)
from imubio.chains.unit import (  # noqa: F401 (the notebooks' 01 steps)
    calibration_figures,
    calibration_note,
    characterisation_recording,
    characterise_noise,
    characterise_sensor,
    noise_recording,
)
from imubio.comparison import EDGE_S, STAGE, TrialComparison, angular_acceleration_B, compare_trial, pooled_metrics  # noqa: F401 (04)
from imubio.contract import ChainResult, ImuTrial, SegmentTrial, clock_figures
from imubio.errors import DegenerateGeometryWarning, DegenerateInputError, StudyError, warnings_kept_on_failure
from imubio.files.c3d import Trial
from imubio.rests import find_rests, stillest_window
from imubio.study import Recording, Study
from imubio.study.recordings import each_file_read_once, load_markers, sensor_specs
from imubio.units import LOCAL_GRAVITY


# ------------------------------------------------------------ 02 five-pose calibration
def anatomical_frame(study: Study, name: str, anatomical_G: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The segment frame B and its COM in G from the anatomical markers' mean positions in a pose.

    ``segment.kind = "thigh"``: :func:`imubio.markers.segment_frame` (GT, LFE, MFE), the COM
    ``com_fraction`` of the way from GT to the epicondyles' midpoint. ``"shank"``:
    :func:`imubio.markers.shank_frame` (ISB, Wu et al. 2002), the COM ``com_fraction`` of the
    way from the tibial condyles' midpoint to the malleoli's (de Leva 1996 measures the shank
    from the knee: 0.4459 male, 0.4416 female). Either keeps ``segment.exact_axis`` exact.

    Parameters
    ----------
    anatomical_G : ndarray, shape (L, 3)
        The landmarks in the order of ``segment.anatomical`` [m].
    """
    seg = study.segment
    if seg.kind == "thigh":
        checks.anatomical_markers(seg, name, *anatomical_G)
        return markers.segment_frame(*anatomical_G, side=seg.side, com_fraction=seg.com_fraction,
                                     **_exact_axis(seg))
    if seg.kind == "shank":
        lm, mm, lc, mc = anatomical_G
        R_G_B, im = markers.shank_frame(lm, mm, lc, mc, seg.side, **_exact_axis(seg))
        ic = 0.5 * (lc + mc)
        return R_G_B, ic + seg.com_fraction * (im - ic)
    raise StudyError(f"{study.path}: the static poses build B for segment.kind 'thigh' or 'shank', "
                     f"not {seg.kind!r}; set [alignment] method = \"motion\"")


def pose_measurements(study: Study, sensor_cal: characterisation.SensorCalibration
                      ) -> tuple[np.ndarray, np.ndarray, list, list]:
    """Per static pose: mean calibrated specific force in S, and the lab's up in B from markers.

    Returns ``f_S (P, 3)``, ``up_B (P, 3)``, the per-pose cluster points and the per-pose
    (R_G_B, COM_G) so that the cluster-to-segment link can be formed.
    """
    seg = study.segment
    checks.recording_lists(study)
    checks.segment_labels(study)
    f_S, up_B, clusters, frames = [], [], [], []
    for rec in study.poses:
        imu = trial_imu(study, rec, sensor_cal)
        trial = load_markers(rec)
        try:
            rests = find_rests(imu.accel_raw, imu.gyro_raw, imu.fs)
        except DegenerateInputError as err:
            raise DegenerateInputError(f"pose {rec.name!r}: {err}") from None
        # A person holding a pose sways; with no stretch as still as the sensor's noise, the
        # pose's stillest second stands in. Either way it must be still in physical units.
        rest = (max(rests, key=lambda r: r.stop - r.start) if rests
                else stillest_window(imu.accel_raw, imu.gyro_raw, imu.fs))
        _, omega_S = sensor_cal.apply(imu.accel_raw[rest], imu.gyro_raw[rest])
        sway = float(np.degrees(np.sqrt(omega_S.var(axis=0).sum())))
        if sway > POSE_SWAY_MAX_DPS:
            raise DegenerateInputError(
                f"pose {rec.name!r}: the IMU shows no still stretch of at least 1 s (its stillest "
                f"second still turns at {sway:.1f} °/s rms, above {POSE_SWAY_MAX_DPS:g} °/s); each "
                "static pose must be held still for ≥ 2 s (the paper's second measurement set)")
        if not rests:
            warnings.warn(f"pose {rec.name!r} is never as still as the sensor's noise (the subject "
                          f"sways); its stillest second ({sway:.1f} °/s rms) is used",
                          DegenerateGeometryWarning, stacklevel=2)
        still = _still_frames(trial, imu, rest)
        if still.size == 0:
            raise DegenerateInputError(f"pose {rec.name!r}: no marker frames fall inside the "
                                       "IMU's still stretch; check that markers and IMU overlap in time")
        anat = trial.markers(list(seg.anatomical))[still]
        seen = np.isfinite(anat).all(axis=2).any(axis=0)
        if not seen.all():
            missing = [lab for lab, ok in zip(seg.anatomical, seen, strict=True) if not ok]
            raise DegenerateInputError(f"pose {rec.name!r}: anatomical marker(s) {missing} are "
                                       "missing throughout the still stretch")
        mean_anat = np.nanmean(anat, axis=0)
        R_G_B, com_G = anatomical_frame(study, rec.name, mean_anat)
        f_acc, _ = sensor_cal.apply(imu.accel_raw[rest], imu.gyro_raw[rest])
        f_S.append(f_acc.mean(axis=0))
        up_B.append(R_G_B.T @ study.lab_up)
        clusters.append(trial.markers(list(seg.cluster))[still])
        frames.append((R_G_B, com_G))
    return np.array(f_S), np.array(up_B), clusters, frames


def _another_units_calibration(study: Study) -> str:
    """The words that name a reused calibration file among a failure's causes (else nothing)."""
    if study.calibration_file is None:
        return ""
    return (f", or the calibration file {study.calibration_file.name} (characterisation.calibration) is "
            "another unit's: its gravity then points wrong in S")


def calibrate_segment(study: Study, sensor_cal: characterisation.SensorCalibration,
                      poses: tuple[int, ...] | None = None,
                      lab_vertical: str | None = None) -> SegmentCalibration:
    """R_B_S from the static poses by eq. 1–5, and the cluster-to-segment link (02).

    Parameters
    ----------
    poses : tuple of int, optional
        Indices of the poses to use (default: all).
    lab_vertical : {"auto", "estimate", "given"}, optional
        ``"given"``: the paper's eq. 1–5 with the study's ``poses.lab_up`` (default the
        optical frame's z axis) taken as exactly vertical; ``"estimate"``: the true
        vertical fitted together with R_B_S, starting from ``lab_up``
        (``alignment.fit_rotation_and_vertical``); ``"auto"``: estimate with four or
        more poses, else given (with three poses the five unknowns have one equation to
        spare and the vertical is barely determined). Default: the study's
        ``poses.lab_vertical`` (itself ``"auto"`` unless set).

    Warns
    -----
    DegenerateGeometryWarning
        A pose leaves a residual above ``POSE_RESIDUAL_WARN_DEG``: far more than noise,
        so the lab's up axis, the marker labels or that pose is wrong.

    Examples
    --------
    >>> from imubio.chains.unit import characterise_sensor
    >>> from imubio.study import load_study
    >>> study = load_study()
    >>> seg = calibrate_segment(study, characterise_sensor(study))
    >>> seg.lab_vertical, bool(abs(np.linalg.det(seg.R_B_S) - 1) < 1e-12)
    ('estimate', True)
    """
    f_S, up_B, clusters, frames = pose_measurements(study, sensor_cal)
    use = list(range(len(f_S))) if poses is None else list(poses)
    mode = lab_vertical or study.lab_vertical
    if mode == "auto":
        mode = "estimate" if len(use) >= AUTO_VERTICAL_MIN_POSES else "given"
    R_G_B = np.array([frames[i][0] for i in use])
    # the characterisation's tilt error is the same in every pose: no residual shows it
    common = sensor_cal.accel.map_covariance
    if mode == "estimate":
        fit, up_G = alignment.fit_rotation_and_vertical(f_S[use], R_G_B, up_start=study.lab_up,
                                                        map_covariance_S=common)
        up_B = np.einsum("nji,j->ni", np.array([f[0] for f in frames]), up_G)  # R_G_Bᵀ up_G
    elif mode == "given":
        fit, up_G = alignment.fit_rotation(f_S[use], up_B[use], map_covariance_S=common), study.lab_up
    else:
        raise StudyError(f"lab_vertical is {mode!r}; use 'auto', 'estimate' or 'given'")
    names = [study.poses[i].name for i in use]
    worst = np.degrees(fit.residuals)
    if worst.max() > POSE_RESIDUAL_WARN_DEG:
        bad = [f"{n} ({r:.1f}°)" for n, r in zip(names, worst, strict=True) if r > POSE_RESIDUAL_WARN_DEG]
        warnings.warn(
            f"eq. 1–5 leave residuals far above noise in pose(s) {', '.join(bad)}: the lab's up "
            f"axis (poses.lab_up = {[round(float(v), 3) for v in study.lab_up]}), the anatomical marker labels "
            "or those poses are wrong" + _another_units_calibration(study) + "; R_B_S is not to be trusted",
            DegenerateGeometryWarning, stacklevel=2)
    # The cluster's reference shape comes from the pose where most of its markers are seen.
    seen = [np.isfinite(clusters[i]).all(axis=2).sum() for i in use]
    never = [lab for k, lab in enumerate(study.segment.cluster)
             if not any(np.isfinite(clusters[i][:, k]).all(axis=1).any() for i in use)]
    if never:
        raise DegenerateInputError(
            f"cluster marker(s) {never} (segment.cluster) are missing in every static pose; "
            "check the labels against the C3D files, or drop them from segment.cluster")
    reference_M = markers.cluster_reference(clusters[use[int(np.argmax(seen))]])
    R_M_B, p_M_com = [], []
    for i in use:
        with warnings.catch_warnings():  # a marker unseen in this pose: NaN, fitted without it
            warnings.simplefilter("ignore", RuntimeWarning)
            mean_i = np.nanmean(clusters[i], axis=0)
        cf = markers.fit_cluster(mean_i[None], reference_M)
        R_G_M, p_G_M = cf.R_G_M[0], cf.p_G_M[0]
        R_G_B_i, com_G = frames[i]
        R_M_B.append(R_G_M.T @ R_G_B_i)
        p_M_com.append(R_G_M.T @ (com_G - p_G_M))
    R_M_B = Rotation.from_matrix(np.array(R_M_B)).mean().as_matrix()
    table = pd.DataFrame({
        "pose": names,
        "|f_S| [m/s²]": np.linalg.norm(f_S[use], axis=1),
        "up_B x": up_B[use, 0], "up_B y": up_B[use, 1], "up_B z": up_B[use, 2],
        "residual [deg]": np.degrees(fit.residuals),
    }).set_index("pose")
    return SegmentCalibration(fit, table, reference_M, R_M_B, np.mean(p_M_com, axis=0),
                              f_S[use], up_B[use], up_G, mode, R_G_B, common)


#: How the static chain builds B in a trial (``SegmentTrial.frame``).
MARKER_FRAME = ("the segment frame of the static poses' anatomical markers, carried by the cluster's "
                "rigid fit (low-passed)")


# ------------------------------------------------------- 03 reference angular velocity
def cluster_points(study: Study, recording: Recording) -> tuple[Trial, np.ndarray]:
    """The trial and its cluster markers, shape (N, M, 3) [m], gaps filled up to max_gap_s."""
    trial = load_markers(recording)
    points = trial.markers(list(study.segment.cluster))
    return trial, markers.fill_gaps(points, trial.point_rate, study.max_gap_s)


def choose_marker_cutoff(study: Study, cutoffs: np.ndarray | None = None
                         ) -> tuple[float, pd.DataFrame]:
    """The marker low-pass cut-off: the study's, else Winter's residual analysis.

    Residual analysis runs on every sit-to-stand trial's cluster coordinates; the median
    of the per-trial choices is used. Returns the cut-off [Hz] and a table of the
    residual curves (one column per trial, index = trial cut-off [Hz], values [mm]).
    """
    checks.recording_lists(study)
    curves, chosen = {}, []
    loaded = [cluster_points(study, rec) for rec in study.sit_to_stand]
    if cutoffs is None:  # 1 Hz up to 20 Hz, or 0.4 of the slowest trial's point rate if lower
        top = min(20.0, 0.4 * min(trial.point_rate for trial, _ in loaded))
        cutoffs = np.arange(1.0, top + 1e-9, 0.5)
    cutoffs = np.asarray(cutoffs, float)
    for rec, (trial, pts) in zip(study.sit_to_stand, loaded, strict=True):
        flat = pts.reshape(len(pts), -1)
        flat = flat[:, np.isfinite(flat).all(axis=0)]  # columns with an unfilled gap sit out
        if flat.shape[1] == 0:
            continue
        fc, res, pick = signals.residual_analysis(flat, trial.point_rate, cutoffs)
        curves[rec.name] = res * 1e3
        chosen.append(pick)
    table = pd.DataFrame(curves, index=pd.Index(cutoffs, name="cut-off [Hz]"))
    if study.marker_cutoff_hz is not None:
        return study.marker_cutoff_hz, table
    if not chosen:
        raise DegenerateInputError("no sit-to-stand trial has a cluster marker without long gaps; "
                                   "set filters.marker_cutoff_hz in the study file")
    return float(np.median(chosen)), table


def marker_kinematics(study: Study, recording: Recording, segment_cal: SegmentCalibration,
                      cutoff_hz: float, g: float = LOCAL_GRAVITY) -> SegmentTrial:
    """Thigh orientation, ω_B and COM specific force of one trial from the cluster (03).

    Markers are gap-filled (up to ``max_gap_s``), fitted to the cluster reference frame
    by frame, the cluster's pose (quaternion and origin) is low-pass filtered (zero-phase
    Butterworth at ``cutoff_hz``) and carried to the thigh frame by the link found in the
    static poses. ω_B follows from the quaternions of R_G_B by the rotation between
    neighbouring samples (``kinematics.angular_velocity``'s default increment method; the
    paper's ω = 2 q* ⊗ q̇ is its ``method="quaternion_derivative"``); the COM's specific
    force from its trajectory, differentiated twice with gravity added along the true
    vertical found in the static poses (``segment_cal.up_G``).
    """
    trial, pts = cluster_points(study, recording)
    gaps = pd.Series(markers.gap_fraction(trial.markers(list(study.segment.cluster))),
                     index=list(study.segment.cluster), name=recording.name)
    # Fit the cluster frame by frame first (any ≥ 3 visible markers), then low-pass the
    # cluster's pose: a marker dropping out then changes the fit by noise only, where
    # filtering each marker's broken trajectory would put filter edges at every gap.
    fit = markers.fit_cluster(pts, segment_cal.reference_M)
    q_G_M = rotations.quat_unwrap(rotations.quat_from_matrix(fit.R_G_M))
    q_G_M = signals.lowpass_runs(q_G_M, trial.point_rate, cutoff_hz)
    R_G_M = rotations.matrix_from_quat(q_G_M)  # renormalises the filtered quaternions
    p_G_M = signals.lowpass_runs(fit.p_G_M, trial.point_rate, cutoff_hz)
    R_G_B = R_G_M @ segment_cal.R_M_B
    com_G = p_G_M + R_G_M @ segment_cal.p_M_com
    q_G_B = rotations.quat_unwrap(rotations.quat_from_matrix(R_G_B))
    omega_B = kinematics.angular_velocity(q_G_B, trial.point_rate, frame="body")
    f_com_B = kinematics.specific_force_from_trajectory(com_G, R_G_B, trial.point_rate, g=g,
                                                        up_G=segment_cal.up_G)
    if study.segment.kind == "thigh":   # the thigh's inclination changes by ~80° in a rise
        checks.trial_motion(recording.name, R_G_B, segment_cal.up_G)
    return SegmentTrial(recording.name, trial.point_time, float(trial.point_rate), R_G_B, q_G_B, omega_B,
                        float(cutoff_hz), MARKER_FRAME, com_G=com_G, f_com_B=f_com_B, gaps=gaps)


def imu_kinematics(study: Study, recording: Recording, sensor_cal: characterisation.SensorCalibration,
                   segment_cal: SegmentCalibration, cutoff_hz: float) -> ImuTrial:
    """Gyro ω_B and the specific force at the sensor, in B, from the IMU (04).

    Calibrated sensor outputs are rotated into B with R_B_S and low-pass filtered at the
    markers' cut-off (so both systems see the same bandwidth). Samples at a rail (or a
    flat top near full scale) are flagged, bridged before filtering so they are not
    smeared across the trial, and kept out of the metrics with a guard band of
    :func:`saturation_guard_s`. ``comparison.force_at`` carries the force to the COM (eq. 6).
    The calibrated outputs as logged, nothing bridged or filtered, are kept too (``omega_S``, ``f_S``).
    """
    imu = trial_imu(study, recording, sensor_cal)
    checks.dead_channels(study.imu, recording.name, imu.accel_raw, imu.gyro_raw)
    accel_spec, gyro_spec = sensor_specs(study.imu)
    saturated = sensor.saturated_samples(imu.accel_raw, imu.gyro_raw, accel_spec, gyro_spec, imu.fs)
    guard = int(round(saturation_guard_s(cutoff_hz) * imu.fs))
    excluded = np.zeros_like(saturated)
    for start, stop in zip(*signals.true_runs(saturated), strict=True):
        excluded[max(start - guard, 0):stop + guard] = True
    accel_raw, gyro_raw = _bridge(imu.accel_raw, saturated), _bridge(imu.gyro_raw, saturated)
    f_S, omega_S = sensor_cal.apply(accel_raw, gyro_raw)
    R_B_S = segment_cal.R_B_S
    omega_B = signals.lowpass(omega_S @ R_B_S.T, imu.fs, cutoff_hz)
    f_sensor_B = signals.lowpass(f_S @ R_B_S.T, imu.fs, cutoff_hz)
    f_S_logged, omega_S_logged = sensor_cal.apply(imu.accel_raw, imu.gyro_raw)
    return ImuTrial(recording.name, imu.time, imu.fs, omega_S_logged, f_S_logged, calibration_note(study),
                    saturated, imu.clock, imu.clock_offset_s, omega_B=omega_B, f_sensor_B=f_sensor_B,
                    excluded=excluded)


def system_delays(study: Study, marker_trials: dict[str, SegmentTrial],
                  imu_trials: dict[str, ImuTrial]) -> tuple[float, float]:
    """Delays of the gyro and of the accelerometer behind the markers [s] (04).

    The gyro's is estimated from the data (:func:`estimate_delay`, within
    ``filters.max_delay_s``); the accelerometer's differs from it only by the two output
    filters' datasheet lags, 1/(2π f₋₃dB) each.
    """
    delay_gyro = estimate_delay(marker_trials, imu_trials, max_delay_s=study.max_delay_s)
    accel_spec, gyro_spec = sensor_specs(study.imu)
    return delay_gyro, delay_gyro - sensor.filter_lag_s(gyro_spec) + sensor.filter_lag_s(accel_spec)


def lever_arm(study: Study, marker_trials: dict[str, SegmentTrial],
              imu_trials: dict[str, ImuTrial], delay_accel_s: float) -> tuple[np.ndarray, str]:
    """The lever arm sensor → COM in B [m]: the study's measured one, else fitted by eq. 6.

    Without a measured lever arm, eq. 6 is solved for it by least squares over every
    trial: the markers' COM specific force, put on the IMU's samples with the
    accelerometer's delay, against the IMU's sensor specific force, ω_B and ω̇_B.
    Returns the lever arm and a note of its source.
    """
    if study.imu.lever_arm_B is not None:
        return np.asarray(study.imu.lever_arm_B, float), "measured, from the study file"
    blocks = []
    for _, mk, ik in _paired(marker_trials, imu_trials):
        keep = ~ik.excluded
        f_P = signals.resample(mk.time, mk.f_com_B, ik.time - delay_accel_s)[keep]
        blocks.append((f_P, ik.f_sensor_B[keep], ik.omega_B[keep], angular_acceleration_B(ik)[keep]))
    stacked = [np.concatenate(parts) for parts in zip(*blocks, strict=True)]
    return kinematics.lever_arm_fit(*stacked), "fitted by eq. 6 (none measured in the study)"


# ---------------------------------------------------------------------- the whole chain
@dataclass(frozen=True)
class StudyResult(ChainResult):
    """Everything :func:`run` computes on a study; every per-trial result keyed by trial name.

    The result interface both chains share (:class:`imubio.contract.ChainResult`), with
    ``alignment = "static_poses"``; its one metrics stage is ``"compared"``.

    Attributes
    ----------
    study : Study
    sensor_cal : characterisation.SensorCalibration — offsets, sensitivities, gyro axes (01)
    segment_cal : SegmentCalibration — R_B_S by eq. 1–5 and the cluster-to-segment link (02)
    marker_cutoff_hz : float — the marker low-pass cut-off [Hz], one for the study (03);
        ``cutoff_hz`` gives it per trial, as the contract asks
    residuals : pandas.DataFrame — Winter's residual curves per trial [mm] (03)
    segments : dict of str → SegmentTrial — marker orientation, ω_B and COM force per trial (03)
    imu : dict of str → ImuTrial — the calibrated IMU, and its ω_B and sensor force in B, per trial (04)
    delay_gyro_s, delay_accel_s : float — delays of each sensor behind the markers [s] (04)
    lever_arm_B : ndarray, shape (3,) — sensor → COM, in B [m]; ``lever_arm_source`` says whence
    comparisons : dict of str → TrialComparison — IMU against markers per trial (04)
    warnings : tuple of str — every warning the chain raised, as text, in order
    """

    study: Study
    sensor_cal: characterisation.SensorCalibration
    segment_cal: SegmentCalibration
    marker_cutoff_hz: float
    residuals: pd.DataFrame
    segments: dict
    imu: dict
    delay_gyro_s: float
    delay_accel_s: float
    lever_arm_B: np.ndarray
    lever_arm_source: str
    comparisons: dict
    warnings: tuple

    alignment: ClassVar[str] = "static_poses"
    headline_stage: ClassVar[str] = STAGE

    @property
    def up_G(self) -> np.ndarray:
        """The true vertical in G, measured with R_B_S in the static poses (02)."""
        return self.segment_cal.up_G

    @property
    def cutoff_hz(self) -> dict[str, float]:
        """The low-pass of each trial's comparison [Hz]: the study's one marker cut-off."""
        return {name: self.marker_cutoff_hz for name in self.comparisons}

    def pooled_metrics(self, *, min_coverage: float | None = None) -> pd.DataFrame:
        """RMSE and r over every trial and axis together (:func:`pooled_metrics`); with
        ``min_coverage``, over the trials whose metrics cover that much of their movement."""
        return pooled_metrics(self.comparisons, min_coverage=min_coverage)

    def movement_coverage(self) -> dict[str, float]:
        """Per trial, the fraction of its movement its metrics cover
        (:attr:`imubio.comparison.TrialComparison.movement_coverage`)."""
        return {name: c.movement_coverage for name, c in self.comparisons.items()}

    def trial_figures(self) -> dict[str, dict]:
        """Per trial: ``TrialComparison.figures`` and the gyro's delay (the study's) [s]."""
        return copy.deepcopy(self._memo("trial_figures", lambda: {
            name: {**c.figures(), "delay_gyro_s": self.delay_gyro_s, **clock_figures(self.imu[name])}
            for name, c in self.comparisons.items()}))

    def R_B_S_of(self, name: str) -> np.ndarray:
        return self.segment_cal.R_B_S

    def lag_s_of(self, name: str) -> float:
        return self.delay_gyro_s

    def study_figures(self) -> dict:
        """The calibration (01), R_B_S and the lab vertical (02), the cut-off (03), the delays,
        the lever arm and the pooled metrics (04); with ground truth, every goal's figure."""
        seg, pooled = self.segment_cal, self.pooled_metrics()
        doc = {"sensor": calibration_figures(self.sensor_cal, self.study.imu.units),
               "R_B_S": seg.R_B_S, "R_B_S_predicted_error_deg": seg.fit.predicted_error_deg,
               "lab_up_G": seg.up_G, "lab_vertical": seg.lab_vertical,
               "delay_gyro_s": self.delay_gyro_s, "delay_accel_s": self.delay_accel_s,
               "lever_arm_B_m": self.lever_arm_B, "lever_arm_source": self.lever_arm_source,
               "marker_cutoff_hz": self.marker_cutoff_hz,
               "pooled": {"omega_B_rmse_deg_s": pooled.loc["omega_B", "rmse"],
                          "omega_B_r": pooled.loc["omega_B", "r"],
                          "f_com_B_rmse_m_s2": pooled.loc["f_com_B", "rmse"],
                          "f_com_B_r": pooled.loc["f_com_B", "r"],
                          "samples_compared": int(pooled.loc["omega_B", "n"] // 3)}}
        if self.study.truth() is not None:
            doc.update(validation.truth_figures(self))
        return doc


def _progress(items, progress: bool, desc: str):
    if not progress:
        return items
    from tqdm.auto import tqdm  # only when a bar is asked: tqdm.auto adds ~0.2 s to a start-up

    return tqdm(items, desc=desc, unit="trial", leave=False)


def run(study: Study, progress: bool = False) -> ChainResult:
    """The paper's chain on a study, once, in order: 01 → 02 → 03 → 04.

    The same public steps the notebooks call one at a time: :func:`characterise_sensor`,
    :func:`calibrate_segment`, :func:`choose_marker_cutoff`, :func:`marker_kinematics`,
    :func:`imu_kinematics`, :func:`system_delays`, :func:`lever_arm`, :func:`compare_trial`.
    Warnings are passed on as they arise and also kept, as text, in ``StudyResult.warnings``.
    A study without static poses (``alignment = "motion"``) runs ``imubio.chains.motion.run``
    instead; both results answer the same calls (:class:`imubio.contract.ChainResult`).

    Parameters
    ----------
    study : Study
    progress : bool, optional
        A progress bar per trial (tqdm, on stderr) in the per-trial steps.

    Examples
    --------
    >>> from imubio.study import load_study
    >>> result = run(load_study())
    >>> sorted(result.comparisons) == sorted(r.name for r in result.study.sit_to_stand)
    True
    >>> bool(result.pooled_metrics().loc["omega_B", "r"] > 0.99)
    True
    """
    with each_file_read_once():
        return _run(study, progress)


def _run(study: Study, progress: bool) -> ChainResult:
    checks.recording_lists(study)
    if study.alignment == "motion":  # no static poses: R_B_S and the lag from the movement
        return motion.run(study)
    with warnings_kept_on_failure() as caught:
        sensor_cal = characterise_sensor(study)
        segment_cal = calibrate_segment(study, sensor_cal)
        cutoff_hz, residuals = choose_marker_cutoff(study)
        trials = _progress(study.sit_to_stand, progress, "markers and IMU")
        marker_trials, imu_trials = {}, {}
        for rec in trials:
            marker_trials[rec.name] = marker_kinematics(study, rec, segment_cal, cutoff_hz)
            imu_trials[rec.name] = imu_kinematics(study, rec, sensor_cal, segment_cal, cutoff_hz)
        checks.anatomy_from_motion(study.segment, {n: s.R_G_B for n, s in marker_trials.items()}, segment_cal.up_G)
        delay_gyro, delay_accel = system_delays(study, marker_trials, imu_trials)
        arm, arm_source = lever_arm(study, marker_trials, imu_trials, delay_accel)
        comparisons = {name: compare_trial(mk, ik, delay_gyro, delay_accel, arm)
                       for name, mk, ik in _paired(marker_trials, imu_trials)}
        checks.trial_agreement(comparisons)
    return StudyResult(study, sensor_cal, segment_cal, cutoff_hz, residuals, marker_trials,
                       imu_trials, delay_gyro, delay_accel, arm, arm_source, comparisons,
                       tuple(str(w.message) for w in caught))
