"""A hinge joint's axis from the gyros of the two segments it joins (Seel, Raisch and Schauer 2014).

Two rigid segments joined by a hinge turn, relative to each other, about one axis only. With
ω₁ (the proximal sensor's rate, in its frame S₁) and ω₂ (the distal one's, in S₂), the hinge's
axis j₁ (in S₁) and j₂ (in S₂) is the same line in space, and ω₂ − ω₁ (both in one frame) lies
along it; so the rate's part *normal* to the axis is the same for both sensors:

    |ω₁(t) × j₁| = |ω₂(t) × j₂|      at every instant t.

:func:`hinge_axes` finds the unit axes j₁ and j₂ that minimise Σₜ (|ω₁ × j₁| − |ω₂ × j₂|)² by
Gauss–Newton on spherical coordinates, as Seel, Raisch and Schauer (2014), *IMU-based joint
angle measurement for gait analysis*, Sensors 14:6891–6909 (the joint-axis identification). It needs no
markers, no mounting and no knowledge of the segments' frames; only movement with some rotation of the
segments about axes other than the hinge (a movement purely about the hinge identifies the
axis too, as long as the two segments' rates do not keep one ratio).

Each axis is found up to its sign; :func:`hinge_axes` returns them as found, and the caller
points them to one side (:func:`point_along`). :func:`hinge_heading` turns the axes into the
heading between two 6-D filters' earth frames. :func:`centre_heading` takes Seel's second
constraint instead, the joint's position: its centre is one point of both segments, so it
accelerates alike seen from either sensor, which fixes the heading without assuming a hinge.
Arrays are time-first; rates in rad/s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from imubio.errors import DegenerateInputError
from imubio.rotations import skew

__all__ = ["CentreHeading", "HingeAxes", "HingeHeading", "centre_heading", "hinge_axes", "hinge_heading",
           "hinge_residual", "point_along"]

#: The fit stops when the step in the four angles is below this [rad].
STEP_TOL_RAD = 1e-10
#: At most this many steps.
MAX_STEPS = 100
#: A fit needs at least this many samples with both rates finite.
MIN_SAMPLES = 20


@dataclass(frozen=True)
class HingeAxes:
    """The hinge's axis in each sensor's frame, as :func:`hinge_axes` found it.

    Attributes
    ----------
    j1_S1 : ndarray, shape (3,) — unit axis in the proximal sensor's frame S₁
    j2_S2 : ndarray, shape (3,) — unit axis in the distal sensor's frame S₂
    rms_residual : float — RMS of |ω₁ × j₁| − |ω₂ × j₂| over the samples used [rad/s]
    n_samples : int — the samples the fit used
    steps : int — the (damped) Gauss–Newton steps taken
    """

    j1_S1: np.ndarray
    j2_S2: np.ndarray
    rms_residual: float
    n_samples: int
    steps: int


def _axis(phi: float, theta: float, basis: NDArray) -> NDArray:
    """The unit axis at latitude phi and longitude theta [rad] in ``basis`` (3×3, columns the
    axes): spherical coordinates about a basis whose first column is the starting guess, so
    the fit starts on the equator, far from the coordinates' poles."""
    local = np.array([np.cos(phi) * np.cos(theta), np.cos(phi) * np.sin(theta), np.sin(phi)])
    return basis @ local


def _axis_derivatives(phi: float, theta: float, basis: NDArray) -> NDArray:
    """d axis / d(phi, theta), shape (3, 2)."""
    d_phi = [-np.sin(phi) * np.cos(theta), -np.sin(phi) * np.sin(theta), np.cos(phi)]
    d_theta = [-np.cos(phi) * np.sin(theta), np.cos(phi) * np.cos(theta), 0.0]
    return basis @ np.column_stack([d_phi, d_theta])


def _basis_about(guess: NDArray) -> NDArray:
    """A right-handed orthonormal basis (3×3, columns) whose first axis is ``guess``."""
    e1 = guess / np.linalg.norm(guess)
    helper = np.eye(3)[int(np.argmin(np.abs(e1)))]
    e2 = np.cross(e1, helper)
    e2 /= np.linalg.norm(e2)
    return np.column_stack([e1, e2, np.cross(e1, e2)])


