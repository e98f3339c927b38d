"""The gateway's configuration: a TOML file, environment variables and the command line.

Precedence: command line > environment > file > defaults. Every key is
checked the way scenario files are (:func:`railobs.config.build`): a typo, an
unknown observer or an impossible value stops start-up with the key named.

.. code-block:: toml

    [bus]                     # python-can: -i/--interface, -c/--channel, -b/--bitrate
    interface = "socketcan"
    channel = "vcan0"

    [plant]                   # the plant the observers model, and parameter overrides
    name = "running-gear"
    [plant.params]
    normal_force_n = 85.0

    [loop]
    rate_hz = 500.0           # 100-2000
    max_input_age_s = 0.05
    max_measurement_age_s = 0.02
    measurement_lag_s = 0.002

    [[observers]]             # the first one's estimates go on CAN; all go on Zenoh
    name = "ekf-mu"           # the running gear's default (docs/sweep.md)
    initial_speed_mps = 0.0
    initial_mu0 = 0.3

    [[observers]]             # paper 1's estimator beside it, on Zenoh
    name = "ekf-pe"
    tuning = "docs/tuned/ekf-pe.toml"  # a path relative to this file

    [zenoh]
    mode = "peer"
    prefix = "railobs"
    vehicle = "rig"
    unit = "gear1"
    listen = ["tcp/127.0.0.1:7447"]

    [realtime]                # a real-time host; each off by default
    priority = 50             # SCHED_FIFO, 1-99
    cpus = [1]                # CPU affinity
    lock_memory = true        # mlockall
"""

from __future__ import annotations

import dataclasses
import difflib
import enum
import logging
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from railobs.config import ConfigError, bounds, build, load_toml
from railobs.observers import OBSERVERS
from railobs.parameters import merge_tables
from railobs.plants import PLANTS
from railobs_gateway.zenoh_settings import ZenohSettings, check_zenoh

log = logging.getLogger(__name__)

ENVIRONMENT: Mapping[str, tuple[str, type]] = {
    "RAILOBS_INTERFACE": ("bus.interface", str),
    "RAILOBS_CHANNEL": ("bus.channel", str),
    "RAILOBS_BITRATE": ("bus.bitrate", int),
    "RAILOBS_RATE_HZ": ("loop.rate_hz", float),
    "RAILOBS_TIME_SCALE": ("loop.time_scale", float),
    "RAILOBS_ZENOH_MODE": ("zenoh.mode", str),
    "RAILOBS_VEHICLE": ("zenoh.vehicle", str),
    "RAILOBS_UNIT": ("zenoh.unit", str),
}
"""Environment variables and the keys they set."""
NOT_OURS = frozenset({"RAILOBS_VM", "RAILOBS_IN_VM", "RAILOBS_VM_CACHE", "RAILOBS_VM_TIMEOUT_S"})
"""``RAILOBS_*`` variables of the test VM's scripts, not the gateway's."""
MAX_RECEIVE_BUFFER_BYTES = 256 * 1024 * 1024


@dataclass(frozen=True)
class BusSettings:
    interface: str = "socketcan"
    channel: str = "vcan0"
    bitrate: int | None = field(default=None, metadata=bounds(gt=0))
    receive_buffer_bytes: int = field(
        default=4 * 1024 * 1024, metadata=bounds(ge=4096, le=MAX_RECEIVE_BUFFER_BYTES)
    )
    """``SO_RCVBUF`` on a socket-backed bus (SocketCAN, UDP multicast): bursts beyond the
    default buffer are lost (python-can #657)."""
    mapping: str | None = None
    """A mapping file (``docs/mapping.md``): which frame and signal of its DBC carries each
    channel, estimate and command; the shipped rig's (``dbc/railobs.mapping.toml``) if absent."""


@dataclass(frozen=True)
class PlantSettings:
    name: str = "running-gear"
    parameter_file: str | None = None
    """A plant parameter file (``railobs params``' format); the bundled one if absent."""


