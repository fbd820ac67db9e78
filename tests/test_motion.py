"""imubio.chains.motion: the chain for a study aligned from motion.

Analytic cases (a cluster spinning at a known rate, volts through the datasheet model),
and a study file written as docs/other_protocols.md says for a layout the suite has not seen
(a BROAD trial re-exported scalar-last, in mm and ms, semicolon-separated).
"""

import warnings
from pathlib import Path

import h5py
import numpy as np
import pandas as pd
import pytest
from scipy.spatial.transform import Rotation

from imubio.chains import motion
from imubio.errors import ImubioWarning, StudyError
from imubio.files.c3d import Trial, write_c3d
from imubio.sensor import ADXL203, ADXRS150
from imubio.study import load_study

ROOT = Path(__file__).resolve().parents[1]
BROAD = ROOT / "data" / "real" / "broad"


def _spin_study(tmp_path, kind="cluster", side="right", rate_dps=90.0, seed=0):
    """A 3-marker cluster turning at a constant rate about a tilted axis, and a gyro in volts."""
    rng = np.random.default_rng(seed)
    fs, n = 100.0, 1000
    t = np.arange(n) / fs
    axis = np.array([0.3, 0.2, 0.9]) / np.linalg.norm([0.3, 0.2, 0.9])
    ref = np.array([[0.0, 0, 0], [0.25, 0, 0], [0.18, 0.05, 0.0]])  # heel, toe, fm5 (right)
    if side == "left":
        ref = ref * [1, -1, 1]
    rot = Rotation.from_rotvec(np.radians(rate_dps) * t[:, None] * axis)
    pts = np.einsum("nij,mj->nmi", rot.as_matrix(), ref) + [0.5, 0.5, 0.1]
    labels = ["FCC", "TOE", "FM5"]
    write_c3d(tmp_path / "spin.c3d", Trial.from_points(pts + 1e-6 * rng.standard_normal(pts.shape), labels, fs))
    # gyro in volts (datasheet model), in S = B turned by a fixed R_S_B, 200 Hz
    R_B_S = Rotation.from_euler("xyz", [20, -30, 50], degrees=True)
    t_imu = np.arange(2000) / 200.0
    # ω_B is constant for a spin about a fixed axis: the lab axis in the body frame
    omega_B = np.radians(rate_dps) * axis  # rot maps body to lab; at t=0 they coincide, and the axis is fixed by both
    omega_S = np.tile(R_B_S.inv().apply(omega_B), (t_imu.size, 1))
    omega_S += np.radians(0.3) * np.sin(2 * np.pi * 0.7 * t_imu)[:, None] * [1, -1, 0.5]  # needs some variation
    gyr_V = ADXRS150.nominal_zero + ADXRS150.nominal_sensitivity * omega_S
    acc_V = ADXL203.nominal_zero + ADXL203.nominal_sensitivity * np.tile([0, 0, 9.81], (t_imu.size, 1))
    pd.DataFrame({"time_s": t_imu, **{f"a{k}": acc_V[:, i] for i, k in enumerate("xyz")},
                  **{f"g{k}": gyr_V[:, i] for i, k in enumerate("xyz")}}).to_csv(tmp_path / "imu.csv", index=False)
    seg = (f'kind = "foot"\nside = "{side}"\ncluster = ["FCC", "TOE", "FM5"]\n'
           'landmarks = { toe = "TOE", heel = "FCC", fifth_metatarsal = "FM5" }' if kind == "foot"
           else f'kind = "cluster"\nside = "{side}"\ncluster = ["FCC", "TOE", "FM5"]')
    (tmp_path / "study.toml").write_text(f"""
[segment]
{seg}
[imu]
source = "csv"
units = "V"
accel_channels = ["ax", "ay", "az"]
gyro_channels = ["gx", "gy", "gz"]
[trials]
files = [{{ c3d = "spin.c3d", csv = "imu.csv", name = "spin" }}]
[alignment]
method = "motion"
""", encoding="utf-8")
    return load_study(tmp_path / "study.toml"), omega_S, np.radians(rate_dps)


