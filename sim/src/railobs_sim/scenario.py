"""Scenario files: what a user writes to describe a run of a plant.

A scenario is a TOML file (examples in ``sim/scenarios/``)::

    [scenario]            name, plant, duration_s, description, seed
    [plant]               plain-valued overrides of the plant's parameter file
    [initial]             speed_mps: rolling without slip at t = 0
    [track]               time_s or distance_m, mu0: the track friction, piecewise linear
    [track.offset]        optional: added to mu0 under named contacts (a wheel, a side)
    [track.grade]         optional, the four-axle vehicle: distance_m, per_mille (+ uphill)
    [command]             time_s and the demand of each plant input, piecewise linear
    [command.readhesion]  optional: rule-based slip/slide control of the demand
    [command.speed_limiter] optional: traction fades below a limit, braking near standstill
    [command.reference]   what the slip control acts on: truth, estimates, fastest-axle
    [simulation]          step_s, output_rate_hz, stop_at_standstill
    [sensors.*]           wheel_encoder, reference_encoder, torque, pressure, force,
                          accelerometer, radar
    [observer]            the observer's beliefs: initial_speed_mps, initial_mu0, belief_mu0
    [observer.model]      where the observers' plant model differs from the plant (unknowns)

Every key is checked: an unknown key, a missing one, a wrong type or unit,
or an impossible value raises :class:`railobs.config.ConfigError` naming the
file, the key and what was expected.
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from railobs.config import ConfigError, bounds, build, parse_toml, read_text_file
from railobs.parameters import merge_tables
from railobs.plants import PLANTS, Plant, load_plant
from railobs.plants.channels import DEMANDS
from railobs.plants.four_axle import FourAxlePlant, Grade
from railobs_sim.controllers import ReadhesionSettings, ReferenceSettings, SpeedLimiter
from railobs_sim.profiles import PiecewiseLinear
from railobs_sim.sensors import Sensors
from railobs_sim.track import Track

MAX_TORQUE_NM = 1e6
"""Ten times a heavy locomotive's axle torque: a larger demand is a typo, not a test case."""
MAX_PRESSURE_BAR = 1000.0
MAX_SIMULATED_STEPS = 5_000_000
"""Steps one run may take (an hour at 1 ms is 3.6 million): a finer step would grow the run's
record without bound (``step_s = 1e-12`` did, after passing ``check``)."""
MAX_OUTPUT_SAMPLES = 10_000_000


@dataclass(frozen=True)
class ScenarioHeader:
    name: str
    plant: str
    duration_s: float = field(metadata=bounds(gt=0, le=3600))
    description: str = ""
    seed: int = field(default=0, metadata=bounds(ge=0))


@dataclass(frozen=True)
class SimulationSettings:
    step_s: float = field(default=0.001, metadata=bounds(ge=1e-5, le=0.01))
    speed_tolerance: float = field(default=1e-4, metadata=bounds(gt=0))
    """A step is halved where ROS2's error estimate on a speed exceeds this (rad/s or m/s) ..."""
    speed_tolerance_rel: float = field(default=1e-5, metadata=bounds(ge=0))
    """... plus this share of the speed (**assumed**, both: a hundredth of the encoders' noise;
    a tenth let a wheel near its adhesion's limit take off or lock at other instants than
    Radau's, seconds apart, under a friction of 0.08: ``railobs sweep --radau``)."""
    output_rate_hz: float = field(default=1000.0, metadata=bounds(gt=0, le=10000))
    stop_at_standstill: bool = False
    """End the run once the reference speed falls below ``standstill_speed_mps`` (stop brakings)."""
    standstill_speed_mps: float = field(default=0.05, metadata=bounds(gt=0))


@dataclass(frozen=True)
class InitialConditions:
    speed_mps: float = field(metadata=bounds(ge=0))


@dataclass(frozen=True)
class GradeSettings:
    """The grade by the vehicle's distance travelled, piecewise linear, held past the ends."""

    distance_m: tuple[float, ...] = field(metadata=bounds(ge=0))
    per_mille: tuple[float, ...] = field(metadata=bounds(ge=-60, le=60))
    """``tan theta`` in per mille, positive uphill (main lines keep within +-35)."""


@dataclass(frozen=True)
class TrackSettings:
    mu0: tuple[float, ...] = field(metadata=bounds(gt=0, le=1))
    time_s: tuple[float, ...] | None = None
    distance_m: tuple[float, ...] | None = None
    """The reference's travelled distance since the start: ``mu0`` over the track, not time."""
    clean_mu0: float | None = field(default=None, metadata=bounds(gt=0, le=1))
    """The rail's friction when clean: each passing axle conditions it for those behind."""
    conditioning_axles: float = field(default=3.0, metadata=bounds(gt=0, le=1000))
    """``k_c``, **assumed** 3: soap-test reports show the trailing axles of a train using
    markedly more adhesion than the leading one."""
    grade: GradeSettings | None = None
    """The four-axle vehicle's track's grade; level if absent. Its observers are not told."""


