"""The references a slide control acts on: the fastest axle's rate limit, the gateway's frames
as a controller reads them, its fallback, and a scenario key with a typo."""

import math
import tomllib

import can
import numpy as np
import pytest

from railobs.canbus.codec import FrameEncoder
from railobs.canbus.mapping import shipped_mapping
from railobs.config import ConfigError
from railobs_sim.brake_controller import BrakeController, GatewayReference
from railobs_sim.controllers import ReadhesionController, ReadhesionSettings, Source
from railobs_sim.scenario import load_scenario, parse_scenario, resolve

MAPPING = shipped_mapping()
SCENARIO = load_scenario("brake-test-wet-60")
RADIUS_M = 0.5


class _Clock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def _estimate_frames(speed_mps: float, valid: bool, wheels_mps: list[float]) -> list[can.Message]:
    """The gateway's vehicle and axle speed frames, as its encoder signs them."""
    encoder = FrameEncoder(MAPPING.database, MAPPING.plants["four-axle"].protections)
    frames = []
    for name, values in (
        ("GwVehicleSpeed", {"EstVehicleSpeed": speed_mps, "EstVehicleSpeedValid": int(valid)}),
        ("GwSpeed12", _wheel_signals(wheels_mps[:2], 1)),
        ("GwSpeed34", _wheel_signals(wheels_mps[2:], 3)),
    ):
        message = encoder.message(name)
        full = {s.name: 0 for s in message.signals if s.name not in ("Counter", "Checksum")}
        full.update(values)
        frame_id, data = encoder.encode(name, full)
        frames.append(can.Message(arbitration_id=frame_id, data=data, is_extended_id=False))
    return frames


def _wheel_signals(speeds_mps: list[float], first: int) -> dict[str, float]:
    signals: dict[str, float] = {}
    for k, speed in enumerate(speeds_mps, start=first):
        signals[f"EstWheel{k}Speed"] = speed / RADIUS_M
        signals[f"EstWheel{k}SpeedValid"] = 1
    return signals


def _controller_hearing(frames: list[can.Message], clock: _Clock) -> BrakeController:
    bus = can.Bus(interface="virtual", channel="reference-test", receive_own_messages=False)
    controller = BrakeController(SCENARIO, bus, clock=clock)
    sender = can.Bus(interface="virtual", channel="reference-test")
    for frame in frames:
        sender.send(frame)
    for _ in frames:
        controller._receive(0.5)
    sender.shutdown()
    return controller


def test_valid_estimates_are_the_reference_and_every_frame_is_counted() -> None:
    clock = _Clock()
    controller = _controller_hearing(_estimate_frames(15.0, True, [14.0, 15.0, 15.0, 15.0]), clock)
    reading = controller.reference.read(3.0, None)
    assert reading.valid and reading.source is Source.ESTIMATES
    assert reading.speed_mps == pytest.approx(15.0, abs=0.002)
    np.testing.assert_allclose(reading.wheel_speed_mps, [14.0, 15.0, 15.0, 15.0], atol=0.01)
    assert controller.report.received == controller.report.used == 3
    controller._bus.shutdown()


def test_a_vehicle_speed_not_valid_falls_back_to_the_fastest_axle_then_to_holding() -> None:
    clock = _Clock()
    controller = _controller_hearing(_estimate_frames(15.0, False, [13.0, 14.5, 14.0, 12.0]), clock)
    reading = controller.reference.read(3.0, None)
    assert reading.valid and reading.source is Source.FASTEST_AXLE
    assert reading.speed_mps == pytest.approx(14.5, abs=0.01)
    clock.now = 1.0  # nothing heard for a second: stale, the command factors are held
    reading = controller.reference.read(4.0, None)
    assert not reading.valid and controller.reference.last is reading
    controller._bus.shutdown()


