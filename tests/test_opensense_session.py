"""``imubio export`` of a whole session (imubio/exports/opensense_session/) on the twin's knee session:
the folder's files and headers, every column on one clock, the headings (a subject facing 40° off
the lab's x), the joints' .mot read by OpenSim, and the bad input. OpenSense's placer and IK run
from the setup files alone: the slow tests at the end."""

from __future__ import annotations

import json
import os
import re
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from imubio import joints, rotations
from imubio.chains import pipeline
from imubio.chains.validation import is_natural_trial
from imubio.errors import DegenerateGeometryWarning, StudyError
from imubio.exports.opensense_session import export_session, session_orientations
from imubio.exports.opensim_export import MANIFEST
from imubio.files.opensim_files import opensim_from_lab, read_opensim_table, read_orientations_sto
from imubio.files.run_folders import RUN_MANIFEST
from imubio.study.session import load_session

KNEE = Path(__file__).resolve().parents[1] / "data" / "knee"
TURN_DEG = 40.0


@pytest.fixture(scope="module")
def session():
    return load_session(KNEE / "study_knee.toml")


@pytest.fixture(scope="module")
def chains(session):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return {name: pipeline.run(study) for name, study in session.studies.items()}


@pytest.fixture(scope="module")
def exported(session, chains, tmp_path_factory):
    out = tmp_path_factory.mktemp("opensense") / "export"
    export_session(session, out, chains=chains)
    return out


class _FacingTurned:
    """A chain whose markers see the subject turned by ``deg`` about the lab's vertical (up_G): the
    same IMU data, the lab's x 40° off the subject's forward. (The TRC, read from the files, is not
    turned; the orientation files and setups are what this checks.)"""

    def __init__(self, result, deg: float, up_G):
        self._result = result
        up = np.asarray(up_G, float) / np.linalg.norm(up_G)     # one lab vertical for every sensor
        self._R = rotations.matrix_from_quat(np.r_[np.cos(np.radians(deg) / 2), np.sin(np.radians(deg) / 2) * up])

    def __getattr__(self, name):
        return getattr(self._result, name)

    def segment_pose(self, name):
        time, rate, R_G_B = self._result.segment_pose(name)
        return time, rate, self._R @ R_G_B


def _turn_y(theta_deg: float) -> np.ndarray:
    c, s = np.cos(np.radians(theta_deg)), np.sin(np.radians(theta_deg))
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _matrices(q: np.ndarray) -> np.ndarray:
    out = np.full((len(q), 3, 3), np.nan)
    ok = np.isfinite(q).all(axis=1)
    out[ok] = rotations.matrix_from_quat(q[ok])
    return out