@dataclass(frozen=True)
class CommandSettings:
    time_s: tuple[float, ...]
    motor_torque_nm: tuple[float, ...] | None = field(
        default=None, metadata=bounds(ge=-MAX_TORQUE_NM, le=MAX_TORQUE_NM)
    )
    roller_torque_nm: tuple[float, ...] | None = field(
        default=None, metadata=bounds(ge=-MAX_TORQUE_NM, le=MAX_TORQUE_NM)
    )
    brake_pressure_bar: tuple[float, ...] | None = field(
        default=None, metadata=bounds(ge=0, le=MAX_PRESSURE_BAR)
    )
    readhesion: ReadhesionSettings | None = None
    speed_limiter: SpeedLimiter | None = None
    reference: ReferenceSettings = field(default_factory=ReferenceSettings)


@dataclass(frozen=True)
class ObserverBeliefs:
    """What the observer is told at start-up (paper 1, Table 2's cases)."""

    initial_speed_mps: float | None = field(default=None, metadata=bounds(ge=0))
    """Defaults to the plant's true initial speed."""
    initial_mu0: float | None = field(default=None, metadata=bounds(gt=0, le=1))
    """The friction estimate's start; defaults to the track's friction at t = 0 (the mean
    over the contacts)."""
    belief_mu0: float | None = field(default=None, metadata=bounds(gt=0, le=1))
    """What a friction estimator returns to where it is not observed (ekf-pe's belief);
    defaults to ``initial_mu0``."""


@dataclass(frozen=True)
class ScenarioSettings:
    scenario: ScenarioHeader
    initial: InitialConditions
    track: TrackSettings
    command: CommandSettings
    simulation: SimulationSettings = field(default_factory=SimulationSettings)
    sensors: Sensors = field(default_factory=Sensors)
    observer: ObserverBeliefs = field(default_factory=ObserverBeliefs)


@dataclass(frozen=True)
class Scenario:
    """A validated scenario with its plant built and its profiles parsed."""

    settings: ScenarioSettings
    plant: Plant
    observer_plant: Plant
    """The plant as the observers believe it: ``[plant]`` with ``[observer.model]`` over it."""
    track: Track
    demands: tuple[PiecewiseLinear, ...]
    """One profile per demand channel of the plant (``plant.channels.demand_channels``)."""
    source: str
    text: str

    @property
    def name(self) -> str:
        return self.settings.scenario.name

    def observer_initial_speed_mps(self) -> float:
        belief = self.settings.observer.initial_speed_mps
        return self.settings.initial.speed_mps if belief is None else belief

    def observer_initial_mu0(self) -> float:
        belief = self.settings.observer.initial_mu0
        return self.track.at_start() if belief is None else belief

    def observer_belief_mu0(self) -> float:
        belief = self.settings.observer.belief_mu0
        return self.observer_initial_mu0() if belief is None else belief


def bundled_scenarios() -> dict[str, Path]:
    """The scenarios shipped with railobs-sim, by name."""
    from importlib import resources

    folder = Path(str(resources.files("railobs_sim.scenarios")))
    return {path.stem: path for path in sorted(folder.glob("*.toml"))}


