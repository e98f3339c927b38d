"""One interface for every observer (python-can's bus pattern, applied to estimators).

The public :meth:`Observer.step` does what every observer needs: it checks the
time step, treats NaN and stale values as missing, records diagnostics and
never lets a non-finite estimate out. Each observer implements only
``_predict`` (the model over one step, with the inputs it was given) and
``_correct`` (the measurement update with the measurements that are valid).

A valid flag is earned: after the observer starts, and after every
:meth:`Observer.restart`, its estimates are flagged ``CONVERGING`` and not
valid until it has had measurements for ``settle_s`` and, for a filter, its
recent innovations are what its covariance predicts (``_settled``). A restart takes no file
and builds nothing: it returns to the state the observer was built with, then
starts from the first measurements it gets where the observer knows how
(``_start_from``), not from a belief the vehicle may have left long ago.

Inputs and measurements arrive as arrays in the order the observer names
them (:attr:`Observer.input_names`, :attr:`Observer.measurement_names`),
each with its age in seconds; NaN or ``inf`` age means missing. Mapping
channel names to positions happens once, at the edge (the offline
evaluation, the gateway), not in the fixed-rate path.
"""

from __future__ import annotations

import abc
import copy
import functools
import math
import operator
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import cast

import numpy as np

from railobs.arrays import FloatArray
from railobs.config import bounds
from railobs.observers import step_kernel as kernel
from railobs.observers.adhesion import adhesion_name
from railobs.observers.radius import RadiusCalibration, RadiusSettings
from railobs.observers.uncertainty import UncertaintySettings, std_limits

_VECTOR_KINDS = ("inputs", "input ages", "measurements", "measurement ages")
DT_TOLERANCE = 0.25
"""A step may differ from the nominal period by this fraction before it is flagged."""


@dataclass(frozen=True)
class ObserverSettings:
    """How an observer runs, whichever it is."""

    rate_hz: float = field(default=500.0, metadata=bounds(ge=100.0, le=2000.0))
    max_measurement_age_s: float = field(default=0.02, metadata=bounds(gt=0))
    """A measurement older than this is stale and not used."""
    max_input_age_s: float = field(default=0.05, metadata=bounds(gt=0))
    """An input older than this is stale: the observer predicts with its last good value."""
    max_prediction_s: float = field(default=0.2, metadata=bounds(gt=0))
    """How long estimates stay valid on prediction alone, with no measurement at all."""
    max_unmeasured_s: float = field(default=0.01, metadata=bounds(gt=0))
    """How long the estimates one measurement rests on (a wheel's speed and its contact's
    friction, force and slip: :func:`measured_estimates`) stay valid once that measurement
    alone is too old to use (**assumed**: a wheel of paper 1's case 1 whose sensor said "not
    available" from 3 s, as it began to slip: ekf-mu's speed of it was 1.6 sigma off 10 ms
    after its last use, 3 sigma off 25 ms after, 3.9 sigma when it came back)."""
    regain_settle_s: float = field(default=0.05, metadata=bounds(ge=0, le=1.0))
    """After such a gap, how long they stay not valid while the filter takes the measurement
    in again (**assumed**: in that case 40 ms brought the wheel's speed within 0.5 sigma)."""
    measurement_lag_s: float = field(default=0.0, metadata=bounds(ge=0, le=0.1))
    """How much older a measured value is than its sample: an encoder counting pulses
    over a window ``T_w`` reports the mean speed over it, ``T_w / 2`` late."""
    settle_s: float = field(default=0.25, metadata=bounds(ge=0, le=10.0))
    """After a start or restart, how long the observer must have had measurements before
    its estimates are flagged valid (**assumed**: ekf-pe's creep forces settle within
    0.01-0.32 s from paper 1's Table 2 starts)."""
    uncertainty: UncertaintySettings = field(default_factory=UncertaintySettings)
    """What a valid flag promises of each estimate's standard deviation."""
    radius: RadiusSettings = field(default_factory=RadiusSettings)
    """How the wheels' radii are learnt, where a reference measures the speed (:mod:`.radius`)."""
    belief_mu0: float | None = field(default=None, metadata=bounds(gt=0, le=1))
    """The friction a friction estimator returns to where the wheels do not hold it off
    (ekf-pe's belief); None: its initial estimate."""

    @property
    def period_s(self) -> float:
        return 1.0 / self.rate_hz