def test_imu_rates_datasheet_model_stands_in_without_characterisation(tmp_path):
    study, omega_S, _ = _spin_study(tmp_path)
    rates = motion.imu_rates(study, study.trials[0])
    np.testing.assert_allclose(rates.omega_S, omega_S, atol=1e-12)
    np.testing.assert_allclose(rates.f_S, np.tile([0, 0, 9.81], (len(rates.time), 1)), atol=1e-12)
    assert rates.fs == pytest.approx(200.0)
    assert "characterisation skipped" in rates.calibration and "datasheet" in rates.calibration


@pytest.mark.parametrize("side", ["right", "left"])
def test_segment_orientation_cluster_spin_has_the_spin_rate(tmp_path, side):
    # a constant-rate spin: |ω_B| equals the rate (marker noise 1 µm on a 5 cm lever: about
    # 2e-5 rad per frame, 3e-3 rad/s of ω noise at 100 Hz; 4σ is 1 % of the 1.57 rad/s rate)
    study, _, rate = _spin_study(tmp_path, side=side)
    seg = motion.segment_orientation(study, study.trials[0])
    w = np.linalg.norm(seg.omega_B, axis=1)
    assert abs(np.mean(w) - rate) < 1e-3 * rate
    assert np.abs(w - rate).max() < 0.01 * rate
    assert np.nanmax(seg.fit_rms) < 5e-6


def test_foot_kind_and_cluster_kind_agree_on_a_rigid_foot(tmp_path):
    # foot_frame is cluster_frame with the markers as heel, toe, FM5: on a rigid cluster the
    # landmark frame (every frame) and the cluster's rigid fit give the same ω
    cl, _, _ = _spin_study(tmp_path / "c" if (tmp_path / "c").mkdir() is None else None, kind="cluster")
    ft, _, _ = _spin_study(tmp_path / "f" if (tmp_path / "f").mkdir() is None else None, kind="foot")
    w_c = motion.segment_orientation(cl, cl.trials[0]).omega_B
    w_f = motion.segment_orientation(ft, ft.trials[0]).omega_B
    assert np.sqrt(np.mean((w_c - w_f) ** 2)) < np.radians(0.5)


def _reexport_broad(tmp_path, trial="24_disturbed_tapping_A"):
    """The BROAD pose table as another exporter writes it: scalar last, mm, ms, ';'."""
    pose = pd.read_csv(BROAD / f"{trial}_pose.csv")
    out = pd.DataFrame({"Frame": np.arange(len(pose)), "Time (ms)": pose["time_s"] * 1e3,
                        "Rot X": pose["qx"], "Rot Y": pose["qy"], "Rot Z": pose["qz"], "Rot W": pose["qw"],
                        "Pos X": pose["x_m"] * 1e3, "Pos Y": pose["y_m"] * 1e3, "Pos Z": pose["z_m"] * 1e3})
    lines = ["Rigid body export;;;;;;;;", "Frame;Time;Rotation;Rotation;Rotation;Rotation;Position;Position;Position",
             ";(ms);X;Y;Z;W;X;Y;Z"]
    (tmp_path / "body.csv").write_text("\n".join(lines[1:]) + "\n" + out.to_csv(sep=";", header=False, index=False,
                                                                               float_format="%.10g"))
    with h5py.File(BROAD / f"{trial}_imu.h5", "r") as src, h5py.File(tmp_path / "imu.h5", "w") as dst:
        dst.create_dataset("gyro", data=np.degrees(src["imu_gyr"][()]))  # °/s this time
        dst.create_dataset("acc", data=src["imu_acc"][()] / 9.80665)      # and g
        dst.attrs["fs"] = src.attrs["sampling_rate"]


def test_study_file_for_another_export_layout_runs_and_matches(tmp_path):
    # written from docs/other_protocols.md alone: pose table with two header rows, time in ms,
    # scalar-last quaternion, positions in mm; IMU in °/s and g under other dataset names
    _reexport_broad(tmp_path)
    (tmp_path / "study.toml").write_text("""
name = "BROAD 24 re-exported"
[segment]
kind = "rigid_body"
[optical]
source = "pose_table"
quat_columns = ["Rotation/X", "Rotation/Y", "Rotation/Z", "Rotation/W"]
scalar_last = true
position_columns = ["Position/X", "Position/Y", "Position/Z"]
position_unit = "mm"
[optical.layout]
header_rows = 2
time_column = "Time/(ms)"
time_unit = "ms"
delimiter = ";"
[imu]
source = "hdf5"
accel_channels = ["acc"]
gyro_channels = ["gyro"]
accel_units = "g"
gyro_units = "deg/s"
rate_attribute = "fs"
[trials]
files = [{ hdf5 = "imu.h5", pose = "body.csv", name = "tapping" }]
[filters]
max_delay_s = 0.05
""", encoding="utf-8")
    _assert_same_as_shipped_broad_24(tmp_path / "study.toml", "tapping")


