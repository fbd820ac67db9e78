"""Tests of imubio.markers: rigid cluster fit, reference, thigh frame, gaps."""

import warnings

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from imubio.errors import DegenerateGeometryWarning, DegenerateInputError, ImubioError
from imubio.markers import cluster_reference, fill_gaps, fit_cluster, gap_fraction, segment_frame
from imubio.rotations import rotation_angle

REF = np.array([[0.06, 0.0, 0.0], [0.0, 0.05, 0.01], [-0.06, 0.0, 0.0], [0.0, -0.05, -0.01]])


def _frames(rng, n, ref=REF, sigma=0.0):
    R = Rotation.random(n, random_state=rng).as_matrix()
    p = rng.uniform(-1, 1, size=(n, 3))
    pts = np.einsum("nij,mj->nmi", R, ref) + p[:, None] + rng.normal(scale=sigma, size=(n,) + ref.shape)
    return R, p, pts


def test_fit_cluster_exact_vectorised():
    rng = np.random.default_rng(1)
    R, p, pts = _frames(rng, 500)
    fit = fit_cluster(pts, REF)
    assert np.allclose(fit.R_G_M, R, atol=1e-12)
    assert np.allclose(fit.p_G_M, p, atol=1e-12)
    assert np.all(fit.rms < 1e-12)
    assert np.all(fit.n_visible == 4)
    assert np.allclose(np.linalg.det(fit.R_G_M), 1.0)


def test_fit_cluster_matches_scipy_align_vectors_single_frames():
    rng = np.random.default_rng(2)
    R, p, pts = _frames(rng, 20, sigma=1e-3)
    fit = fit_cluster(pts, REF)
    for k in range(20):  # the reference solution, frame by frame
        a = pts[k] - pts[k].mean(axis=0)
        b = REF - REF.mean(axis=0)
        rot, _ = Rotation.align_vectors(a, b)
        assert np.allclose(fit.R_G_M[k], rot.as_matrix(), atol=1e-10)


def test_fit_cluster_noise_tolerance_and_rms():
    rng = np.random.default_rng(3)
    sigma, n, m = 1e-4, 4000, 4  # Optotrak-like 0.1 mm
    R, p, pts = _frames(rng, n, sigma=sigma)
    fit = fit_cluster(pts, REF)
    err = rotation_angle(np.swapaxes(R, 1, 2) @ fit.R_G_M)
    # small-angle error per axis ~ sigma / sqrt(sum of squared distances perpendicular to
    # that axis); the smallest such sum bounds it; 5 standard errors for the worst frame
    c = REF - REF.mean(axis=0)
    spread = np.sum(c**2) - np.max(np.linalg.eigvalsh(c.T @ c))
    assert err.max() < 5 * np.sqrt(3) * sigma / np.sqrt(spread)
    # E[sum of squared residuals] = sigma^2 (3m - 6) -> rms^2 mean = sigma^2 (3m - 6) / m
    assert abs(np.mean(fit.rms**2) / (sigma**2 * (3 * m - 6) / m) - 1) < 0.05


def test_fit_cluster_nan_markers_and_too_few():
    rng = np.random.default_rng(4)
    R, p, pts = _frames(rng, 3)
    pts[1, 0] = np.nan  # three left: still determined
    pts[2, :2] = np.nan  # two left: NaN
    fit = fit_cluster(pts, REF)
    assert np.array_equal(fit.n_visible, [4, 3, 2])
    assert np.allclose(fit.R_G_M[:2], R[:2], atol=1e-12)
    assert np.isnan(fit.R_G_M[2]).all() and np.isnan(fit.p_G_M[2]).all() and np.isnan(fit.rms[2])
    assert not fit.collinear.any()


