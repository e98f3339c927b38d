"""A live gateway learns a worn wheel's radius from the rig and keeps it for the next start
(``calibration.file``, :mod:`railobs_gateway.radius_file`)."""

from __future__ import annotations

import json
import math
import threading
from pathlib import Path

import can
import pytest

from railobs.plants import load_plant
from railobs_gateway.config import (
    CalibrationSettings,
    GatewayConfig,
    LoopSettings,
    ObserverEntry,
    PlantSettings,
)
from railobs_gateway.gateway import Gateway
from railobs_gateway.zenoh_settings import ZenohSettings
from railobs_sim.controllers import wheel_radius_m
from railobs_sim.rig import RigEmulator
from railobs_sim.scenario import parse_scenario
from railobs_sim.sweep import _shipped, _untold

RADIUS_FACTOR = 1.008
"""The rig's wheelset 0.8 % larger than the gateway's model."""


def _worn_wheelset(duration_s: float):  # type: ignore[no-untyped-def]
    document = _shipped("paper2-wet-80")
    document["scenario"]["duration_s"] = duration_s
    nominal_m = wheel_radius_m(load_plant("braked-wheelset"))
    _untold(document, "wheel_radius_m", nominal_m, RADIUS_FACTOR)
    return parse_scenario(document, source="paper2-wet-80, worn")


def _config(path: Path) -> GatewayConfig:
    return GatewayConfig(
        plant=PlantSettings(name="braked-wheelset"),
        loop=LoopSettings(rate_hz=500.0),
        observers=(ObserverEntry("disturbance-kf", initial_speed_mps=22.2),),
        zenoh=ZenohSettings(enabled=False),
        calibration=CalibrationSettings(file=str(path), save_interval_s=0.5),
    )


def test_a_radius_learnt_live_is_kept_for_the_next_start(tmp_path: Path) -> None:
    path = tmp_path / "radii.json"
    scenario = _worn_wheelset(3.0)
    with (
        can.Bus(interface="virtual", channel="radius-kept") as gateway_bus,
        can.Bus(interface="virtual", channel="radius-kept") as rig_bus,
    ):
        gateway = Gateway(_config(path), gateway_bus)
        stop = threading.Event()
        runner = threading.Thread(target=lambda: gateway.run(stop))
        runner.start()
        RigEmulator(scenario, rig_bus).run(threading.Event())
        stop.set()
        runner.join()
    assert gateway.counters.received_add_up() and gateway.counters.received > 0
    kept = json.loads(path.read_text(encoding="utf-8"))
    wheelset = kept["observers"]["disturbance-kf"]["wheelset"]
    assert wheelset["correction"] == pytest.approx(RADIUS_FACTOR - 1.0, abs=1e-3)
    assert wheelset["std"] <= 5e-4  # learnt, not the prior's 0.005

    with can.Bus(interface="virtual", channel="radius-kept-again") as bus:
        restarted = Gateway(_config(path), bus)
    learnt = restarted.parts.bank.primary.learnt_radii
    assert learnt is not None
    assert float(learnt[1].correction[0]) == pytest.approx(wheelset["correction"], rel=1e-9)
    assert float(learnt[1].std[0]) == pytest.approx(wheelset["std"], rel=1e-9)


def test_a_rig_with_measured_wheels_says_how_well_it_knows_them() -> None:
    """``calibration.radius_std_rel`` is the prior every observer starts from: a radius
    known to 0.05 % is, before any free rolling, uncertain by that (and the floor)."""
    config = GatewayConfig(
        observers=(ObserverEntry("ekf-mu"),),
        zenoh=ZenohSettings(enabled=False),
        calibration=CalibrationSettings(radius_std_rel=0.0005),
    )
    with can.Bus(interface="virtual", channel="radius-prior") as bus:
        gateway = Gateway(config, bus)
    learnt = gateway.parts.bank.primary.learnt_radii
    assert learnt is not None
    floor = learnt[1].settings.floor_std
    assert learnt[1].std == pytest.approx([math.hypot(0.0005, floor)] * 4)
