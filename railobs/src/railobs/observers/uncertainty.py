"""How far each estimate can be trusted: its standard deviation, and the limit of a valid one.

Every observer reports a standard deviation ``sigma`` beside each estimate
(:attr:`railobs.observers.base.Estimate.std`); an estimate is valid only while
its ``sigma`` is within the limit of its kind (:func:`std_limits`), so a
controller reading the Valid bit and a monitor reading ``sigma`` see one signal.
The pieces the observers build their ``sigma`` from:

- :class:`Spread`: the running RMS of a quantity over ``T_c``. For an
  observer without a covariance, a measured quantity's ``sigma`` is the running
  RMS of its output error.
- :class:`Consistency`: a filter's standard deviations come from its
  covariance, scaled by a factor ``c >= 1`` that its innovations earn, plus
  the part of each output error that is not noise. A forged or faulty
  channel, a slip taking off, or a model the vehicle has left (a wheel load, a
  mass) raises them and with them ``sigma``.
- :func:`passed_noise`: a filter that trusts a sensor more than the sensor deserves passes
  the sensor's real noise on to its estimate, beyond what its covariance says:
  ``K^2 max(0, <r^2>_long - P^- - (T_lag domega/dt)^2 - Z)`` per measured quantity,
  with ``K = P^- / (P^- + Z)`` (the roller's encoder 3x noisier than its ``Z``, the
  estimate following it at ``K`` ~1).
- :class:`SensorNoise`: what a sensor's noise is, learnt from its own samples rather than
  told (an encoder 3x noisier than its ``Z`` makes a filter follow the noise, and its
  friction states with it): a sample's second difference against the two before it,
  ``d = y_k - 2 y_{k-1} + y_{k-2}``, has variance ``6 sigma^2`` for white noise
  ``sigma``, whatever the model; the truth's own share, ``h^2 (d^2y/dt^2) h^2``, is a
  hundredth of it at an encoder's 2 ms except where a slip jumps. The variance is the
  running mean of ``d^2 / 6`` over ``T_long``, a plain mean over the first samples, each
  term at most ``3^2`` times the variance so far (a jump of the truth counts as 3 sigma).
- :class:`FrictionConfidence`: a friction coefficient is seen only through the
  force it limits. With ``s = (dFx/dmu0) / F_z`` the contact's sensitivity
  (0 while coasting or at small slip, 1 in full slide), the observed share
  ``W`` is its square's running mean over ``T_mu``, and

  .. math::

      \\sigma_\\mu^2 = \\sigma_W^2
          + \\min\\Big(\\frac{|\\delta F|}{|\\partial F_x / \\partial\\mu_0|},
                  \\sigma_{prior}\\Big)^2
          + (\\hat\\mu - \\bar\\mu)^2 + (\\hat\\mu\\,\\epsilon_{F_z})^2

  with ``sigma_prior`` the belief's uncertainty, ``sigma_seen`` the
  estimate's at full use, ``delta F`` the force error the speeds' output
  error shows (a friction the estimate has not caught up with makes the wheel
  slip otherwise than modelled), ``mu_bar`` the estimate's
  own running mean over ``T_mu`` (an estimate on its way to a new friction
  lags it by about as much as it has moved lately) and ``epsilon_Fz`` the
  wheel load's relative uncertainty (a load the model does not know reads as
  friction). The mean ``W`` is the share of friction used over ``T_mu``: a
  stretch of coasting makes the friction not observable now. ``sigma_W`` is what
  that share leaves of the belief's uncertainty. An estimator that holds what it
  has seen (pe-pi's integral; disturbance-kf's regression back to the belief
  takes 5 s, and its covariance grows meanwhile) keeps the information it
  gathered, ``sigma_W^-2 = sigma_prior^-2 + W sigma_seen^-2``. One that returns
  to its belief within about ``T_mu`` where the output error does not hold it off
  (ekf-pe's ``belief_return_s``, 1 s) is, over ``T_mu``, the belief in the share
  ``1 - W`` and what it has seen in ``W``: ``sigma_W = (1 - W) sigma_prior + W
  sigma_seen``; a contact used half the time is not known to better than half the
  belief's uncertainty.
- :class:`TorqueStepLag`: what a wheel filter with a random-walk acceleration leaves out
  while a slide protection steps the torque. A step moves a sliding wheel's acceleration by
  ``n_g dT / J`` at once, and ``F = (n_g T - J alpha) / R`` with it, while the filter takes
  the step on only over its lag ``T_lag``: the latest step ``T - T_fast`` (``T_fast`` the
  torque's running mean over ``T_fast``) is what ``F`` may be off by, ``(n_g / J) |T - T_fast|
  T_lag`` what the wheel's speed may, and ``alpha_rate T_lag`` (the filter's acceleration's
  change per correction, over ``T_fast``) what the acceleration may.
- :class:`DriftBound`: an estimate that follows its model, not its
  measurements, drifts as far as the model is wrong. With the model's
  acceleration off by at most ``epsilon_a |a| + epsilon_0`` (a mass not told:
  ``epsilon_a = 2 sigma_M / M``) and the estimator's slowest error mode
  decaying at ``lambda``, the error's ``2 sigma`` bound follows
  ``db/dt = -lambda b + epsilon_a |a| + epsilon_0``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Generic, TypeVar

import numpy as np
from numba import types

from railobs.arrays import FloatArray
from railobs.compiled import compiled
from railobs.config import bounds
from railobs.observers.step_kernel import F8, MASK, VALUES

VECTOR = types.float64[:]
MATRIX = types.float64[:, ::1]


@dataclass(frozen=True)
class UncertaintySettings:
    """What a valid estimate promises, and the assumptions behind every ``sigma``."""

    max_speed_std_rel: float = field(default=0.015, metadata=bounds(gt=0, le=1.0))
    """A speed is valid while ``sigma`` is at most this share of it (**assumed**: ``2 sigma``
    within paper 3's 3 % target) ..."""
    speed_std_floor_mps: float = field(default=0.04, metadata=bounds(gt=0))
    """... or at most this, m/s (rad/s for angular speeds), near standstill: 1.5 % of
    10 km/h, where the 3 % target starts, so a valid speed keeps it there too."""
    max_mu_std: float = field(default=0.02, metadata=bounds(gt=0, le=1.0))
    """A friction coefficient is observable now while ``sigma`` is at most this: the friction
    target, a mean error of at most 0.02 wherever it is observable (a calibrated estimate's
    mean error is 0.8 sigma)."""
    max_force_std_rel: float = field(default=0.25, metadata=bounds(gt=0))
    """A creep force is valid while ``sigma`` is at most this share of it ..."""
    force_std_floor_share: float = field(default=0.02, metadata=bounds(gt=0))
    """... or at most this share of the wheel load, near zero force (**assumed**)."""
    max_correction_std: float = field(default=0.05, metadata=bounds(gt=0))
    """A dimensionless correction (pad friction) is valid while ``sigma`` is at most this."""
    max_radius_correction_std: float = field(default=5e-4, metadata=bounds(gt=0, le=0.1))
    """A wheel's radius correction is valid (learnt) while ``sigma`` is at most this: within
    0.1 % as ``2 sigma`` (:mod:`.radius`)."""
    wheel_radius_std_rel: float = field(default=0.005, metadata=bounds(gt=0, le=0.1))
    """``sigma_prior``: how far a wheel's radius may be off the model's until it is learnt
    (**assumed**: +-1 % as ``2 sigma``, wear between two measurements of the wheel)."""
    running_rms_time_s: float = field(default=0.5, metadata=bounds(gt=0))
    """``T_c``: the time constant of every running RMS (**assumed**) ..."""
    sudden_change_time_s: float = field(default=0.05, metadata=bounds(gt=0))
    """... but ``T_fast``, the recent output error's (**assumed**) ..."""
    usual_innovation_time_s: float = field(default=5.0, metadata=bounds(gt=0))
    """... against ``T_long``, what a channel's innovations usually are (**assumed**) ..."""
    lasting_excess_time_s: float = field(default=60.0, metadata=bounds(gt=0))
    """... which learns from innovations in excess only over ``T_stuck`` (**assumed**)."""
    mu_prior_std: float = field(default=0.1, metadata=bounds(gt=0))
    """``sigma_prior``: how far the friction belief may be off (**assumed**: +-0.1)."""
    mu_seen_std: float = field(default=0.01, metadata=bounds(gt=0))
    """``sigma_seen``: the friction estimate's deviation while the contact uses all of it."""
    mu_memory_s: float = field(default=1.0, metadata=bounds(gt=0))
    """``T_mu``: how long a stretch of force keeps the friction observed (**assumed**)."""
    wheel_load_std_rel: float = field(default=0.176, metadata=bounds(ge=0, le=0.5))
    """``epsilon_Fz``: the relative uncertainty a wheel load the model does not know gives a
    friction estimate (**assumed**: the load within +-15 % with the vehicle's). A load
    ``(1 + delta) F_z`` reads as the friction ``(1 + delta) mu``, the estimate off by up to
    ``0.15 / 0.85 = 17.6 %`` of itself, and the whole bound is one ``sigma``: the error is a
    bias for the whole run, not noise that averages out, so a mean error within 0.02 where
    the friction is flagged observable (``sigma <= max_mu_std``) needs the bias itself
    within it. So above ``mu`` ~0.11 the friction is never known to 0.02 from speeds alone.
    Taken as ``2 sigma`` (8.8 %), it was flagged observable up to ~0.23 and off by up to
    0.034 there over the sweep."""
    measured_load_std_rel: float = field(default=0.01, metadata=bounds(ge=0, le=0.5))
    """... and a wheel load its wheel module's load cell measures (**assumed**: calibrated to
    1 % of its load)."""
    mass_std_rel: float = field(default=0.125, metadata=bounds(ge=0, le=0.5))
    """``sigma_M / M``: the vehicle mass's relative uncertainty (**assumed**: +-25 % with its
    load, as ``2 sigma``; at +-20 %, trains 21 and 25 % lighter than the model's, slipping
    from the start, had their vehicle speed covered on 19 and 57 % of the run)."""
    resistance_std_mps2: float = field(default=0.005, metadata=bounds(ge=0))
    """``epsilon_0``: the running resistance's uncertainty as a deceleration (**assumed**)."""


def running_mean_weight(dt_s: float, time_constant_s: float) -> float:
    """The new sample's weight in a first-order running mean: ``1 - exp(-dt / T)``."""
    return 1.0 - math.exp(-dt_s / time_constant_s)


TORQUE_FAST_S = 0.02
"""A torque's fast running mean, against its sensor's noise: ``T - T_fast`` is its latest
step."""


Value = TypeVar("Value", float, FloatArray)
"""One wheel's value, or an array of several wheels'."""


class TorqueStepLag(Generic[Value]):
    """A wheel filter's torques' fast running mean and its acceleration's rate of change, one
    wheel's (floats) or several's (arrays), for the terms a torque step adds to ``sigma``."""

    def __init__(self, zero: Value) -> None:
        self.state: tuple[Value | None, Value] = (None, zero)
        """``(T_fast, alpha_rate)``, rebound, never mutated, by every update: a reference is
        a snapshot. ``T_fast`` is ``None`` until the first torque, which is no step."""

    def take_torque(self, dt_s: float, torque_nm: Value) -> None:
        """Take the torque applied over the next ``dt_s``."""
        fast, rate = self.state
        if fast is None:
            fast = torque_nm
        self.state = (fast + running_mean_weight(dt_s, TORQUE_FAST_S) * (torque_nm - fast), rate)

    def take_correction(self, dt_s: float, alpha_before: Value, alpha_after: Value) -> None:
        """Take the acceleration's change by the filter's correction after ``dt_s``."""
        fast, rate = self.state
        change = (alpha_after - alpha_before) / dt_s
        self.state = (fast, rate + running_mean_weight(dt_s, TORQUE_FAST_S) * (change - rate))

    @property
    def torque_fast_nm(self) -> Value:
        """``T_fast`` (after the first torque)."""
        fast = self.state[0]
        assert fast is not None, "no torque taken yet"
        return fast

    @property
    def alpha_rate(self) -> Value:
        """The filter's acceleration's rate of change, ``alpha_rate``."""
        return self.state[1]

    def torque_step_nm(self, torque_nm: Value) -> Value:
        """The latest step, ``T - T_fast``."""
        return torque_nm - self.torque_fast_nm


class Spread:
    """The running RMS of output errors, per measured quantity, from ``initial_std``."""

    def __init__(self, initial_std: FloatArray, time_constant_s: float) -> None:
        self._time_constant_s = time_constant_s
        self.mean_square = np.square(np.asarray(initial_std, dtype=float))
        """Rebound, never mutated, by every update: a reference is a snapshot."""

    def update(self, errors: FloatArray, used: np.ndarray, dt_s: float) -> None:
        """Take the ``used`` quantities' errors after ``dt_s``."""
        self.mean_square = _spread_step(
            self.mean_square, errors, used, running_mean_weight(dt_s, self._time_constant_s)
        )

    @property
    def std(self) -> FloatArray:
        return np.sqrt(self.mean_square)


@compiled(VECTOR, VALUES, MASK, F8)
def _spread_step(
    mean_square: FloatArray, errors: FloatArray, used: np.ndarray, weight: float
) -> FloatArray:
    """:meth:`Spread.update`'s new mean squares, compiled: each used quantity's moved by
    ``weight`` towards its error's square."""
    moved = mean_square.copy()
    for i in range(moved.size):
        if used[i]:
            moved[i] += weight * (errors[i] * errors[i] - moved[i])
    return moved


CONSISTENCY_ROWS = (
    "normalised",
    "recent_normalised",
    "recent",
    "usual",
    "seen_s",
    "mean",
    "mean_noise_share",
    "excess",
)
"""The rows of a :class:`Consistency`'s state, a channel a column: the mean squares of the
normalised innovations over ``T_c`` and ``T_fast``, of the innovations over ``T_fast`` and
``T_long`` (what is usual), how long each channel has been seen, the innovations' mean over
``T_c``, that mean's variance per unit of the noise's, and the excess they give."""
NORMALISED, RECENT_NORMALISED, RECENT, USUAL, SEEN_S, MEAN, MEAN_NOISE_SHARE, EXCESS = range(8)
SETTLED_NORMALISED_RMS = 2.0
"""A converging filter has settled once its recent normalised innovations' RMS is at most
this (1 for a consistent filter; over 25 samples its scatter is +-30 %, **assumed**)."""
EXCESS_MARGIN = 2.0
"""How many times its usual mean square a channel's recent one must exceed to count."""
BIAS_MARGIN = 3.0
"""How many standard deviations of its scatter on noise alone the innovations' running mean
must be off 0 to count, by default (**assumed**; on pure noise a channel passes it 0.3 % of
the time)."""


class Consistency:
    """How far a filter's estimates of its measured quantities may be trusted, from the
    innovations ``r_i`` and their predicted variances ``S_ii``.

    - :attr:`factor`, ``c >= 1``, scales the covariance's standard deviations: the RMS of
      ``r_i / sqrt(S_ii)`` over ``T_c``, the largest over the channels (the states are
      coupled: one channel's error spreads to the others); 1 for a consistent filter.
    - :attr:`excess` is, per channel, the part of the output error that is not noise,
      the larger of two signs of it:

      .. math::

          e^2 = \\max\\big(0,\\; \\langle r^2\\rangle_{fast} - k \\langle r^2\\rangle_{long},\\;
                \\langle r\\rangle_c^2 - z^2 v \\langle r^2\\rangle_{long}\\big)

      The first: the recent innovations stand out from the channel's usual ones (over
      ``T_fast`` and ``T_long``; ``k`` = :data:`EXCESS_MARGIN` keeps the recent mean's own
      scatter out: over 25 samples of noise it is +-30 %). A filter whose noise model is
      looser than its sensors (paper 1's ``Z`` is ~20x the wheel encoders' variance) keeps
      its ``S`` large and trusts its model while a wheel's slip takes off, but the wheel's
      innovations jump against their own history within milliseconds. The second: the
      innovations' running mean over ``T_c`` is further from 0 than noise puts it (``v``
      that mean's variance per unit of the noise's, ``v <- (1 - w)^2 v + w^2`` with ``w``
      each sample's weight, ``w / (2 - w)`` at a steady rate; ``z`` the ``bias_margin``,
      :data:`BIAS_MARGIN` by default). A model the vehicle has left (a friction or a load the filter
      does not know) offsets the estimate by about as much, steadily, even where that
      offset hides in larger noise (a braked wheel near its friction's limit, encoders
      3x noisier than usual: the mean squares hardly move). The observer adds ``excess``
      to the measured quantity's ``sigma``.
    - :attr:`settled`: on every channel the RMS of ``r_i / sqrt(S_ii)`` over ``T_fast``
      is at most :data:`SETTLED_NORMALISED_RMS`, or at most its own RMS over ``T_c`` (a
      filter whose innovations are steadily larger than its ``S`` has ``c`` for them):
      the transient after a start or a reset has passed, and what remains ``c``
      covers. The observer waits for it (``Health.CONVERGING``) beside ``settle_s``.
    """

    def __init__(
        self, channels: int, settings: UncertaintySettings, bias_margin: float = BIAS_MARGIN
    ) -> None:
        self._bias_margin = bias_margin
        self._times_s = (
            settings.running_rms_time_s,
            settings.sudden_change_time_s,
            settings.usual_innovation_time_s,
            settings.lasting_excess_time_s,
        )
        state = np.zeros((len(CONSISTENCY_ROWS), channels))
        state[NORMALISED] = state[RECENT_NORMALISED] = 1.0
        self._state: FloatArray = state
        self.factor: float
        self.settled: bool
        self.factor, self.settled = _consistency_summary(state)

    def update(
        self, innovation: FloatArray, variance: FloatArray, used: np.ndarray, dt_s: float
    ) -> None:
        """``innovation`` and ``variance`` (``S_ii``) per channel; ``used`` the channels
        that have them this step."""
        state = self._state.copy()
        self.factor, self.settled = _consistency_step(
            state,
            np.asarray(innovation, dtype=float),
            np.asarray(variance, dtype=float),
            np.asarray(used, dtype=np.bool_),
            dt_s,
            self._times_s,
            self._bias_margin,
        )
        self._state = state

    @property
    def usual_mean_square(self) -> FloatArray:
        """``<r^2>_long`` per channel: what its innovations usually are (0 before any)."""
        return self._state[USUAL]

    @property
    def excess(self) -> FloatArray:
        return self._state[EXCESS]

    @property
    def state(self) -> FloatArray:
        """For a snapshot: the rows of :data:`CONSISTENCY_ROWS` (rebound, never mutated, by
        updates)."""
        return self._state

    @state.setter
    def state(self, value: FloatArray) -> None:
        self._state = value
        self.factor, self.settled = _consistency_summary(value)


@compiled(MATRIX)
def _consistency_summary(state: FloatArray) -> tuple[float, bool]:
    """:attr:`Consistency.factor` and :attr:`Consistency.settled` of a state (the class's
    equations; NaN as NumPy's reductions propagate it)."""
    largest = -math.inf
    settled = True
    for i in range(state.shape[1]):
        normalised = state[NORMALISED, i]
        if largest == largest and not normalised <= largest:  # NaN stays the largest
            largest = normalised
        limit = normalised
        if limit < SETTLED_NORMALISED_RMS**2:
            limit = SETTLED_NORMALISED_RMS**2
        settled = settled and state[RECENT_NORMALISED, i] <= limit
    factor = math.sqrt(largest)
    return (factor if factor != factor or factor > 1.0 else 1.0), settled


@compiled(MATRIX, VALUES, VALUES, MASK, F8, types.UniTuple(F8, 4), F8)
def _consistency_step(
    state: FloatArray,
    innovation: FloatArray,
    variance: FloatArray,
    used: np.ndarray,
    dt_s: float,
    times_s: tuple[float, float, float, float],
    bias_margin: float,
) -> tuple[float, bool]:
    """:meth:`Consistency.update` on ``state`` in place, compiled (on a few channels NumPy's
    per-call cost would be most of the work): each used channel's running means of
    ``(r / sqrt(S))^2`` over ``T_c`` and ``T_fast`` and of ``r^2`` over ``T_fast``, then of
    ``r^2`` over ``T_long`` while it is ordinary (seen for less than ``T_long``, or its recent
    mean square within :data:`EXCESS_MARGIN` of its usual one), else over ``T_stuck``; of
    ``r`` over ``T_c``, and that mean's variance per unit of the noise's; then every
    channel's excess, and the factor and whether settled (:func:`_consistency_summary`)."""
    rms_s, fast_s, usual_s, stuck_s = times_s
    rms_weight = 1.0 - math.exp(-dt_s / rms_s)
    fast_weight = 1.0 - math.exp(-dt_s / fast_s)
    for i in range(innovation.size):
        if used[i]:
            z = innovation[i] / math.sqrt(variance[i])
            square = innovation[i] * innovation[i]
            state[NORMALISED, i] += rms_weight * (z * z - state[NORMALISED, i])
            state[MEAN, i] += rms_weight * (innovation[i] - state[MEAN, i])
            state[MEAN_NOISE_SHARE, i] = (1.0 - rms_weight) ** 2 * state[
                MEAN_NOISE_SHARE, i
            ] + rms_weight**2
            state[RECENT_NORMALISED, i] += fast_weight * (z * z - state[RECENT_NORMALISED, i])
            state[RECENT, i] += fast_weight * (square - state[RECENT, i])
            state[SEEN_S, i] += dt_s
            ordinary = (
                state[SEEN_S, i] < usual_s or state[RECENT, i] <= EXCESS_MARGIN * state[USUAL, i]
            )
            usual_weight = 1.0 - math.exp(-dt_s / (usual_s if ordinary else stuck_s))
            state[USUAL, i] += usual_weight * (square - state[USUAL, i])
        beyond = state[RECENT, i] - EXCESS_MARGIN * state[USUAL, i]
        offset = (
            state[MEAN, i] * state[MEAN, i]
            - bias_margin**2 * state[MEAN_NOISE_SHARE, i] * state[USUAL, i]
        )
        larger = beyond if beyond != beyond or beyond >= offset else offset
        state[EXCESS, i] = math.sqrt(larger if larger != larger or larger >= 0.0 else 0.0)
    return _consistency_summary(state)


@compiled(VECTOR, VECTOR, VECTOR, VECTOR)
def passed_noise(
    prior_variance: FloatArray,
    measurement_noise: FloatArray,
    lag_variance: FloatArray,
    usual_mean_square: FloatArray,
) -> FloatArray:
    """The variance of the sensor noise beyond ``Z`` that each measured quantity's estimate
    passes on (the module's equation): ``P^-_ii``, ``Z_ii``, ``(T_lag domega/dt)^2`` and
    :attr:`Consistency.usual_mean_square` per channel."""
    passed = np.empty(prior_variance.size)
    for i in range(prior_variance.size):
        gain = prior_variance[i] / (prior_variance[i] + measurement_noise[i])
        unexplained = (
            usual_mean_square[i] - prior_variance[i] - lag_variance[i] - measurement_noise[i]
        )
        passed[i] = gain * gain * max(unexplained, 0.0)
    return passed


SENSOR_NOISE_ROWS = ("variance", "last", "before", "last_age_s", "count", "at_least_floor")
"""The rows of a :class:`SensorNoise`'s state, a channel a column: the learnt variance, the
last two samples, the last one's age, the samples counted, and the variance at least the
floor (what :attr:`SensorNoise.variance` gives)."""
NOISE_CLIP = 3.0
"""A sample's share of :class:`SensorNoise`'s variance is at most this many deviations."""


class SensorNoise:
    """Each channel's white-noise variance, from its samples' second differences (the
    module's equation), never below ``floor``."""

    def __init__(self, floor: FloatArray, time_constant_s: float) -> None:
        self._floor = np.array(floor, dtype=float)
        self._time_constant_s = time_constant_s
        state = np.full((len(SENSOR_NOISE_ROWS), self._floor.size), np.nan)
        state[0], state[4], state[5] = self._floor, 0.0, self._floor
        self.state = state

    def update(
        self, samples: FloatArray, ages_s: FloatArray, used: np.ndarray, dt_s: float
    ) -> None:
        """``samples`` and their ``ages_s`` per channel at a step of ``dt_s``; a sample is
        new where it is younger than the last one would be now (a held sample ages by
        ``dt_s``)."""
        state = self._state.copy()
        _sensor_noise_step(state, samples, ages_s, used, dt_s, self._time_constant_s, self._floor)
        self.state = state

    @property
    def state(self) -> FloatArray:
        """For a snapshot: the rows of :data:`SENSOR_NOISE_ROWS` (rebound, never mutated, by
        updates)."""
        return self._state

    @state.setter
    def state(self, value: FloatArray) -> None:
        self._state = value
        self.variance: FloatArray = value[5]
        """Per channel: the learnt variance, at least the floor."""


@compiled(MATRIX, VALUES, VALUES, MASK, F8, F8, VALUES)
def _sensor_noise_step(
    state: FloatArray,
    samples: FloatArray,
    ages_s: FloatArray,
    used: np.ndarray,
    dt_s: float,
    time_constant_s: float,
    floor: FloatArray,
) -> None:
    """:meth:`SensorNoise.update` on ``state`` (a copy) in place, compiled: per new sample of
    a used channel, ``d^2 / 6`` (at most :data:`NOISE_CLIP` squared times the variance) into
    the running mean, whose weight is ``1 / n`` over the first ``n`` samples, then
    ``1 - exp(-gap / T)`` with ``gap`` the time since the sample before; then each variance at
    least its ``floor``."""
    variance, last, before, last_age_s, count = state[0], state[1], state[2], state[3], state[4]
    for i in range(samples.size):
        if used[i]:
            held_age_s = last_age_s[i] + dt_s  # NaN before the first sample: that one is new
            last_age_s[i] = ages_s[i]
            if not ages_s[i] >= held_age_s - 0.5 * dt_s:  # a NaN held age: new
                if not math.isnan(before[i]):
                    curvature = samples[i] - 2.0 * last[i] + before[i]
                    square = min(curvature * curvature / 6.0, NOISE_CLIP * NOISE_CLIP * variance[i])
                    count[i] += 1.0
                    gap_s = max(held_age_s - ages_s[i], 0.0)
                    weight = max(1.0 - math.exp(-gap_s / time_constant_s), 1.0 / count[i])
                    variance[i] += weight * (square - variance[i])
                before[i], last[i] = last[i], samples[i]
        else:
            last_age_s[i] += dt_s
        state[5, i] = (
            variance[i] if variance[i] >= floor[i] or variance[i] != variance[i] else floor[i]
        )


class FrictionConfidence:
    """``sigma_mu`` per contact from the share of friction each has used lately."""

    def __init__(
        self, mu: FloatArray, settings: UncertaintySettings, *, returns_to_belief: bool
    ) -> None:
        self._settings = settings
        self.returns_to_belief = returns_to_belief
        """Whether the estimate returns to its belief where it is not held off (the module's
        ``sigma_W``)."""
        self._state = np.stack((np.zeros(len(mu)), np.array(mu, dtype=float)))

    @property
    def observed_share(self) -> FloatArray:
        """``W`` per contact: its sensitivity's square's running mean over ``T_mu``."""
        return self._state[0]

    @property
    def mean_mu(self) -> FloatArray:
        """``mu_bar`` per contact: the estimate's running mean over ``T_mu``."""
        return self._state[1]

    @property
    def state(self) -> FloatArray:
        """For a snapshot: :attr:`observed_share` and :attr:`mean_mu`, a row each (rebound,
        never mutated, by updates)."""
        return self._state

    @state.setter
    def state(self, value: FloatArray) -> None:
        self._state = value

    def update(self, sensitivity: FloatArray, mu: FloatArray, dt_s: float) -> None:
        """``sensitivity``: ``(dFx/dmu0) / F_z`` per contact at this step; ``mu`` the
        estimate after it."""
        state = self._state.copy()
        friction_confidence_step(
            state,
            np.asarray(sensitivity, dtype=float),
            np.asarray(mu, dtype=float),
            running_mean_weight(dt_s, self._settings.mu_memory_s),
        )
        self._state = state

    @property
    def stds(self) -> tuple[float, float, float]:
        """``(sigma_prior, sigma_seen, epsilon_Fz)``, as :func:`friction_std` takes them."""
        s = self._settings
        return s.mu_prior_std, s.mu_seen_std, s.wheel_load_std_rel

    def std(self, mu: FloatArray, force_error_n: FloatArray, d_mu_n: FloatArray) -> FloatArray:
        """``force_error_n``: the creep force's error the speeds' innovations show, and
        ``d_mu_n`` its sensitivity to the friction, ``dFx/dmu0``, per contact."""
        return friction_std(
            self.observed_share,
            self.mean_mu,
            np.asarray(mu, dtype=float),
            np.asarray(force_error_n, dtype=float),
            np.asarray(d_mu_n, dtype=float),
            self.stds,
            self.returns_to_belief,
        )


@compiled(MATRIX, VALUES, VALUES, F8)
def friction_confidence_step(
    state: FloatArray, sensitivity: FloatArray, mu: FloatArray, weight: float
) -> None:
    """:meth:`FrictionConfidence.update` on its ``state`` (a copy: it is never mutated) in
    place, compiled, with ``weight`` its running means' (over ``T_mu``): each contact's
    observed share moved by ``weight`` towards ``min(s^2, 1)``, its mean towards ``mu``."""
    for i in range(mu.size):
        seen = sensitivity[i] * sensitivity[i]
        if seen > 1.0:  # as NumPy's minimum: NaN stays NaN
            seen = 1.0
        state[0, i] += weight * (seen - state[0, i])
        state[1, i] += weight * (mu[i] - state[1, i])


@compiled(VECTOR, VECTOR, VECTOR, VECTOR, VECTOR, types.UniTuple(F8, 3), types.boolean)
def friction_std(
    observed_share: FloatArray,
    mean_mu: FloatArray,
    mu: FloatArray,
    force_error_n: FloatArray,
    d_mu_n: FloatArray,
    stds: tuple[float, float, float],
    returns_to_belief: bool,
) -> FloatArray:
    """:class:`FrictionConfidence`'s ``sigma_mu`` per contact, compiled (the module's
    equation); ``stds`` is :attr:`FrictionConfidence.stds`."""
    prior, seen, load_rel = stds
    sigma = np.empty(mu.size)
    for i in range(mu.size):
        share = observed_share[i]
        if returns_to_belief:
            seen_so_far = (1.0 - share) * prior + share * seen
            from_share = seen_so_far * seen_so_far
        else:
            from_share = 1.0 / (1.0 / (prior * prior) + share / (seen * seen))
        shown = min(abs(force_error_n[i]) / max(abs(d_mu_n[i]), 1e-9), prior)
        lag = mu[i] - mean_mu[i]
        load = mu[i] * load_rel
        sigma[i] = math.sqrt(from_share + shown * shown + lag * lag + load * load)
    return sigma


def mass_ratio_std(mass_std_rel: float) -> float:
    """``sigma_theta`` for ``theta = M_0 / M`` with ``M`` within ``+-2 sigma_M``: the band
    ``[1 / (1 + 2 sigma_M), 1 / (1 - 2 sigma_M)]`` reaches ``2 sigma_M / (1 - 2 sigma_M)``
    above 1 (a train 25 % lighter accelerates 33 % faster)."""
    return mass_std_rel / max(1.0 - 2.0 * mass_std_rel, 0.05)


class DriftBound:
    """The ``2 sigma`` bound ``b`` of a model-following estimate's drift: a model whose mass
    is ``M_0`` gets the acceleration ``M_0 / M`` times wrong, by up to
    ``2 sigma_theta`` (:func:`mass_ratio_std`) of it."""

    def __init__(self, decay_per_s: float, settings: UncertaintySettings) -> None:
        self._decay_per_s = decay_per_s
        self._per_acceleration = 2.0 * mass_ratio_std(settings.mass_std_rel)
        self._floor_mps2 = settings.resistance_std_mps2
        self.bound = 0.0

    def update(self, acceleration: float, dt_s: float) -> None:
        growth = self._per_acceleration * abs(acceleration) + self._floor_mps2
        self.bound = self.bound * math.exp(-self._decay_per_s * dt_s) + growth * dt_s

    @property
    def std(self) -> float:
        return self.bound / 2.0


def std_limits(
    names: tuple[str, ...], settings: UncertaintySettings, wheel_load_n: float
) -> tuple[FloatArray, FloatArray]:
    """``(floor, share)`` per estimate: valid while ``sigma <= max(floor, share * |value|)``.

    The kind is read from the name: ``mu_*`` friction, ``*_n`` force, ``*_radps`` and
    ``*_mps`` speed, ``adhesion_*`` a utilised adhesion (no limit of its own: it is valid
    while its force is, :mod:`.adhesion`), ``radius_correction_*`` a wheel's radius
    (:mod:`.radius`), anything else a dimensionless correction.
    """
    floor, share = np.empty(len(names)), np.zeros(len(names))
    for i, name in enumerate(names):
        if name.startswith("mu_"):
            floor[i] = settings.max_mu_std
        elif name.startswith("adhesion_"):
            floor[i] = math.inf
        elif name.startswith("radius_correction_"):
            floor[i] = settings.max_radius_correction_std
        elif name.endswith("_n"):
            floor[i] = settings.force_std_floor_share * wheel_load_n
            share[i] = settings.max_force_std_rel
        elif name.endswith(("_radps", "_mps")):
            floor[i] = settings.speed_std_floor_mps
            share[i] = settings.max_speed_std_rel
        else:
            floor[i] = settings.max_correction_std
    return floor, share
