"""Knee angles from two IMUs against the markers, on the twin's knee session (data/knee/):
the goals of docs/joint_angles.md, each sensor's single-sensor goals (docs/goals.md), the
truth the twin holds, and the errors a mismatched pair of studies gets."""

import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from imubio.chains import joint_imu, pipeline, validation
from imubio.errors import DegenerateInputError, StudyError
from imubio.study import load_study

KNEE = Path(__file__).resolve().parents[1] / "data" / "knee"
KNEE_GOALS_DEG = validation.KNEE_GOALS_DEG


def _run(name):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return pipeline.run(load_study(KNEE / name))


@pytest.fixture(scope="module")
def thigh():
    return _run("study.toml")


@pytest.fixture(scope="module")
def shank():
    return _run("study_shank.toml")


@pytest.fixture(scope="module")
def by_markers(thigh, shank):
    return joint_imu.compare_joint(thigh, shank, heading="markers")


def _natural(result):
    truth = result.study.truth()
    return [n for n in result.trial_names if validation.is_natural_trial(truth, n)]


def test_knee_angles_meet_the_goals_on_every_natural_rise(thigh, by_markers):
    table = joint_imu.joint_table(by_markers)
    natural = table.loc[_natural(thigh)]
    assert len(natural) >= 2
    for angle, goal in KNEE_GOALS_DEG.items():
        worst = natural[f"{angle}_rmse_deg"].max()
        assert worst <= goal, f"{angle}: {worst:.3f}° RMSE on a natural rise, goal {goal}°\n{natural}"
    assert (natural["flexion_r"] >= 0.999).all()


def test_knee_markers_and_imus_agree_with_the_true_knee(thigh, by_markers):
    # the twin's true knee angles (noise-free frames): the markers' are within their noise
    # (0.1 mm on ~8 cm landmark spans: a few hundredths of a degree, filtered), and the
    # IMUs' within the goals
    for name in _natural(thigh):
        t = by_markers[name]
        true = pd.read_csv(KNEE / "truth" / "shank" / f"{name}_knee.csv")
        assert np.allclose(true["time_s"], t.time)
        ref = true[["flexion_deg", "adduction_deg", "internal_rotation_deg"]].to_numpy()[t.used]
        mk = np.sqrt(np.mean((t.angles_markers[t.used] - ref) ** 2, axis=0))
        imu = np.sqrt(np.mean((t.angles_imu[t.used] - ref) ** 2, axis=0))
        assert (mk < 0.2).all(), (name, mk)
        assert (imu <= list(KNEE_GOALS_DEG.values())).all(), (name, imu)


def _true_knee_in_long_shank_frames(shank, name):
    """The twin's true knee angles of trial ``name`` with the shank's frame keeping its long axis
    exact: the true rotation between the study's frames (truth/shank/<trial>_knee.csv) turned by
    the constant between the shank's two frames, built from the twin's true landmarks in B."""
    from imubio import joints, markers

    true = pd.read_csv(KNEE / "truth" / "shank" / f"{name}_knee.csv")
    lm = {k: np.array(v) for k, v in shank.study.truth()["anatomical_in_B_m"].items()}
    R_B_L, _ = markers.shank_frame(lm["LM"], lm["MM"], lm["LTC"], lm["MTC"], "right", exact_axis="long")
    R_Bp_B = joints.joint_rotation(true[["flexion_deg", "adduction_deg", "internal_rotation_deg"]].to_numpy(),
                                   "knee", "right")
    thigh_frame = np.broadcast_to(np.eye(3), R_Bp_B.shape)
    return true["time_s"].to_numpy(), joints.joint_angles(thigh_frame, R_Bp_B @ R_B_L, "knee", "right"), true


