"""``ekf-mu``'s prediction, update and standard deviations, compiled by Numba (the equations:
:mod:`.ekf_mu`).

The joint filter's state is the five speeds and the four wheels' frictions, ``x = (omega,
mu)``; a step is a few thousand floating-point operations on 9 x 9 matrices, where NumPy's
per-call cost was most of the work. As in :mod:`.ekf_pe_kernel`, the entry points'
signatures are explicit: compiled at import, never mid-loop.

The update takes any subset of the five speeds (``used``), with ``S = H P H^T + Z + L``
(``L`` the measurement lag's variance), factored by Cholesky, ``K = P H^T S^-1`` and the
Joseph form ``P^+ = (I - K H) P (I - K H)^T + K Z K^T``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import types

from railobs.arrays import FloatArray
from railobs.compiled import compiled
from railobs.contact.polach_kernel import contact_point
from railobs.observers.ekf_pe_kernel import SLIP_SIGN_MARGIN
from railobs.observers.linalg_kernel import (
    cholesky,
    innovation_and_covariance,
    inverse,
    joseph_covariance,
    kalman_gain,
    sandwich,
)
from railobs.plants.running_gear_kernel import VECTOR, rates_and_jacobian, slip_and_std

F8 = types.float64
MATRIX = types.float64[:, ::1]
MASK = types.Array(types.boolean, 1, "A", readonly=True)
SPEEDS = 5
STATES = 9


@compiled()
def _clip_frictions(x: FloatArray, mu_min: float, mu_max: float) -> None:
    for i in range(SPEEDS, STATES):
        x[i] = min(max(x[i], mu_min), mu_max)


@compiled(VECTOR, MATRIX, VECTOR, VECTOR, VECTOR, types.UniTuple(F8, 2), F8, types.UniTuple(F8, 2))
def predict(
    x: FloatArray,
    p: FloatArray,
    torques_nm: FloatArray,
    constants: FloatArray,
    speed_noise: FloatArray,
    friction_noise: tuple[float, float],
    dt_s: float,
    mu_bounds: tuple[float, float],
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """``x^- = x + h Phi f``, ``P^- = Phi (P + Q h) Phi^T`` with ``Phi = (I - h J)^-1`` (the
    frictions' own rate is zero); returns the prior state, its covariance, the speeds' rates
    and the contacts at ``x`` (a row a wheel: ``Fx, dFx/dw, dFx/dv, dFx/dmu0``).

    ``Q`` is ``speed_noise`` on the speeds and, on each friction, ``friction_noise``
    ``(q_seen, q_unseen)`` blended by the share of its contact's force that the friction
    sets, ``s = mu |dFx/dmu0| / |Fx|`` (at most 1; 0 where there is no force):
    ``q_seen + (q_unseen - q_seen)(1 - s)``."""
    rate, speed_jacobian, contacts = rates_and_jacobian(
        x[:SPEEDS], torques_nm, x[SPEEDS:], constants
    )
    r_wheel, r_roller, j_wheel, j_roller = constants[0], constants[1], constants[2], constants[3]
    q_seen, q_unseen = friction_noise
    noise = p.copy()
    for i in range(SPEEDS):
        noise[i, i] += speed_noise[i] * dt_s
    for i in range(4):
        force = abs(contacts[i, 0])
        share = min(abs(contacts[i, 3]) * x[SPEEDS + i] / force, 1.0) if force > 0.0 else 0.0
        noise[SPEEDS + i, SPEEDS + i] += (q_seen + (q_unseen - q_seen) * (1.0 - share)) * dt_s
    step_matrix = np.eye(STATES)
    for i in range(SPEEDS):
        for j in range(SPEEDS):
            step_matrix[i, j] -= dt_s * speed_jacobian[i, j]
    for i in range(4):
        step_matrix[i, SPEEDS + i] += dt_s * r_wheel * contacts[i, 3] / j_wheel
        step_matrix[4, SPEEDS + i] -= dt_s * r_roller * contacts[i, 3] / j_roller
    phi = inverse(step_matrix)
    x_prior = x.copy()
    rates = np.empty(SPEEDS)
    for i in range(STATES):
        step = 0.0
        for k in range(SPEEDS):
            step += phi[i, k] * rate[k]
        x_prior[i] += dt_s * step
        if i < SPEEDS:
            rates[i] = step
    _clip_frictions(x_prior, mu_bounds[0], mu_bounds[1])
    p_prior = sandwich(phi, noise)
    return x_prior, p_prior, rates, contacts


POSTERIOR = types.Tuple((VECTOR, MATRIX, MATRIX, VECTOR, VECTOR))
""":func:`update`'s outputs, filled in place: the posterior state and covariance, the
contacts there, and per speed its innovation and its variance ``S_ii`` (0 and 1 where the
speed was not used)."""


@compiled(
    *(VECTOR, MATRIX, VECTOR, types.int64[:], VECTOR, VECTOR, VECTOR),
    *(types.UniTuple(F8, 2), types.boolean, POSTERIOR),
)
def update(
    x_prior: FloatArray,
    p_prior: FloatArray,
    measurements: FloatArray,
    used: np.ndarray,
    z_diagonal: FloatArray,
    lag_variance: FloatArray,
    constants: FloatArray,
    mu_bounds: tuple[float, float],
    frictions_move: bool,
    posterior: tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray],
) -> float:
    """The update with the ``used`` speeds (indices); ``frictions_move``: whether the gain
    reaches the frictions (the Joseph form holds for any gain). Fills ``posterior``
    (:data:`POSTERIOR`; the caller allocates it, cheaper than arrays returned to Python) and
    returns the NIS; if ``S`` is not positive definite (only from a covariance gone
    non-finite) the state comes back NaN, for the base to reject."""
    x_out, p_out, contacts_out, full_innovation, full_variance = posterior
    n = used.size
    noise = z_diagonal + lag_variance
    innovation, s = innovation_and_covariance(x_prior, p_prior, measurements, used, noise)
    full_innovation[:], full_variance[:] = 0.0, 1.0
    for a in range(n):
        full_innovation[used[a]] = innovation[a]
        full_variance[used[a]] = s[a, a]
    factor = cholesky(s)
    if factor.size == 0:
        x_out[:], p_out[:, :], contacts_out[:, :] = math.nan, p_prior, math.nan
        return math.nan
    gain = kalman_gain(factor, p_prior, used)
    if not frictions_move:
        gain[SPEEDS:] = 0.0
    nis = 0.0
    whitened = innovation.copy()  # L^-1 r
    for i in range(n):
        for k in range(i):
            whitened[i] -= factor[i, k] * whitened[k]
        whitened[i] /= factor[i, i]
        nis += whitened[i] * whitened[i]
    x = x_prior.copy()
    for i in range(STATES):
        for a in range(n):
            x[i] += gain[i, a] * innovation[a]
    _clip_frictions(x, mu_bounds[0], mu_bounds[1])
    x_out[:] = x
    p_out[:, :] = joseph_covariance(p_prior, gain, used, z_diagonal)
    contacts_out[:, :] = rates_and_jacobian(x[:SPEEDS], np.zeros(4), x[SPEEDS:], constants)[2]
    return nis


@compiled(VECTOR, F8, types.UniTuple(F8, 2))
def published_loads(
    loads_n: FloatArray, nominal_n: float, stds: tuple[float, float]
) -> tuple[FloatArray, FloatArray]:
    """Per wheel, ``F_z`` nominal over the load its friction is published for, and that
    load's relative uncertainty (:meth:`railobs.observers.ekf_mu.EkfMu._publish_for_loads`):
    the measured load where it is finite and within ``[1/2, 2]`` times the nominal one, with
    ``stds[0]``, else the nominal load with ``stds[1]``."""
    ratio, std_rel = np.ones(4), np.full(4, stds[1])
    for i in range(4):
        load = loads_n[i]
        if 0.5 * nominal_n <= load <= 2.0 * nominal_n:  # False for NaN
            ratio[i] = nominal_n / load
            std_rel[i] = stds[0]
    return ratio, std_rel


LostState = tuple[FloatArray, FloatArray]
"""Per wheel: the normalised innovations' running mean over ``T_lost`` and that mean's
variance per unit of the noise's."""


@compiled(
    *(VECTOR, MATRIX, types.UniTuple(VECTOR, 2), VECTOR, VECTOR, MASK, VECTOR, VECTOR),
    *(F8, F8, F8),
)
def reacquire(
    x: FloatArray,
    p: FloatArray,
    lost: LostState,
    innovation: FloatArray,
    variance: FloatArray,
    usable: np.ndarray,
    measurements: FloatArray,
    measurement_variance: FloatArray,
    weight: float,
    sigmas: float,
    friction_variance: float,
) -> tuple[FloatArray, FloatArray, LostState, int]:
    """Take again the wheels the filter has lost (:meth:`railobs.observers.ekf_mu.EkfMu._correct`):
    per used wheel speed (the first four), the running mean ``m`` of ``r / sqrt(S)`` with
    ``weight`` and its variance per unit of the noise's, ``v <- (1 - w)^2 v + w^2``; a wheel whose
    ``m^2 > sigmas^2 v`` starts again from its measurement, with the measurement's variance
    and no correlation, and its friction's variance at least ``friction_variance``.
    Returns the state, the covariance, the new running means and how many wheels were taken."""
    mean, share = lost[0].copy(), lost[1].copy()
    x_new, p_new = x.copy(), p.copy()
    taken = 0
    for i in range(4):
        if not usable[i]:
            continue
        mean[i] += weight * (innovation[i] / math.sqrt(variance[i]) - mean[i])
        share[i] = (1.0 - weight) ** 2 * share[i] + weight * weight
        if mean[i] * mean[i] <= sigmas * sigmas * share[i]:
            continue
        friction = SPEEDS + i
        kept = p_new[friction, friction]
        for k in range(STATES):
            p_new[i, k] = p_new[k, i] = 0.0
            p_new[friction, k] = p_new[k, friction] = 0.0
        x_new[i] = measurements[i]
        p_new[i, i] = measurement_variance[i]
        p_new[friction, friction] = max(kept, friction_variance)
        mean[i] = 0.0
        taken += 1
    return x_new, p_new, (mean, share), taken


@compiled(
    *(MATRIX, MATRIX, VECTOR, VECTOR, MASK, F8, types.UniTuple(F8, 2), F8, types.boolean[::1])
)
def detect_changes(
    p: FloatArray,
    window: FloatArray,
    innovation: FloatArray,
    variance: FloatArray,
    usable: np.ndarray,
    weight: float,
    thresholds: tuple[float, float],
    friction_variance: float,
    changed: np.ndarray,
) -> None:
    """The change test (:meth:`railobs.observers.ekf_mu.EkfMu._detect_changes`): per used
    speed (the four wheels', the roller's), the running mean ``m`` of ``r / sqrt(S)`` with
    ``weight`` and its variance per unit of the noise's, ``v``, as :func:`reacquire`'s;
    ``m^2 / v`` is chi-square with one degree of freedom while the innovations are the
    model's. Where it exceeds ``thresholds[0]`` that wheel (every wheel, for the roller) has
    changed; where it exceeds ``thresholds[1]`` too, their frictions' variances are raised
    to at least ``friction_variance`` (the diagonal only: ``P`` stays positive definite) and
    ``m`` starts again from 0. In place: ``p``, ``window`` (its rows ``m`` and ``v``; both
    copies the caller made, so that what a snapshot holds is never mutated) and ``changed``,
    set where a wheel changed (the caller's, for both windows to mark)."""
    mean, share = window[0], window[1]
    for i in range(SPEEDS):
        if not usable[i]:
            continue
        mean[i] += weight * (innovation[i] / math.sqrt(variance[i]) - mean[i])
        share[i] = (1.0 - weight) ** 2 * share[i] + weight * weight
        standoff = mean[i] * mean[i] / max(share[i], 1e-300)
        if standoff <= thresholds[0]:
            continue
        reset = standoff > thresholds[1]
        if reset:
            mean[i] = 0.0
        for wheel in range(4) if i == 4 else range(i, i + 1):
            changed[wheel] = True
            if reset:
                friction = SPEEDS + wheel
                p[friction, friction] = max(p[friction, friction], friction_variance)


@compiled()
def _edge_std(
    x: FloatArray,
    contacts: FloatArray,
    constants: FloatArray,
    i: int,
    slip: float,
    shift: float,
) -> float:
    """The friction's deviation from where contact ``i`` works: the friction the force would
    need at a slip ``shift`` (``2 sigma_w``, :data:`SLIP_SIGN_MARGIN`) nearer 0, whose sign
    is known, ``mu + (|Fx| - |Fx(w')|) / |dFx/dmu0(w')|``, off the estimate by twice this
    (at most 1; 0 where that slip gives the force already)."""
    polach = (constants[5], constants[6], constants[7], constants[8], constants[9], constants[10])
    nearer = slip - shift if slip > 0.0 else slip + shift
    v = constants[1] * x[4]
    force, _, _, d_mu = contact_point(nearer, v, constants[4], x[SPEEDS + i], polach)
    missing = abs(contacts[i, 0]) - abs(force)
    if missing <= 0.0:
        return 0.0
    return min(missing / max(abs(d_mu), 1e-9), 1.0) / 2.0


AT_LIMIT_SHARE = 0.5
"""A contact is at its friction's limit where the friction sets more than this share of its
force (``s``, :func:`predict`; **assumed**)."""


@compiled()
def _grips_beyond_its_limit(
    contacts: FloatArray, x: FloatArray, lost: LostState, i: int, slip: float, sigmas: float
) -> bool:
    """Whether wheel ``i``, at its friction's limit, slips less than the limit lets it: its
    innovations' running mean over ``T_lost`` (:func:`reacquire`) stands off 0 by more than
    ``sigmas`` of its noise-only deviation, on the side of a smaller slip."""
    force = abs(contacts[i, 0])
    if force <= 0.0 or abs(contacts[i, 3]) * x[SPEEDS + i] <= AT_LIMIT_SHARE * force:
        return False
    mean, variance = lost[0][i], lost[1][i]
    standoff = mean / math.sqrt(max(variance, 1e-12))
    return standoff * math.copysign(1.0, slip) < -sigmas


@compiled(
    *(MATRIX, F8, VECTOR, VECTOR, MATRIX, VECTOR, VECTOR, VECTOR, VECTOR, VECTOR),
    *(types.UniTuple(F8, 2), types.UniTuple(VECTOR, 2), types.UniTuple(F8, 2), VECTOR, MASK),
    VECTOR,
)
def estimate_std(
    p: FloatArray,
    consistency_factor: float,
    excess: FloatArray,
    unheld_variance: FloatArray,
    contacts: FloatArray,
    x: FloatArray,
    mean_mu: FloatArray,
    constants: FloatArray,
    load_ratio: FloatArray,
    load_std_rel: FloatArray,
    radii: tuple[float, float],
    lost: LostState,
    grip: tuple[float, float],
    radius_slip_std: FloatArray,
    changing: np.ndarray,
    friction_lag: FloatArray,
) -> FloatArray:
    """``sigma`` of every estimate (the equations: :meth:`railobs.observers.ekf_mu.EkfMu._std`):
    the five speeds, the four frictions, the four creep forces, the roller's surface speed;
    ``unheld_variance`` is what each speed's variance holds beyond ``P``'s and the excess,
    ``mean_mu`` each friction's running mean over ``T_mu``; per wheel, ``load_ratio`` is
    ``F_z`` nominal over the load the friction is published for and ``load_std_rel`` that
    load's relative uncertainty; ``radii`` is ``(r_W, r_R)``; ``lost`` the lost wheels' rule's
    running means (:func:`reacquire`) and ``grip`` ``(sigmas, sigma_prior)``: a friction
    whose wheel grips beyond its limit (:func:`_grips_beyond_its_limit`) gains
    ``sigma_prior``; ``radius_slip_std`` is the slip velocity each wheel's radius may be off
    by, ``r_W omega sigma_c`` (:mod:`~railobs.observers.radius`), part of its slip's deviation
    (so of the edge's shift) and of its force's, ``|dFx/dw|`` times it; a friction whose
    wheel's change test fired within the hold (``changing``, :func:`detect_changes`) gains
    ``sigma_prior`` too, and its force ``sigma_prior`` along ``dFx/dmu0``; ``friction_lag``
    is how far each friction may lag the track's
    (:meth:`railobs.observers.ekf_mu.EkfMu._friction_lag`), part of its deviation and, along
    ``dFx/dmu0``, of the force's: at the limit the force is the friction's, lagging as far."""
    r_wheel, r_roller = radii
    grip_sigmas, prior = grip
    scale = consistency_factor * consistency_factor
    sigma = np.empty(14)
    for i in range(SPEEDS):
        sigma[i] = math.sqrt(p[i, i] * scale + excess[i] * excess[i] + unheld_variance[i])
    for i in range(4):
        published = load_ratio[i] * x[SPEEDS + i]
        load = load_std_rel[i] * published
        slip, filtered_slip_std = slip_and_std(x, p, scale, i, radii)
        shown_slip = math.hypot(r_wheel * excess[i], r_roller * excess[4])
        slip_std = math.hypot(math.hypot(filtered_slip_std, shown_slip), radius_slip_std[i])
        shift = SLIP_SIGN_MARGIN * slip_std
        sign_known = abs(slip) > shift
        edge = _edge_std(x, contacts, constants, i, slip, shift) if sign_known else 1.0
        moved = x[SPEEDS + i] - mean_mu[i]
        lag = friction_lag[i]
        filtered = p[SPEEDS + i, SPEEDS + i] * scale + edge * edge + moved * moved + lag * lag
        if changing[i] or _grips_beyond_its_limit(contacts, x, lost, i, slip, grip_sigmas):
            filtered += prior * prior
        seen = load_ratio[i] * load_ratio[i] * filtered
        sigma[5 + i] = math.sqrt(seen + load * load)
        index = (i, 4, SPEEDS + i)
        g = (
            r_wheel * contacts[i, 1],
            r_roller * (contacts[i, 2] - contacts[i, 1]),
            contacts[i, 3],
        )
        variance = 0.0
        for a in range(3):
            for b in range(3):
                variance += g[a] * p[index[a], index[b]] * scale * g[b]
        shown = math.hypot(
            math.hypot(g[0] * excess[i], g[1] * excess[4]), contacts[i, 1] * radius_slip_std[i]
        )
        shown = math.hypot(shown, contacts[i, 3] * friction_lag[i])
        if changing[i]:
            shown = math.hypot(shown, contacts[i, 3] * prior)
        if not sign_known:  # near standstill: any force within +-|Fx|
            shown = math.hypot(shown, contacts[i, 0])
        sigma[9 + i] = math.sqrt(variance + shown * shown)
    sigma[13] = r_roller * sigma[4]
    return sigma


@compiled(
    *(MATRIX, F8, VECTOR, VECTOR, F8, VECTOR, MATRIX, VECTOR, VECTOR, VECTOR, VECTOR, VECTOR),
    *(types.UniTuple(F8, 2), types.UniTuple(VECTOR, 2), types.UniTuple(F8, 2), F8, VECTOR, VECTOR),
    *(VECTOR, F8, VECTOR),
)
def published_std(
    p: FloatArray,
    consistency_factor: float,
    excess: FloatArray,
    passed_noise: FloatArray,
    lag_s: float,
    rates: FloatArray,
    contacts: FloatArray,
    x: FloatArray,
    mean_mu: FloatArray,
    constants: FloatArray,
    load_ratio: FloatArray,
    load_std_rel: FloatArray,
    radii: tuple[float, float],
    lost: LostState,
    grip: tuple[float, float],
    wheel_radius_m: float,
    radius_scale: FloatArray,
    radius_std: FloatArray,
    since_change_s: FloatArray,
    change_time_s: float,
    friction_lag: FloatArray,
) -> FloatArray:
    """Every published ``sigma`` (:meth:`railobs.observers.ekf_mu.EkfMu._std`): the speeds'
    variance beyond ``P``'s and the excess, ``passed_noise + (T_lag domega/dt)^2``; each
    wheel's radius's slip, ``r_W |omega| sigma_c``; the change test's hold
    (``since_change_s < change_time_s``); :func:`estimate_std` on them; then each wheel's own
    speed's, ``hypot(sigma / (1 + c), |omega| / (1 + c) sigma_c)``, and the radius
    corrections' ``sigma_c`` after the rest."""
    unheld = np.empty(SPEEDS)
    for i in range(SPEEDS):
        lag = lag_s * rates[i]
        unheld[i] = passed_noise[i] + lag * lag
    radius_slip_std, changing = np.empty(4), np.empty(4, dtype=np.bool_)
    for i in range(4):
        radius_slip_std[i] = wheel_radius_m * abs(x[i]) * radius_std[i]
        changing[i] = since_change_s[i] < change_time_s
    sigma = estimate_std(
        p,
        consistency_factor,
        excess,
        unheld,
        contacts,
        x,
        mean_mu,
        constants,
        load_ratio,
        load_std_rel,
        radii,
        lost,
        grip,
        radius_slip_std,
        changing,
        friction_lag,
    )
    published = np.empty(sigma.size + 4)
    published[: sigma.size] = sigma
    for i in range(4):
        wheel = abs(x[i]) / radius_scale[i]
        published[i] = math.hypot(sigma[i] / radius_scale[i], wheel * radius_std[i])
        published[sigma.size + i] = radius_std[i]
    return published