def test_session_folder_holds_every_file_with_its_header(session, exported):
    names = sorted(p.name for p in exported.iterdir())
    trials = [r.name for r in session.study("thigh").sit_to_stand]
    expected = {MANIFEST, RUN_MANIFEST, "calibration_orientations.sto", "imuPlacer_setup.xml"}
    for t in trials:
        expected |= {f"{t}.trc", f"{t}_orientations.sto", f"{t}_markers_orientations.sto", f"{t}_imuIK_setup.xml",
                     f"right_knee_{t}_angles.mot"}
    pytest.importorskip("opensim") and expected.add("model.osim")
    assert expected <= set(names) and set(names) - expected <= {"model.osim"}, names
    manifest = json.loads((exported / MANIFEST).read_text())
    assert manifest["columns"] == {"thigh": "femur_r_imu", "shank": "tibia_r_imu"}
    assert manifest["heading"] == "markers" and manifest["heading_base"] == "thigh"
    digests = json.loads((exported / RUN_MANIFEST).read_text())
    assert set(manifest["files"]) <= set(json.dumps(digests).split('"'))   # every file has its SHA-256
    for t in trials:
        time_imu, imu = read_orientations_sto(exported / f"{t}_orientations.sto")
        time_mk, mk = read_orientations_sto(exported / f"{t}_markers_orientations.sto")
        assert list(imu) == list(mk) == ["femur_r_imu", "tibia_r_imu"]
        np.testing.assert_array_equal(time_imu, time_mk)         # one clock: the optical frames
        assert np.allclose(np.diff(time_imu), 0.01, atol=1e-6)   # the twin's 100 Hz
        header = (exported / f"{t}_orientations.sto").read_text().split("endheader")[0]
        assert "DataType=Quaternion" in header and "heading matched to its markers" in header
        setup = (exported / f"{t}_imuIK_setup.xml").read_text()
        theta = manifest["trials"][t]["heading_turn_deg"]
        turn = float(re.search(r"<sensor_to_opensim_rotations>0 (\S+) 0<", setup).group(1))
        assert turn == pytest.approx(-np.radians(theta), abs=1e-7)   # the manifest keeps 1e-6°
        assert f"<orientations_file>{t}_orientations.sto<" in setup and "<model_file>model_calibrated.osim<" in setup
    placer = (exported / "imuPlacer_setup.xml").read_text()
    assert "<orientation_file_for_calibration>calibration_orientations.sto<" in placer
    assert "base_imu_label" not in placer     # OpenSense's own heading correction is not applied by its IK
    time_cal, cal = read_orientations_sto(exported / "calibration_orientations.sto")
    assert len(time_cal) == 1 and list(cal) == ["femur_r_imu", "tibia_r_imu"]


def test_files_give_the_joint_angles_of_the_mot_and_the_markers(session, exported):
    # the knee from the two columns of each file, by imubio.joints, equals the .mot's (resampling aside),
    # and the IMU file's knee is the markers' within the knee goals (docs/joint_angles.md)
    truth = session.study("thigh").truth()
    for t in [r.name for r in session.study("thigh").sit_to_stand if is_natural_trial(truth, r.name)]:
        mot = read_opensim_table(exported / f"right_knee_{t}_angles.mot")
        assert mot.attrs["in_degrees"]
        for source, stem in (("imu", "orientations"), ("markers", "markers_orientations")):
            time, q = read_orientations_sto(exported / f"{t}_{stem}.sto")
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                knee = joints.joint_angles(_matrices(q["femur_r_imu"]), _matrices(q["tibia_r_imu"]), "knee", "right")
            ours = mot[[f"knee_{a}_{source}" for a in joints.ANGLE_NAMES["knee"]]].to_numpy()
            ok = np.isfinite(knee).all(axis=1) & np.isfinite(ours).all(axis=1)
            assert ok.sum() > 0.9 * len(time)
            # the .mot's IMU angles are on the same frames, from the same filters; 1e-3° written
            assert np.abs(knee[ok] - ours[ok]).max() < 0.05, (t, source)
        edge = (mot.index > mot.index[0] + 0.5) & (mot.index < mot.index[-1] - 0.5)
        e = (mot["knee_flexion_imu"] - mot["knee_flexion_markers"])[edge]
        assert np.sqrt(np.nanmean(e ** 2)) < 0.5, t


def test_mot_is_read_by_opensim(exported):
    osim = pytest.importorskip("opensim", reason="the optional opensim package is not installed")
    path = next(exported.glob("right_knee_*_angles.mot"))
    table = osim.TimeSeriesTable(str(path))
    ours = read_opensim_table(path)
    assert list(table.getColumnLabels()) == list(ours.columns)
    assert table.getTableMetaDataAsString("inDegrees") == "yes"
    row = table.getNumRows() // 2
    np.testing.assert_allclose([table.getRowAtIndex(row)[k] for k in range(table.getNumColumns())],
                               ours.iloc[row].to_numpy(), atol=1e-9)