class Receiving(enum.Enum):
    """Where the gateway receives (``loop.receiver``)."""

    LOOP = "loop"
    """On the loop's own thread, while it waits for a tick and at the tick's start: no second
    thread contends for the interpreter's lock with the loop, and a frame is decoded as it
    comes, not in the tick's critical path (the default). At 1 kHz beside the rig
    (``bench/gateway_processes.py``, five pairs): overruns 0.06 % against 0.24-0.48 % with
    the thread, a wheel frame's p99 latency to its estimate 1.41 ms against 2.8-3.1 ms."""
    THREAD = "thread"
    """A receive thread."""
    PROCESS = "process"
    """A process of its own (:mod:`~railobs_gateway.receiver_process`), which hands the
    latest values and its counts to the loop through shared memory: a flood of frames
    costs the loop a copy a tick. Needs a bus that another process can open (SocketCAN,
    UDP multicast; not python-can's in-process virtual bus)."""


@dataclass(frozen=True)
class LoopSettings:
    rate_hz: float = field(default=500.0, metadata=bounds(ge=100.0, le=2000.0))
    max_input_age_s: float = field(default=0.05, metadata=bounds(gt=0, le=1))
    max_measurement_age_s: float = field(default=0.02, metadata=bounds(gt=0, le=1))
    max_prediction_s: float = field(default=0.2, metadata=bounds(gt=0, le=10))
    max_unmeasured_s: float = field(default=0.01, metadata=bounds(gt=0, le=1))
    """How long what one measurement rests on stays valid once it alone is too old to use."""
    measurement_lag_s: float = field(default=0.002, metadata=bounds(ge=0, le=0.1))
    """Half the encoders' counting window: how much older a speed is than its frame."""
    receiver: Receiving = Receiving.LOOP
    """Where the frames are received and checked (:class:`Receiving`)."""
    time_scale: float = field(default=1.0, metadata=bounds(gt=0, le=1))
    """Plant seconds per wall second: 1 on a real rig; an emulated rig run slower
    (``railobs-sim rig --speed``) needs the same here. The observers then run at
    ``rate_hz / time_scale`` in plant time."""


@dataclass(frozen=True)
class ObserverEntry:
    name: str
    tuning: str | None = None
    """A tuned file (``railobs tune``) for this observer."""
    initial_speed_mps: float = field(default=0.0, metadata=bounds(ge=0))
    initial_mu0: float = field(default=0.3, metadata=bounds(gt=0, le=1))
    belief_mu0: float | None = field(default=None, metadata=bounds(gt=0, le=1))
    """What its friction estimate returns to where the wheels do not hold it off (ekf-pe);
    default: ``initial_mu0``."""


@dataclass(frozen=True)
class CommandSettings:
    """``GwCommand`` (Reset, SelectObserver): off unless enabled, then authenticated
    (``railobs_gateway.secoc``, ``docs/commands.md``)."""

    enabled: bool = False
    key_file: str | None = None
    """The AES-128 key, 32 hex digits, in a file only its owner may read; needed when enabled."""
    freshness_file: str | None = None
    """Where the last accepted freshness value is kept across restarts (memory only if absent)."""
    max_per_s: float = field(default=2.0, metadata=bounds(gt=0, le=100))
    """Commands looked at per second at most; the rest are refused unread."""
    freshness_window: int = field(default=1024, metadata=bounds(ge=1, le=32768))
    """How far ahead of the last accepted freshness value a command may be."""


@dataclass(frozen=True)
class RealtimeSettings:
    """Settings for a real-time host, each off by default (``railobs_gateway.realtime``,
    ``docs/gateway.md``); where the host does not allow one, start-up stops with it named."""

    priority: int = field(default=0, metadata=bounds(ge=0, le=99))
    """``SCHED_FIFO`` priority of the loop and the threads it starts; 0: the default
    scheduler."""
    cpus: tuple[int, ...] = ()
    """The CPUs the gateway may run on (its affinity); empty: any."""
    lock_memory: bool = False
    """``mlockall``: every page of the process stays in memory, none is faulted in later."""