def test_a_shank_keeping_its_long_axis_meets_the_goals_against_its_own_truth(thigh, by_markers):
    # a lab defining the shank by its long axis (y from the ankle to the knee centre, z made
    # normal): the twin's malleoli differ 12 mm in height, so its adduction truth moves by ~9.5°;
    # IMUs and markers follow the chosen frames and meet the goals against that truth
    import dataclasses

    study = load_study(KNEE / "study_shank.toml")
    study = dataclasses.replace(study, segment=dataclasses.replace(study.segment, exact_axis="long"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        long_shank = pipeline.run(study)
    trials = joint_imu.compare_joint(thigh, long_shank, heading="markers")
    for name in _natural(thigh):
        t = trials[name]
        time, ref, isb = _true_knee_in_long_shank_frames(long_shank, name)
        assert np.allclose(time, t.time)
        moved = np.abs(ref[:, 1] - isb["adduction_deg"].to_numpy())
        assert 8.0 < np.median(moved) < 11.0, np.median(moved)           # the conventions differ
        ref = ref[t.used]
        mk = np.sqrt(np.mean((t.angles_markers[t.used] - ref) ** 2, axis=0))
        imu = np.sqrt(np.mean((t.angles_imu[t.used] - ref) ** 2, axis=0))
        assert (mk < 0.2).all(), (name, mk)
        assert (imu <= list(KNEE_GOALS_DEG.values())).all(), (name, imu)


def test_parallel_axes_heading_costs_the_seated_rotation(thigh, shank, by_markers):
    # without markers the start's knee rotation is taken as zero: the rotation's error is
    # then about that seated rotation, and far above the markers' heading's
    blind = joint_imu.compare_joint(thigh, shank, heading="parallel_axes")
    for name in _natural(thigh):
        t, m = blind[name], by_markers[name]
        seated = float(np.mean(t.angles_markers[t.still, 2]))
        bias = float(np.mean(t.angles_imu[t.used, 2] - t.angles_markers[t.used, 2]))
        assert abs(seated) > 3.0
        assert abs(bias + seated) < 0.3 * abs(seated), (name, bias, seated)
        assert t.metrics()["internal_rotation_rmse_deg"] > 5 * m.metrics()["internal_rotation_rmse_deg"]


def test_flexion_axis_heading_needs_no_markers_and_costs_far_less(thigh, shank, by_markers):
    # the knee's axis from the gyros (Seel 2014) sets the heading: no seated rotation assumed.
    # Measured on the committed twin (docs/joint_angles.md): internal rotation 0.08, 0.46 and
    # 2.46° RMSE on the natural rises (parallel axes: 15.9–17.3°); the third misses the 1° goal,
    # its shank tilting 8–24° only, which leaves the heading and the axis's turn about the
    # shank's long axis nearly one unknown
    by_axis = joint_imu.compare_joint(thigh, shank, heading="flexion_axis")
    blind = joint_imu.compare_joint(thigh, shank, heading="parallel_axes")
    natural = _natural(thigh)
    got = joint_imu.joint_table(by_axis).loc[natural]
    parallel = joint_imu.joint_table(blind).loc[natural]
    rotation = got["internal_rotation_rmse_deg"]
    assert (rotation <= KNEE_GOALS_DEG["internal_rotation"]).sum() >= 2, got
    assert rotation.max() <= 3.0 and (rotation < parallel["internal_rotation_rmse_deg"] / 5).all(), got
    for angle in ("flexion", "adduction"):
        assert (got[f"{angle}_rmse_deg"] <= parallel[f"{angle}_rmse_deg"]).all(), (angle, got, parallel)
    # the turn is off by the rotation's bias: it is the only thing the heading changes
    for name in natural:
        off = by_axis[name].heading_turn_deg - by_markers[name].heading_turn_deg
        assert abs(off) == pytest.approx(rotation[name], abs=0.3), (name, off)


def test_joint_centre_heading_brings_every_natural_rise_within_the_goals(thigh, shank, by_markers):
    # issue 28 item 7: without markers, the heading from the knee's centre, which both sensors'
    # accelerometers see move alike (Seel 2014's second constraint). Measured on the committed twin
    # (docs/joint_angles.md): internal rotation 0.13, 0.73, 0.44° RMSE, where the flexion axis gives
    # 0.08, 0.46, 2.46° — the twin's knee is no hinge: its true rotation in the study's frames moves
    # by 5-8° through a rise (truth/shank/<trial>_knee.csv), which a fixed centre does not mind
    by_centre = joint_imu.compare_joint(thigh, shank, heading="joint_centre")
    natural = _natural(thigh)
    got = joint_imu.joint_table(by_centre).loc[natural]
    for angle, goal in KNEE_GOALS_DEG.items():
        assert (got[f"{angle}_rmse_deg"] <= goal).all(), (angle, got)
    for name in natural:
        true_rotation = pd.read_csv(KNEE / "truth" / "shank" / f"{name}_knee.csv")["internal_rotation_deg"]
        assert np.ptp(true_rotation) > 4.0, name                    # the knee is not a hinge
        # the turn is off the markers' by the rotation's bias: it is the only thing the heading changes
        off = by_centre[name].heading_turn_deg - by_markers[name].heading_turn_deg
        assert abs(off) == pytest.approx(got.loc[name, "internal_rotation_rmse_deg"], abs=0.3), (name, off)


def test_joint_centre_is_one_point_of_the_subject_over_the_natural_rises(thigh, shank):
    # the knee's centre seen from each sensor is fixed by the mounting: the natural rises, fitted
    # one by one, put it within 2 cm of each other (a sensor 25-30 cm from the knee on the thigh,
    # 12-14 cm on the shank); the fast rise is cut at the thigh's rail and not held to it
    fits = [joint_imu.joint_centre(thigh, shank, name) for name in _natural(thigh)]
    for attr, reach in (("o1_S1", (0.22, 0.34)), ("o2_S2", (0.08, 0.20))):
        centres = np.array([getattr(f, attr) for f in fits])
        assert np.ptp(centres, axis=0).max() < 0.02, (attr, centres)
        assert reach[0] < np.linalg.norm(centres.mean(axis=0)) < reach[1], (attr, centres)


class _Still:
    """A chain's result whose gyros read zero throughout (a trial that does not move)."""

    def __init__(self, result):
        self._r = result

    def __getattr__(self, attr):
        return getattr(self._r, attr)

    def imu_in_si(self, name):
        t, fs, omega, f = self._r.imu_in_si(name)
        return t, fs, np.zeros_like(omega), f


def test_joint_centre_refuses_a_trial_that_does_not_move(thigh, shank):
    with pytest.raises(DegenerateInputError, match="heading='joint_centre' finds the heading from the joint's"):
        joint_imu.joint_centre(_Still(thigh), _Still(shank), _natural(thigh)[0])


def test_flexion_axis_points_to_the_right_in_both_segments(thigh, shank):
    for name in _natural(thigh):
        axes = joint_imu.flexion_axis(thigh, shank, name)
        j1_B = thigh.R_B_S_of(name) @ axes.j1_S1
        j2_B = shank.R_B_S_of(name) @ axes.j2_S2
        # within about 15° of each segment's medio-lateral axis (the study's frames are not the
        # joint's: on the twin the thigh's runs to the trochanter, the shank's follows the malleoli)
        assert j1_B[2] > np.cos(np.radians(15)) and j2_B[2] > np.cos(np.radians(15)), (name, j1_B, j2_B)


def test_flexion_axis_refuses_a_trial_that_does_not_move(thigh, shank):
    name = _natural(thigh)[0]
    with pytest.raises(DegenerateInputError, match="flexion_axis"):
        joint_imu.flexion_axis(_Still(thigh), _Still(shank), name)


def test_peak_flexion_bland_altman_across_trials(thigh, by_markers):
    natural = {n: by_markers[n] for n in _natural(thigh)}
    ba = joint_imu.peak_flexion_agreement(natural)
    assert ba["n_trials"] == len(natural)
    assert abs(ba["bias_deg"]) < 0.5 and ba["lower_deg"] <= ba["bias_deg"] <= ba["upper_deg"]


def test_each_sensor_meets_the_single_sensor_goals(thigh, shank):
    # docs/goals.md's R_B_S, gyro against marker ω and COM force goals, for either unit
    keys = ("R_B_S_error_deg", "gyro_omega_rmse_dps", "com_force_rmse_mps2", "marker_omega_rmse_dps")
    for result in (thigh, shank):
        table = validation.check_goals({k: v for k, v in validation.goal_figures(result).items() if k in keys})
        assert table["pass"].all(), f"{result.study.path.name}:\n{table}"


def test_the_shank_truth_holds_its_own_unit(thigh, shank):
    t, s = thigh.study.truth(), shank.study.truth()
    assert not np.allclose(t["R_B_S"], s["R_B_S"])
    assert t["gyroscope"]["zero_V"] != s["gyroscope"]["zero_V"]
    assert t["imu_clock_offset_s"] == s["imu_clock_offset_s"]     # one logger clock
    assert set(s["knee_angles"]["peak_flexion_deg"]) == set(thigh.trial_names)


def test_still_start_refuses_a_trial_that_moves_at_once():
    time = np.arange(300) / 100.0
    omega = np.zeros((300, 2))
    omega[30:, 1] = 50.0
    with pytest.raises(DegenerateInputError, match="still for only 0.09 s"):
        joint_imu.still_start(time, omega, "sts_x")
    omega[:] = 0.0
    omega[150:, 0] = 50.0
    assert joint_imu.still_start(time, omega) == slice(0, 130)


def test_compare_joint_refuses_mismatched_studies(thigh, shank):
    with pytest.raises(StudyError, match="not in the proximal study"):
        joint_imu.compare_joint_trial(thigh, shank, "sts_natural_9")
    with pytest.raises(DegenerateInputError, match="heading"):
        joint_imu.compare_joint_trial(thigh, shank, thigh.trial_names[0], heading="compass")


class _Gyro:
    """A chain result holding only a calibrated gyro (what :func:`joint_imu._gyro_rate_dps` reads)."""

    def __init__(self, t_imu, omega_S):
        self.t_imu, self.omega_S = t_imu, omega_S

    def imu_in_si(self, name):
        return self.t_imu, 1 / np.median(np.diff(self.t_imu)), self.omega_S, np.zeros_like(self.omega_S)


@pytest.mark.parametrize("imu_hz, marker_hz", [(100, 50), (500, 100), (1000, 200), (2000, 250), (256, 120)])
def test_gyro_rate_on_the_marker_samples_keeps_every_burst(imu_hz, marker_hz):
    # |ω| on the marker samples is the gyro's largest in each marker interval: a burst of two
    # IMU samples between two marker samples is not lost, at rates that divide or not
    rng = np.random.default_rng(imu_hz)
    t_imu = 0.0031 + np.arange(int(6 * imu_hz)) / imu_hz
    omega = np.radians(rng.normal(0, 0.3, (len(t_imu), 3)))        # noise of a still gyro
    burst = np.searchsorted(t_imu, 4.0)
    omega[burst:burst + 2, 2] = np.radians(40.0)
    time = np.arange(int(6 * marker_hz)) / marker_hz
    rate = joint_imu._gyro_rate_dps(_Gyro(t_imu, omega), "rise", time)
    assert np.isnan(rate[time > t_imu[-1]]).all()
    k = np.flatnonzero(rate > joint_imu.STILL_OMEGA_DPS)
    assert len(k) >= 1 and abs(time[k[0]] - 4.0) <= 1 / marker_hz + 1 / imu_hz
    still = joint_imu.still_start(time, rate[:, None])
    assert time[still.stop - 1] == pytest.approx(4.0 - joint_imu.STILL_MARGIN_S, abs=2 / marker_hz)


#: A lab's own names for the knee twin's markers and channels (left leg).
_OTHER_LABELS = dict(
    cluster_labels=("LTHA", "LTHB", "LTHC", "LTHD"), proximal_label="L_TROCH", lateral_distal_label="L_EPI_LAT",
    medial_distal_label="L_EPI_MED", accel_labels=("acc1", "acc2", "acc3"), gyro_labels=("gyr1", "gyr2", "gyr3"),
    shank_cluster_labels=("LSHA", "LSHB", "LSHC", "LSHD"),
    shank_landmark_labels=("L_MAL_LAT", "L_MAL_MED", "L_TIB_LAT", "L_TIB_MED"),
    shank_accel_labels=("s_acc1", "s_acc2", "s_acc3"), shank_gyro_labels=("s_gyr1", "s_gyr2", "s_gyr3"))


@pytest.mark.parametrize("imu_hz, marker_hz, side", [(100, 50, "left"), (1000, 200, "right"), (2000, 250, "right")])
def test_knee_at_other_rates_finds_its_still_start(imu_hz, marker_hz, side, tmp_path):
    # a small knee twin at another lab's rates: the still start is found from the gyros (VQF's
    # start-up reads 20-70 °/s in the first samples while the legs are still) and the knee
    # meets its goals on the natural rise with the heading from the markers. Without markers, from
    # the joint's centre: flexion and adduction meet the goals too; rotation is 0.09-1.02° RMSE on
    # eight small twins (docs/joint_angles.md), held to 1.5°: a small twin's short calibration
    # recordings leave each R_B_S 0.2-0.3° off, whose part about the shank's long axis only the
    # markers' heading absorbs, and the fit itself is within ±0.6° on the markers' own orientations,
    # the filters' inclination adding up to 0.5° (1.3°, and the markers' 0.1-0.3° against the truth)
    from imubio.twin import TwinConfig, generate

    # the left leg's lab names every marker and channel its own way (nothing may depend on the twin's)
    labels = _OTHER_LABELS if side == "left" else {}
    generate(tmp_path, TwinConfig.small(shank=True, imu_rate=float(imu_hz), point_rate=float(marker_hz), side=side,
                                        R_B_S_euler_deg=(10.0, 170.0, 0.0), **labels), progress=False)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        thigh, shank = (pipeline.run(load_study(tmp_path / n)) for n in ("study.toml", "study_shank.toml"))
    for heading in ("markers", "joint_centre"):
        metrics = joint_imu.compare_joint(thigh, shank, heading=heading)["sts_natural_1"].metrics()
        goals = KNEE_GOALS_DEG if heading == "markers" else {**KNEE_GOALS_DEG, "internal_rotation": 1.5}
        for angle, goal in goals.items():
            assert metrics[f"{angle}_rmse_deg"] <= goal, (heading, angle, metrics)


def test_a_shank_with_its_condyles_and_malleoli_swapped_is_named(tmp_path, thigh, by_markers):
    # the markers' knee then flexes by −74 to −174° (no truth needed to see it); the true
    # session's knee never goes below −30° in a twentieth of a trial, and says nothing
    from imubio.errors import AnatomyWarning

    assert all(np.percentile(t.angles_markers[:, 0], 5) > joint_imu.KNEE_FLEXION_FLOOR_DEG for t in by_markers.values())
    for c3d in KNEE.glob("*.c3d"):
        (tmp_path / c3d.name).symlink_to(c3d)
    text = (KNEE / "study_shank.toml").read_text()
    right = 'lateral_malleolus = "RLM", medial_malleolus = "RMM", lateral_condyle = "RLTC", medial_condyle = "RMTC"'
    assert right in text
    text = text.replace(right, 'lateral_malleolus = "RLTC", medial_malleolus = "RMTC", lateral_condyle = "RLM", '
                               'medial_condyle = "RMM"').replace('ground_truth = "truth/shank/truth.json"', "")
    (tmp_path / "study_shank.toml").write_text(text)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        swapped = pipeline.run(load_study(tmp_path / "study_shank.toml"))
    with pytest.warns(AnatomyWarning, match="landmarks are swapped .*condyles and malleoli"):
        joint_imu.compare_joint(thigh, swapped)


class _Partial:
    """A chain result seen through a lab's mishaps: some trials missing, or the IMU at a lower rate
    (every ``step``-th sample), everything else the result's own."""

    def __init__(self, result, *, drop=(), step=1):
        self._result, self._drop, self._step = result, set(drop), step

    def __getattr__(self, attr):
        return getattr(self._result, attr)

    @property
    def trial_names(self):
        return [n for n in self._result.trial_names if n not in self._drop]

    def imu_in_si(self, name):
        time, fs, omega_S, f_S = self._result.imu_in_si(name)
        k = self._step
        return time[::k], fs / k, omega_S[::k], f_S[::k]

    def rail_flags(self, name):  # on the IMU's samples, as the contract says
        flags = self._result.rail_flags(name)
        return None if flags is None else flags[::self._step]


def _session_of(thigh, shank):
    from imubio.study.session import JointSpec, Session

    return Session(KNEE / "study_knee.toml", "knee", {"thigh": thigh.study, "shank": shank.study},
                   (JointSpec("right knee", "knee", "thigh", "shank"),), listed=True)


def test_sensors_at_different_rates_give_the_same_knee(thigh, shank, by_markers):
    # the shank's IMU at 250 Hz beside the thigh's 500 Hz: each is resampled onto the markers
    slow = joint_imu.compare_joint(thigh, _Partial(shank, step=2), heading="markers")
    for name in _natural(thigh):
        got, ref = slow[name].metrics(), by_markers[name].metrics()
        for angle, goal in KNEE_GOALS_DEG.items():
            assert got[f"{angle}_rmse_deg"] <= goal, (name, angle, got)
            assert abs(got[f"{angle}_rmse_deg"] - ref[f"{angle}_rmse_deg"]) < 0.1, (name, angle)


def test_a_trial_one_sensor_lacks_is_named_and_the_others_are_compared(thigh, shank):
    from imubio.errors import DataQualityWarning

    session = _session_of(thigh, shank)
    chains = {"thigh": thigh, "shank": _Partial(shank, drop={"sts_fast_1"})}
    with pytest.warns(DataQualityWarning, match=r"right knee: trial 'sts_fast_1' has no result from sensor "
                                                r"'shank', only from 'thigh': its knee angles are not compared"):
        compared = joint_imu.compare_session(session, chains)
    assert list(compared["right knee"]) == [n for n in thigh.trial_names if n != "sts_fast_1"]
    # a trial that cannot be compared (here: it moves at once) is named; the rest are kept
    original = joint_imu.compare_joint_trial

    def compare(p, d, name, **kw):
        if name == "sts_natural_2":
            _raise_still(name)
        return original(p, d, name, **kw)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(joint_imu, "compare_joint_trial", compare)
        with pytest.warns(DataQualityWarning, match=r"right knee \(sensors 'thigh' and 'shank'\): trial "
                                                    r"'sts_natural_2': the segments are still for only"):
            compared = joint_imu.compare_session(session, {"thigh": thigh, "shank": shank})
        assert "sts_natural_2" not in compared["right knee"] and len(compared["right knee"]) == 3
        mp.setattr(joint_imu, "compare_joint_trial", lambda p, d, name, **kw: _raise_still(name))
        with pytest.raises(DegenerateInputError, match="right knee: no trial could be compared"):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                joint_imu.compare_session(session, {"thigh": thigh, "shank": shank})


def _raise_still(name):
    time = np.arange(100) / 100.0
    joint_imu.still_start(time, np.full((100, 2), 50.0), name)


def test_two_studies_of_two_sides_are_named_with_what_to_do(thigh, shank):
    import dataclasses

    left = _Partial(shank)
    left.study = dataclasses.replace(shank.study, segment=dataclasses.replace(shank.study.segment, side="left"))
    with pytest.raises(StudyError, match=r"\(right shank, .*study_shank.toml\) on the left; a joint joins two "
                                         r"segments of one side: correct segment.side of the wrong one"):
        joint_imu.compare_joint_trial(thigh, left, thigh.trial_names[0])
