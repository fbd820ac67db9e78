"""Two public recordings from other labs (data/real/): the library against numpy/scipy alone.

Each central number is computed twice: by an independent chain written here with numpy,
scipy, pandas, h5py and ezc3d only (no imubio), and through imubio
(``kinematics.angular_velocity``, ``markers.foot_frame``, ``alignment.align_from_motion``).
The two must agree: lags within 0.1 ms, rotations within 0.05°, RMSEs within 0.2 °/s.

* BROAD (Laidig et al. 2021, CC BY 4.0): ω_B from the optical quaternions against the
  gyro, after the lag (|ω| first, then three axes) and the small residual rotation.
* gaitmap example data (MaD-Lab, MIT): ω of the foot from its three markers (TOE, FCC,
  FM5) against the foot gyro, rotated by a fixed R, for each foot.
"""

from functools import cache
from pathlib import Path

import ezc3d
import h5py
import numpy as np
import pandas as pd
import pytest
from scipy.interpolate import CubicSpline
from scipy.spatial.transform import Rotation

REAL = Path(__file__).resolve().parents[1] / "data" / "real"
BROAD_TRIALS = ["07_undisturbed_fast_rotation_B", "24_disturbed_tapping_A"]
DEG = np.degrees(1.0)


# ----------------------------------------------------------------- independent chain
def _omega_body(rot: Rotation, fs: float) -> np.ndarray:
    """Body-frame ω by the central difference of the rotation increments (ends NaN)."""
    phi = (rot[:-1].inv() * rot[1:]).as_rotvec()
    w = np.full((len(rot), 3), np.nan)
    w[1:-1] = 0.5 * fs * (phi[:-1] + phi[1:])
    return w


def _xcorr_lag(x, y, fs, max_lag_s):
    """Lag of y behind x [s]: peak of the normalised cross-correlation, parabolic refinement."""
    x = np.atleast_2d(x.T).T
    y = np.atleast_2d(y.T).T
    m = int(np.ceil(max_lag_s * fs))
    core = slice(m, len(x) - m)
    r = []
    for k in range(-m, m + 1):
        a, b = x[core], y[m + k:len(y) - m + k]
        ok = np.isfinite(a).all(axis=1) & np.isfinite(b).all(axis=1)
        a, b = a[ok] - a[ok].mean(axis=0), b[ok] - b[ok].mean(axis=0)
        r.append(np.sum(a * b) / np.sqrt(np.sum(a * a) * np.sum(b * b)))
    r = np.array(r)
    i = int(np.argmax(r))
    p, q, s = r[i - 1], r[i], r[i + 1]
    return (i - m + 0.5 * (p - s) / (p - 2 * q + s)) / fs


def _kabsch_with_offset(a, b):
    """R, offset with b ≈ R (a − offset): align_vectors on centred pairs, |a||b| weights."""
    ma, mb = a.mean(axis=0), b.mean(axis=0)
    ac, bc = a - ma, b - mb
    na, nb = np.linalg.norm(ac, axis=1), np.linalg.norm(bc, axis=1)
    rot, _ = Rotation.align_vectors(bc / nb[:, None], ac / na[:, None], weights=na * nb)
    return rot.as_matrix(), ma - rot.as_matrix().T @ mb


def _independent(t_ref, w_ref, t_imu, w_imu, max_lag_s):
    fs = 1.0 / np.median(np.diff(t_ref))
    spline = CubicSpline(t_imu, w_imu)

    def imu_at(lag):
        t = t_ref + lag
        out = spline(t)
        out[(t < t_imu[0]) | (t > t_imu[-1])] = np.nan
        return out

    lag1 = _xcorr_lag(np.linalg.norm(w_ref, axis=1), np.linalg.norm(imu_at(0.0), axis=1), fs,
                      max_lag_s)

    def fit(lag):
        a = imu_at(lag)
        ok = np.isfinite(a).all(axis=1) & np.isfinite(w_ref).all(axis=1)
        R, off = _kabsch_with_offset(a[ok], w_ref[ok])
        return R, off, a[ok], w_ref[ok]

    R = fit(lag1)[0]
    lag2 = _xcorr_lag(w_ref, imu_at(0.0) @ R.T, fs, max_lag_s)
    R, off, a, b = fit(lag2)
    e = (a - off) @ R.T - b
    rms_axes = np.sqrt(np.mean(e ** 2, axis=0)) * DEG
    rms_norm = np.sqrt(np.mean((np.linalg.norm(a - off, axis=1) - np.linalg.norm(b, axis=1)) ** 2)) * DEG
    return dict(lag_magnitude_s=lag1, lag_s=lag2, R=R, rms_axes=rms_axes, rms_norm=rms_norm,
                rms_axes_unrotated=np.sqrt(np.mean((a - off - b) ** 2, axis=0)) * DEG)


