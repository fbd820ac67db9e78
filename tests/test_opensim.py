"""The OpenSim export read by OpenSim itself: TRCFileAdapter, IMUPlacer, IMUInverseKinematicsTool.

Skipped, saying so, when the optional ``opensim`` package is not installed
(``pip install .[opensim]``). The model is built here: ground → pelvis (free joint, all but
its turn about the vertical locked) → femur on a hip pin about the pelvis' z axis. The
thigh's flexion from OpenSense must match the twin's true sagittal inclination of the thigh
within 1° RMSE on the natural rises, from the IMU file and from the markers' file.
"""

import json
from pathlib import Path

import numpy as np
import pytest

from imubio import rotations
from imubio.chains import pipeline
from imubio.chains.orientation import sagittal_inclination_deg, up_in_segment
from imubio.chains.validation import is_natural_trial
from imubio.exports.opensim_export import MANIFEST, export_opensim
from imubio.files.marker_files import read_trc
from imubio.files.opensim_files import opensim_from_lab, read_opensim_table, read_orientations_sto
from imubio.study import load_study
from imubio.study.recordings import load_markers

#: OpenSim's own reader and IK on the export: minutes, so `make test-slow`.
pytestmark = pytest.mark.slow

DATA = Path(__file__).resolve().parents[1] / "data"
#: Seconds of each trial around the rise that IK solves (from the truth's onset and standing).
MARGIN_S = 0.3


@pytest.fixture(scope="module")
def osim():
    module = pytest.importorskip("opensim", reason="the optional opensim package is not installed "
                                                   "(pip install .[opensim]); OpenSim checks skipped")
    module.Logger.setLevelString("error")
    return module


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    study = load_study(DATA / "study.toml")
    result = pipeline.run(study)
    out = tmp_path_factory.mktemp("opensim") / "export"
    export_opensim(study, out, result=result)
    return study, result, out


def _model(osim, folder: Path) -> Path:
    """ground → pelvis (free, only its turn about the vertical free) → femur_r (hip pin about z)."""
    model = osim.Model()
    model.setName("pelvis_femur")
    pelvis = osim.Body("pelvis", 10.0, osim.Vec3(0), osim.Inertia(0.1, 0.1, 0.1))
    femur = osim.Body("femur_r", 8.0, osim.Vec3(0, -0.17, 0), osim.Inertia(0.1, 0.03, 0.1))
    model.addBody(pelvis)
    model.addBody(femur)
    free = osim.FreeJoint("ground_pelvis", model.getGround(), osim.Vec3(0, 0.9, 0), osim.Vec3(0),
                          pelvis, osim.Vec3(0), osim.Vec3(0))
    hip = osim.PinJoint("hip_r", pelvis, osim.Vec3(0, -0.07, 0.08), osim.Vec3(0), femur, osim.Vec3(0),
                        osim.Vec3(0))
    model.addJoint(free)
    model.addJoint(hip)
    hip.upd_coordinates(0).setName("hip_flexion_r")
    for k in range(6):  # FreeJoint: rotations about x, y, z then translations; y is the vertical
        free.upd_coordinates(k).setDefaultLocked(k != 1)
    model.finalizeConnections()
    path = folder / "pelvis_femur.osim"
    model.printToXML(str(path))
    return path


def _truth_flexion(study, name: str):
    """Time [s] and the thigh's true sagittal inclination [°] (its flexion from the vertical)."""
    import pandas as pd

    truth = study.truth()
    up_G = np.asarray(truth["R_W_G"])[2]  # W's z (up) in G
    pose = pd.read_csv(study.ground_truth.parent / f"{name}_pose.csv")
    R_G_B = rotations.matrix_from_quat(pose[["q_G_B_w", "q_G_B_x", "q_G_B_y", "q_G_B_z"]].to_numpy())
    return pose["time_s"].to_numpy(), sagittal_inclination_deg(up_in_segment(R_G_B, up_G))


def test_trc_read_by_opensim_equals_markers(osim, exported):
    study, _, out = exported
    manifest = json.loads((out / MANIFEST).read_text())
    R_O_G = np.asarray(manifest["R_O_G"])
    np.testing.assert_allclose(R_O_G, opensim_from_lab(manifest["up_G"]), atol=1e-12)
    np.testing.assert_allclose(R_O_G @ manifest["up_G"], [0.0, 1.0, 0.0], atol=1e-9)  # lab up → y
    for rec in study.trials:
        table = osim.TimeSeriesTableVec3(str(out / f"{rec.name}.trc"))
        assert table.getTableMetaDataAsString("Units") == "mm"
        labels = list(table.getColumnLabels())
        flat_table = table.flatten()  # kept: the matrix is a view into it
        flat = flat_table.getMatrix().to_numpy().reshape(table.getNumRows(), len(labels), 3)
        trial = load_markers(rec)
        expected_mm = np.einsum("ij,nmj->nmi", R_O_G, trial.markers(labels)) * 1e3
        assert np.array_equal(np.isnan(flat), np.isnan(expected_mm))
        assert np.nanmax(np.abs(flat - expected_mm)) <= 0.01  # mm
        np.testing.assert_allclose(np.asarray(table.getIndependentColumn()), trial.point_time, atol=1e-9)
        # and our own reader agrees with OpenSim's
        np.testing.assert_allclose(read_trc(out / f"{rec.name}.trc").points * 1e3, flat, atol=1e-9)