def test_subject_facing_40_degrees_off_the_lab_x_gives_the_same_opensim_files(session, chains):
    # the markers see the subject turned 40° about the vertical: the IMU file follows the markers'
    # heading, and the setup's turn takes the base's forward direction back onto OpenSim's x
    R_O_G = opensim_from_lab(chains["thigh"].segment_cal.up_G)
    turned = {s: _FacingTurned(r, TURN_DEG, chains["thigh"].segment_cal.up_G) for s, r in chains.items()}
    a = session_orientations(session, chains, "sts_natural_1", R_O_G)
    b = session_orientations(session, turned, "sts_natural_1", R_O_G)
    assert b.heading_turn_deg - a.heading_turn_deg == pytest.approx(TURN_DEG, abs=1e-6)
    for column in a.imu:
        for qa, qb in ((a.imu[column], b.imu[column]), (a.markers[column], b.markers[column])):
            Ra = _turn_y(-a.heading_turn_deg) @ _matrices(qa)
            Rb = _turn_y(-b.heading_turn_deg) @ _matrices(qb)
            ok = np.isfinite(Ra).all(axis=(1, 2))
            assert np.abs(Ra[ok] - Rb[ok]).max() < 1e-6, column
    # in OpenSim's ground the base (thigh) faces x: up × z_B along x at the still start
    R = _turn_y(-b.heading_turn_deg) @ _matrices(b.imu["femur_r_imu"][b.still])
    forward = np.cross([0.0, 1.0, 0.0], R[:, :, 2]).mean(axis=0)
    # (1e-4°: the export takes the circular mean of the angles, this the mean of the vectors)
    assert np.degrees(np.arctan2(-forward[2], forward[0])) == pytest.approx(0.0, abs=1e-4)


def test_base_heading_needs_no_markers_and_costs_what_notebook_09_says(session, chains, tmp_path):
    # heading="base": the shank's heading from the thigh's by parallel medio-lateral axes at the still
    # start, no marker used. The files and the .mot agree; against the markers it costs what
    # joint_imu's parallel_axes costs on this twin (its seated knee is at 12° adduction and −15°
    # rotation, taken as none): several degrees, shown here, not hidden behind a loose goal.
    out = tmp_path / "base"
    export_session(session, out, chains=chains, heading="base")
    assert json.loads((out / MANIFEST).read_text())["heading"] == "base"
    path = out / "right_knee_sts_natural_1_angles.mot"
    assert "(heading parallel_axes)" in path.read_text()
    mot = read_opensim_table(path)
    _, q = read_orientations_sto(out / "sts_natural_1_orientations.sto")
    knee = joints.joint_angles(_matrices(q["femur_r_imu"]), _matrices(q["tibia_r_imu"]), "knee", "right")
    ours = mot[[f"knee_{a}_imu" for a in joints.ANGLE_NAMES["knee"]]].to_numpy()
    ok = np.isfinite(knee).all(axis=1) & np.isfinite(ours).all(axis=1)
    assert np.abs(knee[ok] - ours[ok]).max() < 0.05
    still = slice(0, 100)                  # the first second: seated, still
    assert np.abs(np.median(mot["knee_internal_rotation_imu"].to_numpy()[still])) < np.abs(
        np.median(mot["knee_internal_rotation_markers"].to_numpy()[still]))   # the start's rotation is lost
    assert 1.0 < np.sqrt(np.nanmean((mot["knee_flexion_imu"] - mot["knee_flexion_markers"]) ** 2)) < 8.0


def _copy_session(tmp_path, edit) -> Path:
    body = (KNEE / "study_knee.toml").read_text()
    for name in {p.name for p in KNEE.glob("*.c3d")}:
        body = body.replace(f'"{name}"', json.dumps(str(KNEE / name)))
    path = tmp_path / "knee.toml"
    path.write_text(edit(body.replace('"truth/', f'"{KNEE}/truth/')))
    return path


def test_a_sensor_without_an_opensim_body_is_named(tmp_path):
    path = _copy_session(tmp_path, lambda b: b.replace('kind = "shank"', 'kind = "shank"\nopensim_body = ""'))
    with pytest.raises(StudyError, match=r"sensor 'shank' is on a 'shank' segment, which has no OpenSim body.*"
                                         r"opensim_body = \"femur_r\""):
        export_session(load_session(path), tmp_path / "out", chains={})
    assert not (tmp_path / "out").exists()