def test_fit_cluster_planar_cluster_needs_reflection_correction():
    rng = np.random.default_rng(5)
    planar = np.array([[0.05, 0, 0], [0, 0.04, 0], [-0.05, 0.01, 0], [0.01, -0.06, 0]])
    R, p, pts = _frames(rng, 200, ref=planar)
    fit = fit_cluster(pts, planar)
    assert np.allclose(fit.R_G_M, R, atol=1e-10)
    # independent check that the plain U V^T (paper's eq. 4) would have been a reflection
    a = pts - pts.mean(axis=1, keepdims=True)
    b = planar - planar.mean(axis=0)
    U, _, Vt = np.linalg.svd(np.swapaxes(a, 1, 2) @ b)
    assert (np.linalg.det(U @ Vt) < 0).any()


def test_fit_cluster_mirrored_data_gives_proper_rotation():
    chiral = np.array([[0.06, 0, 0], [0, 0.05, 0], [-0.04, 0, 0.02], [0.01, -0.05, 0.03]])
    mirrored = chiral * [1.0, 1.0, -1.0]  # a mirror image no rotation can produce
    fit = fit_cluster(mirrored[None], chiral)
    assert np.isclose(np.linalg.det(fit.R_G_M[0]), 1.0)
    assert fit.rms[0] > 1e-3  # the mismatch shows in the residual, not as a reflection


def test_fit_cluster_collinear_visible_markers_nan_and_flagged():
    ref = np.array([[0.0, 0, 0], [0.05, 0, 0], [0.1, 0, 0], [0.0, 0.05, 0]])
    pts = np.tile(ref, (3, 1, 1)) + 0.5
    pts[1, 3] = np.nan  # the three left are on a line
    with pytest.warns(DegenerateGeometryWarning, match="collinear"):
        fit = fit_cluster(pts, ref)
    assert np.array_equal(fit.collinear, [False, True, False])
    assert np.isnan(fit.R_G_M[1]).all()
    assert np.isfinite(fit.R_G_M[[0, 2]]).all()


def test_fit_cluster_bad_shapes_raise():
    with pytest.raises(DegenerateInputError, match=r"\(N, M, 3\)"):
        fit_cluster(np.zeros((4, 3)), REF)
    with pytest.raises(DegenerateInputError, match="reference_M"):
        fit_cluster(np.zeros((2, 4, 3)), REF[:3])


def test_cluster_reference_recovers_shape_and_is_lab_independent():
    rng = np.random.default_rng(6)
    sigma = 1e-4
    R = Rotation.random(random_state=rng).as_matrix()
    pts = (REF @ R.T + [0.3, 0.2, 0.9])[None] + rng.normal(scale=sigma, size=(400, 4, 3))
    pts[rng.random((400, 4)) < 0.05] = np.nan
    est = cluster_reference(pts)
    d = lambda a: np.linalg.norm(a[:, None] - a[None], axis=2)  # noqa: E731
    # mean of ~380 samples: distance error std ~ sigma * sqrt(2/380); allow 6x
    assert np.abs(d(est) - d(REF)).max() < 6 * sigma * np.sqrt(2 / 380)
    assert np.allclose(est.mean(axis=0), 0.0, atol=1e-12)
    assert est[0, 0] >= 0 and est[0, 1] >= 0
    # the same cluster seen from another lab orientation gives the same reference
    R2 = Rotation.random(random_state=rng).as_matrix()
    est2 = cluster_reference(np.einsum("ij,nmj->nmi", R2, pts))
    assert np.allclose(est, est2, atol=1e-9, equal_nan=False)


def test_cluster_reference_invisible_marker_raises():
    pts = np.tile(REF, (10, 1, 1))
    pts[:, 2] = np.nan
    with pytest.raises(DegenerateInputError, match=r"\[2\]"):
        cluster_reference(pts)