def hinge_residual(omega1_S1: ArrayLike, omega2_S2: ArrayLike, j1_S1: ArrayLike, j2_S2: ArrayLike
                   ) -> NDArray[np.float64]:
    """Seel's hinge constraint |ω₁ × j₁| − |ω₂ × j₂| per sample [rad/s], shape (N,).

    Parameters
    ----------
    omega1_S1, omega2_S2 : array_like, shape (N, 3) — the two sensors' rates, each in its own
        frame, on the same instants [rad/s]
    j1_S1, j2_S2 : array_like, shape (3,) — unit axes in S₁ and S₂

    Examples
    --------
    >>> import numpy as np
    >>> w1 = np.array([[0.0, 0.0, 1.0], [0.3, 0.0, 0.5]])
    >>> hinge_residual(w1, w1 + [0.0, 0.0, 2.0], [0, 0, 1.0], [0, 0, 1.0])   # a hinge about z
    array([0., 0.])
    """
    w1, w2 = np.asarray(omega1_S1, float), np.asarray(omega2_S2, float)
    return (np.linalg.norm(np.cross(w1, np.asarray(j1_S1, float)), axis=1)
            - np.linalg.norm(np.cross(w2, np.asarray(j2_S2, float)), axis=1))


def _jacobian(w: NDArray, j: NDArray, d_j: NDArray) -> NDArray:
    """d|ω × j| / d(phi, theta), shape (N, 2): d|ω × j|/dj = (ω × j) × ω / |ω × j|."""
    cross = np.cross(w, j)
    norm = np.linalg.norm(cross, axis=1, keepdims=True)
    grad = np.cross(cross, w) / np.maximum(norm, 1e-12)     # a sample along j has no gradient
    return grad @ d_j


def _dominant_direction(omega_S: NDArray) -> NDArray:
    """The direction of the largest rates (first principal axis of Σ ω ωᵀ): the hinge axis
    when the movement is mostly about it, the default guess."""
    _, vecs = np.linalg.eigh(omega_S.T @ omega_S)
    return vecs[:, -1]


def _usable(omega1_S1: ArrayLike, omega2_S2: ArrayLike) -> tuple[NDArray, NDArray]:
    w1, w2 = np.asarray(omega1_S1, float), np.asarray(omega2_S2, float)
    if w1.ndim != 2 or w1.shape[1] != 3 or w1.shape != w2.shape:
        raise DegenerateInputError(f"the two sensors' rates must be (N, 3) arrays on the same instants; got "
                                   f"{w1.shape} and {w2.shape}: resample one onto the other's samples first")
    ok = np.isfinite(w1).all(axis=1) & np.isfinite(w2).all(axis=1)
    if ok.sum() < MIN_SAMPLES:
        raise DegenerateInputError(f"only {int(ok.sum())} samples have both sensors' rates finite; the hinge axis "
                                   f"needs at least {MIN_SAMPLES} samples of movement")
    return w1[ok], w2[ok]