def test_the_fastest_axle_falls_no_faster_than_its_limit() -> None:
    clock = _Clock()
    reference = GatewayReference(SCENARIO, clock)
    limit = SCENARIO.settings.command.reference.deceleration_limit_mps2
    reference._fallback.hold(0.0, 15.0)
    reference._latest = {
        **{f"omega_axle{k}_radps": (10.0 / RADIUS_M, 0.0) for k in range(1, 5)},
        **{f"omega_axle{k}_radps_valid": (1.0, 0.0) for k in range(1, 5)},
    }
    reading = reference.read(0.5, None)
    assert reading.speed_mps == pytest.approx(15.0 - 0.5 * limit)
    assert math.isfinite(reading.speed_mps)


def test_a_slide_beyond_its_share_of_the_reference_is_a_slide() -> None:
    """EN 15595 practice: 1.5 km/h or 10 % of the reference, whichever is larger."""
    settings = ReadhesionSettings(slip_threshold_mps=0.4167, slip_threshold_share=0.1)
    controller = ReadhesionController(settings, 2)
    braking = np.array([-1.0, -1.0])
    factor = controller.update(np.array([-1.5, -2.5]), braking, reference_mps=20.0)
    assert factor[0] == 1.0 and factor[1] < 1.0  # 1.5 m/s is within 10 % of 20 m/s; 2.5 is not


def test_a_reference_source_with_a_typo_is_refused_with_its_key() -> None:
    document = tomllib.loads(resolve("brake-test-wet-60").read_text(encoding="utf-8"))
    document["command"]["reference"]["source"] = "estimate"
    with pytest.raises(ConfigError, match=r"command\.reference\.source"):
        parse_scenario(document, source="typo.toml")


def test_the_brake_sweep_draws_stops_that_meet_their_stretch_the_same_for_a_seed() -> None:
    from railobs_sim.brake_sweep import COASTING_S, brake_variations

    first, again = brake_variations(6, 11), brake_variations(6, 11)
    assert [v.document for v in first] == [v.document for v in again]
    for variation in first:
        scenario = parse_scenario(variation.document, source=variation.document["scenario"]["name"])
        braking_at_m = scenario.settings.initial.speed_mps * COASTING_S
        start_m = variation.document["track"]["distance_m"][1]
        assert braking_at_m <= start_m <= braking_at_m + 60.0
        assert 0.03 <= min(variation.document["track"]["mu0"]) <= 0.10
    assert {v.parameters["accelerometer"] for v in first} == {"yes", "no"}


def test_the_estimates_fallback_falls_from_the_last_valid_estimate_as_the_controller_does() -> None:
    """Offline as live: once the estimates turn not valid, the fastest-axle reference starts
    from the last valid estimate, not from where the fastest axle alone had taken it."""
    from railobs.observers import Estimate
    from railobs_sim.speed_reference import EstimatedReference
    from railobs_sim.stepper import PlantStepper

    stepper = PlantStepper(SCENARIO)
    reference = EstimatedReference(SCENARIO, stepper, SCENARIO.settings.command.reference)
    names = reference.observer.estimate_names
    wheels_mps = reference._fallback.read(0.0, stepper.x).wheel_speed_mps
    above_mps = float(np.max(wheels_mps)) + 1.0  # what the estimates say: above every axle

    def estimate(t_s: float, valid: bool) -> Estimate:
        values = np.full(len(names), above_mps / RADIUS_M)
        values[names.index("reference_speed_mps")] = above_mps
        n = len(names)
        return Estimate(t_s, values, np.full(n, 0.01), np.full(n, valid), 0, np.array([]),
                        math.nan, np.array([]), np.array([]))  # fmt: skip

    reference.log.append(estimate(0.01, True))
    assert reference.read(0.01, stepper.x).speed_mps == pytest.approx(above_mps, abs=0.01)
    reference.log.append(estimate(0.11, False))
    fallback = reference.read(0.11, stepper.x)
    limit = SCENARIO.settings.command.reference.deceleration_limit_mps2
    assert fallback.valid
    assert fallback.speed_mps == pytest.approx(above_mps - 0.1 * limit, abs=0.01)