@cache
def _broad_files(name):
    with h5py.File(REAL / "broad" / f"{name}_imu.h5", "r") as f:
        fs = float(f.attrs["sampling_rate"])
        gyr = f["imu_gyr"][()]
    pose = pd.read_csv(REAL / "broad" / f"{name}_pose.csv")
    return fs, gyr, pose


@cache
def broad_independent(name):
    fs, gyr, pose = _broad_files(name)
    q = pose[["qx", "qy", "qz", "qw"]].to_numpy()  # scipy is scalar-last
    w_B = _omega_body(Rotation.from_quat(q), fs)
    return _independent(pose["time_s"].to_numpy(), w_B, np.arange(len(gyr)) / fs, gyr, 0.05)


GAIT_IMU_RATE, GAIT_MOCAP_RATE = 204.8, 100.0


@cache
def _gait_imu(sensor):
    imu = pd.read_csv(REAL / "gaitmap" / "imu.csv", header=[0, 1], index_col=0)
    return np.radians(imu[sensor][["gyr_x", "gyr_y", "gyr_z"]].to_numpy())


@cache
def gait_independent_omega(side):
    c = ezc3d.c3d(str(REAL / "gaitmap" / "mocap.c3d"))  # a second C3D reader
    labels = c["parameters"]["POINT"]["LABELS"]["value"]
    pts = c["data"]["points"][:3].transpose(2, 1, 0) / 1000.0  # mm → m, (N, M, 3)
    toe, heel, fm5 = (pts[:, labels.index(f"{side[0].upper()}_{k}")] for k in ("TOE", "FCC", "FM5"))
    x = toe - heel
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    v = fm5 - heel
    u = v - np.sum(v * x, axis=1, keepdims=True) * x  # Gram–Schmidt
    z = (1 if side == "right" else -1) * u / np.linalg.norm(u, axis=1, keepdims=True)
    y = np.cross(z, x)
    return _omega_body(Rotation.from_matrix(np.stack([x, y, z], axis=2)), GAIT_MOCAP_RATE)


@cache
def gait_independent(side):
    w_B = gait_independent_omega(side)
    g = _gait_imu(f"{side}_sensor")
    return _independent(np.arange(len(w_B)) / GAIT_MOCAP_RATE, w_B,
                        np.arange(len(g)) / GAIT_IMU_RATE, g, 0.1)


# ---------------------------------------------------------------------- imubio chain
@cache
def broad_imubio(name):
    from imubio.alignment import align_from_motion
    from imubio.kinematics import angular_velocity

    fs, gyr, pose = _broad_files(name)
    w_B = angular_velocity(pose[["qw", "qx", "qy", "qz"]].to_numpy(), fs, frame="body")
    return align_from_motion(pose["time_s"].to_numpy(), w_B, np.arange(len(gyr)) / fs, gyr,
                             max_lag_s=0.05)


@cache
def gait_imubio(side):
    from imubio.alignment import align_from_motion
    from imubio.files.c3d import read_c3d
    from imubio.kinematics import angular_velocity
    from imubio.markers import foot_frame
    from imubio.rotations import quat_from_matrix

    trial = read_c3d(REAL / "gaitmap" / "mocap.c3d")
    s = side[0].upper()
    R_G_B, _ = foot_frame(trial.marker(f"{s}_TOE"), trial.marker(f"{s}_FCC"),
                          trial.marker(f"{s}_FM5"), side)
    w_B = angular_velocity(quat_from_matrix(R_G_B), trial.point_rate)
    g = _gait_imu(f"{side}_sensor")  # the lab's CSV layout, read with pandas
    return align_from_motion(trial.point_time, w_B, np.arange(len(g)) / GAIT_IMU_RATE, g,
                             max_lag_s=0.1)


def _angle_deg(Ra, Rb):
    return float(np.degrees(Rotation.from_matrix(Ra @ Rb.T).magnitude()))


CASES = [("broad", n) for n in BROAD_TRIALS] + [("gaitmap", s) for s in ("left", "right")]


def _both(kind, key):
    import warnings

    from imubio.errors import ImubioWarning

    with warnings.catch_warnings():  # the split-half warning is the point on real data
        warnings.simplefilter("ignore", ImubioWarning)
        if kind == "broad":
            return broad_independent(key), broad_imubio(key)
        return gait_independent(key), gait_imubio(key)