def hinge_axes(omega1_S1: ArrayLike, omega2_S2: ArrayLike, *, guess1_S1: ArrayLike | None = None,
               guess2_S2: ArrayLike | None = None) -> HingeAxes:
    """The hinge's axis in each sensor's frame, from the two gyros during a movement (Seel 2014).

    Minimises Σₜ (|ω₁ × j₁| − |ω₂ × j₂|)² (:func:`hinge_residual`) over the unit axes j₁, j₂ by
    Gauss–Newton on each axis's spherical coordinates (damped as Levenberg–Marquardt), as Seel,
    Raisch and Schauer (2014), Sensors 14:6891 (module notes). The coordinates are taken about each starting guess,
    so no axis passes a pole of its coordinates.

    Parameters
    ----------
    omega1_S1 : array_like, shape (N, 3)
        The proximal sensor's angular rate relative to the earth, expressed in its frame S₁
        [rad/s].
    omega2_S2 : array_like, shape (N, 3)
        The distal sensor's, in S₂, on the same instants [rad/s]. Samples where either is NaN
        are left out.
    guess1_S1, guess2_S2 : array_like, shape (3,), optional
        Starting axes (e.g. each segment's medio-lateral axis carried into its sensor by R_B_S);
        by default each sensor's dominant rate direction.

    Returns
    -------
    HingeAxes
        j₁ in S₁ and j₂ in S₂ (unit; each sign as found), the RMS residual [rad/s].

    Raises
    ------
    DegenerateInputError
        Fewer than :data:`MIN_SAMPLES` samples, arrays of other shapes, or a movement that does
        not determine the axes (the normal equations singular).

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> w1 = rng.normal(size=(400, 3))                    # the thigh tumbling
    >>> rate = rng.normal(size=(400, 1))                   # the knee's flexion rate
    >>> j = np.array([0.0, 0.6, 0.8])                      # the hinge, in both frames here
    >>> fit = hinge_axes(w1, w1 + rate * j)
    >>> np.round(point_along(fit.j1_S1, j), 6) + 0.0, np.round(point_along(fit.j2_S2, j), 6) + 0.0
    (array([0. , 0.6, 0.8]), array([0. , 0.6, 0.8]))
    """
    w1, w2 = _usable(omega1_S1, omega2_S2)
    g1 = _dominant_direction(w1) if guess1_S1 is None else np.asarray(guess1_S1, float)
    g2 = _dominant_direction(w2) if guess2_S2 is None else np.asarray(guess2_S2, float)
    basis1, basis2 = _basis_about(g1), _basis_about(g2)

    def residual_and_jacobian(x):
        j1, j2 = _axis(x[0], x[1], basis1), _axis(x[2], x[3], basis2)
        J = np.hstack([_jacobian(w1, j1, _axis_derivatives(x[0], x[1], basis1)),
                       -_jacobian(w2, j2, _axis_derivatives(x[2], x[3], basis2))])
        return hinge_residual(w1, w2, j1, j2), J

    x, steps = _levenberg_marquardt(residual_and_jacobian, np.zeros(4))
    j1, j2 = _axis(x[0], x[1], basis1), _axis(x[2], x[3], basis2)
    rms = float(np.sqrt(np.mean(hinge_residual(w1, w2, j1, j2) ** 2)))
    return HingeAxes(j1 / np.linalg.norm(j1), j2 / np.linalg.norm(j2), rms, len(w1), steps)


def _levenberg_marquardt(residual_and_jacobian, x0: NDArray) -> tuple[NDArray, int]:
    """Gauss–Newton steps on the angles x (from x0), each damped (Levenberg–Marquardt) just
    enough to lower the cost: undamped, a movement mostly about the hinge (a sit-to-stand)
    leaves two directions weakly determined and the plain step overshoots. Returns x and the
    steps taken."""
    x = np.asarray(x0, float).copy()
    e, J = residual_and_jacobian(x)
    cost, damping, steps = float(e @ e), 1e-3, 0
    for steps in range(1, MAX_STEPS + 1):  # noqa: B007 (the count is reported after the loop)
        JtJ, Jte = J.T @ J, J.T @ e
        _check_determined(JtJ)
        step = np.linalg.solve(JtJ + damping * np.diag(np.diag(JtJ)), Jte)
        e_new, J_new = residual_and_jacobian(x - step)
        if float(e_new @ e_new) <= cost:        # accepted: towards Gauss-Newton
            x, e, J, cost, damping = x - step, e_new, J_new, float(e_new @ e_new), damping / 3.0
        else:                                   # rejected: towards a short gradient step
            damping *= 4.0
        if np.max(np.abs(step)) < STEP_TOL_RAD or damping > 1e12:
            break
    return x, steps


def _check_determined(JtJ: NDArray) -> None:
    """Refuse normal equations that are (near) singular: the movement leaves a direction of an
    axis undetermined."""
    eig = np.linalg.eigvalsh(JtJ)
    if not np.isfinite(eig).all() or eig[0] <= 1e-12 * max(eig[-1], 1e-300):
        raise DegenerateInputError(
            "the gyros do not determine the hinge axes (the movement leaves a direction of an axis "
            "undetermined: the segments still, or turning only together); fit over a trial with movement "
            "of the joint")