class Health:
    """Bits of :attr:`Estimate.health`."""

    OK = 0
    MEASUREMENT_STALE = 1 << 0
    """At least one measurement was missing or stale: the update used the rest."""
    NO_MEASUREMENT = 1 << 1
    """No measurement at all: prediction only."""
    INPUT_STALE = 1 << 2
    """An input was missing or stale: its last good value was held."""
    TIME_STEP = 1 << 3
    """The step differed from the nominal period by more than ``DT_TOLERANCE``."""
    REJECTED = 1 << 4
    """The step gave a non-finite estimate: the previous step's state was kept instead."""
    CONVERGING = 1 << 5
    """Started or restarted less than ``settle_s`` of measurements ago, or its innovations
    not yet what its covariance predicts (:attr:`.uncertainty.Consistency.settled`):
    nothing is valid yet."""
    UNCERTAIN = 1 << 6
    """An estimate's standard deviation is beyond its limit (:mod:`.uncertainty`): it is
    flagged not valid (for a friction coefficient: not observable now)."""


@dataclass(slots=True)
class Estimate:
    """What one step reports. ``valid`` is per value; a value flagged invalid is not to be used."""

    time_s: float
    values: FloatArray
    std: FloatArray
    """Each value's standard deviation, in its unit (``inf``: the observer cannot say)."""
    valid: np.ndarray
    health: int
    innovation: FloatArray
    """Measurement minus prediction, NaN where a measurement was not used."""
    nis: float
    """Normalised innovation squared of the used measurements (NaN when none)."""
    used_measurements: np.ndarray
    used_inputs: np.ndarray


def measured_estimates(
    measurement_names: tuple[str, ...], estimate_names: tuple[str, ...]
) -> list[np.ndarray]:
    """Per measurement, the estimates that rest on it: the estimate of the same name (a wheel's
    speed), and for a wheel's speed ``omega_<c>_radps`` every estimate of contact ``c``
    (its friction, creep force, adhesion, slip, radius: ``<c>`` a word of their names)."""
    dependents = []
    for name in measurement_names:
        words = name.split("_")
        contact = (
            words[1] if len(words) == 3 and words[0] == "omega" and words[2] == "radps" else None
        )
        dependents.append(
            np.array(
                [
                    k
                    for k, estimate in enumerate(estimate_names)
                    if estimate == name or (contact is not None and contact in estimate.split("_"))
                ],
                dtype=int,
            )
        )
    return dependents


class MeasurementGaps:
    """When each measurement was last used and when it came back after a gap: what it rests
    on (:func:`measured_estimates`) is not valid from ``max_unmeasured_s`` after its last use
    until ``regain_settle_s`` after it is back. Half a period more is allowed on the first, so
    that a measurement used every tick is never in a gap (at 100 Hz a period is 10 ms)."""

    def __init__(self, count: int, settings: ObserverSettings) -> None:
        self._last_used_s = np.full(count, -math.inf)
        self._regained_s = np.full(count, -math.inf)
        self._limit_s = settings.max_unmeasured_s + 0.5 * settings.period_s
        self._settle_s = settings.regain_settle_s
        self._oldest_use_s = -math.inf
        """The earliest of the last uses: within the limit, no measurement is in a gap."""
        self._settled_s = -math.inf
        """When the last one back has settled."""

    def update(self, time_s: float, usable: np.ndarray, *, every_used: bool) -> np.ndarray | None:
        """Take this step's used measurements (``every_used``: all of them); which are in a
        gap or settling (None: none, the common step, taken without a mask)."""
        if (
            every_used
            and time_s - self._oldest_use_s <= self._limit_s
            and time_s >= self._settled_s
        ):
            self._last_used_s.fill(time_s)
            self._oldest_use_s = time_s
            return None
        back = usable & (time_s - self._last_used_s > self._limit_s)
        if back.any():
            self._regained_s[back] = time_s
            self._settled_s = time_s + self._settle_s
        self._last_used_s[usable] = time_s
        self._oldest_use_s = float(self._last_used_s.min()) if usable.size else time_s
        unmeasured = (time_s - self._last_used_s > self._limit_s) | (
            time_s - self._regained_s < self._settle_s
        )
        return unmeasured if unmeasured.any() else None