def test_segment_frame_definition_right_and_left():
    rng = np.random.default_rng(7)
    gt = rng.normal(size=(50, 3))
    lfe = gt + [0.05, 0.01, -0.4] + 0.01 * rng.normal(size=(50, 3))
    mfe = gt + [-0.05, 0.0, -0.41] + 0.01 * rng.normal(size=(50, 3))
    R, origin = segment_frame(gt, lfe, mfe)
    k = (lfe + mfe) / 2
    y = (gt - k) / np.linalg.norm(gt - k, axis=1, keepdims=True)
    assert np.allclose(R[:, :, 1], y)
    assert np.allclose(np.sum(R[:, :, 2] * (lfe - mfe), axis=1), np.linalg.norm(
        (lfe - mfe) - np.sum((lfe - mfe) * y, axis=1, keepdims=True) * y, axis=1))
    assert np.allclose(R[:, :, 0], np.cross(R[:, :, 1], R[:, :, 2]))
    assert np.allclose(np.swapaxes(R, 1, 2) @ R, np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(R), 1.0)
    assert np.allclose(origin, gt + 0.4095 * (k - gt))
    R_left, _ = segment_frame(gt, lfe, mfe, side="left")
    assert np.allclose(R_left[:, :, 2], -R[:, :, 2])
    assert np.allclose(R_left[:, :, 1], R[:, :, 1])
    assert np.allclose(np.linalg.det(R_left), 1.0)


def test_segment_frame_nan_and_degenerate():
    gt = np.array([[0, 0, 0.9], [np.nan, 0, 0.9], [0, 0, 0.9]])
    lfe = np.array([[0.05, 0, 0.5], [0.05, 0, 0.5], [0.0, 0, 0.5]])
    mfe = np.array([[-0.05, 0, 0.5], [-0.05, 0, 0.5], [0.0, 0, 0.5]])  # frame 2: LFE = MFE
    with pytest.warns(DegenerateGeometryWarning, match="1 frame"):
        R, origin = segment_frame(gt, lfe, mfe)
    assert np.isfinite(R[0]).all()
    assert np.isnan(R[1]).all() and np.isnan(R[2]).all() and np.isnan(origin[2]).all()
    with pytest.raises(ImubioError, match="side"):
        segment_frame(gt[0], lfe[0], mfe[0], side="up")


def test_segment_frame_nan_only_no_warning():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        R, _ = segment_frame([np.nan] * 3, [0.05, 0, 0.5], [-0.05, 0, 0.5])
    assert np.isnan(R).all()


def test_fill_gaps_cubic_exact_and_long_gaps_stay():
    fs = 100.0
    t = np.arange(200) / fs
    truth = np.stack([t**3 - t, 2 * t**2, 0 * t + 1.0], axis=1)[:, None, :].repeat(2, axis=1)
    x = truth.copy()
    x[10:15, 0] = np.nan  # 50 ms: filled
    x[50:80, 1] = np.nan  # 300 ms: too long
    x[:3, 1] = np.nan  # leading: stays
    x[-2:, 0, 2] = np.nan  # trailing: stays
    out = fill_gaps(x, fs, max_gap_s=0.1)
    assert np.allclose(out[10:15, 0], truth[10:15, 0], atol=1e-10)  # cubic spline reproduces cubics
    assert np.isnan(out[50:80, 1]).all() and np.isnan(out[:3, 1]).all()
    assert np.isnan(out[-2:, 0, 2]).all()
    expected_nan = np.isnan(x)
    expected_nan[10:15, 0] = False
    assert np.array_equal(np.isnan(out), expected_nan)
    assert np.array_equal(out[~np.isnan(x)], x[~np.isnan(x)])  # valid samples untouched


def test_fill_gaps_boundary_length():
    fs = 100.0
    x = np.sin(np.arange(100) / 10.0)
    x[20:25] = np.nan  # exactly 5 samples = 0.05 s
    assert np.isfinite(fill_gaps(x, fs, max_gap_s=0.05)).all()
    assert np.isnan(fill_gaps(x, fs, max_gap_s=0.049)).sum() == 5


def test_gap_fraction_per_marker():
    x = np.zeros((10, 3, 3))
    x[:2, 0, 0] = np.nan
    x[5, 2] = np.nan
    assert np.allclose(gap_fraction(x), [0.2, 0.0, 0.1])
    with pytest.raises(DegenerateInputError):
        gap_fraction(np.zeros((10, 2)))