def test_segment_orientation_refuses_a_rigid_body_without_pose_table(tmp_path):
    study = load_study(BROAD / "study_24.toml")
    from dataclasses import replace

    rec = replace(study.trials[0], pose=None)
    with pytest.raises(StudyError, match="no pose table"):
        motion.segment_orientation(study, rec)


def test_imu_window_refuses_unpaired_intervals():
    cmp = motion.MotionComparison("x", np.arange(10) / 10, 0.0, 5.0, {}, {})
    with pytest.raises(Exception, match="pair up"):
        cmp.imu_window([0.1, 0.5], [0.2])
    np.testing.assert_array_equal(cmp.imu_window([0.2], [0.4]), np.isin(np.arange(10), [2, 3, 4]))


def test_rigid_body_poses_kept_in_the_imu_hdf5_file(tmp_path):
    # BROAD's own layout: the optical quaternions and positions in the same HDF5 file as the
    # IMU (opt_quat (N, 4), opt_pos (N, 3)). Built from the shipped excerpt, it must give
    # what the excerpt's CSV pose table gives.
    src = BROAD / "24_disturbed_tapping_A_imu.h5"
    pose = pd.read_csv(BROAD / "24_disturbed_tapping_A_pose.csv")
    with h5py.File(src, "r") as a, h5py.File(tmp_path / "trial.hdf5", "w") as b:
        for key in ("imu_acc", "imu_gyr"):
            b.create_dataset(key, data=a[key][()])
        b.attrs["sampling_rate"] = a.attrs["sampling_rate"]
        b.create_dataset("opt_quat", data=pose[["qw", "qx", "qy", "qz"]].to_numpy())
        b.create_dataset("opt_pos", data=pose[["x_m", "y_m", "z_m"]].to_numpy())
    text = """
name = "BROAD 24, poses in the HDF5 file"
[segment]
kind = "rigid_body"
[optical]
source = "pose_table"
quat_columns = ["opt_quat"]
position_columns = ["opt_pos"]
[imu]
source = "hdf5"
units = "SI"
accel_channels = ["imu_acc"]
gyro_channels = ["imu_gyr"]
[trials]
files = [{ hdf5 = "trial.hdf5", pose = "trial.hdf5", name = "tapping" }]
"""
    (tmp_path / "study.toml").write_text(text, encoding="utf-8")
    _assert_same_as_shipped_broad_24(tmp_path / "study.toml", "tapping")
    # four column names against an HDF5 file: a message that says what HDF5 needs
    (tmp_path / "bad.toml").write_text(text.replace('quat_columns = ["opt_quat"]',
                                                    'quat_columns = ["w", "x", "y", "z"]')
                                       .replace('position_columns = ["opt_pos"]', 'position_columns = ["x", "y", "z"]'),
                                       encoding="utf-8")
    with pytest.raises(StudyError, match="is HDF5: optical.quat_columns and position_columns name one dataset each"):
        motion.run(load_study(tmp_path / "bad.toml"))


def _assert_same_as_shipped_broad_24(study_file, trial):
    """``study_file``'s trial gives what the shipped BROAD 24 study gives: lag, R_B_S, metrics."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ImubioWarning)
        new = motion.run(load_study(study_file))
        shipped = motion.run(load_study(BROAD / "study_24.toml"))
    a, b = new.alignments[trial], shipped.alignments["24_disturbed_tapping_A"]
    assert abs(a.lag_s - b.lag_s) < 1e-6
    assert np.degrees(Rotation.from_matrix(a.R_B_S @ b.R_B_S.T).magnitude()) < 1e-4
    pd.testing.assert_frame_equal(new.stage_table().droplevel("trial"), shipped.stage_table().droplevel("trial"),
                                  rtol=1e-6)