# ------------------------------------------------------------------------------ tests
@pytest.mark.parametrize("kind,key", CASES)
def test_real_recording_lag_agrees_with_independent_chain(kind, key):
    # the sub-sample peak is refined by a cubic spline in imubio and a parabola here: they
    # differ by a few hundredths of a sample (0.1 ms at 286 Hz, 0.3 ms at 100 Hz)
    ind, lib = _both(kind, key)
    tol = 0.03 / lib.fs
    assert abs(lib.lag_magnitude_s - ind["lag_magnitude_s"]) < tol
    assert abs(lib.lag_s - ind["lag_s"]) < tol


@pytest.mark.parametrize("kind,key", CASES)
def test_real_recording_rotation_agrees_with_independent_chain(kind, key):
    ind, lib = _both(kind, key)
    assert _angle_deg(lib.R_B_S, ind["R"]) < 0.05


@pytest.mark.parametrize("kind,key", CASES)
def test_real_recording_rmse_agrees_with_independent_chain(kind, key):
    ind, lib = _both(kind, key)
    np.testing.assert_allclose(lib.residual_rms * DEG, ind["rms_axes"], atol=0.2)
    assert abs(lib.residual_rms_norm * DEG - ind["rms_norm"]) < 0.2


def test_broad_optical_data_lag_the_gyro_by_about_4_ms():
    # the authors call the data "synchronized"; both trials show the same 4.2 ms
    lags = [broad_independent(n)["lag_s"] for n in BROAD_TRIALS]
    assert all(3.5e-3 < lag < 5.0e-3 for lag in lags), lags
    assert abs(lags[0] - lags[1]) < 0.3e-3


def test_gaitmap_direction_only_fit_is_far_from_the_weighted_one():
    # the finding, reproduced independently: eq. 1–5 on unweighted directions
    # (fit_rotation's default) turns the foot gyro by another 10–30°
    for side in ("left", "right"):
        ind, lib = _both("gaitmap", side)
        g = _gait_imu(f"{side}_sensor")
        b = gait_independent_omega(side)
        t_m = np.arange(len(b)) / GAIT_MOCAP_RATE
        a = CubicSpline(np.arange(len(g)) / GAIT_IMU_RATE, g)(t_m + ind["lag_s"])
        keep = np.isfinite(b).all(axis=1) & (t_m + ind["lag_s"] <= (len(g) - 1) / GAIT_IMU_RATE)
        unit = lambda v: v / np.linalg.norm(v, axis=1, keepdims=True)  # noqa: E731
        rot, _ = Rotation.align_vectors(unit(b[keep]), unit(a[keep]))
        assert 10.0 < _angle_deg(rot.as_matrix(), ind["R"]) < 40.0


# ------------------------------------------------------- the notebook's chain (05)
STUDY_FILES = {("broad", BROAD_TRIALS[0]): REAL / "broad" / "study_07.toml",
               ("broad", BROAD_TRIALS[1]): REAL / "broad" / "study_24.toml",
               ("gaitmap", "left"): REAL / "gaitmap" / "study_left_foot.toml",
               ("gaitmap", "right"): REAL / "gaitmap" / "study_right_foot.toml"}


@cache
def motion_result(kind, key):
    import warnings

    from imubio.chains import motion
    from imubio.errors import ImubioWarning
    from imubio.study import load_study

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ImubioWarning)
        return motion.run(load_study(STUDY_FILES[(kind, key)]))


@pytest.mark.parametrize("kind,key", CASES)
def test_real_recording_study_file_chain_agrees_with_independent_chain(kind, key):
    # notebook 05's central numbers: the study file through imubio.chains.motion, against numpy/scipy
    ind, _ = _both(kind, key)
    result = motion_result(kind, key)
    (al,) = result.alignments.values()
    (cmp,) = result.comparisons.values()
    m = cmp.metrics().loc["bias removed"]
    np.testing.assert_allclose([m["rmse_x [°/s]"], m["rmse_y [°/s]"], m["rmse_z [°/s]"]], ind["rms_axes"], atol=0.2)
    assert abs(m["rmse_|ω| [°/s]"] - ind["rms_norm"]) < 0.2
    assert abs(al.lag_s - ind["lag_s"]) < 0.03 / al.fs
    assert _angle_deg(al.R_B_S, ind["R"]) < 0.05


