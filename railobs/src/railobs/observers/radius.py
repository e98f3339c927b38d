"""Each wheel's effective radius, learnt while it rolls freely (as wheel slide protection does).

A wheel's radius is not the model's for long: it wears, and a reprofiled wheel is smaller. An
error of 1 % in it is a slip of 1 %, which the creep law reads as a friction far off. Per wheel,
the correction ``c = r / r_model - 1`` is learnt from samples taken while the wheel rolls
freely above ``min_speed_mps``: while the force its torque and inertia leave to the contact,
``F_k = (T - J domega/dt) / r`` (the wheel accelerating with the reference), is at most
``u_free`` of the least friction's and would take a slip ratio of at most ``s_free``
in the creep law's linear part (whose slope at no slip, ``dF_x/dw``, does not depend on the
friction):

.. math::

    c_k = \\frac{v_{ref} + w_k}{r_{model} \\, \\omega_k} - 1, \\qquad
    \\sigma_k^2 = \\frac{\\sigma_\\omega^2}{\\omega_k^2} + \\frac{\\sigma_v^2}{v_{ref}^2},

and while it rolls with the reference: its measured slip, at the radius learnt so far and over
``rolling_s``, within ``rolling_slip`` of the speed. Here ``v_ref`` is the reference's surface
speed (a roller rig's roller), ``w_k = F_k / (dF_x/dw)``
the slip velocity of that force and ``sigma`` the encoders' learnt noise. The force is bounded
from the wheel's torque and the reference's acceleration, not taken from the filter: with its
radius wrong a filter's slip, and the force it gives at that slip, is off by as much. Two running
sums of the samples' information weigh each by ``1 / sigma_k^2``, forgetting over
``memory_s`` and ``check_s`` of free rolling (each new sample scales them by
``lambda = exp(-gap / T)``):

.. math::

    I = \\sum \\lambda_k / \\sigma_k^2, \\quad S = \\sum \\lambda_k c_k / \\sigma_k^2, \\qquad
    c = \\frac{S}{I + 1 / \\sigma_{prior}^2}, \\quad
    \\sigma_c^2 = \\frac{1}{I + 1 / \\sigma_{prior}^2} + \\sigma_{floor}^2 .

The long sum is the correction, from the prior ``N(0, sigma_prior^2)``: before a wheel has
rolled freely its radius is the model's, to ``sigma_prior``. The short one checks it: where the
two differ by more than ``check_sigmas`` of their combined deviation, the radius has changed (a
wheel changed, a flat reprofiled, a calibration kept from another vehicle): both sums start
again, the radius the prior's, flagged not valid, until the next samples have learnt it anew
(a few hundred milliseconds of free rolling: a mix of the old radius and the new, taken over,
would have been trusted). ``sigma_floor`` is what the samples cannot average away: the
creep's share of ``w_k`` and the encoders' correlated errors.

An observer scales its wheels' measured speeds by ``1 + c`` (the speed the model's radius would
turn at) and publishes ``radius_correction_<wheel>`` with ``sigma_c``: valid once learnt to
``max_radius_correction_std``. That and ``sigma_prior`` (``wheel_radius_std_rel``) are
:class:`~railobs.observers.uncertainty.UncertaintySettings`. What depends on the radius (a slip,
a friction, a speed over ground from the wheel) carries ``sigma_c`` in its own sigma.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numba import types

from railobs.arrays import FloatArray
from railobs.compiled import compiled
from railobs.config import bounds
from railobs.observers.step_kernel import F8, INDICES, MASK, VALUES
from railobs.plants.base import radius_correction_name

__all__ = ["RadiusCalibration", "RadiusSettings", "WheelRadii", "radius_correction_name"]

RadiusState = tuple[FloatArray, FloatArray, FloatArray, FloatArray]
"""The long and the short sums, ``(I_long, S_long, I_short, S_short)``: rebound, never mutated."""


@dataclass(frozen=True)
class RadiusSettings:
    """How the wheels' radii are learnt (every value **assumed**)."""

    floor_std: float = field(default=3e-4, metadata=bounds(ge=0, le=0.01))
    """``sigma_floor``: what averaging the samples does not remove (at 1e-4, the running gear's
    learnt corrections lay 2-3 of their sigmas off on most ticks of the sweep's cases)."""
    free_utilisation: float = field(default=0.25, metadata=bounds(gt=0, le=1))
    """``u_free``: a freely rolling wheel's force is at most this share of the least friction's
    (``mu_min F_z``): whatever the friction, the contact is in its creep law's linear part,
    not saturated at a friction too low to carry more (a wheel slipping on 0.03 at a small
    torque would pass the slip's test alone)."""
    free_slip: float = field(default=3e-4, metadata=bounds(gt=0, le=0.01))
    """``s_free``: a wheel rolls freely while the slip its force would take in the creep law's
    linear part, ``|w_k| / v_ref``, is at most this (the creep stiffness is not known to better
    than ~30 %: what of ``w_k`` is off stays below ``sigma_floor``)."""
    rolling_slip: float = field(default=0.02, metadata=bounds(gt=0, le=0.2))
    """A wheel rolls with the reference only while its measured slip, over ``rolling_s``, is
    at most this share of the reference's speed (four prior sigmas: more than a radius is
    off, less than a wheel that slips; a wheel that slipped, coasting back to the reference's
    speed at a torque of 0, passes every test of its force on its way) ..."""
    rolling_s: float = field(default=0.05, metadata=bounds(gt=0))
    """... the running mean's time constant (over the encoders' noise, not the sample's: a
    sample's own noise would bias a test of it)."""
    min_speed_mps: float = field(default=0.5, metadata=bounds(gt=0))
    """Below this reference speed no sample is taken (the encoders' noise over the speed)."""
    memory_s: float = field(default=60.0, metadata=bounds(gt=0))
    """``T_long``: how long (of free rolling) the correction remembers."""
    check_s: float = field(default=1.0, metadata=bounds(gt=0))
    """``T_check``: the short sum's memory ..."""
    check_sigmas: float = field(default=5.0, metadata=bounds(gt=0))
    """... and how far off the long one it must be for the radius to have changed."""


