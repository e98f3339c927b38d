"""The traction and brake controllers a scenario drives its plant with (docs/model.md sec. 8).

They stand in for what a real vehicle's traction and brake control does, so
they belong to the simulator, not to the observers, which only see the
torque and pressure commands. They act on a reference: the plant's true speeds, the
estimates, or the fastest axle (:mod:`railobs_sim.speed_reference`).

- :class:`ReadhesionController`: the rule-based slip/slide control after
  Kadowaki et al. (2007). When a wheel's slip (or slide) velocity or its
  rate passes a threshold, the command for that wheel is cut by a factor;
  once the slip is back below the threshold the command is restored
  stepwise.
- :class:`SpeedLimiter`: a traction demand fades out over a band below a
  speed limit, and a braking torque fades out over a band above standstill,
  so that a wheel driven by a constant demand neither overspeeds nor turns
  backwards.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Protocol

import numpy as np

from railobs.arrays import FloatArray
from railobs.config import bounds
from railobs.observers.uncertainty import running_mean_weight

if TYPE_CHECKING:
    from railobs.plants import Plant


class Source(enum.StrEnum):
    """Where a slip control takes its speeds from."""

    TRUTH = "truth"
    ESTIMATES = "estimates"
    FASTEST_AXLE = "fastest-axle"
    SLOWEST_AXLE = "slowest-axle"


class Fallback(enum.StrEnum):
    """What a slip control on the estimates does while they are not valid."""

    HOLD = "hold"
    FASTEST_AXLE = "fastest-axle"


@dataclass(frozen=True)
class ReferenceSettings:
    """``[command.reference]``: where the slip and slide control takes its speeds from."""

    source: Source = Source.TRUTH
    fallback: Fallback = Fallback.FASTEST_AXLE
    """What the control does while the estimates are not valid."""
    observer: str | None = None
    """The observer behind ``estimates``; None: the plant's default."""
    rate_hz: float = field(default=500.0, metadata=bounds(ge=100.0, le=2000.0))
    """The observer's rate, as the gateway's."""
    deceleration_limit_mps2: float = field(default=1.2, metadata=bounds(gt=0))
    """How fast the fastest-axle reference may fall (rise) when every axle slides (slips):
    **assumed** a train's full braking on a dry rail."""
    wheel_filter_s: float = field(default=0.04, metadata=bounds(gt=0, le=1.0))
    """The fastest-axle reference's filter on each axle's measured speed (**assumed**)."""


@dataclass(frozen=True)
class Reading:
    """What the control sees now."""

    speed_mps: float
    wheel_speed_mps: FloatArray
    valid: bool
    source: Source
    """Where the speeds came from (an estimates reference's fallback says so)."""


class Reference(Protocol):
    def read(self, t_s: float, x: FloatArray) -> Reading: ...

    def record_step(self) -> None:
        """Take in the step the plant just made."""


class TruthReference:
    """The plant's true speeds."""

    def __init__(self, plant: Plant) -> None:
        self._plant = plant

    def read(self, t_s: float, x: FloatArray) -> Reading:
        del t_s
        return Reading(
            float(self._plant.reference_speed_mps(x)),
            self._plant.wheel_speed_mps(x),
            True,
            Source.TRUTH,
        )

    def record_step(self) -> None:
        return None


TRUSTED_RATE_S = 0.2
"""The time constant (s) of the running mean of how fast a trusted speed was changing."""


class LimitedAxleSpeed:
    """The fastest (braking) or slowest (traction) of the axles' speeds, moving from the last
    one it gave no faster than a limit (falling in braking, rising in traction): the reference
    of simple slide protection when every axle slides.

    The limit is ``limit_mps2``, or how fast the last trusted speed (:meth:`hold`) was
    changing, if that was faster: a train braking on a good rail at 1.8 m/s^2 when its
    estimates turn not valid does not slow to 1.2 m/s^2 at that moment, and a reference that
    did would read every axle as sliding."""

    def __init__(self, limit_mps2: float, *, braking: bool) -> None:
        self._limit = limit_mps2
        self._braking = braking
        self.last: tuple[float, float] | None = None
        """The last speed given and when, ``(t_s, speed_mps)``."""
        self._trusted: tuple[float, float] | None = None
        self._trusted_rate_mps2 = 0.0
        """How fast the trusted speed fell (braking) or rose (traction): a running mean over
        :data:`TRUSTED_RATE_S`."""

    def hold(self, t_s: float, speed_mps: float) -> None:
        """Take ``speed_mps`` as the last speed given (a trusted reference meanwhile)."""
        if self._trusted is not None and t_s > self._trusted[0]:
            then_s, then_mps = self._trusted
            change = (then_mps - speed_mps) if self._braking else (speed_mps - then_mps)
            weight = running_mean_weight(t_s - then_s, TRUSTED_RATE_S)
            self._trusted_rate_mps2 += weight * (change / (t_s - then_s) - self._trusted_rate_mps2)
        self._trusted = self.last = (t_s, speed_mps)

    def __call__(self, t_s: float, wheel_speed_mps: FloatArray) -> float:
        """The speed at ``t_s`` from the axles' (NaN: not heard), which must not all be NaN."""
        braking = self._braking
        chosen = float(np.nanmax(wheel_speed_mps) if braking else np.nanmin(wheel_speed_mps))
        if self.last is not None:
            last_s, last_mps = self.last
            step = max(self._limit, self._trusted_rate_mps2) * (t_s - last_s)
            chosen = max(chosen, last_mps - step) if braking else min(chosen, last_mps + step)
        self.last = (t_s, chosen)
        return chosen