def resolve(name_or_path: str) -> Path:
    """A scenario file path, or the name of a shipped scenario (``paper1-case1``)."""
    path = Path(name_or_path)
    if path.exists() or path.suffix == ".toml":
        return path
    shipped = bundled_scenarios()
    if name_or_path in shipped:
        return shipped[name_or_path]
    raise ConfigError(
        name_or_path, "", f"no such file or shipped scenario; shipped: {', '.join(shipped)}"
    )


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Read, validate and build a scenario file."""
    path = resolve(str(name_or_path))
    source = str(path)
    text = read_text_file(path)
    return parse_scenario(parse_toml(text, source), source=source, text=text)


def _on_grade(plant: Plant, grade: GradeSettings, source: str) -> Plant:
    """The true plant on ``grade`` (the observers' model stays on a level track)."""
    if not isinstance(plant, FourAxlePlant):
        raise ConfigError(
            source, "track.grade", f"only the four-axle vehicle has one, not {plant.name}"
        )
    distance, per_mille = grade.distance_m, grade.per_mille
    if len(distance) != len(per_mille) or not distance:
        raise ConfigError(source, "track.grade", "distance_m and per_mille need one value each")
    if any(b <= a for a, b in itertools.pairwise(distance)):
        raise ConfigError(source, "track.grade.distance_m", "expected increasing distances")
    return dataclasses.replace(plant, grade=Grade(distance, per_mille))


def parse_scenario(document: Mapping[str, Any], *, source: str, text: str = "") -> Scenario:
    """Build a scenario from an already parsed TOML document."""
    body = dict(document)
    overrides = body.pop("plant", {})
    offsets: Any = {}
    if isinstance(body.get("track"), Mapping):
        track_table = dict(body["track"])
        offsets = track_table.pop("offset", {})
        body["track"] = track_table
    model_overrides: Any = {}
    if isinstance(body.get("observer"), Mapping):
        observer_table = dict(body["observer"])
        model_overrides = observer_table.pop("model", {})
        body["observer"] = observer_table
    settings = build(ScenarioSettings, body, source=source)
    header = settings.scenario
    if header.plant not in PLANTS:
        raise ConfigError(
            source, "scenario.plant", f"expected one of {', '.join(PLANTS)}, got {header.plant!r}"
        )
    for key, table in (("plant", overrides), ("observer.model", model_overrides)):
        if not isinstance(table, Mapping):
            raise ConfigError(source, key, "expected a table of parameter overrides")
    plant = load_plant(header.plant, overrides, overrides_source=source, overrides_prefix="plant")
    observer_plant = load_plant(
        header.plant,
        merge_tables(overrides, model_overrides),
        overrides_source=source,
        overrides_prefix="observer.model",
    )
    t = settings.track
    if t.grade is not None:
        plant = _on_grade(plant, t.grade, source)
    track = Track.build(
        t.time_s,
        t.distance_m,
        t.mu0,
        offsets,
        plant.contact_names,
        source=source,
        positions_m=plant.contact_positions_m(),
        clean_mu0=t.clean_mu0,
        conditioning_axles=t.conditioning_axles,
    )
    demands = _demand_profiles(settings.command, header.plant, source)
    _check_sampling(settings, source)
    return Scenario(settings, plant, observer_plant, track, demands, source, text)


def _demand_profiles(
    command: CommandSettings, plant_name: str, source: str
) -> tuple[PiecewiseLinear, ...]:
    wanted = PLANTS[plant_name].channels.demand_channels
    given = {name: getattr(command, name) for name in DEMANDS if getattr(command, name) is not None}
    for name in given:
        if name not in wanted:
            raise ConfigError(
                source,
                f"command.{name}",
                f"plant {plant_name!r} has no such input; it takes {', '.join(wanted)}",
            )
    profiles = []
    for name in wanted:
        if name not in given:
            raise ConfigError(source, f"command.{name}", f"missing; plant {plant_name!r} needs it")
        profiles.append(
            PiecewiseLinear.from_lists(
                command.time_s, given[name], source=source, key=f"command.{name}"
            )
        )
    return tuple(profiles)


def _check_sampling(settings: ScenarioSettings, source: str) -> None:
    """Controllers act on whole steps; sensors sample no faster than the output grid."""
    step = settings.simulation.step_s
    output_rate = settings.simulation.output_rate_hz
    duration = settings.scenario.duration_s
    if duration / step > MAX_SIMULATED_STEPS:
        raise ConfigError(
            source,
            "simulation.step_s",
            f"{duration:g} s in steps of {step:g} s is {duration / step:.3g} steps; "
            f"at most {MAX_SIMULATED_STEPS:g}",
        )
    if duration * output_rate > MAX_OUTPUT_SAMPLES:
        raise ConfigError(
            source,
            "simulation.output_rate_hz",
            f"{duration:g} s at {output_rate:g} Hz is {duration * output_rate:.3g} samples; "
            f"at most {MAX_OUTPUT_SAMPLES:g}",
        )
    for key, rate in settings.sensors.sample_rates_hz().items():
        if rate > output_rate:
            raise ConfigError(
                source,
                f"{key}.sample_rate_hz",
                f"must be at most simulation.output_rate_hz = {output_rate:g}, got {rate:g}",
            )
    if (
        settings.command.speed_limiter is not None
        and not PLANTS[settings.scenario.plant].channels.torque_controlled
    ):
        raise ConfigError(
            source,
            "command.speed_limiter",
            f"acts on motor torques; plant {settings.scenario.plant!r} has none",
        )
    readhesion = settings.command.readhesion
    if readhesion is not None:
        per_step = readhesion.period_s / step
        if abs(per_step - round(per_step)) > 1e-6 or round(per_step) < 1:
            raise ConfigError(
                source,
                "command.readhesion.period_s",
                f"must be a whole number of steps of {step:g} s, got {readhesion.period_s:g} s",
            )