class RadiusCalibration:
    """The radius corrections of ``wheels`` wheels, from ``N(0, prior_std^2)`` (module
    docstring)."""

    def __init__(self, wheels: int, settings: RadiusSettings, prior_std: float) -> None:
        self.settings = settings
        self._prior_information = 1.0 / prior_std**2
        zeros = np.zeros(wheels)
        self.state: RadiusState = (zeros, zeros, zeros, zeros)

    @property
    def state(self) -> RadiusState:
        """For a snapshot (rebound, never mutated, by updates)."""
        return self._state

    @state.setter
    def state(self, value: RadiusState) -> None:
        self._state = value
        self.correction, self.std = self._estimate(value)
        """Per wheel, ``c = r / r_model - 1`` and ``sigma_c``."""
        self.scale: FloatArray = 1.0 + self.correction
        """Per wheel, ``1 + c``: a measured wheel speed times this turns the model's radius."""

    def update(
        self, samples: FloatArray, variances: FloatArray, taken: np.ndarray, gaps_s: FloatArray
    ) -> None:
        """Take each wheel's sample ``c_k`` with variance ``sigma_k^2`` where ``taken``, the
        time since its sample before being ``gaps_s``; the other wheels' sums are kept."""
        if not taken.any():
            return
        s = self.settings
        long_information, long_sum, short_information, short_sum = self._state
        gaps = np.where(taken, gaps_s, 0.0)
        weight = np.where(taken, 1.0 / np.where(taken, variances, 1.0), 0.0)
        kept_long, kept_short = np.exp(-gaps / s.memory_s), np.exp(-gaps / s.check_s)
        long_information = kept_long * long_information + weight
        long_sum = kept_long * long_sum + weight * np.where(taken, samples, 0.0)
        short_information = kept_short * short_information + weight
        short_sum = kept_short * short_sum + weight * np.where(taken, samples, 0.0)
        changed = self._changed(long_information, long_sum, short_information, short_sum)
        if changed.any():  # learnt anew from the next samples, the prior's until then
            kept = ~changed
            long_information, long_sum = long_information * kept, long_sum * kept
            short_information, short_sum = short_information * kept, short_sum * kept
        self.state = (long_information, long_sum, short_information, short_sum)

    def _changed(
        self,
        long_information: FloatArray,
        long_sum: FloatArray,
        short_information: FloatArray,
        short_sum: FloatArray,
    ) -> np.ndarray:
        """Where the short sum, once it holds ``T_check`` worth of information at least as
        much as the prior's, is off the long one by more than ``check_sigmas``."""
        s = self.settings
        floor = s.floor_std**2
        long_information = long_information + self._prior_information
        short_information = short_information + self._prior_information
        off = short_sum / short_information - long_sum / long_information
        variance = 1.0 / long_information + 1.0 / short_information + 2.0 * floor
        full = short_information >= 2.0 * self._prior_information
        return np.asarray(full & (off * off > s.check_sigmas**2 * variance))

    def kept(self) -> tuple[FloatArray, FloatArray]:
        """``(c, sigma_c)`` per wheel from one state, for another thread to keep: an update
        rebinds the state, so this reads no half-updated one."""
        return self._estimate(self._state)

    def _estimate(self, state: RadiusState) -> tuple[FloatArray, FloatArray]:
        """``(c, sigma_c)`` per wheel from the long sum and the prior (module docstring)."""
        information = state[0] + self._prior_information
        return state[1] / information, np.sqrt(1.0 / information + self.settings.floor_std**2)

    def load(self, correction: FloatArray, std: FloatArray) -> None:
        """Start from a kept calibration: each wheel's ``c`` with ``sigma_c`` (at most the
        prior's; a NaN keeps the prior)."""
        known = np.isfinite(correction) & np.isfinite(std)
        variance = np.maximum(np.square(np.where(known, std, 1.0)) - self.settings.floor_std**2, 0)
        information = np.where(
            known, np.maximum(1.0 / np.maximum(variance, 1e-30) - self._prior_information, 0.0), 0
        )
        total = information + self._prior_information
        long_sum = np.where(known, np.where(known, correction, 0.0) * total, 0.0)
        zeros = np.zeros_like(information)
        self.state = (information, long_sum, zeros, zeros)