@dataclass(frozen=True)
class HingeHeading:
    """The hinge's axes in the two segments and the turn about the vertical between their
    earth frames, as :func:`hinge_heading` found them.

    Attributes
    ----------
    j1_B1, j2_B2 : ndarray, shape (3,) — unit axis in each segment's frame
    turn_rad : float — δ, the turn about the vertical that carries the distal segment's earth
        frame into the proximal one's [rad]
    turn_sd_rad : float — δ's formal standard error [rad], from the residuals as if they were
        independent; they are not (neighbouring samples, a joint not quite a hinge), so it
        understates the error: on the twin's knee 0.1–0.2° where δ is 0.02–2.4° off
    rms_residual_rad : float — RMS of |R₁ j₁ − R_z(δ) R₂ j₂| over the samples [rad]
    """

    j1_B1: np.ndarray
    j2_B2: np.ndarray
    turn_rad: float
    turn_sd_rad: float
    rms_residual_rad: float


def _turn_about_vertical(delta: float) -> tuple[NDArray, NDArray]:
    """R_z(δ) and dR_z/dδ (3×3 each)."""
    c, s = np.cos(delta), np.sin(delta)
    return (np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]),
            np.array([[-s, -c, 0.0], [c, -s, 0.0], [0.0, 0.0, 0.0]]))


def hinge_heading(R_E1_B1: ArrayLike, R_E2_B2: ArrayLike, j1_B1: ArrayLike, j2_B2: ArrayLike,
                  turn_rad: float = 0.0) -> HingeHeading:
    """The turn about the vertical between two segments' earth frames, and their hinge's axes,
    that make the axis one line in space over a movement.

    Two 6-D orientation filters agree on the vertical but not on the heading: the proximal
    segment's earth frame E₁ and the distal one's E₂ differ by a turn δ about z. A hinge's axis
    is one line, so R_E1_B1(t) j₁ = R_z(δ) R_E2_B2(t) j₂ at every instant; this minimises
    Σₜ |R_E1_B1 j₁ − R_z(δ) R_E2_B2 j₂|² over δ and the unit axes j₁, j₂ (damped Gauss–Newton,
    from the given start, e.g. :func:`hinge_axes`'s axes carried into the segments). It uses the
    orientations' inclination as well as the rates, which the gyros' constraint alone does not.

    δ is determined only as well as the movement turns the distal segment about horizontal
    axes: for a segment that stays near vertical, a turn of its axis about its own long axis and
    δ are almost the same thing; ``turn_sd_rad`` says how well.

    Parameters
    ----------
    R_E1_B1, R_E2_B2 : array_like, shape (N, 3, 3)
        The proximal and distal segments' orientations in their filters' earth frames, on the
        same instants (NaN samples left out).
    j1_B1, j2_B2 : array_like, shape (3,)
        Starting axes in each segment's frame.
    turn_rad : float
        Starting δ [rad].

    Returns
    -------
    HingeHeading

    Raises
    ------
    DegenerateInputError
        Fewer than :data:`MIN_SAMPLES` samples, or a movement that does not determine them.

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.spatial.transform import Rotation
    >>> flex = np.radians(np.linspace(0.0, 90.0, 50))
    >>> R_1 = Rotation.from_rotvec(np.outer(np.linspace(0.0, 1.5, 50), [0.0, 0.0, 1.0])).as_matrix()
    >>> R_1 = Rotation.from_euler("x", 20, degrees=True).as_matrix() @ R_1      # proximal, tilted
    >>> R_2 = R_1 @ Rotation.from_rotvec(np.outer(flex, [0.0, 0.0, 1.0])).as_matrix()  # hinge about z
    >>> R_2 = Rotation.from_euler("z", -30, degrees=True).as_matrix() @ R_2     # its filter 30° off
    >>> fit = hinge_heading(R_1, R_2, [0.1, 0.0, 1.0], [0.0, 0.1, 1.0])
    >>> round(float(np.degrees(fit.turn_rad)), 6), np.round(fit.j1_B1, 6) + 0.0
    (30.0, array([0., 0., 1.]))
    """
    R1, R2 = np.asarray(R_E1_B1, float), np.asarray(R_E2_B2, float)
    ok = np.isfinite(R1).all(axis=(1, 2)) & np.isfinite(R2).all(axis=(1, 2))
    if ok.sum() < MIN_SAMPLES:
        raise DegenerateInputError(f"only {int(ok.sum())} samples have both segments' orientations; the hinge's "
                                   f"heading needs at least {MIN_SAMPLES}")
    R1, R2 = R1[ok], R2[ok]
    basis1, basis2 = _basis_about(np.asarray(j1_B1, float)), _basis_about(np.asarray(j2_B2, float))

    def residual_and_jacobian(x):
        j1, j2 = _axis(x[0], x[1], basis1), _axis(x[2], x[3], basis2)
        Rz, dRz = _turn_about_vertical(x[4])
        b_E1 = (R2 @ j2) @ Rz.T                                # the distal axis in E₁, (N, 3)
        e = (R1 @ j1 - b_E1).ravel()
        J = np.concatenate([(R1 @ _axis_derivatives(x[0], x[1], basis1)),
                            -(Rz @ R2 @ _axis_derivatives(x[2], x[3], basis2)),
                            -((R2 @ j2) @ dRz.T)[:, :, None]], axis=2).reshape(-1, 5)
        return e, J

    x, _ = _levenberg_marquardt(residual_and_jacobian, np.array([0.0, 0.0, 0.0, 0.0, turn_rad]))
    e, J = residual_and_jacobian(x)
    dof = max(len(e) - 5, 1)
    sd = float(np.sqrt(float(e @ e) / dof * np.linalg.inv(J.T @ J)[4, 4]))
    j1, j2 = _axis(x[0], x[1], basis1), _axis(x[2], x[3], basis2)
    rms = float(np.sqrt(float(e @ e) / len(R1)))
    return HingeHeading(j1 / np.linalg.norm(j1), j2 / np.linalg.norm(j2),
                        float(np.angle(np.exp(1j * x[4]))), sd, rms)