def test_two_sensors_on_one_body_are_named(tmp_path):
    path = _copy_session(tmp_path, lambda b: b.replace('kind = "shank"', 'kind = "shank"\nopensim_body = "femur_r"'))
    with pytest.raises(StudyError, match=r"sensors 'thigh' and 'shank' are both on the OpenSim body 'femur_r'"):
        export_session(load_session(path), tmp_path / "out", chains={})


def test_a_heading_base_not_in_the_study_is_named(session, tmp_path):
    with pytest.raises(StudyError, match=r"the heading base 'pelvis' is not a sensor of the study; it lists "
                                         r"thigh, shank"):
        export_session(session, tmp_path / "out", chains={}, base="pelvis")


def test_a_trial_one_sensor_has_no_data_for_is_named(session, chains, tmp_path):
    class Missing:
        def __init__(self, result):
            self._result = result

        def __getattr__(self, name):
            return getattr(self._result, name)

        @property
        def trial_names(self):
            return [n for n in self._result.trial_names if n != "sts_natural_2"]

    with pytest.raises(StudyError, match=r"trial 'sts_natural_2': sensor 'shank' has no data for it"):
        export_session(session, tmp_path / "out", chains={**chains, "shank": Missing(chains["shank"])})
    assert not (tmp_path / "out").exists()


def test_session_export_never_replaces_a_file_it_did_not_write(session, chains, exported, tmp_path):
    from imubio.files.run_folders import RunError

    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(RunError, match="imubio export did not write"):
        export_session(session, tmp_path, chains=chains)
    assert (tmp_path / "notes.txt").read_text() == "mine"
    with pytest.raises(RunError, match="inside the suite.s own notebooks/figures/data"):
        export_session(session, KNEE, chains=chains)


# ------------------------------------------------------------------ OpenSense itself (slow)
def _opensense(osim, folder: Path, trial: str):
    """IMUPlacer and IK from the folder's setup files alone, run in the folder as the GUI does."""
    cwd = os.getcwd()
    os.chdir(folder)      # OpenSense resolves the setups' file names against the working directory
    try:
        if not (folder / "model_calibrated.osim").exists():
            assert osim.IMUPlacer("imuPlacer_setup.xml").run(False)
        osim.IMUInverseKinematicsTool(f"{trial}_imuIK_setup.xml").run(False)
    finally:
        os.chdir(cwd)
    return read_opensim_table(folder / "ik" / f"ik_{trial}_orientations.mot")


def _rmse(a, b) -> float:
    e = np.asarray(a, float) - np.asarray(b, float)
    return float(np.sqrt(np.nanmean(e ** 2)))


@pytest.fixture(scope="module")
def osim():
    module = pytest.importorskip("opensim", reason="the optional opensim package is not installed "
                                                   "(pip install .[opensim]); OpenSense checks skipped")
    module.Logger.setLevelString("error")
    return module


@pytest.mark.slow
def test_opensense_knee_from_the_setup_files_matches_the_truth_and_imubio(osim, session, chains, tmp_path):
    out = tmp_path / "export"
    export_session(session, out, chains=chains)
    truth = session.study("thigh").truth()
    rows = []
    for rec in session.study("thigh").sit_to_stand:
        if not is_natural_trial(truth, rec.name):
            continue
        mot = _opensense(osim, out, rec.name)
        assert mot.attrs["in_degrees"]
        t = mot.index.to_numpy()
        true = pd.read_csv(KNEE / "truth" / "shank" / f"{rec.name}_knee.csv")
        ours = read_opensim_table(out / f"right_knee_{rec.name}_angles.mot")
        flexion = mot["knee_flexion_r"].to_numpy()
        rows.append((rec.name, _rmse(flexion, np.interp(t, true["time_s"], true["flexion_deg"])),
                     _rmse(flexion, np.interp(t, ours.index, ours["knee_flexion_imu"])), float(np.ptp(flexion))))
    print("\nOpenSense knee flexion (trial, RMSE against the truth °, against imubio's °, range °):")
    for row in rows:
        print(f"  {row[0]:15s} {row[1]:.3f} {row[2]:.3f} {row[3]:.1f}")
    assert len(rows) == 3
    for name, to_truth, to_ours, span in rows:
        assert span > 60.0, name           # a rise: a wrong frame or sign fails, it cannot hide
        assert to_truth < 1.0 and to_ours < 1.0, (name, to_truth, to_ours)