def test_gaitmap_swing_phases_agree_better_than_the_whole_walk():
    # the swing mask built by hand from the events (IMU samples → optical clock by the lag)
    events = pd.read_csv(REAL / "gaitmap" / "stride_events.csv")
    for side in ("left", "right"):
        result = motion_result("gaitmap", side)
        cmp = result.comparisons["walking"]
        ev = events[events["foot"] == side]
        t_imu = cmp.time + cmp.lag_s
        mask = np.zeros(t_imu.size, bool)
        for tc, ic in zip(ev["tc"] / GAIT_IMU_RATE, ev["ic"] / GAIT_IMU_RATE, strict=True):
            mask |= (t_imu >= tc) & (t_imu <= ic)
        np.testing.assert_array_equal(mask, cmp.imu_window(ev["tc"] / GAIT_IMU_RATE, ev["ic"] / GAIT_IMU_RATE))
        m_whole, m_swing = cmp.metrics(), cmp.metrics(mask)
        assert m_swing.loc["low-pass", "rmse_|ω| [°/s]"] < m_whole.loc["low-pass", "rmse_|ω| [°/s]"]


# ------------------------------------------------- notebook 05's claims, from its text
def test_broad_claims_of_notebook_05():
    # "the same lag twice", "a few tenths of a degree", an offset "under 1 °/s"; each stage
    # improves on the one before as the text orders them; the gyro's gain on trial 07 is
    # 0.3–0.4 % high and within 0.2 % on trial 24
    results = {key[:2]: motion_result("broad", key) for key in BROAD_TRIALS}
    table = pd.concat([r.alignment_table() for r in results.values()])
    assert table["lag [ms]"].between(3.5, 5.0).all() and np.ptp(table["lag [ms]"]) < 0.3, table
    assert (table["R_B_S angle [°]"] < 0.5).all() and (table["|bias| [°/s]"] < 1.0).all(), table
    for r in results.values():
        m = r.stage_table().droplevel("trial")
        rmse = m.filter(like="rmse")
        assert (rmse.loc["aligned"] < rmse.loc["as shipped"]).all(), m
        assert (rmse.loc["low-pass"] < 0.5 * rmse.loc["bias removed"]).all(), m
        assert (m.loc["low-pass"].filter(like="r_") > 0.999).all(), m
    gain = {k: next(iter(r.comparisons.values())).scale() for k, r in results.items()}
    assert 1.002 < gain["07"].min() and gain["07"].max() < 1.005, gain
    assert np.abs(gain["24"] - 1).max() < 0.002, gain


def test_gaitmap_claims_of_notebook_05():
    # the lag (about 2 ms) and R_B_S to about a degree; the residual rotation from gaitmap's
    # own foot frame 25–30°; ω_x the worst axis; the swing phases and the low-pass halving
    # the error; the shoe markers near 1 mm in swing; the heel–toe distance changing by ~3 cm
    from imubio.report import walking

    events = pd.read_csv(REAL / "gaitmap" / "stride_events.csv")
    R_F_gaitmap = np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]])  # gaitmap's x toe, y left, z up
    feet = {side: motion_result("gaitmap", side) for side in ("left", "right")}
    swings = walking.swing_masks(feet, events)
    tables = walking.alignment_table(feet, R_F_gaitmap)
    all_pairs, fits = walking.shoe_rigidity(feet, swings)
    for side, r in feet.items():
        table = tables.loc[(side, "walking")]
        cmp, swing, pairs = r.comparisons["walking"], swings[side], all_pairs.loc[side]
        # the swing mask by hand: gaitmap's events are IMU samples at the file's 204.8 Hz
        strides = events[events["foot"] == side]
        assert np.array_equal(swing, cmp.imu_window(strides["tc"] / GAIT_IMU_RATE, strides["ic"] / GAIT_IMU_RATE))
        turn = table["from a quarter turn [°]"]
        whole, sw = cmp.metrics(), cmp.metrics(swing)
        fit_mm = r.segments["walking"].fit_rms * 1e3
        assert fits[side] == {"walk": np.median(fit_mm), "swing": np.median(fit_mm[swing]),
                              "p95": np.percentile(fit_mm, 95)}
        assert table["lag [ms]"] < 5.0 and table["predicted error [°]"] < 1.5, table
        assert 20.0 < turn < 35.0, turn
        assert whole.loc["low-pass", "rmse_x [°/s]"] == whole.loc["low-pass"].filter(like="rmse_").iloc[:3].max()
        low, unfiltered = whole.loc["low-pass", "rmse_|ω| [°/s]"], whole.loc["bias removed", "rmse_|ω| [°/s]"]
        assert sw.loc["low-pass", "rmse_|ω| [°/s]"] < low < 0.6 * unfiltered, (sw, whole)
        assert sw.loc["low-pass", "r_|ω|"] > 0.95, sw
        assert np.median(fit_mm[swing]) < np.median(fit_mm) < 1.5, fit_mm
        heel_toe = pairs.query("a.str.endswith('FCC') and b.str.endswith('TOE')")["range_m"].item()
        assert heel_toe > 0.02, pairs