@dataclass(frozen=True)
class CalibrationSettings:
    """Where the wheels' learnt radii are kept across restarts (``railobs_gateway.radius_file``)."""

    file: str | None = None
    """A JSON file, read at start-up and written atomically; none: learnt anew each start."""
    save_interval_s: float = field(default=10.0, metadata=bounds(gt=0, le=3600))
    """How often the radii are written while they change (and once when the gateway stops)."""
    radius_std_rel: float = field(default=0.005, metadata=bounds(gt=0, le=0.1))
    """How well the plant file's wheel radius is known until a wheel's is learnt, 1 sigma
    (``UncertaintySettings.wheel_radius_std_rel``): a rig whose wheels are measured may say
    0.0005; a vehicle's, worn between two measurements, the default's 0.5 %."""


@dataclass(frozen=True)
class GatewayConfig:
    bus: BusSettings = field(default_factory=BusSettings)
    plant: PlantSettings = field(default_factory=PlantSettings)
    loop: LoopSettings = field(default_factory=LoopSettings)
    observers: tuple[ObserverEntry, ...] = (ObserverEntry("ekf-mu"),)
    """The running gear's default is ekf-mu: over the sweep its valid wheel speeds are within
    3 sigma on 95 % of their ticks, where paper 1's ekf-pe's are not on a third of them when
    one side's friction differs (``docs/sweep.md``)."""
    zenoh: ZenohSettings = field(default_factory=ZenohSettings)
    commands: CommandSettings = field(default_factory=CommandSettings)
    realtime: RealtimeSettings = field(default_factory=RealtimeSettings)
    calibration: CalibrationSettings = field(default_factory=CalibrationSettings)
    plant_params: Mapping[str, Any] = field(default_factory=dict)
    """``[plant.params]``: overrides of the plant's parameter file."""


def load_config(
    path: Path | None,
    *,
    overrides: Mapping[str, Any] | None = None,
    environment: Mapping[str, str] | None = None,
) -> GatewayConfig:
    """The configuration from ``path`` (or defaults), the environment and ``overrides``.

    ``overrides`` are dotted keys (``{"bus.channel": "vcan1"}``) from the command line.
    """
    document: dict[str, Any] = {} if path is None else _paths_from(load_toml(path), path.parent)
    source = str(path) if path is not None else "defaults"
    env = os.environ if environment is None else environment
    for variable in sorted(v for v in env if v.startswith("RAILOBS_")):
        if variable not in ENVIRONMENT and variable not in NOT_OURS:
            close = difflib.get_close_matches(variable, ENVIRONMENT, n=1)
            hint = f"; did you mean {close[0]}?" if close else ""
            log.warning("railobs-gateway: %s is not a variable of ours, ignored%s", variable, hint)
    layers: list[tuple[str, Mapping[str, Any]]] = []
    for variable, (key, kind) in ENVIRONMENT.items():
        if variable in env:
            try:
                value = kind(env[variable])
            except ValueError:
                raise ConfigError(
                    variable, key, f"expected {kind.__name__}, got {env[variable]!r}"
                ) from None
            layers.append((variable, {key: value}))
    for key, value in (overrides or {}).items():
        if value is not None:
            layers.append(("command line", {key: value}))
    set_by: dict[str, str] = {}
    for name, layer in layers:
        for dotted, value in layer.items():
            document = merge_tables(document, _nest(dotted, value))
            set_by[dotted] = name
    try:
        return _build_and_check(document, source)
    except ConfigError as error:  # blame the variable or the option that set the key
        if error.key in set_by:
            raise ConfigError(set_by[error.key], error.key, error.message) from None
        raise