# ---------------------------------------------------------------- rigidity and segment frames
from scipy.spatial.transform import Rotation as _Rotation  # noqa: E402

from imubio.markers import cluster_frame, foot_frame, pair_distance_ranges, pelvis_frame, rigid_fit_rms, shank_frame  # noqa: E402

# anatomical layouts in a frame with x anterior, y superior, z to the subject's right
_FOOT_RIGHT = {"heel": [0.0, 0.03, 0.0], "toe": [0.26, 0.03, 0.0], "fm5": [0.19, 0.03, 0.045]}
_SHANK_RIGHT = {"lm": [0.0, 0.0, 0.035], "mm": [0.01, 0.01, -0.03],
                "lc": [0.0, 0.40, 0.045], "mc": [0.0, 0.40, -0.04]}


def _mirror(p):
    return np.asarray(p, float) * [1.0, 1.0, -1.0]  # through the sagittal plane (z → −z)


def test_foot_frame_gives_the_known_rotation():
    R = _Rotation.from_euler("zyx", [40, -20, 110], degrees=True).as_matrix()
    shift = np.array([0.3, -1.2, 0.05])
    lab = {k: R @ np.asarray(v) + shift for k, v in _FOOT_RIGHT.items()}
    R_G_B, origin = foot_frame(lab["toe"], lab["heel"], lab["fm5"], "right")
    # the layout's own foot frame: x along heel→toe = anatomical x; z ⊥ x towards FM5
    R0, _ = foot_frame(_FOOT_RIGHT["toe"], _FOOT_RIGHT["heel"], _FOOT_RIGHT["fm5"], "right")
    np.testing.assert_allclose(R0, np.eye(3), atol=1e-12)  # heel, toe, FM5 level (y = 0.03)
    np.testing.assert_allclose(R_G_B, R, atol=1e-12)
    np.testing.assert_allclose(origin, lab["heel"], atol=1e-15)


def test_foot_frame_left_mirror_is_right_handed_with_the_same_meaning():
    R = _Rotation.from_rotvec([0.2, 1.0, -0.3]).as_matrix()
    left = {k: R @ _mirror(v) for k, v in _FOOT_RIGHT.items()}
    right = {k: R @ np.asarray(v) for k, v in _FOOT_RIGHT.items()}
    R_l, _ = foot_frame(left["toe"], left["heel"], left["fm5"], "left")
    R_r, _ = foot_frame(right["toe"], right["heel"], right["fm5"], "right")
    assert np.linalg.det(R_l) == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(R_l, R, atol=1e-12)  # x anterior, y up, z right on both
    np.testing.assert_allclose(R_r, R, atol=1e-12)
    # the wrong side flag gives a frame whose z points medially (x kept, z flipped)
    R_wrong, _ = foot_frame(left["toe"], left["heel"], left["fm5"], "right")
    np.testing.assert_allclose(R_wrong[:, 2], -R[:, 2], atol=1e-12)


def test_cluster_frame_mirrored_clusters_agree():
    rng = np.random.default_rng(4)
    right = rng.normal(scale=0.05, size=(4, 3))
    R_r, _ = cluster_frame(right, "right")
    R_l, _ = cluster_frame(_mirror(right), "left")
    assert np.linalg.det(R_l) == pytest.approx(1.0)
    # same anatomical meaning: x and y of the left frame are the mirrors of the right's
    # (in the mirrored coordinates), z the same axis (the mirror flips z, the side flag back)
    np.testing.assert_allclose(R_l[:, 0], _mirror(R_r[:, 0]), atol=1e-12)
    np.testing.assert_allclose(R_l[:, 1], _mirror(R_r[:, 1]), atol=1e-12)
    np.testing.assert_allclose(R_l[:, 2], -_mirror(R_r[:, 2]), atol=1e-12)


