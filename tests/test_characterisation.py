"""Tests of imubio.characterisation: offsets, sensitivities, gyro bias and axes."""

import warnings

import numpy as np
import pandas as pd
import pytest
from scipy.spatial.transform import Rotation

from imubio.chains.validation import GOALS
from imubio.characterisation import GyroBias, accel_six_position, characterise, gyro_bias, gyro_from_turns
from imubio.errors import DegenerateGeometryWarning, DegenerateInputError
from tests._static_set import DEG, G_LOCAL, G_STD, _accel_frame, _min_jerk, _simulate_static_set, _unit_rows


# --------------------------------------------------------------------------------------
# accelerometer
# --------------------------------------------------------------------------------------
def _six_pose_means(K_H, zero, g=G_LOCAL, tilts=None):
    f = g * np.vstack([np.eye(3), -np.eye(3)])
    if tilts is not None:  # small rotations of the gravity direction, one per pose
        f = np.array([Rotation.from_rotvec(t).apply(fi) for t, fi in zip(tilts, f, strict=True)])
    return zero + f @ K_H.T


def test_accel_six_position_noise_free_full_matrix():
    rng = np.random.default_rng(300)
    K_H = np.diag([0.1, 0.104, 0.097]) + (1 - np.eye(3)) * rng.uniform(-0.0015, 0.0015, (3, 3))
    zero = np.array([2.49, 2.52, 2.47])
    v = _six_pose_means(K_H, zero)
    for method in ("six_position", "tilt_robust"):
        cal = accel_six_position(v, method=method)
        np.testing.assert_allclose(cal.zero_V, zero, atol=1e-12)
        # K in S times R_S_H gives back the housing-frame matrix; K lower-triangular
        np.testing.assert_allclose(cal.K @ cal.R_S_H, K_H, atol=1e-12)
        assert np.allclose(np.triu(cal.K, 1), 0) and np.all(np.diag(cal.K) > 0)
        np.testing.assert_allclose(cal.R_S_H, _accel_frame(K_H), atol=1e-12)
        np.testing.assert_allclose(cal.sensitivity, np.linalg.norm(K_H, axis=1), rtol=1e-12)
        # apply(): the +x pose reads +g along the accelerometer x axis (S x)
        f = cal.apply(v[0])
        np.testing.assert_allclose(f, _accel_frame(K_H) @ [G_LOCAL, 0, 0], atol=1e-12)


def test_accel_six_position_paper_method_diagonal():
    K_H = np.diag([0.1, 0.104, 0.097])
    zero = np.array([2.49, 2.52, 2.47])
    v = _six_pose_means(K_H, zero)
    cal = accel_six_position(v[:3], method="paper")  # up poses suffice in the paper's method
    np.testing.assert_allclose(cal.zero_V, zero, atol=1e-12)
    np.testing.assert_allclose(cal.K, K_H, atol=1e-12)
    assert cal.method == "paper"


def test_accel_six_position_tilt_robust_offset():
    # 0.2° tilt per pose, 1.5 % cross-axis: the plain least squares offset takes up the
    # tilt of the horizontal poses (≈ g·ε·2/6 ≈ 0.7 mg here); the tilt-robust one only
    # cross-axis × tilt (≤ 0.02·g·ε ≈ 0.07 mg) plus the second order g·ε²/2.
    rng = np.random.default_rng(301)
    K_H = np.diag([0.1, 0.104, 0.097]) @ (np.eye(3) + (1 - np.eye(3)) * 0.015)
    zero = np.array([2.49, 2.52, 2.47])
    eps = 0.2 * DEG
    phis = rng.uniform(0, 2 * np.pi, 6)
    tilts = eps * np.column_stack([np.cos(phis), np.sin(phis), np.zeros(6)])
    tilts = np.array([Rotation.align_vectors([[0, 0, 1]], [f])[0].inv().apply(t)
                      for t, f in zip(tilts, np.vstack([np.eye(3), -np.eye(3)]), strict=True)])
    v = _six_pose_means(K_H, zero, tilts=tilts)
    sens = np.linalg.norm(K_H, axis=1)
    err = {m: np.abs(accel_six_position(v, method=m).zero_V - zero) / sens / G_LOCAL
           for m in ("six_position", "tilt_robust")}
    bound = 0.03 * eps + eps**2  # in g
    assert np.all(err["tilt_robust"] < bound)
    assert err["six_position"].max() > 3 * bound  # the plain method really is affected