def point_along(axis: ArrayLike, reference: ArrayLike) -> NDArray[np.float64]:
    """``axis`` (3,), its sign chosen so that it points to the side of ``reference`` (3,).

    Examples
    --------
    >>> point_along([0.2, 0.3, -1.0], [0.1, 0.0, 1.0])
    array([-0.2, -0.3,  1. ])
    """
    a = np.asarray(axis, float)
    return -a if float(a @ np.asarray(reference, float)) < 0 else a


@dataclass(frozen=True)
class CentreHeading:
    """The joint's centre seen from each sensor and the turn about the vertical between the two
    sensors' earth frames, as :func:`centre_heading` found them.

    Attributes
    ----------
    o1_S1 : ndarray, shape (3,) — the joint's centre from the proximal sensor, in S₁ [m]
    o2_S2 : ndarray, shape (3,) — from the distal sensor, in S₂ [m]
    turn_rad : float — δ, the turn about the vertical that carries the distal sensor's earth frame
        into the proximal one's [rad]
    turn_sd_rad : float — δ's formal standard error from the cost's curvature [rad], the residuals
        taken as independent (they are not: it understates the error)
    offset_E1_mps2 : ndarray, shape (2,) — the constant horizontal offset fitted (x, y in E₁) [m/s²]
    rms_residual_mps2 : float — RMS of the constraint's residual per component [m/s²]
    n_samples : int — the samples the fit used
    """

    o1_S1: np.ndarray
    o2_S2: np.ndarray
    offset_E1_mps2: np.ndarray
    turn_rad: float
    turn_sd_rad: float
    rms_residual_mps2: float
    n_samples: int


def _rate_matrices(omega_S: NDArray, omega_dot_S: NDArray) -> NDArray:
    """K = [ω̇]× + [ω]×[ω]× (N, 3, 3): the specific force at a point o fixed in the sensor's body is
    f + K o (the paper's eq. 6)."""
    S = skew(omega_S)
    return skew(omega_dot_S) + S @ S