def test_shank_frame_gives_the_known_rotation_on_both_sides():
    R0, im0 = shank_frame(_SHANK_RIGHT["lm"], _SHANK_RIGHT["mm"], _SHANK_RIGHT["lc"],
                          _SHANK_RIGHT["mc"], "right")
    R = _Rotation.from_euler("xyz", [10, 75, -30], degrees=True).as_matrix()
    lab = {k: R @ np.asarray(v) for k, v in _SHANK_RIGHT.items()}
    R_r, im = shank_frame(lab["lm"], lab["mm"], lab["lc"], lab["mc"], "right")
    np.testing.assert_allclose(R_r, R @ R0, atol=1e-12)
    np.testing.assert_allclose(im, R @ im0, atol=1e-15)
    # z along the malleoli (to the right), y near the long axis, x anterior
    z = np.subtract(_SHANK_RIGHT["lm"], _SHANK_RIGHT["mm"])
    np.testing.assert_allclose(R0[:, 2], z / np.linalg.norm(z), atol=1e-12)
    assert R0[1, 1] > 0.98 and R0[0, 0] > 0.98
    left = {k: _mirror(v) for k, v in _SHANK_RIGHT.items()}
    R_l, _ = shank_frame(left["lm"], left["mm"], left["lc"], left["mc"], "left")
    assert np.linalg.det(R_l) == pytest.approx(1.0)
    np.testing.assert_allclose(R_l[:, 2], R0[:, 2] * [-1, -1, 1], atol=1e-12)  # mirror of z, then to the right
    np.testing.assert_allclose(R_l[:, 0], _mirror(R0[:, 0]), atol=1e-12)


# malleoli 12 mm apart in height over 72 mm across, the long axis vertical: the ISB shank's z
# follows the malleolar line, a long-axis shank's y the ankle-to-knee line
_TILTED_SHANK = {"lm": [0.0, 0.006, 0.036], "mm": [0.0, -0.006, -0.036],
                 "lc": [0.0, 0.40, 0.045], "mc": [0.0, 0.40, -0.045]}


@pytest.mark.parametrize("side", ["right", "left"])
def test_shank_conventions_differ_by_the_malleoli_tilt_and_keep_their_axis(side):
    R = _Rotation.from_euler("xyz", [10, 75, -30], degrees=True).as_matrix()
    lay = {k: (_mirror(v) if side == "left" else np.asarray(v, float)) for k, v in _TILTED_SHANK.items()}
    lab = {k: R @ v + [0.2, -0.1, 0.3] for k, v in lay.items()}
    args = (lab["lm"], lab["mm"], lab["lc"], lab["mc"], side)
    R_ml, im_ml = shank_frame(*args)
    R_long, im_long = shank_frame(*args, exact_axis="long")
    np.testing.assert_allclose(im_long, im_ml, atol=1e-15)             # the origin is the same
    for frame in (R_ml, R_long):
        np.testing.assert_allclose(frame.T @ frame, np.eye(3), atol=1e-12)
        assert np.linalg.det(frame) == pytest.approx(1.0)
    # each keeps its axis exactly: z along the malleoli, or y from IM to IC
    sign = 1.0 if side == "right" else -1.0
    ml = sign * (lab["lm"] - lab["mm"])
    long = 0.5 * (lab["lc"] + lab["mc"]) - 0.5 * (lab["lm"] + lab["mm"])
    np.testing.assert_allclose(R_ml[:, 2], ml / np.linalg.norm(ml), atol=1e-12)
    np.testing.assert_allclose(R_long[:, 1], long / np.linalg.norm(long), atol=1e-12)
    # x (normal to the torsional plane) is shared; between them a turn about it of the tilt
    R_ml_long = R_ml.T @ R_long
    np.testing.assert_allclose(R_ml_long[:, 0], [1.0, 0.0, 0.0], atol=1e-12)
    tilt = np.degrees(np.arctan2(R_ml_long[2, 1], R_ml_long[1, 1]))
    assert abs(tilt) == pytest.approx(np.degrees(np.arctan(12 / 72)), abs=1e-9)   # 9.46°


