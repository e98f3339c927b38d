"""The fixed-rate loop's clock and the loop's receiving: deadlines on the grid, the wait's
idle time handed to the receiver, and the receiver taking frames as they come up to its cap."""

import threading
import time

import can
import pytest

from railobs.canbus.listening import listen_only_to
from railobs_gateway.config import GatewayConfig
from railobs_gateway.counters import Counters
from railobs_gateway.parts import build_parts
from railobs_gateway.ratekeeper import SPIN_S, RateKeeper
from railobs_gateway.receiver import Receiver
from railobs_gateway.zenoh_settings import ZenohSettings
from railobs_sim.rig import RigEmulator
from railobs_sim.scenario import load_scenario


class SteppingClock:
    """A clock that moves on by ``step_s`` each time it is read."""

    def __init__(self, start_s: float = 100.0, step_s: float = 1e-5) -> None:
        self.t_s, self.step_s = start_s, step_s

    def __call__(self) -> float:
        self.t_s += self.step_s
        return self.t_s


def test_the_wait_hands_its_idle_time_to_idle_and_keeps_the_grid() -> None:
    clock = SteppingClock()
    keeper = RateKeeper(1000.0, clock)
    asked: list[float] = []

    def idle(until_s: float) -> None:
        asked.append(until_s)
        clock.t_s = max(clock.t_s, until_s)  # busy until then, as a receiver would be

    first = keeper.wait(idle)
    assert first == pytest.approx(keeper.start_s + 0.001)
    assert asked == [pytest.approx(first - SPIN_S)]  # never past the spin before the deadline
    assert clock.t_s >= first
    clock.t_s += 0.0035  # a tick of 3.5 periods: an overrun, the missed ticks skipped
    late = keeper.wait(idle)
    assert keeper.overruns == 1
    assert (late - keeper.start_s) / keeper.period_s == pytest.approx(keeper.tick)
    assert late == pytest.approx(first + 0.003)  # tick 4: ticks 2 and 3 were missed


def test_the_spin_takes_frames_and_yields_only_when_none_came(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    clock = SteppingClock()
    keeper = RateKeeper(1000.0, clock)
    yields: list[float] = []
    monkeypatch.setattr(time, "sleep", lambda s_: yields.append(clock.t_s))
    spun: list[float] = []
    frames = iter([1, 1, 0, 1])  # a frame, a frame, none (a yield), a frame, then none

    def spin() -> int:
        spun.append(clock.t_s)
        return next(frames, 0)

    deadline = keeper.wait(lambda until_s: setattr(clock, "t_s", until_s), spin)
    assert len(spun) >= 5 and all(deadline - t <= SPIN_S for t in spun)
    assert len(yields) == len(spun) - 3  # a yield each time the spin took nothing
    assert clock.t_s >= deadline


def rig_frames(count: int) -> list[can.Message]:
    frames: list[can.Message] = []

    class Keep(can.Listener):
        def on_message_received(self, msg: can.Message) -> None:
            if len(frames) < count:
                frames.append(msg)

    with can.Bus(interface="virtual", channel="ratekeeper-rig") as bus:
        rig = RigEmulator(load_scenario("paper1-case1"), bus, speed=1e6, listener=Keep())
        stop = threading.Event()
        threading.Timer(0.2, stop.set).start()
        rig.run(stop)
    return frames


def loop_receiver(bus: can.BusABC) -> tuple[Receiver, Counters, frozenset[tuple[int, bool]]]:
    """The loop's receiver on ``bus`` as the gateway builds it, its counters and what it hears."""
    parts, counters = build_parts(GatewayConfig(zenoh=ZenohSettings(enabled=False))), Counters()
    hears = listen_only_to(bus, parts.received_ids(), in_kernel=False)
    receiver = Receiver(
        bus, parts.decoder, parts.store, counters, lambda _: None, time.monotonic,
        threading.Event(), hears=hears,
    )  # fmt: skip
    return receiver, counters, hears


def test_receiving_while_waiting_takes_frames_as_they_come_up_to_its_cap() -> None:
    with (
        can.Bus(interface="virtual", channel="ratekeeper") as bus,
        can.Bus(interface="virtual", channel="ratekeeper") as rig,
    ):
        receiver, counters, _ = loop_receiver(bus)
        for frame in rig_frames(3):
            rig.send(frame)
        soon = time.monotonic() + 0.5
        assert receiver.receive_until(soon, most=2) == 2  # the third waits for the next call
        assert receiver.receive_until(soon, most=2) == 1
        assert receiver.receive_until(time.monotonic() + 0.01, most=2) == 0  # none came
        assert counters.received == 3 and counters.used == 3 and counters.received_add_up()


def test_a_drain_goes_on_past_the_frames_it_does_not_take() -> None:
    with (
        can.Bus(interface="virtual", channel="ratekeeper-foreign") as bus,
        can.Bus(interface="virtual", channel="ratekeeper-foreign") as rig,
    ):
        receiver, counters, hears = loop_receiver(bus)
        foreign = next(i for i in range(0x700, 0x800) if (i, False) not in hears)
        rig.send(can.Message(arbitration_id=foreign, is_extended_id=False, data=bytes(8)))
        for frame in rig_frames(2):
            rig.send(frame)
        assert receiver.drain(most=10) == 3  # python-can's own filters would stop at the first
        assert counters.received == 2 and counters.used == 2 and counters.received_add_up()
