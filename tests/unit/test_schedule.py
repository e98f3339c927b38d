"""The gateway's output schedule: each frame's cycle in whole loop ticks, Zenoh's periods too."""

from __future__ import annotations

import numpy as np

from railobs.canbus.database import load_database
from railobs_gateway.schedule import OutputSchedule

DATABASE = load_database()


def test_each_output_goes_on_the_ticks_its_cycle_rounds_to() -> None:
    schedule = OutputSchedule.build(
        DATABASE, ["GwSpeed12", "GwSpeedStd", "GwStatus"], rate_hz=500.0, estimates_hz=50.0,
        status_hz=2.0,
    )  # fmt: skip
    assert schedule.frame_ticks == {"GwSpeed12": 5, "GwSpeedStd": 10, "GwStatus": 50}
    assert [t for t in range(21) if schedule.frame_due(t, "GwSpeed12")] == [0, 5, 10, 15, 20]
    assert schedule.due(10, ["GwSpeed12", "GwSpeedStd", "GwStatus"]) == ["GwSpeed12", "GwSpeedStd"]
    assert (schedule.estimate_ticks, schedule.status_ticks) == (10, 250)
    assert schedule.estimates_due(30) and not schedule.estimates_due(35)


def test_a_cycle_shorter_than_a_tick_or_an_event_frame_goes_every_tick() -> None:
    slow = OutputSchedule.build(
        DATABASE, ["GwSpeed12", "GwCommand"], rate_hz=50.0, estimates_hz=500.0, status_hz=2.0
    )
    assert slow.frame_ticks == {"GwSpeed12": 1, "GwCommand": 1} and slow.estimate_ticks == 1


def test_frames_that_share_a_cycle_are_spread_over_it() -> None:
    frames = ["GwSpeed12", "GwSpeed34", "GwFriction", "GwVehicleSpeed"]
    schedule = OutputSchedule.build(DATABASE, frames, rate_hz=1000.0, estimates_hz=50.0,
                                    status_hz=2.0)  # fmt: skip
    assert set(schedule.frame_ticks.values()) == {10}
    on_ticks = {name: [t for t in range(40) if schedule.frame_due(t, name)] for name in frames}
    for ticks in on_ticks.values():
        assert len(ticks) == 4 and set(np.diff(ticks)) == {10}
    per_tick = [len(schedule.due(t, frames)) for t in range(40)]
    assert max(per_tick) == 1 and sum(per_tick) == 16  # one a tick at most, none left out