class WheelRadii:
    """The radius calibration of the wheels whose speeds are at ``wheels`` in an observer's
    measurements, against a reference speed: what an observer needs of :mod:`.radius`."""

    def __init__(
        self, wheels: tuple[int, ...], radius_m: float, settings: RadiusSettings, prior_std: float
    ) -> None:
        self._wheels = np.array(wheels, dtype=np.int64)
        self._radius_m = radius_m
        self.calibration = RadiusCalibration(len(wheels), settings, prior_std)
        self._slip_mps = np.full(len(wheels), np.nan)
        """Each wheel's measured slip velocity's running mean over ``rolling_s`` (from its
        first sample)."""

    def take(
        self,
        reference_mps: float,
        measurements: FloatArray,
        usable: np.ndarray,
        new_samples: tuple[np.ndarray, FloatArray],
        force_n: FloatArray,
        creep: tuple[float, FloatArray],
        variance_rel: Callable[[], FloatArray],
    ) -> None:
        """Learn from this step's new samples of the wheels that roll freely: the reference's
        surface speed (NaN: none now), the observer's measurements, which are usable and
        :meth:`~railobs.observers.base.Observer.new_samples`, each wheel's force ``F_k``,
        ``creep`` the creep law's slope at no slip (N per m/s) and each contact's least
        saturated force ``mu_min F_z``, and what gives each sample's relative variance (module
        docstring; called only when a wheel is taken)."""
        s = self.calibration.settings
        if not (math.isfinite(reference_mps) and abs(reference_mps) >= s.min_speed_mps):
            return
        slope, saturated_n = creep
        new, gaps_s = new_samples
        slip_mps, taken, samples = (
            self._slip_mps.copy(),
            np.empty(len(self._wheels), bool),
            np.empty(len(self._wheels)),
        )
        limits = (s.min_speed_mps, s.rolling_s, s.free_utilisation, s.free_slip, s.rolling_slip)
        count = _rolling_samples(
            reference_mps,
            self._radius_m,
            self._wheels,
            measurements,
            usable,
            new,
            gaps_s,
            force_n,
            slope,
            saturated_n,
            self.calibration.scale,
            limits,
            (slip_mps, taken, samples),
        )
        self._slip_mps = slip_mps
        if count:
            self.calibration.update(samples, variance_rel(), taken, gaps_s[self._wheels])

    def at_model_radius(self, measurements: FloatArray) -> FloatArray:
        """The measurements with each wheel's speed times ``1 + c``: the speed at which a wheel
        of the model's radius would roll as it does."""
        scaled = np.array(measurements, dtype=float)
        scaled[self._wheels] *= self.calibration.scale
        return scaled


@compiled(
    *(F8, F8, INDICES, VALUES, MASK, MASK, VALUES, VALUES, F8, VALUES, VALUES),
    *(
        types.UniTuple(F8, 5),
        types.Tuple((types.float64[::1], types.boolean[::1], types.float64[::1])),
    ),
)
def _rolling_samples(
    reference_mps: float,
    radius_m: float,
    wheels: np.ndarray,
    measurements: FloatArray,
    usable: np.ndarray,
    new: np.ndarray,
    gaps_s: FloatArray,
    force_n: FloatArray,
    slope: float,
    saturated_n: FloatArray,
    scale: FloatArray,
    limits: tuple[float, float, float, float, float],
    out: tuple[FloatArray, np.ndarray, FloatArray],
) -> int:
    """:meth:`WheelRadii.take`'s arithmetic, compiled (module docstring): per wheel (at
    ``wheels`` in the measurements) its measured slip's running mean, whether it rolls freely
    and its sample ``c_k``, into ``out`` (the running means, in place of the last ones; the
    mask; the samples); returns how many were taken. ``limits`` are ``(min_speed_mps,
    rolling_s, free_utilisation, free_slip, rolling_slip)``."""
    min_speed_mps, rolling_s, free_utilisation, free_slip, rolling_slip = limits
    slip_mean_mps, taken, samples = out
    count = 0
    for k in range(wheels.size):
        w = wheels[k]
        slip_mps = force_n[k] / max(slope, 1e-9)
        surface_mps = radius_m * measurements[w]
        fresh = usable[w] and new[w]
        if fresh:
            measured_slip = surface_mps * scale[k] - reference_mps
            weight = 1.0 - math.exp(-gaps_s[w] / rolling_s)
            before = slip_mean_mps[k] if math.isfinite(slip_mean_mps[k]) else measured_slip
            slip_mean_mps[k] = before + weight * (measured_slip - before)
        taken[k] = (
            fresh
            and abs(surface_mps) >= min_speed_mps
            and abs(force_n[k]) <= free_utilisation * saturated_n[k]
            and abs(slip_mps) <= free_slip * abs(reference_mps)
            and abs(slip_mean_mps[k]) <= rolling_slip * abs(reference_mps)
        )
        samples[k] = (reference_mps + slip_mps) / (surface_mps if taken[k] else 1.0) - 1.0
        count += taken[k]
    return count