def test_accel_six_position_missing_down_names_axis():
    v = _six_pose_means(np.eye(3) * 0.1, np.full(3, 2.5))
    with pytest.raises(DegenerateInputError, match="no 'down' pose for z"):
        accel_six_position(v[:5])
    with pytest.raises(DegenerateInputError, match="not one axis up or down"):
        accel_six_position(np.vstack([v, 2.5 + 0.07 * np.array([[1, 1, 0]])]))
    with pytest.raises(DegenerateInputError, match="unknown method"):
        accel_six_position(v, method="magic")


# --------------------------------------------------------------------------------------
# gyro
# --------------------------------------------------------------------------------------
def test_gyro_bias_separates_g_sensitivity():
    rng = np.random.default_rng(400)
    f = G_LOCAL * np.vstack([np.eye(3), -np.eye(3), np.eye(3)])  # unbalanced: extra up rests
    G = 2e-4 * rng.uniform(-1, 1, (3, 3))
    b = np.array([2.4, 2.55, 2.6])
    gb = gyro_bias(b + f @ G.T, f)
    np.testing.assert_allclose(gb.bias_V, b, atol=1e-12)
    np.testing.assert_allclose(gb.G, G, atol=1e-12)
    np.testing.assert_allclose(gb.at(f[:2]), b + f[:2] @ G.T, atol=1e-12)
    gb0 = gyro_bias(b + f @ G.T, f, fit_g_sensitivity=False)
    np.testing.assert_allclose(gb0.G, 0)


def test_gyro_bias_degenerate_raises():
    f = G_LOCAL * np.tile([0.0, 0.0, 1.0], (5, 1))
    with pytest.raises(DegenerateInputError, match="fit_g_sensitivity=False"):
        gyro_bias(np.full((5, 3), 2.5), f)