class Observer(abc.ABC):
    """The base of every observer; subclasses implement ``_predict`` and ``_correct``."""

    name: str = ""
    input_names: tuple[str, ...] = ()
    optional_input_names: tuple[str, ...] = ()
    """Those of :attr:`input_names` from a sensor a vehicle may lack (a wheel module's load
    cell): where one is missing or stale the observer is given NaN for it, not its last value,
    and the step is not flagged ``INPUT_STALE`` for it."""
    measurement_names: tuple[str, ...] = ()
    optional_measurement_names: tuple[str, ...] = ()
    """Those of :attr:`measurement_names` from a sensor a vehicle may lack (a body's radar):
    the step is not flagged ``MEASUREMENT_STALE`` for one missing."""
    estimate_names: tuple[str, ...] = ()

    wheel_load_n: float = 1.0
    """The wheel load the observer's model assumes, for the creep forces' validity floor."""

    def __init__(self, settings: ObserverSettings) -> None:
        self.settings = settings
        self._std_limits: tuple[FloatArray, FloatArray] | None = None
        self._last_time_s: float | None = None
        self._last_measured_s = -math.inf
        self._first_measured_s: float | None = None
        self._converged = False
        self._initial: object = None
        self._start_pending = False
        self._held_inputs = np.zeros(len(self.input_names))
        self.measurement_ages_s = np.full(len(self.measurement_names), np.inf)
        """This step's measurements' ages, for an observer that tells a new sample from a held
        one (:class:`~railobs.observers.uncertainty.SensorNoise`)."""
        self._lengths = (len(self.input_names),) * 2 + (len(self.measurement_names),) * 2
        self._last_ages_s = self.measurement_ages_s
        self._ages_step_s = self.settings.period_s
        """The last step's ages and the step since: a held sample's age is their sum now."""
        self._all_valid = np.ones(len(self.estimate_names), dtype=bool)
        self._none_valid = np.zeros(len(self.estimate_names), dtype=bool)
        self._every_input = np.ones(len(self.input_names), dtype=bool)
        self._optional_inputs = np.array(
            [name in self.optional_input_names for name in self.input_names], dtype=bool
        )
        self._every_measurement = np.ones(len(self.measurement_names), dtype=bool)
        self._optional_measurements = np.array(
            [name in self.optional_measurement_names for name in self.measurement_names],
            dtype=bool,
        )
        names = self.estimate_names
        self._measured_estimates = measured_estimates(self.measurement_names, names)
        self._gaps = MeasurementGaps(len(self.measurement_names), settings)
        self._adhesion_forces = np.array(
            [i for i, name in enumerate(names) if adhesion_name(name) in names], dtype=int
        )
        """The creep forces whose utilised adhesion closes the estimates (:mod:`.adhesion`)."""
        self._adhesion_at = len(names) - len(self._adhesion_forces)
        self._model_loads_n: FloatArray | None = None
        """:meth:`_normal_forces_n`'s default, built at its first call (after the subclass has
        set :attr:`wheel_load_n`)."""
        self._untold_load_std_rel = np.full(
            len(self._adhesion_forces), settings.uncertainty.wheel_load_std_rel
        )
        closing = tuple(adhesion_name(names[i]) for i in self._adhesion_forces)
        if names[self._adhesion_at :] != closing:
            raise TypeError(f"{type(self).__name__}: the adhesions must close the estimates")
        for shared in (
            self._all_valid,
            self._none_valid,
            self._every_input,
            self._every_measurement,
            self._untold_load_std_rel,
        ):
            shared.flags.writeable = False

    def step(
        self,
        time_s: float,
        inputs: FloatArray,
        input_ages_s: FloatArray,
        measurements: FloatArray,
        measurement_ages_s: FloatArray,
    ) -> Estimate:
        """Advance to ``time_s`` with the latest inputs and measurements and their ages."""
        if (len(inputs), len(input_ages_s), len(measurements), len(measurement_ages_s)) != (
            self._lengths
        ):
            self._refuse_lengths(inputs, input_ages_s, measurements, measurement_ages_s)
        health = Health.OK
        if self._initial is None:
            self._initial = self._snapshot()
        dt = self._time_step(time_s)
        if abs(dt - self.settings.period_s) > DT_TOLERANCE * self.settings.period_s:
            health |= Health.TIME_STEP

        settings = self.settings
        if kernel.fresh_count(inputs, input_ages_s, settings.max_input_age_s) == len(inputs):
            self._held_inputs = inputs
            used_inputs = self._every_input
        else:
            good_inputs = _fresh_and_finite(inputs, input_ages_s, settings.max_input_age_s)
            if not (good_inputs | self._optional_inputs).all():
                health |= Health.INPUT_STALE
            missing = np.where(self._optional_inputs, math.nan, self._held_inputs)
            self._held_inputs = np.where(good_inputs, inputs, missing)
            used_inputs = good_inputs

        count = len(measurements)
        if self._start_pending:
            max_age_s = settings.max_measurement_age_s
            fresh = kernel.fresh_count(measurements, measurement_ages_s, max_age_s)
            if fresh or not count:
                usable = (
                    self._every_measurement
                    if fresh == count
                    else _fresh_and_finite(measurements, measurement_ages_s, max_age_s)
                )
                self._start_from(measurements, usable)
                self._start_pending = False
        snapshot = self._snapshot()
        self._predict(dt, self._held_inputs)
        rates = self._measured_rates()
        if rates is not None:  # bring each measured value forward to now along the model
            # (over at most the age limit: a value older, or never seen, is not used anyway)
            measurements = kernel.brought_forward(
                measurements,
                measurement_ages_s,
                rates,
                settings.max_measurement_age_s,
                settings.measurement_lag_s,
            )
        fresh = kernel.fresh_count(measurements, measurement_ages_s, settings.max_measurement_age_s)
        self._last_ages_s, self._ages_step_s = self.measurement_ages_s, dt
        self.measurement_ages_s = measurement_ages_s
        nis = math.nan
        if fresh == count:
            usable = self._every_measurement
            innovation, nis = self._correct(measurements, usable)
        else:
            usable = _fresh_and_finite(
                measurements, measurement_ages_s, settings.max_measurement_age_s
            )
            innovation = np.full(count, np.nan)
            if fresh:
                if not (usable | self._optional_measurements).all():
                    health |= Health.MEASUREMENT_STALE
                innovation[usable], nis = self._correct(np.where(usable, measurements, 0.0), usable)
            else:
                health |= Health.NO_MEASUREMENT
        unmeasured = self._gaps.update(time_s, usable, every_used=fresh == count)
        if fresh or not count:  # an observer without measurements is never stale
            self._last_measured_s = time_s
            if self._first_measured_s is None:
                self._first_measured_s = time_s
        values = self._estimates()
        if not kernel.all_finite(values):
            self._restore(snapshot)  # hold the last good estimate rather than publish NaN
            health |= Health.REJECTED
            values = self._estimates()
        std = self._std()
        if self._adhesion_forces.size:
            closed = (np.empty(len(self.estimate_names)), np.empty(len(self.estimate_names)))
            kernel.with_adhesion(
                values,
                std,
                self._adhesion_forces,
                self._normal_forces_n(),
                self._normal_force_std_rel(),
                closed,
            )
            values, std = closed
        self._converged = self._converged or (
            self._first_measured_s is not None
            and time_s - self._first_measured_s >= self.settings.settle_s - 1e-9
            and self._settled()
        )
        settled = self._converged
        if settled:
            valid = self._validity(time_s - self._last_measured_s <= self.settings.max_prediction_s)
            if self._std_limits is None:  # the subclass has set its wheel load by now
                self._std_limits = std_limits(
                    self.estimate_names, self.settings.uncertainty, self.wheel_load_n
                )
            limited = np.empty(len(values), dtype=bool)
            if not kernel.limit_validity(std, values, *self._std_limits, valid, limited):
                health |= Health.UNCERTAIN
            valid = limited
            if unmeasured is not None:  # a wheel whose sensor is or was just silent: guesses
                for k in np.flatnonzero(unmeasured):
                    valid[self._measured_estimates[k]] = False
            if self._adhesion_forces.size:  # valid exactly while its force is
                valid[self._adhesion_at :] = valid[self._adhesion_forces]
        else:
            health |= Health.CONVERGING
            valid = self._none_valid
        return Estimate(
            time_s=time_s,
            values=values,
            std=std,
            valid=valid,
            health=health,
            innovation=innovation,
            nis=nis,
            used_measurements=usable,
            used_inputs=used_inputs,
        )

    def restart(self) -> None:
        """Start again: the state the observer was built with, taken over by the first
        measurements it gets (``_start_from``), flagged ``CONVERGING`` for ``settle_s``.
        The inputs held are kept: they are the sensors' last good values, not the state's
        (zeroed, a loop whose torques came stale under load after a Reset predicted the
        wheels unpowered, and its first valid wheel speed was 1 rad/s low, said to 0.13).

        Cheap and free of I/O: the gateway calls it in its loop on a ``GwCommand`` Reset.
        """
        if self._initial is not None:
            self._restore(copy.deepcopy(self._initial))  # the initial state stays pristine
        self._last_time_s = None
        self._last_measured_s = -math.inf
        self._first_measured_s = None
        self._converged = False
        self.measurement_ages_s = self._last_ages_s = np.full(len(self.measurement_names), np.inf)
        self._gaps = MeasurementGaps(len(self.measurement_names), self.settings)
        self._start_pending = True

    @property
    def learnt_radii(self) -> tuple[tuple[str, ...], RadiusCalibration] | None:
        """The contacts whose wheel radii this observer learns, and their calibration
        (:mod:`.radius`), for a caller that keeps it across restarts; None: it learns none."""
        return None

    def new_samples(self) -> tuple[np.ndarray, FloatArray]:
        """This step's new measurements and, per new one, the time since the sample before
        (NaN where held; the period for the first). A sample is new where it is younger than
        the last step's would be now, less half a period (a held sample ages by the step)."""
        return kernel.new_samples(
            self._last_ages_s, self.measurement_ages_s, self._ages_step_s, self.settings.period_s
        )

    def every_sample_new(self) -> bool:
        """Whether this step has a new sample of every measurement (:meth:`new_samples`)."""
        return kernel.every_sample_new(
            self._last_ages_s, self.measurement_ages_s, self._ages_step_s, self.settings.period_s
        )

    def sample_gap_s(self, index: int) -> float:
        """:meth:`new_samples` of measurement ``index`` alone: the time since its sample
        before if this step's is new, else NaN."""
        return kernel.sample_gap_s(
            float(self._last_ages_s[index]),
            float(self.measurement_ages_s[index]),
            self._ages_step_s,
            self.settings.period_s,
        )

    def _refuse_lengths(self, *vectors: FloatArray) -> None:
        """Name the vector not as long as the names it is given in the order of (a caller
        mapping the channels wrongly gets this, not NumPy's broadcast error, or none, from
        deep inside)."""
        inputs, measurements = self.input_names, self.measurement_names
        expected = (inputs, inputs, measurements, measurements)
        for vector, names, what in zip(vectors, expected, _VECTOR_KINDS, strict=True):
            if len(vector) != len(names):
                listed = ", ".join(names) or "none"
                raise ValueError(f"{self.name}: {len(vector)} {what}, expected {listed}")

    def _time_step(self, time_s: float) -> float:
        if self._last_time_s is None:
            dt = self.settings.period_s
        else:
            dt = time_s - self._last_time_s
            if not dt > 0:
                raise ValueError(
                    f"{self.name}: time must advance, got {time_s} s after {self._last_time_s} s"
                )
        self._last_time_s = time_s
        return dt

    @abc.abstractmethod
    def _predict(self, dt_s: float, inputs: FloatArray) -> None:
        """Propagate the state (and covariance) over ``dt_s`` with ``inputs``."""

    @abc.abstractmethod
    def _correct(self, measurements: FloatArray, usable: np.ndarray) -> tuple[FloatArray, float]:
        """Update with the usable measurements; return their innovation and the NIS."""

    @abc.abstractmethod
    def _estimates(self) -> FloatArray:
        """The current estimates, in :attr:`estimate_names` order."""

    @abc.abstractmethod
    def _std(self) -> FloatArray:
        """Each estimate's standard deviation now, in :attr:`estimate_names` order
        (``inf`` where the observer cannot tell)."""

    snapshot_attributes: tuple[str, ...] = ()
    """What a step may change, as attribute paths (``"_consistency.state"``); each is rebound,
    never mutated, by a step, so references to them are a snapshot."""

    def _snapshot(self) -> object:
        """Whatever :meth:`_restore` needs to undo a rejected step (by default the
        :attr:`snapshot_attributes`)."""
        return _attributes_getter(type(self))(self)

    def _restore(self, snapshot: object) -> None:
        """Return to the state of ``snapshot``."""
        values = cast(tuple[object, ...], snapshot)
        for path, value in zip(self.snapshot_attributes, values, strict=True):
            owner, _, name = path.rpartition(".")
            setattr(operator.attrgetter(owner)(self) if owner else self, name, value)

    def _settled(self) -> bool:
        """Whether a converging observer's innovations say it has settled (checked once
        ``settle_s`` has passed); by default yes."""
        return True

    def _start_from(self, measurements: FloatArray, usable: np.ndarray) -> None:
        """After a restart, take the state from the usable measurements, where the observer
        measures a state directly; by default nothing (the built state stands)."""
        del measurements, usable

    def _measured_rates(self) -> FloatArray | None:
        """The model's rate of change of each measured quantity over the last prediction.

        With it, a measurement that is ``age + measurement_lag_s`` old is compared with the
        prediction at its own time rather than now. None: no such compensation.
        """
        return None

    def _normal_forces_n(self) -> FloatArray:
        """Each force's contact's load, N, in the order of the creep forces: by default the
        model's (:attr:`wheel_load_n`)."""
        if self._model_loads_n is None or self._model_loads_n[0] != self.wheel_load_n:
            self._model_loads_n = np.full(len(self._adhesion_forces), self.wheel_load_n)
        return self._model_loads_n

    def _normal_force_std_rel(self) -> FloatArray:
        """Those loads' relative uncertainty: by default ``epsilon_Fz``, a load untold."""
        return self._untold_load_std_rel

    def _validity(self, recently_measured: bool) -> np.ndarray:
        """Which estimates are valid; by default all, while measurements are recent enough."""
        return self._all_valid if recently_measured else self._none_valid


@functools.cache
def _attributes_getter(kind: type[Observer]) -> Callable[[Observer], tuple[object, ...]]:
    """One getter of every :attr:`~Observer.snapshot_attributes` path of ``kind``, built once
    per observer class rather than a getter per path each step."""
    paths = kind.snapshot_attributes
    if len(paths) == 1:
        one = operator.attrgetter(paths[0])
        return lambda observer: (one(observer),)
    if not paths:
        return lambda observer: ()
    return operator.attrgetter(*paths)


def _fresh_and_finite(values: FloatArray, ages_s: FloatArray, max_age_s: float) -> np.ndarray:
    """Which values are finite and at most ``max_age_s`` old (a NaN age compares False, so
    missing values fail the age test too): the mask behind :func:`.step_kernel.fresh_count`
    where that is not all of them."""
    good = [
        age <= max_age_s and math.isfinite(value)
        for value, age in zip(values.tolist(), ages_s.tolist(), strict=True)
    ]
    return np.array(good, dtype=bool)