@pytest.mark.slow
def test_opensense_with_the_subject_facing_40_degrees_off_gives_the_same_hip_and_knee(osim, session, chains,
                                                                                      exported, tmp_path):
    out = tmp_path / "turned"
    export_session(session, out, chains={s: _FacingTurned(r, TURN_DEG, chains["thigh"].segment_cal.up_G)
                                                  for s, r in chains.items()})
    straight = _opensense(osim, exported, "sts_natural_1")
    turned = _opensense(osim, out, "sts_natural_1")
    true = pd.read_csv(KNEE / "truth" / "shank" / "sts_natural_1_knee.csv")
    t = turned.index.to_numpy()
    to_truth = _rmse(turned["knee_flexion_r"], np.interp(t, true["time_s"], true["flexion_deg"]))
    print(f"\nsubject facing {TURN_DEG:g}° off: OpenSense knee flexion {to_truth:.3f}° RMSE against the truth; "
          "hip and knee against the straight export: " + ", ".join(
              f"{c} {_rmse(turned[c], straight[c]):.4f}°" for c in ("hip_flexion_r", "hip_adduction_r",
                                                                   "hip_internal_rotation_r", "knee_flexion_r")))
    assert to_truth < 1.0
    # the pelvis (locked upright, facing OpenSim's x) sees the thigh as it did with the subject facing x
    for coordinate in ("hip_flexion_r", "hip_adduction_r", "hip_internal_rotation_r", "knee_flexion_r"):
        assert _rmse(turned[coordinate], straight[coordinate]) < 0.05, coordinate


class _MountedOff:
    """A chain whose R_B_S is ``deg`` off about the sensor's x: the IMU's segment orientation then
    disagrees with the markers' by about that much in every frame."""

    def __init__(self, result, deg: float):
        self._result, self._deg = result, deg

    def __getattr__(self, name):
        return getattr(self._result, name)

    def R_B_S_of(self, name):
        a = np.radians(self._deg)
        turn = np.array([[1.0, 0.0, 0.0], [0.0, np.cos(a), -np.sin(a)], [0.0, np.sin(a), np.cos(a)]])
        return self._result.R_B_S_of(name) @ turn


def test_the_export_records_how_far_imu_and_markers_agree_and_warns_before_ik(session, chains, exported, tmp_path):
    from imubio.exports.opensense_session import AGREEMENT_WARN_DEG

    doc = json.loads((exported / "opensim_export.json").read_text())
    for name, trial in doc["trials"].items():
        for column, entry in trial["imu_vs_markers_deg"].items():
            assert set(entry) == {"tilt_still_deg", "tilt_rms_deg", "angle_still_deg", "angle_rms_deg"}
            if name == "sts_fast_1" and column == "femur_r_imu":
                # the fast rise clips the thigh's gyro (±150 °/s): its filtered orientation drifts off, and
                # the export says so before OpenSense would follow it
                assert entry["angle_rms_deg"] > AGREEMENT_WARN_DEG > entry["angle_still_deg"], entry
            else:  # the twin's IMU and markers agree to a fraction of a degree
                assert max(entry.values()) < 1.0, (name, column, entry)
    off = {**chains, "shank": _MountedOff(chains["shank"], 20.0)}
    with pytest.warns(DegenerateGeometryWarning, match="tibia_r_imu: the IMU's segment orientation is 19"):
        export_session(session, tmp_path / "off", chains=off)