def test_orientation_files_read_by_opensim(osim, exported):
    _, _, out = exported
    for path in sorted(out.glob("*_orientations.sto")):
        table = osim.TimeSeriesTableQuaternion(str(path))
        time, ours = read_orientations_sto(path)
        assert list(table.getColumnLabels()) == list(ours) == ["femur_r_imu"]
        assert table.getNumRows() == len(time)
        q = table.getRowAtIndex(len(time) // 2).getElt(0, 0)
        np.testing.assert_allclose([q.get(k) for k in range(4)], ours["femur_r_imu"][len(time) // 2], atol=1e-9)


def _ik(osim, folder: Path, placed: Path, orientations: Path, start: float, stop: float):
    ik = osim.IMUInverseKinematicsTool()
    ik.set_model_file(str(placed))
    ik.set_orientations_file(str(orientations))
    ik.set_sensor_to_opensim_rotations(osim.Vec3(0, 0, 0))
    ik.set_results_directory(str(folder))
    ik.set_time_range(0, start)
    ik.set_time_range(1, stop)
    ik.set_accuracy(1e-4)
    ik.run(False)
    stem = "ik_" + orientations.stem
    return read_opensim_table(folder / f"{stem}.mot"), read_opensim_table(folder / f"{stem}_orientationErrors.sto")


def test_opensense_thigh_flexion_matches_truth(osim, exported, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # OpenSim writes its log beside the working directory
    study, _, out = exported
    placer = osim.IMUPlacer()
    placer.set_model_file(str(_model(osim, tmp_path)))
    placer.set_orientation_file_for_calibration(str(out / "neutral_orientations.sto"))
    placer.set_sensor_to_opensim_rotations(osim.Vec3(0, 0, 0))
    placed = tmp_path / "placed.osim"
    placer.set_output_model_file(str(placed))
    assert placer.run(False)
    truth = study.truth()
    rows = {}
    for rec in study.trials:
        if not is_natural_trial(truth, rec.name):
            continue
        info = truth["trials"][rec.name]
        start, stop = info["movement_onset_s"] - MARGIN_S, info["standing_s"] + MARGIN_S
        t_true, flex_true = _truth_flexion(study, rec.name)
        for source in ("orientations", "markers_orientations"):
            mot, errors = _ik(osim, tmp_path / f"{rec.name}_{source}", placed,
                              out / f"{rec.name}_{source}.sto", start, stop)
            assert mot.attrs["in_degrees"]
            t = mot.index.to_numpy()
            e = mot["hip_flexion_r"].to_numpy() - np.interp(t, t_true, flex_true)
            rmse = float(np.sqrt(np.mean(e ** 2)))
            rows[(rec.name, source)] = (rmse, float(np.degrees(errors["femur_r_imu"]).mean()),
                                        float(np.ptp(np.interp(t, t_true, flex_true))))
    print("\nOpenSense hip flexion against the twin's thigh inclination (RMSE °, mean orientation "
          "error °, range of flexion °):")
    for key, value in rows.items():
        print(f"  {key[0]:15s} {key[1]:22s} {value[0]:.3f} {value[1]:.2f} {value[2]:.1f}")
    assert len(rows) >= 2 * 3
    # The goal: within 1° RMSE; the thigh's flexion range on a rise is ~90°, so a wrong frame or sign fails.
    for key, (rmse, _, span) in rows.items():
        assert span > 60.0, key
        assert rmse < 1.0, (key, rmse)


def test_export_refuses_a_folder_of_user_files(exported, tmp_path):
    from imubio.files.run_folders import RunError

    study, result, out = exported
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(RunError, match="imubio export did not write"):
        export_opensim(study, tmp_path, result=result)
    assert (tmp_path / "notes.txt").read_text() == "mine"
    with pytest.raises(RunError, match="inside the suite.s own notebooks/figures/data"):
        export_opensim(study, DATA, result=result)
    # an earlier export is replaced as a whole
    again = export_opensim(study, out, result=result)
    assert sorted(p.name for p in out.iterdir()) == sorted(p.name for p in again)