def _centre_fit(A1: NDArray, F1: NDArray, A2: NDArray, F2: NDArray, delta: float) -> tuple[float, NDArray]:
    """The least-squares joint centres (o₁, o₂) and horizontal offset b at a given δ, linear in
    them, and the cost."""
    Rz, _ = _turn_about_vertical(delta)
    offset = np.broadcast_to(np.eye(3)[:, :2], (len(A1), 3, 2))
    A = np.concatenate([A1, -(Rz @ A2), offset], axis=2).reshape(-1, 8)
    y = (F2 @ Rz.T - F1).ravel()
    o, *_ = np.linalg.lstsq(A, y, rcond=None)
    e = A @ o - y
    return float(e @ e), o


def centre_heading(R_E1_S1: ArrayLike, f1_S1: ArrayLike, omega1_S1: ArrayLike, omega_dot1_S1: ArrayLike,
                   R_E2_S2: ArrayLike, f2_S2: ArrayLike, omega2_S2: ArrayLike, omega_dot2_S2: ArrayLike,
                   *, grid_step_deg: float = 1.0) -> CentreHeading:
    """The turn about the vertical between two sensors' earth frames from their accelerometers: the
    joint's centre is one point of both segments, so it accelerates alike seen from either.

    Seel, Raisch and Schauer (2014), Sensors 14:6891, find the joint's position in each sensor
    from this: the specific force at a point o fixed in a sensor's segment is f + K o, with
    K = [ω̇]× + [ω]×[ω]× (the paper's eq. 6), and at the joint's centre o₁ (in S₁) and o₂ (in S₂) it
    is the same vector. With each sensor's orientation in its 6-D filter's earth frame, which
    agree on the vertical but not on the heading (E₁ = R_z(δ) E₂), that is

        R_E1_S1 (f₁ + K₁ o₁) = R_z(δ) R_E2_S2 (f₂ + K₂ o₂)      at every instant,

    and its horizontal part fixes δ: the joint's centre moves (forward and back in a sit-to-stand)
    the same way seen from both. It assumes a joint with a fixed centre, not a hinge: the axial
    rotation a knee couples to its flexion costs it nothing. A constant horizontal offset b (in E₁)
    is fitted beside: a filter's constant tilt error leaks gravity (9.81 m/s² × the tilt) into the
    horizontal as a constant, which would otherwise pull δ towards it. This minimises the squared
    residual over o₁, o₂, b (linear: solved exactly at each δ) and δ (a grid of ``grid_step_deg``,
    then a bounded scalar search about the best point).

    Parameters
    ----------
    R_E1_S1, R_E2_S2 : array_like, shape (N, 3, 3)
        Each sensor's orientation in its filter's earth frame (z up), on the same instants.
    f1_S1, f2_S2 : array_like, shape (N, 3) — specific force in each sensor's frame [m/s²]
    omega1_S1, omega2_S2 : array_like, shape (N, 3) — angular rate, in each sensor's frame [rad/s]
    omega_dot1_S1, omega_dot2_S2 : array_like, shape (N, 3) — its time derivative [rad/s²]
        (low-pass the rates and the forces alike first: differentiation amplifies noise).
        Samples where anything is NaN are left out.
    grid_step_deg : float — the grid's step over δ [°]

    Returns
    -------
    CentreHeading

    Raises
    ------
    DegenerateInputError
        Fewer than :data:`MIN_SAMPLES` samples, arrays of other shapes, or a movement that does
        not determine the centres or the heading (no rotation, no horizontal acceleration).

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.spatial.transform import Rotation
    >>> rng = np.random.default_rng(3)
    >>> n = 300
    >>> R1, R2 = Rotation.random(n, random_state=1).as_matrix(), Rotation.random(n, random_state=2).as_matrix()
    >>> w1, w2, wd1, wd2 = (rng.normal(size=(n, 3)) for _ in range(4))
    >>> o1, o2 = np.array([0.0, -0.25, 0.05]), np.array([0.02, 0.12, -0.04])
    >>> F_E1 = rng.normal(size=(n, 3)) + [0.0, 0.0, 9.81]            # the centre's specific force
    >>> f1 = np.einsum("nji,nj->ni", R1, F_E1) - np.cross(wd1, o1) - np.cross(w1, np.cross(w1, o1))
    >>> Rz = Rotation.from_euler("z", 40, degrees=True).as_matrix()           # E1 = Rz E2
    >>> f2 = np.einsum("nji,nj->ni", R2, F_E1 @ Rz) - np.cross(wd2, o2) - np.cross(w2, np.cross(w2, o2))
    >>> fit = centre_heading(R1, f1, w1, wd1, R2, f2, w2, wd2)
    >>> round(float(np.degrees(fit.turn_rad)), 6), np.round(fit.o2_S2, 6) + 0.0
    (40.0, array([ 0.02,  0.12, -0.04]))
    """
    from scipy.optimize import minimize_scalar  # here: ~0.15 s CPU to import, for this fit only

    arrays = [np.asarray(a, float) for a in (R_E1_S1, f1_S1, omega1_S1, omega_dot1_S1,
                                             R_E2_S2, f2_S2, omega2_S2, omega_dot2_S2)]
    n = len(arrays[0])
    if any(len(a) != n for a in arrays) or arrays[0].shape[1:] != (3, 3) or arrays[4].shape[1:] != (3, 3) or any(
            a.shape[1:] != (3,) for a in arrays[1:4] + arrays[5:]):
        raise DegenerateInputError(f"the joint centre's heading needs (N, 3, 3) orientations and (N, 3) forces, rates "
                                   f"and their derivatives on the same instants; got shapes "
                                   f"{[a.shape for a in arrays]}: resample one sensor onto the other's samples first")
    ok = np.all([np.isfinite(a.reshape(n, -1)).all(axis=1) for a in arrays], axis=0)
    if ok.sum() < MIN_SAMPLES:
        raise DegenerateInputError(f"only {int(ok.sum())} samples have both sensors' orientations, forces and rates "
                                   f"finite; the joint centre's heading needs at least {MIN_SAMPLES}")
    R1, f1, w1, wd1, R2, f2, w2, wd2 = (a[ok] for a in arrays)
    A1, A2 = R1 @ _rate_matrices(w1, wd1), R2 @ _rate_matrices(w2, wd2)
    F1, F2 = np.einsum("nij,nj->ni", R1, f1), np.einsum("nij,nj->ni", R2, f2)
    _check_centres_determined(np.concatenate([A1, -A2, np.broadcast_to(np.eye(3)[:, :2], (len(A1), 3, 2))],
                                             axis=2).reshape(-1, 8))

    def cost(delta):
        return _centre_fit(A1, F1, A2, F2, delta)[0]

    step = np.radians(grid_step_deg)
    grid = np.arange(-np.pi, np.pi, step)
    best = float(grid[int(np.argmin([cost(d) for d in grid]))])
    delta = float(minimize_scalar(cost, bounds=(best - step, best + step), method="bounded",
                                  options={"xatol": 1e-9}).x)
    c, o = _centre_fit(A1, F1, A2, F2, delta)
    h = 1e-4                                    # the cost's curvature in δ, by central differences [rad]
    curvature = (cost(delta + h) - 2 * c + cost(delta - h)) / h**2
    dof = max(3 * len(R1) - 9, 1)
    if not curvature > 0:
        raise DegenerateInputError("the sensors' accelerations do not determine the heading (the joint's centre does "
                                   "not accelerate horizontally); the heading needs a movement of the joint's centre")
    sd = float(np.sqrt(2.0 * c / dof / curvature))
    return CentreHeading(o[:3], o[3:6], o[6:], float(np.angle(np.exp(1j * delta))), sd,
                         float(np.sqrt(c / (3 * len(R1)))), len(R1))


def _check_centres_determined(A: NDArray) -> None:
    """Refuse a movement that leaves a component of a joint centre undetermined (no rotation, or
    rotation about one axis only)."""
    s = np.linalg.svd(A, compute_uv=False)
    if not np.isfinite(s).all() or s[-1] <= 1e-6 * max(s[0], 1e-300):
        raise DegenerateInputError(
            "the rates do not determine the joint's centre from the sensors (the segments still, or turning about "
            "one axis only); fit over a trial with movement of the joint")
