"""The rig emulator on python-can's virtual bus, in process: frames, timing, logs, closed loop."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import can
import numpy as np
import pytest

from railobs.canbus.codec import FrameDecoder, FrameEncoder, Reading
from railobs.canbus.database import load_database
from railobs.canbus.mapping import shipped_mapping
from railobs_sim.canlog import read_log, reference_run
from railobs_sim.evaluate import build_for, score
from railobs_sim.rig import RigEmulator
from railobs_sim.runner import simulate
from railobs_sim.scenario import load_scenario, parse_scenario

DATABASE = load_database()
CHANNEL_MAPS = shipped_mapping().plants


def short(name: str, duration_s: float) -> object:
    """A shipped scenario cut to ``duration_s``."""
    import tomllib

    from railobs_sim.scenario import resolve

    path = resolve(name)
    document = tomllib.loads(path.read_text(encoding="utf-8"))
    document["scenario"]["duration_s"] = duration_s
    return parse_scenario(document, source=str(path), text=path.read_text(encoding="utf-8"))


class Capture(can.Listener):
    def __init__(self) -> None:
        self.messages: list[can.Message] = []
        self.received_at: list[float] = []

    def on_message_received(self, msg: can.Message) -> None:
        self.messages.append(msg)
        self.received_at.append(time.monotonic())


def run_rig(scenario: object, *, speed: float, listener: can.Listener | None = None, **kw: object):
    with (
        can.Bus(interface="virtual", channel="rig-test", receive_own_messages=False) as rig_bus,
        can.Bus(interface="virtual", channel="rig-test") as peer,
    ):
        capture = Capture()
        notifier = can.Notifier(peer, [capture], timeout=0.01)
        emulator = RigEmulator(scenario, rig_bus, speed=speed, listener=listener, **kw)  # type: ignore[arg-type]
        report = emulator.run(threading.Event())
        guard_s = time.monotonic() + 60.0  # only against a hang: the notifier's pace is the host's
        while len(capture.messages) < report.sent.total() and time.monotonic() < guard_s:
            time.sleep(0.01)
        notifier.stop()
    return emulator, report, capture


def test_every_frame_goes_out_as_often_as_its_cycle_time_says() -> None:
    """Counts in plant time: the rig sends every frame due, late or not. The spacing in wall
    time is the host's (``bench/rig_timing.py`` reports it beside a bare sender's)."""
    emulator, report, capture = run_rig(short("paper1-case1", 2.0), speed=1.0)
    assert report.ended_by == "end of scenario" and report.send_failures == 0
    periods = emulator.frame_periods_s
    assert set(periods) == {
        "RigWheelSpeed12", "RigWheelSpeed34", "RigRoller", "RigMotorTorque12",
        "RigMotorTorque34", "RigForceWheel1", "RigForceWheel2", "RigForceWheel3",
        "RigForceWheel4",
    }  # fmt: skip
    by_id: dict[int, list[float]] = {}
    for message, at in zip(capture.messages, capture.received_at, strict=True):
        by_id.setdefault(message.arbitration_id, []).append(at)
    for name, period in periods.items():
        times = np.array(by_id[DATABASE.get_message_by_name(name).frame_id])
        assert len(times) == pytest.approx(2.0 / period + 1, abs=1), name
        assert np.all(np.diff(times) >= 0), name  # in order


def test_what_the_rig_sends_decodes_into_its_sensors_values() -> None:
    _, report, capture = run_rig(short("paper1-case1", 6.0), speed=20.0)
    decoder = FrameDecoder(DATABASE, CHANNEL_MAPS["running-gear"])
    readings = [
        decoder.decode(m.arbitration_id, bytes(m.data), m.timestamp) for m in capture.messages
    ]
    assert all(isinstance(r, Reading) for r in readings)
    assert len(readings) == sum(report.sent.values())
    roller = [r.values[0] for r in readings if isinstance(r, Reading) and r.frame == "RigRoller"]
    assert max(roller) > 20.0  # the roller spun up: ~5 m/s on its radius
    assert roller[0] < 1.5  # it started from a crawl (0.09 m/s), one encoder quantum 0.38 rad/s


@pytest.mark.parametrize("suffix", [".log", ".asc", ".blf"])
def test_a_recorded_log_evaluates_like_the_offline_run(tmp_path: Path, suffix: str) -> None:
    scenario = load_scenario("paper1-case1")
    path = tmp_path / f"rig{suffix}"
    with can.Logger(path) as logger:
        _, report, _ = run_rig(scenario, speed=50.0, listener=logger)
    log = read_log(path, "running-gear")
    assert log.received == sum(report.sent.values()) and not log.rejected
    recorded = reference_run(log, scenario, str(path))
    offline = simulate(scenario)
    from_log, estimates_log = score(build_for("ekf-pe", scenario, recorded), recorded)
    from_run, estimates_run = score(build_for("ekf-pe", scenario, offline), offline)
    assert from_log.finite and from_run.finite
    n = min(len(estimates_log.time_s), len(estimates_run.time_s))
    for name in ("omega_lr_radps", "omega_roller_radps"):
        difference = estimates_log.column(name)[:n] - estimates_run.column(name)[:n]
        scale = np.sqrt(np.mean(estimates_run.column(name)[:n] ** 2))
        assert np.sqrt(np.mean(difference**2)) < 0.005 * scale, name
    mu_gap = np.abs(estimates_log.column("mu_lr")[:n] - estimates_run.column("mu_lr")[:n])
    assert np.median(mu_gap) < 0.01
    # The force-torque frames stand in for the truth: the force error agrees with the offline one.
    assert from_log.creep_force_err_norm == pytest.approx(from_run.creep_force_err_norm, abs=0.03)
    assert from_log.mu_mae is None  # a log has no track friction


def torque_commands(encoder: FrameEncoder, torque_nm: float) -> list[tuple[int, bytes]]:
    """Both command frames, every motor at ``torque_nm``: ``(id, data)`` each."""
    frames = []
    for frame in ("CtrlTorqueCommand12", "CtrlTorqueCommand34"):
        index = 1 if frame.endswith("12") else 3
        motors = (f"Motor{index}TorqueCommand", f"Motor{index + 1}TorqueCommand")
        frames.append(encoder.encode(frame, dict.fromkeys(motors, torque_nm)))
    return frames


def command_sender(bus: can.BusABC, torque_nm: float, stop: threading.Event, corrupt: bool) -> None:
    encoder = FrameEncoder(DATABASE)
    sent_corrupt = False
    while not stop.is_set():
        for frame_id, data in torque_commands(encoder, torque_nm):
            if corrupt and not sent_corrupt:
                data, sent_corrupt = data[:-1] + bytes([data[-1] ^ 0xFF]), True
            bus.send(can.Message(arbitration_id=frame_id, data=data, is_extended_id=False))
        time.sleep(0.01)


def test_a_closed_loop_rig_follows_the_controllers_commands() -> None:
    scenario = short("paper1-case1", 1.5)
    stop = threading.Event()
    with (
        can.Bus(interface="virtual", channel="closed-loop") as rig_bus,
        can.Bus(interface="virtual", channel="closed-loop") as controller,
    ):
        capture = Capture()
        notifier = can.Notifier(controller, [capture], timeout=0.01)
        emulator = RigEmulator(scenario, rig_bus, speed=1.0, closed_loop=True)
        sender = threading.Thread(target=command_sender, args=(controller, 2.0, stop, True))
        sender.start()  # what came before the rig was built, it drops unread
        report = emulator.run(threading.Event())
        stop.set()
        sender.join()
        notifier.stop()
    # how many arrive in 1.5 s is the host's business; that they are taken and obeyed is not
    assert report.commands_used > 0 and report.commands_rejected == {"bad-checksum": 1}
    decoder = FrameDecoder(DATABASE, CHANNEL_MAPS["running-gear"])
    torques = [
        r.values[0]
        for m in capture.messages
        if isinstance(r := decoder.decode(m.arbitration_id, bytes(m.data), m.timestamp), Reading)
        and r.frame == "RigMotorTorque12"
    ]
    assert any(t == pytest.approx(2.0, abs=0.05) for t in torques)  # commanded, not scheduled


def test_without_commands_a_closed_loop_rig_drives_nothing() -> None:
    with can.Bus(interface="virtual", channel="no-controller") as rig_bus:
        emulator = RigEmulator(short("paper1-case1", 0.5), rig_bus, speed=5.0, closed_loop=True)
        initial = emulator.plant.x.copy()
        emulator.run(threading.Event())
    assert np.all(emulator.plant.u == 0.0)
    assert np.all(emulator.plant.x <= initial + 1e-9)  # no torque: nothing spun up


def test_a_closed_loop_rig_takes_no_command_sent_before_it_was_built() -> None:
    with (
        can.Bus(interface="virtual", channel="early-commands") as rig_bus,
        can.Bus(interface="virtual", channel="early-commands") as controller,
    ):
        # both command frames, once, to a rig not yet built
        for frame_id, data in torque_commands(FrameEncoder(DATABASE), 2.0):
            controller.send(can.Message(arbitration_id=frame_id, data=data, is_extended_id=False))
        emulator = RigEmulator(short("paper1-case1", 0.3), rig_bus, speed=5.0, closed_loop=True)
        report = emulator.run(threading.Event())
    assert sum(report.sent.values()) > 0  # it ran
    assert report.commands_used == 0 and not report.commands_rejected
    assert np.all(emulator.plant.u == 0.0)


class StopAfter(can.Listener):
    """Sets ``stop`` once the rig has sent ``frames`` frames: a stop at a known plant time,
    however fast or slow the host runs the rig."""

    def __init__(self, stop: threading.Event, frames: int) -> None:
        self.stop, self.left = stop, frames

    def on_message_received(self, msg: can.Message) -> None:
        self.left -= 1
        if self.left <= 0:
            self.stop.set()


def test_a_stop_request_ends_the_run_promptly() -> None:
    stop = threading.Event()
    with can.Bus(interface="virtual", channel="stop-test") as bus:
        listener = StopAfter(stop, frames=300)  # ~0.1 s of paper 1's rig (2,900 frames/s)
        emulator = RigEmulator(load_scenario("paper1-case1"), bus, speed=1.0, listener=listener)
        report = emulator.run(stop)
    assert report.ended_by == "stopped by a signal"
    # the run ends at the burst after the stop: nothing of the 18 s beyond a frame cycle more
    assert report.simulated_s <= 0.1 + 0.02
    assert report.sent.total() <= 300 + 9
