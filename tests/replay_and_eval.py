"""The rig's log through a mapping, replayed in the gateway and evaluated by ``railobs eval``:
the two must give the same estimates (for the tests that hold them to it)."""

from __future__ import annotations

import re
import threading
import tomllib
from pathlib import Path

import can
import numpy as np

from railobs.canbus.mapping import load_mapping
from railobs_gateway.config import (
    BusSettings,
    GatewayConfig,
    LoopSettings,
    ObserverEntry,
    ZenohSettings,
)
from railobs_gateway.gateway import Gateway
from railobs_sim.canlog import read_log, reference_run
from railobs_sim.evaluate import build_for, score
from railobs_sim.observer_settings import observer_settings
from railobs_sim.rig import RigEmulator
from railobs_sim.scenario import parse_scenario, resolve


def replayed_and_evaluated(
    mapping_path: Path, folder: Path, seconds: float
) -> tuple[Gateway, np.ndarray, np.ndarray]:
    """Paper 1's rig for ``seconds`` through the mapping at ``mapping_path``, logged in
    ``folder``; the replaying gateway, and ekf-pe's estimates at the ticks both have, replayed
    and evaluated (rows alike)."""
    mapping = load_mapping(mapping_path)
    path = resolve("paper1-case1")
    text = re.sub(r"(?m)^duration_s = .*$", f"duration_s = {seconds}", path.read_text(), count=1)
    scenario = parse_scenario(tomllib.loads(text), source=str(path))
    log = folder / "rig.log"
    with (
        can.Bus(interface="virtual", channel=f"logged-{folder.name}") as bus,
        can.Logger(log) as logger,
    ):
        RigEmulator(scenario, bus, speed=50.0, mapping=mapping, listener=logger).run(
            threading.Event()
        )
    recorded = reference_run(read_log(log, "running-gear", mapping), scenario, str(log))
    _, offline = score(build_for("ekf-pe", scenario, recorded, None), recorded)
    config = GatewayConfig(
        bus=BusSettings(interface="virtual", channel="replayed", mapping=str(mapping_path)),
        loop=LoopSettings(
            rate_hz=500.0, measurement_lag_s=observer_settings(scenario).measurement_lag_s
        ),
        observers=(
            ObserverEntry(
                "ekf-pe",
                initial_speed_mps=scenario.observer_initial_speed_mps(),
                initial_mu0=scenario.observer_initial_mu0(),
            ),
        ),
        zenoh=ZenohSettings(enabled=False),
    )
    replayed: dict[float, np.ndarray] = {}
    with can.Bus(interface="virtual", channel="replayed") as bus:
        gateway = Gateway(
            config, bus, on_estimates=lambda t, _, e: replayed.__setitem__(round(t, 6), e.values)
        )
        counters = gateway.replay(can.LogReader(log))
    assert counters.received_add_up() and not counters.rejected, counters
    common = [k for k, t in enumerate(offline.time_s) if round(float(t), 6) in replayed]
    assert len(common) > 0.95 * len(offline.time_s)
    rows = np.array([replayed[round(float(offline.time_s[k]), 6)] for k in common])
    return gateway, rows, offline.values[common]
