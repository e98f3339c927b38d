r"""Paper 3's robust H-infinity vehicle-speed estimator: the uncertain model, its LMI synthesis.

The linearised LuGre locomotive (P3-15..22) with ``x = [omega, vr, p~]`` (the
bristle state scaled, ``p~ = sigma0 p``, so that the matrices stay within a
few decades), ``f = |vr| / h`` the uncertain parameter ``delta``:

.. math::

    \dot x = A(\delta) x + B w, \quad y = C x = \omega, \quad
    w = [T_m, \; F_R(v) - M \rho g v]

    A(\delta) = \begin{bmatrix}
        0 & -c\sigma_3 & -c + c\sigma_1\delta \\
        \rho g R & -a\sigma_3 - \rho g & -a + a\sigma_1\delta \\
        0 & \sigma_0 & -\sigma_0\delta \end{bmatrix},\quad
    B = \begin{bmatrix} n_g/J & 0 \\ R n_g/J & 1/M \\ 0 & 0 \end{bmatrix}

with ``c = R Fz / J``, ``a = (R^2/J + n_w/M) Fz``, ``sigma3 = sigma1 + sigma2``.
Paper 3's ``B`` has a zero second column; ours carries there the part of the
Davis resistance (P3-3) that its linearisation ``M rho g v`` misses, which the
estimator evaluates at its own speed estimate: with ``rho = 0.002`` the linear
term alone is seven times the Davis force at 80 km/h, a bias the estimator
otherwise turns into a phantom slip.
The estimator ``x_e' = A_e x_e + B_ey y + B_ew w``, ``u = C_e x_e`` makes the
error ``z = x - u`` small in the L2-gain sense for every ``delta`` in
``[delta_min, delta_max]``.

The synthesis LMIs (P3-32..35) were derived again from the bounded-real lemma
(the paper's extraction is damaged): with ``P = [[X, U], [U', .]]``,
``P^-1 = [[Y, V], [V', .]]``, ``Z = Y^-1`` and the congruence
``diag([[Y, I], [V', 0]], I, I)``, the closed loop's bounded-real inequality
becomes, at each vertex,

.. math::

    \begin{bmatrix}
        ZA + A^TZ & ZA + A^TX + C^TL^T + K^T & ZB & M \\
        * & XA + A^TX + LC + C^TL^T & XB + N & I \\
        * & * & -\gamma^2 I & 0 \\
        * & * & * & -I \end{bmatrix} \prec 0,
    \qquad \begin{bmatrix} Z & Z \\ Z & X \end{bmatrix} \succ 0

affine in ``(Z, X, K, L, M, N, gamma^2)`` and in ``delta``, so the two vertices
suffice. ``K = U A_e V^T Z``, ``L = U B_ey``, ``N = U B_ew``,
``M = I - Z V C_e^T`` do not depend on ``delta``; with ``V = I``,
``U = I - X Y`` they give back
``A_e = U^-1 K Y``, ``B_ey = U^-1 L``, ``B_ew = U^-1 N``, ``C_e = (I - M^T) Y``.

A bound on the LMI variables keeps the estimator's fastest pole within what
the service rate's exact discretisation handles. :func:`verify` checks the
result independently: closed-loop stability and the L2 gain (the H-infinity
norm, by bisection on the Hamiltonian) on a grid of ``delta`` and at the
vertices.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from railobs.arrays import FloatArray
from railobs.plants.locomotive import GRAVITY_MPS2, LocomotiveParams

SOLVERS = ("CLARABEL", "SCS")


@dataclass(frozen=True)
class UncertainModel:
    """``A(delta) = A0 + delta A1``, ``B``, ``C`` of the scaled linear model."""

    a0: FloatArray
    a1: FloatArray
    b: FloatArray
    c: FloatArray
    delta_min: float
    delta_max: float
    rolling_resistance: float
    """``rho`` of the linearised resistance ``F_R = M rho g v`` inside ``A``."""
    performance: FloatArray
    """``C_z``: what the estimator reports, ``u ~ C_z x``: vehicle speed and wheel speed."""

    def a(self, delta: float) -> FloatArray:
        return np.asarray(self.a0 + delta * self.a1, dtype=float)


@dataclass(frozen=True)
class Estimator:
    """The synthesised linear estimator, continuous time."""

    a_e: FloatArray
    b_ey: FloatArray
    b_ew: FloatArray
    c_e: FloatArray
    gamma: float
    rolling_resistance: float
    """``rho`` the estimator was synthesised with: its second input is ``F_R - M rho g v``."""


@dataclass(frozen=True)
class Verification:
    grid_points: int
    stable: bool
    worst_gain: float
    worst_delta: float
    gamma: float

    @property
    def passed(self) -> bool:
        return self.stable and self.worst_gain <= self.gamma * (1 + 1e-6)


class SynthesisError(RuntimeError):
    """The LMIs were infeasible or the solver failed: nothing is to be written."""


def uncertain_model(
    params: LocomotiveParams,
    *,
    rolling_resistance: float,
    delta_max: float,
    delta_min: float = 0.0,
) -> UncertainModel:
    """The scaled polytopic model of (P3-15..22) for ``params``; ``rho`` linearises ``F_R``."""
    lugre = params.friction
    sigma0, sigma1 = lugre.sigma0_per_m, lugre.sigma1_s_per_m
    sigma3 = sigma1 + lugre.sigma2_s_per_m
    j = params.wheel_inertia_kgm2()
    r, fz, m, n_g = params.wheel_radius_m, params.axle_load_n(), params.mass_kg, params.gear_ratio
    c_coef = r * fz / j
    a_coef = (r * r / j + params.axles / m) * fz
    rho_g = rolling_resistance * GRAVITY_MPS2
    a0 = np.array(
        [
            [0.0, -c_coef * sigma3, -c_coef],
            [rho_g * r, -a_coef * sigma3 - rho_g, -a_coef],
            [0.0, sigma0, 0.0],
        ]
    )
    a1 = np.array(
        [
            [0.0, 0.0, c_coef * sigma1],
            [0.0, 0.0, a_coef * sigma1],
            [0.0, 0.0, -sigma0],
        ]
    )
    b = np.array([[n_g / j, 0.0], [r * n_g / j, 1.0 / m], [0.0, 0.0]])
    performance = np.array([[r, -1.0, 0.0], [1.0, 0.0, 0.0]])  # v = R omega - vr, and omega
    return UncertainModel(
        a0=a0,
        a1=a1,
        b=b,
        c=np.array([[1.0, 0.0, 0.0]]),
        delta_min=delta_min,
        delta_max=delta_max,
        rolling_resistance=rolling_resistance,
        performance=performance,
    )


def synthesise(model: UncertainModel, *, variable_bound: float = 1e6) -> Estimator:
    """Solve the vertex LMIs for the smallest ``gamma``; raises :class:`SynthesisError`."""
    try:
        import cvxpy as cp
    except ImportError:
        raise ImportError("the LMI synthesis needs cvxpy: pip install 'railobs[synth]'") from None

    n, m = model.a0.shape[0], model.b.shape[1]
    p = model.c.shape[0]
    cz = model.performance
    q = cz.shape[0]
    z = cp.Variable((n, n), symmetric=True)
    x = cp.Variable((n, n), symmetric=True)
    k = cp.Variable((n, n))
    l_var = cp.Variable((n, p))
    m_var = cp.Variable((n, q))
    n_var = cp.Variable((n, m))
    gamma2 = cp.Variable(nonneg=True)
    eye, margin = np.eye(n), 1e-6
    constraints = [cp.bmat([[z, z], [z, x]]) >> margin * np.eye(2 * n)]
    for delta in (model.delta_min, model.delta_max):
        a = model.a(delta)
        b, c = model.b, model.c
        block = cp.bmat(
            [
                [z @ a + a.T @ z, z @ a + a.T @ x + c.T @ l_var.T + k.T, z @ b, m_var],
                [
                    (z @ a + a.T @ x + c.T @ l_var.T + k.T).T,
                    x @ a + a.T @ x + l_var @ c + c.T @ l_var.T,
                    x @ b + n_var,
                    cz.T,
                ],
                [(z @ b).T, (x @ b + n_var).T, -gamma2 * np.eye(m), np.zeros((m, q))],
                [m_var.T, cz, np.zeros((q, m)), -np.eye(q)],
            ]
        )
        size = 2 * n + m + q
        constraints.append(0.5 * (block + block.T) << -margin * np.eye(size))
    for variable in (z, x, k, l_var, m_var, n_var):
        constraints.append(cp.abs(variable) <= variable_bound)
    problem = cp.Problem(cp.Minimize(gamma2), constraints)
    last_error = "no solver ran"
    for solver in SOLVERS:
        try:
            problem.solve(solver=solver)
        except cp.error.SolverError as error:
            last_error = f"{solver}: {error}"
            continue
        if problem.status == cp.OPTIMAL:
            break
        last_error = f"{solver}: {problem.status}"
    else:
        raise SynthesisError(f"LMI synthesis failed ({last_error})")
    y = np.linalg.inv(z.value)
    u = eye - x.value @ y
    u_inv = np.linalg.inv(u)
    return Estimator(
        a_e=u_inv @ k.value @ y,
        b_ey=u_inv @ l_var.value,
        b_ew=u_inv @ n_var.value,
        c_e=(cz - m_var.value.T) @ y,
        gamma=float(np.sqrt(gamma2.value)),
        rolling_resistance=model.rolling_resistance,
    )


def closed_loop(
    model: UncertainModel, estimator: Estimator, delta: float
) -> tuple[FloatArray, ...]:
    """``(A~, B~, C~)`` of plant and estimator at ``delta``."""
    a = model.a(delta)
    n = a.shape[0]
    a_cl = np.block([[a, np.zeros((n, n))], [estimator.b_ey @ model.c, estimator.a_e]])
    b_cl = np.vstack([model.b, estimator.b_ew])
    c_cl = np.hstack([model.performance, -estimator.c_e])
    return a_cl, b_cl, c_cl


def hinf_norm(a: FloatArray, b: FloatArray, c: FloatArray, *, rtol: float = 1e-6) -> float:
    """The H-infinity norm of a stable ``(A, B, C, 0)``: bisection on the Hamiltonian's spectrum.

    ``gamma`` bounds the norm iff ``H(gamma) = [[A, B B^T / gamma^2], [-C^T C, -A^T]]`` has no
    eigenvalue on the imaginary axis (Boyd, Balakrishnan & Kabamba 1989).
    """

    def has_imaginary_eigenvalue(gamma: float) -> bool:
        h = np.block([[a, b @ b.T / gamma**2], [-c.T @ c, -a.T]])
        eigenvalues = np.linalg.eigvals(h)
        scale = max(1.0, float(np.max(np.abs(eigenvalues))))
        return bool(np.any(np.abs(eigenvalues.real) < 1e-9 * scale))

    low = 0.0
    high = 1.0
    while has_imaginary_eigenvalue(high):
        high *= 2.0
        if high > 1e12:
            return float("inf")
    while high - low > rtol * high:
        middle = 0.5 * (low + high)
        if has_imaginary_eigenvalue(middle):
            low = middle
        else:
            high = middle
    return high


def verify(model: UncertainModel, estimator: Estimator, *, points: int = 201) -> Verification:
    """Stability and the L2 gain on a grid of ``delta`` (the vertices included)."""
    deltas = np.linspace(model.delta_min, model.delta_max, points)
    stable, worst, worst_delta = True, 0.0, float(deltas[0])
    for delta in deltas:
        a_cl, b_cl, c_cl = closed_loop(model, estimator, float(delta))
        if np.max(np.linalg.eigvals(a_cl).real) >= 0:
            stable = False
            worst, worst_delta = float("inf"), float(delta)
            break
        gain = hinf_norm(a_cl, b_cl, c_cl)
        if gain > worst:
            worst, worst_delta = gain, float(delta)
    return Verification(points, stable, worst, worst_delta, estimator.gamma)


def discretise(estimator: Estimator, period_s: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Exact zero-order-hold discretisation: ``x_e+ = Phi x_e + G_y y + G_w w``."""
    n = estimator.a_e.shape[0]
    inputs = np.hstack([estimator.b_ey, estimator.b_ew])
    k = inputs.shape[1]
    augmented = np.zeros((n + k, n + k))
    augmented[:n, :n] = estimator.a_e * period_s
    augmented[:n, n:] = inputs * period_s
    exponential = expm(augmented)
    phi = exponential[:n, :n]
    gamma = exponential[:n, n:]
    return phi, gamma[:, : estimator.b_ey.shape[1]], gamma[:, estimator.b_ey.shape[1] :]
