"""Rigid-body kinematics: angular velocity from orientation, angular acceleration,
point acceleration (paper eq. 6), and the specific force of a point from its
marker trajectory.

The first dimension of every array is time. Every vector names its frame:
``omega_B`` is the angular velocity of B relative to G expressed in B (what a
gyro fixed on B reads), ``omega_G`` the same vector expressed in G. SI units:
rad/s, rad/s², m, m/s².
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from imubio.errors import DegenerateInputError
from imubio.rotations import quat_conjugate, quat_multiply, quat_unwrap, skew
from imubio.signals import derivative
from imubio.signals.sampling import _check_fs
from imubio.units import LOCAL_GRAVITY

__all__ = [
    "angular_velocity",
    "point_acceleration",
    "specific_force_from_trajectory",
    "lever_arm_fit",
]


def _check_vec3(a: ArrayLike, name: str) -> NDArray[np.float64]:
    a = np.asarray(a, dtype=float)
    if a.ndim < 1 or a.shape[-1] != 3:
        raise DegenerateInputError(f"{name} has shape {a.shape}; expected (3,) or (N, 3).")
    return a


def _increment_rotvec(w, x, y, z):
    """Rotation vector [rad] of the quaternions (w, x, y, z) given as component arrays.

    Scale- and sign-invariant: ``q`` and ``-c q`` give the same result, so input
    quaternions need neither normalising nor unwrapping. Overwrites x, y, z.
    """
    s = x * x
    s += y * y
    s += z * z
    np.sqrt(s, out=s)
    with np.errstate(invalid="ignore", divide="ignore"):
        # angle = 2 atan2(s, |w|); rotvec = axis * angle * sign(w); -> 2 v / w as s -> 0
        scale = np.arctan2(s, np.abs(w))
        scale /= s
        tiny = s < 1e-150
        if tiny.any():
            scale[tiny] = 1.0 / np.abs(w[tiny])
        scale *= 2.0
    np.copysign(scale, w, out=scale)
    x *= scale
    y *= scale
    z *= scale
    return x, y, z


def _rel_components(qa, qb, frame: str):
    """Components of conj(qa) ⊗ qb (frame="body") or qb ⊗ conj(qa) (frame="space").

    ``qa``, ``qb``: tuples of component arrays (w, x, y, z).
    """
    aw, ax, ay, az = qa
    bw, bx, by, bz = qb
    # conj(a) = (aw, -ax, -ay, -az); sign of the cross terms depends on the order
    sgn = 1.0 if frame == "body" else -1.0
    w = aw * bw
    w += ax * bx
    w += ay * by
    w += az * bz
    x = aw * bx
    x -= ax * bw
    y = aw * by
    y -= ay * bw
    z = aw * bz
    z -= az * bw
    cx = ay * bz
    cx -= az * by
    cy = az * bx
    cy -= ax * bz
    cz = ax * by
    cz -= ay * bx
    if sgn > 0:
        x -= cx
        y -= cy
        z -= cz
    else:
        x += cx
        y += cy
        z += cz
    return w, x, y, z


def angular_velocity(
    q_G_B: ArrayLike,
    fs: float,
    frame: str = "body",
    *,
    method: str = "increment",
    order: int = 2,
) -> NDArray[np.float64]:
    """Angular velocity of B relative to G from an orientation time series.

    ``method="increment"`` (default): from the rotation between neighbouring
    samples. With ``phi[k]`` the rotation vector of ``q[k]* ⊗ q[k+1]`` (body
    frame; ``q[k+1] ⊗ q[k]*`` for the space frame),
    ``omega[k] = (phi[k-1] + phi[k]) * fs / 2`` inside the series. This is the
    central difference of the rotation vector of ``q[k]* ⊗ q(t)`` about
    ``t_k``: second-order accurate, *exact* for a constant-rate spin about a
    fixed axis at any rate below pi rad per sample, and free of the
    ``sin(|omega| dt / 2)`` shrinkage of the finite-difference quaternion
    derivative. The two end samples use the second-order one-sided
    difference ``(4 phi - psi) * fs / 2`` with ``psi`` the rotation over two
    samples. It needs no normalising or unwrapping (the rotation vector is
    computed from ``2 atan2(|v|, |w|)`` with the sign of ``w``), so sign
    flips of ``q`` and non-unit input do not matter. With ``order=4`` the
    five-point stencil ``(8 (f(h) - f(-h)) - (f(2h) - f(-2h))) / (12 h)`` of
    the same rotation vector is used inside (second order at the two samples
    next to each end): fourth-order accurate, for about twice the time.

    ``method="quaternion_derivative"``: the paper's formula,
    ``omega_B = 2 vec(q* ⊗ q')`` and ``omega_G = 2 vec(q' ⊗ q*)``, with
    ``q'`` by central differences (second-order one-sided at the ends) of the
    unwrapped, normalised quaternions. For a spin at rate w it returns w times
    ``sin(w dt / 2) / (w dt / 2)`` (3.7e-5 low at 3 rad/s and 100 Hz).

    NaN samples (missing frames) make NaN of the samples whose differences
    touch them (the sample itself and its neighbour on each side; two on
    each side with ``order=4``), not the whole series.

    Parameters
    ----------
    q_G_B : array_like, shape (N, 4)
        Orientation of B in G, scalar-first ``(w, x, y, z)``, sampled at
        ``fs``; N >= 3. NaN rows allowed.
    fs : float
        Sampling rate [Hz].
    frame : {"body", "space"}, default "body"
        ``"body"`` returns ``omega_B`` (expressed in B: what a gyro on B
        measures); ``"space"`` returns ``omega_G`` (expressed in G).
    method : {"increment", "quaternion_derivative"}, default "increment"
        See above.
    order : {2, 4}, default 2
        Accuracy order of the ``"increment"`` stencil (N >= 5 for 4).

    Returns
    -------
    omega : ndarray, shape (N, 3)
        ``omega_B`` or ``omega_G`` [rad/s].

    Raises
    ------
    DegenerateInputError
        Wrong shape, fewer than 3 samples, a zero quaternion, bad ``fs``,
        ``frame`` or ``method``.

    Examples
    --------
    A spin at 2 rad/s about B's x axis while B is turned 90° about G's z:

    >>> import numpy as np
    >>> fs = 100.0
    >>> t = np.arange(5) / fs
    >>> q_z = np.array([np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)])
    >>> q_spin = np.stack([np.cos(t), np.sin(t), 0 * t, 0 * t], axis=1)  # 2 rad/s about x
    >>> from imubio.rotations import quat_multiply
    >>> q_G_B = quat_multiply(q_z, q_spin)
    >>> np.round(angular_velocity(q_G_B, fs, frame="body")[2], 9) + 0.0
    array([2., 0., 0.])
    >>> np.round(angular_velocity(q_G_B, fs, frame="space")[2], 9) + 0.0
    array([0., 2., 0.])
    """
    fs = _check_fs(fs)
    q = np.asarray(q_G_B, dtype=float)
    if q.ndim != 2 or q.shape[1] != 4:
        raise DegenerateInputError(
            f"q_G_B has shape {q.shape}; expected (N, 4) scalar-first quaternions."
        )
    n = q.shape[0]
    if n < 3:
        raise DegenerateInputError(f"q_G_B has {n} samples; angular velocity needs at least 3.")
    if frame not in ("body", "space"):
        raise DegenerateInputError(f"frame = {frame!r}; expected 'body' or 'space'.")
    sq = np.einsum("ij,ij->i", q, q)
    if (sq == 0).any():
        raise DegenerateInputError(
            f"q_G_B has a zero quaternion at sample {int(np.argmax(sq == 0))}; "
            "mark missing frames with NaN instead."
        )
    if method == "increment":
        qt = np.ascontiguousarray(q.T)  # (4, N): contiguous components
        phi = _increment_rotvec(
            *_rel_components(tuple(qt[:, :-1]), tuple(qt[:, 1:]), frame)
        )
        out = np.empty((n, 3))
        for i in range(3):  # components, not samples
            np.add(phi[i][:-1], phi[i][1:], out=out[1:-1, i])
        # ends: second-order one-sided difference of the rotation vector
        ends = _rel_components(tuple(qt[:, [0, n - 1]]), tuple(qt[:, [2, n - 3]]), frame)
        psi = np.stack(_increment_rotvec(*ends), axis=1)
        p0 = np.array([c[0] for c in phi])
        p1 = np.array([c[-1] for c in phi])
        out[0] = 4.0 * p0 - psi[0]
        out[-1] = 4.0 * p1 + psi[1]
        out *= 0.5 * fs
        if order == 2:
            return out
        if order != 4 or n < 5:
            raise DegenerateInputError(
                f"order = {order!r} with {n} samples; expected 2, or 4 with at least 5 samples."
            )
        phi2 = _increment_rotvec(
            *_rel_components(tuple(qt[:, :-2]), tuple(qt[:, 2:]), frame)
        )
        c = fs / 12.0
        for i in range(3):  # components, not samples
            inner = phi[i][1:-2] + phi[i][2:-1]  # phi[k-1] + phi[k], k = 2..n-3
            inner *= 8.0
            inner -= phi2[i][2:]
            inner -= phi2[i][:-2]
            inner *= c
            out[2:-2, i] = inner
        return out
    if method == "quaternion_derivative":
        if order != 2:
            raise DegenerateInputError("order = 4 is only available with method='increment'.")
        qn = quat_unwrap(q / np.sqrt(sq)[:, None])
        qdot = derivative(qn, fs)
        if frame == "body":
            prod = quat_multiply(quat_conjugate(qn), qdot)
        else:
            prod = quat_multiply(qdot, quat_conjugate(qn))
        return 2.0 * prod[:, 1:]
    raise DegenerateInputError(
        f"method = {method!r}; expected 'increment' or 'quaternion_derivative'."
    )


def point_acceleration(
    a_Q: ArrayLike, omega: ArrayLike, omega_dot: ArrayLike, r_QP: ArrayLike
) -> NDArray[np.float64]:
    """Acceleration of point P of a rigid body from that of point Q (paper eq. 6).

    ``a_P = a_Q + omega_dot × r_QP + omega × (omega × r_QP)``.
    Every argument must be expressed in one and the same frame (typically B,
    with the gyro's ``omega_B``); the result is in that frame. The relation
    holds equally for specific forces (``f = a - g``), since gravity is the
    same at P and Q.

    Parameters
    ----------
    a_Q : array_like, shape (N, 3) or (3,)
        Acceleration (or specific force) of Q [m/s²].
    omega : array_like, shape (N, 3) or (3,)
        Angular velocity of the body [rad/s].
    omega_dot : array_like, shape (N, 3) or (3,)
        Angular acceleration of the body [rad/s²].
    r_QP : array_like, shape (3,) or (N, 3)
        Position of P relative to Q, fixed in the body when given as (3,) [m].

    Returns
    -------
    a_P : ndarray, shape (N, 3) (broadcast of the inputs)
        Acceleration of P [m/s²], same frame.

    Examples
    --------
    Centripetal acceleration of a point 0.1 m out on a body spinning at 2 rad/s:

    >>> import numpy as np
    >>> point_acceleration([0, 0, 0], [0, 0, 2.0], [0, 0, 0], [0.1, 0, 0])
    array([-0.4,  0. ,  0. ])
    """
    a_Q = _check_vec3(a_Q, "a_Q")
    w = _check_vec3(omega, "omega")
    wd = _check_vec3(omega_dot, "omega_dot")
    r = _check_vec3(r_QP, "r_QP")
    return a_Q + np.cross(wd, r) + np.cross(w, np.cross(w, r))


def specific_force_from_trajectory(
    p_G: ArrayLike, R_G_B: ArrayLike, fs: float, g: float = LOCAL_GRAVITY, up_G: ArrayLike | None = None
) -> NDArray[np.float64]:
    """Specific force of a point from its trajectory, expressed in the segment frame.

    ``f_B = R_G_B.T @ (a_G - g_G)`` with ``a_G`` the second central difference
    of ``p_G`` (see :func:`imubio.signals.derivative`, ``order=2``) and
    ``g_G = (0, 0, -g)``: what an ideal accelerometer at the point, aligned
    with B, would read (at rest ``f_B`` is ``+g`` along B's axis pointing up).
    This is the paper's "gravity manually added to the kinematic acceleration".
    Low-pass ``p_G`` first (e.g. :func:`imubio.signals.lowpass`).

    Parameters
    ----------
    p_G : array_like, shape (N, 3)
        Position of the point in G [m] (e.g. the thigh COM from
        :func:`imubio.markers.segment_frame`), sampled at ``fs``; NaN allowed.
    R_G_B : array_like, shape (N, 3, 3)
        Orientation of the segment frame B in G (``v_G = R_G_B @ v_B``).
    fs : float
        Sampling rate [Hz].
    g : float, default 9.81
        Gravity magnitude [m/s²].
    up_G : array_like, shape (3,), optional
        The true vertical (up) in G, unit; default G's z axis. A lab frame a little off
        true vertical (e.g. estimated by ``alignment.fit_rotation_and_vertical``)
        otherwise leaks g·sin(tilt) into the horizontal components.

    Returns
    -------
    f_B : ndarray, shape (N, 3)
        Specific force of the point expressed in B [m/s²]; NaN next to NaN input.

    Examples
    --------
    A point at rest, B turned 90° about G's x so that B's y axis points up:

    >>> import numpy as np
    >>> p_G = np.zeros((5, 3))
    >>> R_G_B = np.tile([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]], (5, 1, 1))
    >>> specific_force_from_trajectory(p_G, R_G_B, fs=100.0)[0] + 0.0
    array([0.  , 9.81, 0.  ])
    """
    p_G = _check_vec3(p_G, "p_G")
    R = np.asarray(R_G_B, dtype=float)
    if p_G.ndim != 2 or R.shape != (p_G.shape[0], 3, 3):
        raise DegenerateInputError(
            f"p_G has shape {p_G.shape} and R_G_B {R.shape}; expected (N, 3) and (N, 3, 3)."
        )
    up = np.array([0.0, 0.0, 1.0]) if up_G is None else np.asarray(up_G, dtype=float)
    if up.shape != (3,) or not np.isclose(np.linalg.norm(up), 1.0, atol=1e-6):
        raise DegenerateInputError(f"up_G is {up_G!r}; expected a unit vector of shape (3,).")
    f_G = derivative(p_G, fs, order=2) + float(g) * up
    return np.einsum("nji,nj->ni", R, f_G)


def lever_arm_fit(
    f_P_B: ArrayLike, f_Q_B: ArrayLike, omega_B: ArrayLike, omega_dot_B: ArrayLike
) -> NDArray[np.float64]:
    """Least-squares lever arm ``r_QP_B`` from eq. 6 when it was not measured.

    Eq. 6 for specific forces is linear in the lever arm:
    ``f_P - f_Q = K r_QP`` with ``K = [omega_dot]× + [omega]×[omega]×``.
    Solved over all samples where every input is finite, by the normal
    equations ``(Σ K^T K) r = Σ K^T (f_P - f_Q)``.

    Parameters
    ----------
    f_P_B : array_like, shape (N, 3)
        Specific force of P (e.g. the segment COM from markers) in B [m/s²].
    f_Q_B : array_like, shape (N, 3)
        Specific force of Q (e.g. the accelerometer) in B [m/s²].
    omega_B : array_like, shape (N, 3)
        Angular velocity of B, in B [rad/s].
    omega_dot_B : array_like, shape (N, 3)
        Angular acceleration of B, in B [rad/s²].

    Returns
    -------
    r_QP_B : ndarray, shape (3,)
        Position of P relative to Q, in B [m].

    Raises
    ------
    DegenerateInputError
        If fewer than 2 valid samples, or the motion does not determine all
        three components (condition number of ``Σ K^T K`` above 1e8: e.g. a
        rotation about one axis only leaves the along-axis component free).

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(1)
    >>> w, wd = rng.normal(size=(200, 3)), rng.normal(size=(200, 3))
    >>> r_true = np.array([0.012, -0.071, 0.048])
    >>> f_Q = rng.normal(size=(200, 3))
    >>> f_P = point_acceleration(f_Q, w, wd, r_true)
    >>> np.round(lever_arm_fit(f_P, f_Q, w, wd), 6)
    array([ 0.012, -0.071,  0.048])
    """
    arrs = [_check_vec3(a, nm) for a, nm in ((f_P_B, "f_P_B"), (f_Q_B, "f_Q_B"),
                                             (omega_B, "omega_B"), (omega_dot_B, "omega_dot_B"))]
    shapes = {a.shape for a in arrs}
    if len(shapes) != 1 or arrs[0].ndim != 2:
        raise DegenerateInputError(
            f"inputs have shapes {[a.shape for a in arrs]}; expected all (N, 3)."
        )
    fP, fQ, w, wd = arrs
    ok = np.all([np.isfinite(a).all(axis=1) for a in arrs], axis=0)
    if ok.sum() < 2:
        raise DegenerateInputError(
            f"only {int(ok.sum())} samples have every input finite; need at least 2."
        )
    Sw = skew(w[ok])
    K = skew(wd[ok]) + Sw @ Sw
    d = (fP - fQ)[ok]
    A = np.einsum("nki,nkj->ij", K, K)
    b = np.einsum("nki,nk->i", K, d)
    cond = np.linalg.cond(A)
    if not np.isfinite(cond) or cond > 1e8:
        raise DegenerateInputError(
            f"the motion does not determine the lever arm (condition number {cond:.3g}); "
            "it needs rotation about more than one axis. Measure the lever arm instead."
        )
    return np.linalg.solve(A, b)