def wheel_radius_m(plant: Plant) -> float:
    """The radius that turns the plant's wheel speeds (rad/s) into circumferential ones."""
    return float(plant.wheel_speed_mps(np.ones(len(plant.state_names)))[0])


@dataclass(frozen=True)
class ReadhesionSettings:
    """Thresholds and steps of the rule-based slip/slide control."""

    period_s: float = field(default=0.005, metadata=bounds(gt=0, le=0.1))
    slip_threshold_mps: float = field(default=0.15, metadata=bounds(gt=0))
    slip_threshold_share: float = field(default=0.0, metadata=bounds(ge=0, lt=1))
    """A slip is also one beyond this share of the reference speed, whichever is larger
    (EN 15595 practice: 1.5 km/h or 10 %)."""
    slip_rate_threshold_mps2: float = field(default=5.0, metadata=bounds(gt=0))
    """Detects a slip that builds up fast, before it passes the velocity threshold."""
    cut_factor: float = field(default=0.8, metadata=bounds(gt=0, lt=1))
    """The command factor is multiplied by this at each control period with a detection."""
    min_factor: float = field(default=0.1, metadata=bounds(ge=0, lt=1))
    restore_step: float = field(default=0.05, metadata=bounds(gt=0, le=1))
    """Added to the factor after each quiet restore interval."""
    restore_interval_s: float = field(default=0.05, metadata=bounds(gt=0))


class ReadhesionController:
    """Per-channel command factors in ``[min_factor, 1]`` from the slip velocities."""

    def __init__(self, settings: ReadhesionSettings, channels: int) -> None:
        self.settings = settings
        self.factor = np.ones(channels)
        self._quiet_s = np.zeros(channels)
        self._last_slip: FloatArray | None = None

    def new_reference(self) -> None:
        """The next update takes no slip rate: across a change of reference (the estimates
        and their fallback) the slips' change is the references' difference, not a wheel's."""
        self._last_slip = None

    def update(
        self, slip_mps: FloatArray, direction: FloatArray, reference_mps: float = 0.0
    ) -> FloatArray:
        """Advance one control period; returns the factors.

        ``direction`` is +1 where the channel drives (a wheel slips ahead,
        ``slip > 0``) and -1 where it brakes (a wheel slides behind): only a
        slip in that direction counts, so a wheel recovering from a slide does
        not trigger a release.
        """
        s = self.settings
        rate = (
            np.zeros_like(slip_mps)
            if self._last_slip is None
            else (slip_mps - self._last_slip) / s.period_s
        )
        self._last_slip = slip_mps.copy()
        threshold = max(s.slip_threshold_mps, s.slip_threshold_share * abs(reference_mps))
        detected = (direction * slip_mps > threshold) | (
            direction * rate > s.slip_rate_threshold_mps2
        )
        self.factor = np.where(
            detected, np.maximum(s.min_factor, self.factor * s.cut_factor), self.factor
        )
        self._quiet_s = np.where(detected, 0.0, self._quiet_s + s.period_s)
        restore = self._quiet_s >= s.restore_interval_s - 1e-12
        self.factor = np.where(restore, np.minimum(1.0, self.factor + s.restore_step), self.factor)
        self._quiet_s = np.where(restore, 0.0, self._quiet_s)
        return self.factor


@dataclass(frozen=True)
class SpeedLimiter:
    """Fades traction out below ``max_speed_mps`` and braking torque out near standstill.

    Forward running: a positive demand is traction, a negative one braking.
    """

    band_mps: float = field(default=0.2, metadata=bounds(gt=0))
    max_speed_mps: float | None = field(default=None, metadata=bounds(gt=0))

    def scale(self, demand: FloatArray, wheel_speed_mps: FloatArray) -> FloatArray:
        """The factor in ``[0, 1]`` for each channel's demand at its wheel's speed."""
        braking = np.minimum(np.abs(wheel_speed_mps) / self.band_mps, 1.0)
        if self.max_speed_mps is None:
            traction = np.ones_like(demand)
        else:
            headroom = (self.max_speed_mps - wheel_speed_mps) / self.band_mps
            traction = np.minimum(np.maximum(headroom, 0.0), 1.0)
        return np.where(demand >= 0.0, traction, braking)