def test_thigh_conventions_keep_their_axis():
    gt, lfe, mfe = np.array([0.0, 0.0, 0.9]), np.array([0.05, 0.01, 0.5]), np.array([-0.05, -0.01, 0.5])
    R_long, com = segment_frame(gt, lfe, mfe)
    R_ml, com_ml = segment_frame(gt, lfe, mfe, exact_axis="mediolateral")
    np.testing.assert_allclose(com_ml, com, atol=1e-15)
    knee = 0.5 * (lfe + mfe)
    np.testing.assert_allclose(R_long[:, 1], (gt - knee) / np.linalg.norm(gt - knee), atol=1e-12)
    np.testing.assert_allclose(R_ml[:, 2], (lfe - mfe) / np.linalg.norm(lfe - mfe), atol=1e-12)
    np.testing.assert_allclose(R_ml.T @ R_ml, np.eye(3), atol=1e-12)
    with pytest.raises(ImubioError, match="exact_axis = 'lateral'; expected one of 'long', 'mediolateral'"):
        segment_frame(gt, lfe, mfe, exact_axis="lateral")


def test_pelvis_frame_gives_the_known_rotation():
    asis_r, asis_l = np.array([0.0, 0.0, 0.12]), np.array([0.0, 0.0, -0.12])
    psis_r, psis_l = np.array([-0.15, 0.0, 0.045]), np.array([-0.15, 0.0, -0.045])
    R0, o0 = pelvis_frame(asis_r, asis_l, psis_r, psis_l)
    np.testing.assert_allclose(R0, np.eye(3), atol=1e-12)
    R = _Rotation.from_rotvec([-0.4, 0.3, 2.0]).as_matrix()
    R_p, o = pelvis_frame(*(R @ p + 1.0 for p in (asis_r, asis_l, psis_r, psis_l)))
    np.testing.assert_allclose(R_p, R, atol=1e-12)
    np.testing.assert_allclose(o, np.ones(3), atol=1e-15)


def test_pair_distance_ranges_separates_rigid_and_bending_pairs():
    rng = np.random.default_rng(5)
    ref = np.array([[0.0, 0, 0], [0.25, 0, 0], [0.18, 0, 0.05]])
    Rs = _Rotation.random(50, random_state=rng).as_matrix()
    pts = np.einsum("nij,mj->nmi", Rs, ref)
    pts[25:, 1] += 0.01 * (pts[25:, 1] - pts[25:, 0]) / 0.25  # marker 1 slides 1 cm outwards
    pts[10, 2] = np.nan
    table = pair_distance_ranges(pts, ["heel", "toe", "fm5"])
    by = table.set_index(["a", "b"])
    assert by.loc[("heel", "toe"), "range_m"] == pytest.approx(0.01, abs=1e-12)
    assert by.loc[("heel", "fm5"), "range_m"] < 1e-12
    assert by.loc[("heel", "fm5"), "n_frames"] == 49


def test_rigid_fit_rms_is_zero_for_a_rigid_cluster_and_flags_a_deformed_frame():
    rng = np.random.default_rng(6)
    ref = np.array([[0.05, 0, 0], [0, 0.06, 0], [-0.05, 0, 0], [0, -0.04, 0.02]])
    Rs = _Rotation.random(20, random_state=rng).as_matrix()
    pts = np.einsum("nij,mj->nmi", Rs, ref) + rng.normal(size=(20, 1, 3))
    pts[7, 3] += Rs[7] @ [0, 0, 0.004]  # one marker 4 mm off the rigid shape
    rms = rigid_fit_rms(pts, ref)
    assert np.all(np.delete(rms, 7) < 1e-12)
    # 4 mm along z of a marker whose reference shape is planar-ish: the best fit
    # takes part of it up; the rms lies between 4/4 (all in one marker, rest exact)
    # and 4/sqrt(4) mm
    assert 0.5e-3 < rms[7] < 2.0e-3