def _build_and_check(document: dict[str, Any], source: str) -> GatewayConfig:
    if "plant_params" in document:
        raise ConfigError(source, "plant_params", "unknown key; did you mean [plant.params]?")
    plant_table = dict(document.get("plant", {}))
    params = plant_table.pop("params", {})
    document = {**document, "plant": plant_table}
    config = build(GatewayConfig, document, source=source)
    config = dataclasses.replace(config, plant_params=dict(params))
    _check(config, source)
    return config


PATH_KEYS = (
    ("bus", "mapping"),
    ("plant", "parameter_file"),
    ("commands", "key_file"),
    ("commands", "freshness_file"),
    ("calibration", "file"),
    ("zenoh", "config_file"),
)
"""The file paths a config file may give, each relative to that file (as are the observers'
``tuning``); given by the environment or the command line, relative to the working folder."""
READ_KEYS = ("bus.mapping", "plant.parameter_file", "commands.key_file", "zenoh.config_file")
"""The files read at start-up: one that is not there is an error naming its key."""


def _paths_from(document: dict[str, Any], folder: Path) -> dict[str, Any]:
    """``document`` with each relative path of :data:`PATH_KEYS` made ``folder``'s."""

    def rooted(value: Any) -> Any:
        return str(folder / value) if isinstance(value, str) and value else value

    resolved = {key: dict(table) if isinstance(table, Mapping) else table
                for key, table in document.items()}  # fmt: skip
    for table, key in PATH_KEYS:
        section = resolved.get(table)
        if isinstance(section, dict) and key in section:
            section[key] = rooted(section[key])
    observers = resolved.get("observers")
    if isinstance(observers, list):
        resolved["observers"] = [
            {**entry, "tuning": rooted(entry["tuning"])}
            if isinstance(entry, Mapping) and "tuning" in entry
            else entry
            for entry in observers
        ]
    return resolved


def _nest(dotted: str, value: Any) -> dict[str, Any]:
    head, _, rest = dotted.partition(".")
    return {head: _nest(rest, value) if rest else value}


def _check(config: GatewayConfig, source: str) -> None:
    if config.plant.name not in PLANTS:
        raise ConfigError(
            source, "plant.name", f"unknown plant {config.plant.name!r}; known: {', '.join(PLANTS)}"
        )
    if not config.observers:
        raise ConfigError(source, "observers", "name at least one observer")
    for index, entry in enumerate(config.observers):
        key = f"observers[{index}].name"
        kind = OBSERVERS.get(entry.name)
        if kind is None:
            raise ConfigError(
                source, key, f"unknown observer {entry.name!r}; known: {', '.join(OBSERVERS)}"
            )
        if config.plant.name not in kind.plants:
            raise ConfigError(
                source,
                key,
                f"{entry.name!r} observes {', '.join(kind.plants)}, not {config.plant.name!r}",
            )
    if config.commands.enabled and config.commands.key_file is None:
        raise ConfigError(source, "commands.key_file", "needed when commands are enabled")
    names = [entry.name for entry in config.observers]
    if len(set(names)) != len(names):
        raise ConfigError(source, "observers", "each observer may run once")
    check_zenoh(config.zenoh, source)
    for key in READ_KEYS:
        table, _, name = key.partition(".")
        value = getattr(getattr(config, table), name)
        if value is not None and not Path(value).is_file():
            raise ConfigError(source, key, f"{value}: no such file")
    for index, entry in enumerate(config.observers):
        if entry.tuning is not None and not Path(entry.tuning).is_file():
            raise ConfigError(source, f"observers[{index}].tuning", f"{entry.tuning}: no such file")
    if config.loop.receiver is Receiving.PROCESS and config.bus.interface == "virtual":
        raise ConfigError(
            source, "loop.receiver", "a receiver process needs a bus another process can open; "
            "python-can's virtual bus is one process's (use socketcan or udp_multicast)",
        )  # fmt: skip