def test_gyro_from_turns_misaligned_both_senses():
    # noise-free analytic turns: ∫ ω dt = ±2π u exactly (Riemann sum of min-jerk ≈ exact)
    rng = np.random.default_rng(401)
    fs, T = 500.0, 6.0
    n = int(T * fs)
    _, sd = _min_jerk(n, T)
    K = np.diag([0.70, 0.75, 0.66]) @ np.array(
        [Rotation.from_rotvec(rng.uniform(-1, 1, 3) * DEG).apply(e) for e in np.eye(3)])
    G = 1e-4 * rng.uniform(-1, 1, (3, 3))
    b = np.array([2.45, 2.5, 2.55])
    ups = _unit_rows(np.eye(3) + 0.01 * rng.normal(size=(3, 3)))
    senses = np.array([1.0, -1.0, 1.0])
    parts = [b + np.outer(s * 2 * np.pi * sd, K @ u) + G_LOCAL * u @ G.T
             for u, s in zip(ups, senses, strict=True)]
    v = np.vstack(parts)
    turns = [slice(i * n, (i + 1) * n) for i in range(3)]
    cal = gyro_from_turns(v, fs, turns, ups, GyroBias(b, G, np.zeros((0, 3))))
    np.testing.assert_allclose(cal.K, K, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(cal.turn_axes_S, senses[:, None] * ups, atol=1e-12)
    assert cal.misalignment_deg() == pytest.approx(
        np.degrees(np.arccos(np.diag(_unit_rows(K)))), abs=1e-4)
    # apply(): a rate about S z reads back
    w = np.array([[0.1, -0.2, 0.3]])
    np.testing.assert_allclose(cal.apply(b + w @ K.T + [[0, 0, G_LOCAL]] @ G.T,
                                         f_S=[[0, 0, G_LOCAL]]), w, atol=1e-6)


def test_gyro_from_turns_too_few_raises():
    bias = GyroBias(np.full(3, 2.5), np.zeros((3, 3)), np.zeros((0, 3)))
    v = np.full((3000, 3), 2.5)
    with pytest.raises(DegenerateInputError, match="three turns"):
        gyro_from_turns(v, 500.0, [slice(0, 1000)] * 2, np.eye(3)[:2], bias)
    with pytest.raises(DegenerateInputError, match="do not span"):
        v2 = v.copy()
        v2[:, 2] += 0.1
        gyro_from_turns(v2, 500.0, [slice(0, 1000)] * 3, np.tile([0, 0, 1.0], (3, 1)), bias)


# --------------------------------------------------------------------------------------
# the whole characterisation on the private twin: docs/goals.md's goals
# --------------------------------------------------------------------------------------
def _errors(cal, truth):
    acc, gyr = cal.accel, cal.gyro
    s_a = np.linalg.norm(truth["K_a"], axis=1)
    s_g = np.linalg.norm(truth["K_g"], axis=1)
    e = {
        "accel_offset_mg": np.abs(acc.zero_V - truth["z_a"]) / s_a / G_STD * 1e3,
        "accel_sensitivity_pct": np.abs(acc.sensitivity / s_a - 1) * 100,
        "gyro_bias_dps": np.abs(gyr.bias_V - truth["z_g"]) / s_g / DEG,
        "gyro_sensitivity_pct": np.abs(gyr.sensitivity / s_g - 1) * 100,
    }
    # misalignment of gyro axis k relative to accelerometer axis k, as a small-rotation
    # vector m_k = a_k × g_k in the accelerometer-defined frame (truth: frame S* built from
    # the true accelerometer matrix, independently of the library)
    R_S_H = _accel_frame(truth["K_a"])
    a_true = _unit_rows(truth["K_a"]) @ R_S_H.T
    g_true = _unit_rows(truth["K_g"]) @ R_S_H.T
    m_true = np.cross(a_true, g_true)
    m_est = np.cross(acc.axes_S, gyr.axes_S)
    e["gyro_misalignment_deg"] = np.degrees(np.linalg.norm(m_est - m_true, axis=1))
    e["gyro_axis_in_S_deg"] = np.degrees(np.linalg.norm(np.cross(gyr.axes_S, g_true), axis=1))
    return e


# docs/goals.md's goals. Expected errors from the simulated noise (for orientation):
# accel offset: tilt-robust pairs → cross-axis·g·ε ≈ 0.02·3.5 mrad ≈ 0.07 mg, 5 s means of
# 1 mg rms noise ≈ 0.03 mg; sensitivity ≈ ε²/2 + noise ≈ 0.003 %. Gyro bias: 0.05 (°/s)/√Hz
# over ≥ 45 s of rests ≈ 0.005 °/s; sensitivity: angle random walk over a 7 s turn
# 0.05·√3.5 ≈ 0.09° of 360° ≈ 0.03 %; misalignment ≈ 0.1° (turn-angle noise and the
# accelerometer's tilt-limited cross-axis terms). The goals (validation.GOALS) sit ≥ 2× above those.
CHARACTERISATION_GOALS = ["accel_offset_mg", "accel_sensitivity_pct", "gyro_bias_dps",
                          "gyro_sensitivity_pct", "gyro_misalignment_deg"]


@pytest.mark.parametrize(
    "seed, turns",
    [(500, dict()), (501, dict(turn_about_normal=True, lever_m=0.03))],
    ids=["turns-about-vertical", "turns-about-tilted-table-normal-3cm-off-axis"],
)
def test_characterise_meets_design_goals(seed, turns):
    rng = np.random.default_rng(seed)
    acc, gyro, fs, truth = _simulate_static_set(rng, **turns)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a clean static set raises no warning
        cal = characterise(acc, gyro, fs)
    assert cal.pose_labels.count("other") == 0
    assert sorted(set(cal.pose_labels)) == ["+x", "+y", "+z", "-x", "-y", "-z"]
    assert len(cal.turns) == 3
    e = _errors(cal, truth)
    for k in CHARACTERISATION_GOALS:
        assert np.all(e[k] <= GOALS[k]), (k, e[k])
    s = cal.summary()
    assert isinstance(s, pd.DataFrame) and list(s.index) == ["x", "y", "z"]
    np.testing.assert_allclose(s["gyro_misalignment_deg"], cal.gyro.misalignment_deg())
    # calibrated rest readings: |f| = g and ω ≈ 0
    f_S, omega_S = cal.apply(acc[cal.rests[0]], gyro[cal.rests[0]])
    assert np.linalg.norm(f_S.mean(axis=0)) == pytest.approx(G_LOCAL, rel=1e-3)
    assert np.all(np.abs(omega_S.mean(axis=0)) < 0.05 * DEG)


def test_characterise_turn_axis_fit_removes_table_tilt():
    # turns slid round on a table tilted 0.2°: the axis is the table normal, not the
    # vertical of the rests. Taking the vertical puts ~0.2° into the gyro axes (≈ the
    # tilt, 0.24° median over seeds); the fitted circle centre removes it (≈ 0.04°).
    rng = np.random.default_rng(504)
    acc, gyro, fs, truth = _simulate_static_set(rng, turn_about_normal=True, tilt_deg=0.3)
    fitted = _errors(characterise(acc, gyro, fs), truth)["gyro_misalignment_deg"]
    vertical = _errors(characterise(acc, gyro, fs, refine_turn_axis=False), truth)[
        "gyro_misalignment_deg"]
    assert fitted.max() < 0.1
    assert vertical.max() > 0.2


def test_characterise_paper_method_runs_without_down_poses():
    rng = np.random.default_rng(505)
    acc, gyro, fs, truth = _simulate_static_set(rng, poses=("+z", "+x", "+y"), rest_s=3.0)
    with pytest.warns(DegenerateGeometryWarning, match="g-sensitivity is not fitted"):
        cal = characterise(acc, gyro, fs, accel_method="paper")
    assert cal.accel.method == "paper" and np.allclose(np.triu(cal.accel.K, 1), 0)
    # the paper's offsets carry the cross-axis terms and the tilt: a few mg, not 1 mg
    e = _errors(cal, truth)
    # v0 of axis j = mean of the two other "up" poses: their ±1.5 % cross-axis (≤ 15 mg)
    # plus the tilt (3.5 mg) enter it; a sign or pose mix-up would be ≥ 100 mg
    assert np.all(e["accel_offset_mg"] < 20)


def test_characterise_missing_down_pose_message():
    rng = np.random.default_rng(502)
    acc, gyro, fs, _ = _simulate_static_set(rng, poses=("+z", "+x", "-x", "+y", "-y"),
                                            turn_axes="", rest_s=2.0)
    with pytest.raises(DegenerateInputError, match="no 'down' pose for z") as ei:
        characterise(acc, gyro, fs)
    assert "found rests" in str(ei.value) and "up and down" in str(ei.value)


def test_characterise_missing_turn_message():
    rng = np.random.default_rng(503)
    acc, gyro, fs, _ = _simulate_static_set(rng, turn_axes="xy", rest_s=2.0)
    with pytest.raises(DegenerateInputError, match=r"with x, y up"):
        characterise(acc, gyro, fs)


def test_characterise_sections_meets_design_goals():
    # The operator's sections of the same simulated set (imucal's names): each position's rest
    # less 0.5 s at either end, each turn from 0.25 s before to 0.25 s after it; the same
    # goals as finding them (the turn is integrated over its section, as imucal does).
    from imubio.characterisation import characterise_sections

    rng = np.random.default_rng(500)
    acc, gyro, fs, truth = _simulate_static_set(rng)
    n = int(fs)
    names = {"+z": "z_p", "-z": "z_a", "+x": "x_p", "-x": "x_a", "+y": "y_p", "-y": "y_a"}
    # rest k at 7k … 7k + 5 s (2 s moves between), then per turn: move 2 s, rest 3 s, turn 6 s, rest 3 s
    sections = {names[p]: slice(int((7 * k + 0.5) * fs), int((7 * k + 4.5) * fs))
                for k, p in enumerate(("+z", "-z", "+x", "-x", "+y", "-y"))}
    for m, a in enumerate("xyz"):
        start = int((40 + 14 * m + 5) * fs)
        sections[f"{a}_rot"] = slice(start - n // 4, start + 6 * n + n // 4)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        cal = characterise_sections(acc, gyro, fs, sections)
    e = _errors(cal, truth)
    for k in CHARACTERISATION_GOALS:
        assert np.all(e[k] <= GOALS[k]), (k, e[k])
    # a section labelled with the wrong face is refused, naming it
    swapped = {**sections, "x_p": sections["x_a"], "x_a": sections["x_p"]}
    with pytest.raises(DegenerateInputError, match="section 'x_p' reads"):
        characterise_sections(acc, gyro, fs, swapped)


def test_accel_map_covariance_matches_the_placements_scatter():
    # Each rest stands off its nominal ±g by a random tangent tilt (σ_ε = 0.1° per component,
    # the twin's table and faces), which leaves a common error Δ in every calibrated force:
    # f_S,est = L_est⁻¹ L_true f_S,true = (I + Δ) f_S,true. Over 400 draws the scatter of vec(Δ)
    # must match the mean predicted map_covariance. Tolerance: the empirical trace of 400 draws
    # of 9 correlated entries (about 6 free) has relative sd √(2 / (400·6)) ≈ 3 %, the predicted
    # one (σ_d² from 6 residual components each) ≈ √(2 / (400·6)) too: 15 % is over 3σ of both.
    rng = np.random.default_rng(310)
    K_H = np.diag([0.1, 0.104, 0.097]) + (1 - np.eye(3)) * rng.uniform(-0.0015, 0.0015, (3, 3))
    zero = np.array([2.49, 2.52, 2.47])
    L_true = K_H @ _accel_frame(K_H).T     # K_H = L R_S_H, S the accelerometer-defined frame
    sigma_eps = 0.1 * DEG
    deltas, predicted = [], []
    for _ in range(400):
        tilt = rng.normal(size=(6, 3)) * sigma_eps
        axes = np.vstack([np.eye(3), np.eye(3)])
        tilt -= np.einsum("ni,ni->n", tilt, axes)[:, None] * axes   # tangent to each pose's axis
        cal = accel_six_position(_six_pose_means(K_H, zero, tilts=tilt))
        deltas.append((np.linalg.solve(cal.K, L_true) - np.eye(3)).ravel())
        predicted.append(cal.map_covariance)
    empirical = np.cov(np.array(deltas).T)
    predicted = np.mean(predicted, axis=0)
    assert np.trace(predicted) == pytest.approx(np.trace(empirical), rel=0.15)
    # and entry by entry (the structure: which entries of Δ the tilts move, and together);
    # single entries scatter more than the trace (seeds 310–312 gave 5–11 % of the largest)
    assert np.abs(predicted - empirical).max() < 0.2 * np.abs(empirical).max()


def test_accel_map_covariance_is_none_for_the_paper_method():
    K_H = np.diag([0.1, 0.104, 0.097])
    cal = accel_six_position(_six_pose_means(K_H, np.full(3, 2.5)), method="paper")
    assert cal.map_covariance is None
