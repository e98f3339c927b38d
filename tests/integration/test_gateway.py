"""The gateway on python-can's virtual bus with the rig emulator, and Zenoh on loopback."""

from __future__ import annotations

import dataclasses
import datetime
import functools
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import textwrap
import threading
import time
import tomllib
from pathlib import Path

import can
import numpy as np
import pytest
import zenoh
from waiting import until

from railobs.canbus.checksum import frame_checksum
from railobs.canbus.codec import FrameEncoder
from railobs.canbus.database import load_database
from railobs.config import ConfigError
from railobs.observers import Estimate
from railobs.observers.base import Health
from railobs_gateway.config import (
    CommandSettings,
    GatewayConfig,
    LoopSettings,
    ObserverEntry,
    load_config,
)
from railobs_gateway.counters import Counters
from railobs_gateway.gateway import Gateway
from railobs_gateway.payload import SCHEMA_VERSION, LoopStatus, StatusPayload, decode, encode
from railobs_gateway.secoc import command_signals, read_key_file, write_key_file
from railobs_gateway.zenoh_link import ZenohLink
from railobs_gateway.zenoh_session import session_config
from railobs_gateway.zenoh_settings import ZenohSettings
from railobs_sim.evaluate import build_for, score
from railobs_sim.observer_settings import observer_settings
from railobs_sim.rig import RigEmulator
from railobs_sim.runner import simulate
from railobs_sim.scenario import parse_scenario, resolve

DATABASE = load_database()
BIN = Path(sys.executable).parent
DEFAULT_OBSERVER = GatewayConfig().observers[0].name
ROOT = Path(__file__).resolve().parents[2]


def cut(name: str, duration_s: float):  # type: ignore[no-untyped-def]
    path = resolve(name)
    document = tomllib.loads(path.read_text(encoding="utf-8"))
    document["scenario"]["duration_s"] = duration_s
    return parse_scenario(document, source=str(path), text=path.read_text(encoding="utf-8"))


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "gateway.toml"
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.parametrize(
    ("text", "key"),
    [
        ("[loop]\nrate_hz = 5000.0\n", "loop.rate_hz"),
        ("[loop]\nrat_hz = 500.0\n", "loop.rat_hz"),
        ('[[observers]]\nname = "ekf-pee"\n', "observers[0].name"),
        ('[[observers]]\nname = "robust-lmi"\n', "observers[0].name"),
        ('[plant]\nname = "tram"\n', "plant.name"),
        ('[zenoh]\nmode = "mesh"\n', "zenoh.mode"),
        ("[bus]\nbitrate = -5\n", "bus.bitrate"),
        ('[[observers]]\nname = "ekf-pe"\nbelief_mu0 = 1.5\n', "observers[0].belief_mu0"),
    ],
)
def test_a_bad_config_names_its_key(tmp_path: Path, text: str, key: str) -> None:
    with pytest.raises(ConfigError) as caught:
        load_config(write(tmp_path, text), environment={})
    assert caught.value.key == key


def test_command_line_beats_environment_beats_file_beats_defaults(tmp_path: Path) -> None:
    path = write(
        tmp_path, '[bus]\nchannel = "from-file"\ninterface = "virtual"\n[loop]\nrate_hz = 400.0\n'
    )
    assert load_config(None, environment={}).bus.channel == "vcan0"
    assert load_config(path, environment={}).bus.channel == "from-file"
    env = {"RAILOBS_CHANNEL": "from-env", "RAILOBS_RATE_HZ": "250"}
    config = load_config(path, environment=env)
    assert (config.bus.channel, config.loop.rate_hz, config.bus.interface) == (
        "from-env",
        250.0,
        "virtual",
    )
    config = load_config(path, environment=env, overrides={"bus.channel": "from-cli"})
    assert config.bus.channel == "from-cli" and config.loop.rate_hz == 250.0
    with pytest.raises(ConfigError, match="RAILOBS_RATE_HZ"):
        load_config(path, environment={"RAILOBS_RATE_HZ": "fast"})


def test_a_broken_config_stops_the_process_with_the_key(tmp_path: Path) -> None:
    path = write(tmp_path, "[loop]\nrate_hz = 50.0\n")
    done = subprocess.run(
        [str(BIN / "railobs-gateway"), "--config", str(path)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 2
    assert "loop.rate_hz" in done.stderr and "Traceback" not in done.stderr


class Recorder:
    def __init__(self) -> None:
        self.rows: list[tuple[float, str, Estimate]] = []

    def __call__(self, t_s: float, name: str, estimate: Estimate) -> None:
        self.rows.append((t_s, name, estimate))


def gateway_config(scenario, channel: str, zenoh_port: int | None = None) -> GatewayConfig:  # type: ignore[no-untyped-def]
    settings = observer_settings(scenario)
    return GatewayConfig(
        loop=LoopSettings(rate_hz=500.0, measurement_lag_s=settings.measurement_lag_s),
        observers=(
            ObserverEntry(
                "ekf-pe",
                tuning=str(ROOT / "docs" / "tuned" / "ekf-pe.toml"),
                initial_speed_mps=scenario.observer_initial_speed_mps(),
                initial_mu0=scenario.observer_initial_mu0(),
            ),
            ObserverEntry("open-loop", initial_speed_mps=scenario.observer_initial_speed_mps()),
        ),
        zenoh=ZenohSettings(
            enabled=zenoh_port is not None,
            vehicle="test",
            listen=(f"tcp/127.0.0.1:{zenoh_port}",) if zenoh_port else (),
        ),
    )


def inject_corrupt_frames(bus: can.BusABC) -> None:
    """A bad checksum, a wrong length and an out-of-range value, amid the rig's frames."""
    message = DATABASE.get_message_by_name("RigWheelSpeed12")
    good = bytearray(
        FrameEncoder(DATABASE).encode("RigWheelSpeed12", {"Wheel1Speed": 1.0, "Wheel2Speed": 1.0})[
            1
        ]
    )
    bad_checksum = bytes(good[:-1]) + bytes([good[-1] ^ 0x01])
    out_of_range = bytearray(good)
    out_of_range[0:3] = (2**23 - 1).to_bytes(3, "little")
    out_of_range[-1] = frame_checksum(message.frame_id, bytes(out_of_range))
    for data in (bad_checksum, bytes(good[:5]), bytes(out_of_range)):
        bus.send(can.Message(arbitration_id=message.frame_id, data=data, is_extended_id=False))
        time.sleep(0.05)


def test_the_gateway_estimates_as_offline_counts_everything_and_flags_stale_inputs() -> None:
    scenario = cut("paper1-case1", 4.0)
    channel = "gateway-test"
    recorder = Recorder()
    status_frames: list[tuple[float, can.Message]] = []
    with (
        can.Bus(interface="virtual", channel=channel) as gateway_bus,
        can.Bus(interface="virtual", channel=channel) as rig_bus,
        can.Bus(interface="virtual", channel=channel) as tap,
        can.Bus(interface="virtual", channel=channel) as intruder,
    ):
        status_id = DATABASE.get_message_by_name("GwStatus").frame_id
        speeds_id, sigmas_id = (DATABASE.get_message_by_name(n).frame_id
                                for n in ("GwSpeed12", "GwSpeedStd"))  # fmt: skip
        speed_frames: list[can.Message] = []

        def tapped(m: can.Message) -> None:
            if m.arbitration_id == status_id:
                status_frames.append((time.monotonic(), m))
            elif m.arbitration_id in (speeds_id, sigmas_id):
                speed_frames.append(m)

        notifier = can.Notifier(tap, [tapped])
        gateway = Gateway(gateway_config(scenario, channel), gateway_bus, on_estimates=recorder)
        stop = threading.Event()
        runner = threading.Thread(target=lambda: gateway.run(stop))
        runner.start()
        assert until(lambda: status_frames), "the gateway sent no status"  # its loop runs
        injector = threading.Timer(1.0, inject_corrupt_frames, args=(intruder,))
        injector.start()
        RigEmulator(scenario, rig_bus).run(threading.Event())
        rig_ended = time.monotonic()
        until(
            lambda: any(
                at > rig_ended and m.data[1] >> 4 | m.data[2] << 4 for at, m in status_frames
            )
        )  # the inputs go stale
        stop.set()
        runner.join()
        injector.join()
        notifier.stop()
    counters = gateway.counters
    assert counters.received_add_up()
    assert counters.rejected == {"bad-checksum": 1, "wrong-length": 1, "out-of-range": 1}
    assert counters.can_dropped == 0 and counters.can_send_failures == 0
    # The live estimates: finite, nothing valid while converging, then valid ones that follow
    # the rig's spin-up. How closely in time is the host's business on a loaded machine (the
    # rig and the gateway share this interpreter): the estimates themselves are held to
    # railobs eval's in the replay test, the latency is bench/'s.
    rows = [e for _, name, e in recorder.rows if name == "ekf-pe"]
    assert all(np.isfinite(e.values).all() for e in rows)
    assert rows[0].health & Health.CONVERGING and not rows[0].valid.any()
    names = gateway.estimate_names("ekf-pe")
    wheel = names.index("omega_lr_radps")
    valid = [e.values[wheel] for e in rows if e.valid[wheel]]
    peak = float(np.max(simulate(scenario).state_of("omega_lr_radps")))
    assert valid and max(valid) > 0.5 * peak and all(-0.1 * peak < v < 1.2 * peak for v in valid)
    # Each speed's sigma on CAN (GwSpeedStd, beside GwSpeed12): the observer's sigma to the
    # signal's 0.01 rad/s, 2.54 for "this or more".
    sigmas = [DATABASE.decode_message(sigmas_id, m.data)["EstWheel1SpeedStd"]
              for m in speed_frames if m.arbitration_id == sigmas_id]  # fmt: skip
    assert sigmas and any(m.arbitration_id == speeds_id for m in speed_frames)
    stds = np.minimum([e.std[wheel] for e in rows], 2.54)
    assert all(min(stds) - 0.005 <= sigma <= max(stds) + 0.005 for sigma in sigmas)
    assert len(set(sigmas)) > 10  # it follows the observer, not a constant
    # staleness: flagged once the rig's frames end (within three loop periods on the loop's
    # own clock: test_on_the_loops_own_clock_stale_inputs_are_flagged_within_three_loop_periods)
    assert _stale_after(rig_ended, status_frames)


def _set_once(condition, event: threading.Event) -> None:  # type: ignore[no-untyped-def]
    if until(condition):
        event.set()


def _stale_after(t: float, status_frames: list[tuple[float, can.Message]]) -> bool:
    """Whether a GwStatus after ``t`` flags an input stale."""
    return any(at > t and m.data[1] >> 4 | m.data[2] << 4 for at, m in list(status_frames))


def test_zenoh_carries_estimates_status_liveliness_and_the_queryable() -> None:
    # 3 s: in the first 1.5 s of traction the wheels' speeds are not yet valid (their sigma,
    # ~0.25 rad/s from the slip the friction's uncertainty allows, is over 1.5 % of them).
    scenario = cut("paper1-case1", 3.0)
    channel, port = "gateway-zenoh", 17461
    config = gateway_config(scenario, channel, zenoh_port=port)
    seen: list[tuple[str, dict]] = []  # type: ignore[type-arg]
    stamps: list[tuple[str, datetime.datetime | None]] = []  # encoding and HLC time per sample

    def take(sample: zenoh.Sample) -> None:
        key, data = str(sample.key_expr), sample.payload.to_bytes()
        decode(key, data)  # raises if it is not what the payload schema says
        seen.append((key, json.loads(data)))
        stamp = sample.timestamp
        stamps.append((str(sample.encoding), None if stamp is None else stamp.get_time()))

    with (
        can.Bus(interface="virtual", channel=channel) as gateway_bus,
        can.Bus(interface="virtual", channel=channel) as rig_bus,
    ):
        gateway = Gateway(config, gateway_bus)
        stop = threading.Event()
        with ZenohLink(config.zenoh, gateway.describe) as link:
            runner = threading.Thread(target=lambda: gateway.run(stop, link.session))
            runner.start()
            with zenoh.open(session_config("peer", [], [f"tcp/127.0.0.1:{port}"], False)) as peer:
                subscriber = peer.declare_subscriber("railobs/test/**", take)
                started = datetime.datetime.now(datetime.UTC)
                assert until(lambda: any(k.endswith("/status") for k, _ in seen))  # connected
                RigEmulator(scenario, rig_bus).run(threading.Event())
                alive = [str(r.ok.key_expr) for r in peer.liveliness().get("railobs/**") if r.ok]
                info = [
                    json.loads(r.ok.payload.to_string())
                    for r in peer.get("railobs/test/*/info")
                    if r.ok
                ]
                subscriber.undeclare()
            stop.set()
            runner.join()
    keys = {key for key, _ in seen}
    assert {
        "railobs/test/gear1/est/ekf-pe",
        "railobs/test/gear1/est/open-loop",
        "railobs/test/gear1/status",
    } <= keys
    estimates = [p for k, p in seen if k.endswith("/est/ekf-pe")]
    assert estimates[-1]["units"]["omega_lr_radps"] == "rad/s"
    valid = [p["values"]["omega_lr_radps"] for p in estimates if p["valid"]["omega_lr_radps"]]
    assert valid and max(valid) > 5.0  # the rig spun up
    assert all(p["std"]["omega_lr_radps"] > 0.0 for p in estimates)  # each with its sigma
    assert [p["seq"] for p in estimates] == sorted(p["seq"] for p in estimates)
    assert alive == ["railobs/test/gear1"]
    assert {encoding for encoding, _ in stamps} == {"application/json"}
    times = [t for _, t in stamps if t is not None]
    assert len(times) == len(stamps) and min(times) >= started - datetime.timedelta(seconds=5)
    assert info and info[0]["config"]["plant"]["name"] == "running-gear"
    assert info[0]["status"]["primary"] == "ekf-pe"


def test_sigterm_stops_the_gateway_cleanly_with_its_counters(tmp_path: Path) -> None:
    import socket

    address = str(tmp_path / "notify")
    with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM) as listener:
        listener.bind(address)
        listener.settimeout(120)  # a guard against a hang: a loaded host imports slowly
        env = {**os.environ, "RAILOBS_INTERFACE": "virtual", "RAILOBS_CHANNEL": "sigterm-test",
               "NOTIFY_SOCKET": address, "WATCHDOG_USEC": "400000"}  # fmt: skip
        # A --duration far beyond the test's guard: the signal, not the deadline, ends it (a
        # pending deadline once kept the process alive until it expired).
        gateway = subprocess.Popen(
            [str(BIN / "railobs-gateway"), "--log-json", "--duration", "3600"],
            stderr=subprocess.PIPE, text=True, env=env,
        )  # fmt: skip
        while listener.recv(64) != b"WATCHDOG=1":  # the loop has ticked: signals are handled
            pass
    gateway.send_signal(signal.SIGTERM)
    _, stderr = gateway.communicate(timeout=30)
    assert gateway.returncode == 0, stderr
    lines = [json.loads(line) for line in stderr.splitlines() if line.startswith("{")]
    counters = lines[-1]["counters"]
    assert counters["ticks"] > 0 and counters["received"] == 0
    assert counters["can_published"] > 0
    assert counters["kernel_dropped"] is None  # a virtual bus has no kernel to say
    assert shutil.which("railobs-gateway", path=str(BIN))


def record_rig_log(path: Path, duration_s: float, speed: float = 20.0):  # type: ignore[no-untyped-def]
    """Paper 1's rig for ``duration_s``, faster than real time, logged by python-can."""
    scenario = cut("paper1-case1", duration_s)
    with (
        can.Bus(interface="virtual", channel=f"record-{path.name}") as rig_bus,
        can.Logger(path) as logger,
    ):
        RigEmulator(scenario, rig_bus, speed=speed, listener=logger).run(threading.Event())
    return scenario


def test_replaying_a_log_through_the_gateway_gives_the_estimates_of_railobs_eval(
    tmp_path: Path,
) -> None:
    log = tmp_path / "rig.log"
    scenario = record_rig_log(log, 6.0, speed=50.0)
    from railobs_sim.canlog import read_log, reference_run

    recorded = reference_run(read_log(log, "running-gear"), scenario, str(log))
    _, offline = score(build_for("ekf-pe", scenario, recorded, None), recorded)

    config = gateway_config(scenario, "replay")
    config = GatewayConfig(
        loop=config.loop,
        observers=(
            ObserverEntry(
                "ekf-pe",
                initial_speed_mps=scenario.observer_initial_speed_mps(),
                initial_mu0=scenario.observer_initial_mu0(),
            ),
        ),
        zenoh=config.zenoh,
    )
    recorder = Recorder()
    with can.Bus(interface="virtual", channel="replay") as bus:
        gateway = Gateway(config, bus, on_estimates=recorder)
        counters = gateway.replay(can.LogReader(log))
    assert counters.received_add_up() and not counters.rejected
    replayed = {round(t, 6): e.values for t, _, e in recorder.rows}
    common = [k for k, t in enumerate(offline.time_s) if round(float(t), 6) in replayed]
    assert len(common) > 0.95 * len(offline.time_s)
    for k in common:
        np.testing.assert_allclose(
            replayed[round(float(offline.time_s[k]), 6)], offline.values[k], atol=1e-9
        )


def test_the_replay_command_writes_the_estimates(tmp_path: Path) -> None:
    log = tmp_path / "rig.asc"
    record_rig_log(log, 1.0)
    csv = tmp_path / "estimates.csv"
    done = subprocess.run(
        [str(BIN / "railobs-gateway"), "replay", str(log), "--csv", str(csv)],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "rejected 0" in done.stdout
    rows = csv.read_text().splitlines()
    header = rows[0].split(",")
    assert header[:2] == ["t_s", "omega_lr_radps"] and len(rows) > 400
    assert {"omega_lr_radps_valid", "omega_lr_radps_std"} <= set(header)
    last = dict(zip(header, rows[-1].split(","), strict=True))
    assert last["omega_lr_radps_valid"] in {"0", "1"} and float(last["omega_lr_radps_std"]) > 0


def test_a_killed_rig_goes_stale_its_speeds_invalid_and_a_restarted_one_recovers() -> None:
    """Seen at some point after each event, whatever the host's load: the bound of three loop
    periods itself is checked on the loop's own clock
    (``test_on_the_loops_own_clock_stale_inputs_are_flagged_within_three_loop_periods``)."""
    scenario = cut("paper1-case1", 30.0)
    channel = "rig-restart"
    status_id = DATABASE.get_message_by_name("GwStatus").frame_id
    speeds_id = DATABASE.get_message_by_name("GwSpeed12").frame_id
    out: list[tuple[float, can.Message]] = []

    def stale(message: can.Message) -> int:
        return message.data[1] >> 4 | message.data[2] << 4

    def wheel_valid(message: can.Message) -> bool:
        return bool(DATABASE.decode_message(speeds_id, message.data)["EstWheel1SpeedValid"])

    def seen_after(t: float, kind: int, test) -> bool:  # type: ignore[no-untyped-def]
        return any(at > t and m.arbitration_id == kind and test(m) for at, m in list(out))

    with (
        can.Bus(interface="virtual", channel=channel) as gateway_bus,
        can.Bus(interface="virtual", channel=channel) as tap,
    ):
        notifier = can.Notifier(tap, [lambda m: out.append((time.monotonic(), m))])
        gateway = Gateway(gateway_config(scenario, channel), gateway_bus)
        stop = threading.Event()
        runner = threading.Thread(target=lambda: gateway.run(stop))
        runner.start()
        seen = {}
        for run in ("first", "second"):  # the rig runs, is killed, and runs again
            kill = threading.Event()
            started = time.monotonic()
            with can.Bus(interface="virtual", channel=channel) as rig_bus:
                rig = RigEmulator(scenario, rig_bus)
                taken = functools.partial(seen_after, started, speeds_id, wheel_valid)
                threading.Thread(target=_set_once, args=(taken, kill)).start()  # once taken
                rig.run(kill)
            killed = time.monotonic()
            seen[f"{run} valid"] = seen_after(started, speeds_id, wheel_valid)
            seen[f"{run} stale"] = until(lambda: seen_after(killed, status_id, stale))  # noqa: B023
            seen[f"{run} invalid"] = until(
                lambda: seen_after(killed, speeds_id, lambda m: not wheel_valid(m))  # noqa: B023
            )
        stop.set()
        runner.join()
        notifier.stop()
    assert all(seen.values()), seen
    assert all(np.isfinite(DATABASE.decode_message(speeds_id, m.data)["EstWheel1Speed"])
               for _, m in out if m.arbitration_id == speeds_id)  # fmt: skip
    assert gateway.counters.received_add_up()


def test_the_monitor_shows_records_and_plots_what_a_gateway_publishes(tmp_path: Path) -> None:
    port = 17463
    config = write(
        tmp_path,
        textwrap.dedent(
            f"""
            [bus]
            interface = "virtual"
            channel = "monitor-test"
            [zenoh]
            vehicle = "mon"
            listen = ["tcp/127.0.0.1:{port}"]
            publish_rate_hz = 20.0
            """
        ),
    )
    gateway = subprocess.Popen(
        [str(BIN / "railobs-gateway"), "--config", str(config), "--duration", "8"],
        stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    record, figure = tmp_path / "seen.jsonl", tmp_path / "seen.png"
    # Another peer puts what no gateway would on the same keys: a list, a string, wrong
    # types, missing fields, no JSON at all. The monitor must skip and count them.
    malformed = [
        b"[1, 2]", b'"status"', b'{"t_s": "late", "values": {}}', b'{"values": 3}',
        b'{"stale_inputs": "RigRoller"}', b'{"loop": {"overruns": "x"}}', b"\xff{",
    ]  # fmt: skip
    # And a well-formed status of a gateway that does not exist (no liveliness token).
    ghost = encode(
        StatusPayload(
            version=SCHEMA_VERSION,
            t_s=1.0,
            seq=1,
            primary="ekf-pe",
            observers=["ekf-pe"],
            health={},
            stale_inputs=[],
            foreign_sender=False,
            kernel_drops=False,
            input_conflicts=[],
            implausible_inputs=[],
            loop=LoopStatus(rate_hz=1000.0, overruns=0, last_lateness_us=0.0),
            counters=Counters().payload(),
        )
    )
    stop = threading.Event()
    with zenoh.open(session_config("peer", [f"tcp/127.0.0.1:{port + 1}"], [], False)) as rogue:

        def forge() -> None:
            while not stop.wait(0.05):
                for k, payload in enumerate(malformed):
                    kind = "status" if k % 2 else "est/ekf-pe"
                    rogue.put(f"railobs/mon/gear1/{kind}", payload)
                rogue.put("railobs/mon/ghost/status", ghost)

        forger = threading.Thread(target=forge)
        forger.start()
        monitor = subprocess.run(
            [str(BIN / "railobs-gateway"), "monitor", "--key", "railobs/mon/**", "--connect",
             f"tcp/127.0.0.1:{port}", "--connect", f"tcp/127.0.0.1:{port + 1}", "--duration",
             "5", "--record", str(record), "--plot", str(figure)],
            capture_output=True, text=True, timeout=60,
        )  # fmt: skip
        stop.set()
        forger.join()
    _, stderr = gateway.communicate(timeout=60)
    assert monitor.returncode == 0, monitor.stderr
    assert gateway.returncode == 0, stderr
    assert f"railobs/mon/gear1  primary {DEFAULT_OBSERVER}" in monitor.stdout
    assert "stale RigWheelSpeed12" in monitor.stdout  # no rig: every input is missing, and says so
    skipped = re.search(r"(\d+) malformed skipped", monitor.stderr)
    assert skipped and int(skipped.group(1)) > 0, monitor.stderr
    assert "[NO LIVELINESS TOKEN: not a gateway]  railobs/mon/ghost" in monitor.stdout
    foreign = re.search(r"(\d+) foreign \(no liveliness token\)", monitor.stderr)
    assert foreign and int(foreign.group(1)) > 0, monitor.stderr
    recorded = [json.loads(line) for line in record.read_text().splitlines()]
    assert {r["key"] for r in recorded} == {
        f"railobs/mon/gear1/est/{DEFAULT_OBSERVER}",
        "railobs/mon/gear1/status",
        "railobs/mon/ghost/status",
    }
    assert not any(r["live"] for r in recorded if "/ghost/" in r["key"])
    assert any(r["live"] for r in recorded if "/gear1/" in r["key"])
    assert all(isinstance(r["payload"], dict) for r in recorded)
    assert all(isinstance(r["payload"]["t_s"], float) for r in recorded if "/est/" in r["key"])
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_under_systemd_the_gateway_says_ready_feeds_the_watchdog_and_says_stopping(
    tmp_path: Path,
) -> None:
    import socket

    address = str(tmp_path / "notify")
    with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM) as listener:
        listener.bind(address)
        listener.settimeout(120)  # a guard against a hang: a loaded host imports slowly
        env = {**os.environ, "NOTIFY_SOCKET": address, "WATCHDOG_USEC": "400000",
               "RAILOBS_INTERFACE": "virtual", "RAILOBS_CHANNEL": "systemd-test"}  # fmt: skip
        started = time.monotonic()
        gateway = subprocess.Popen(
            [str(BIN / "railobs-gateway"), "--duration", "3"], env=env, stderr=subprocess.DEVNULL
        )
        states = []
        while not states or states[-1] != "STOPPING=1":
            states.append(listener.recv(64).decode())
        gateway.wait(timeout=30)
        elapsed_s = time.monotonic() - started
    assert gateway.returncode == 0
    assert states[0] == "READY=1"
    # Fed every 0.2 s of the loop's time (half WATCHDOG_USEC): at least once, and never more
    # often than the time the process ran allows, however slowly a loaded host ran it.
    assert 1 <= states.count("WATCHDOG=1") <= elapsed_s / 0.2 + 1


def test_an_authenticated_command_selects_the_observer_on_can_and_restarts_them(
    tmp_path: Path,
) -> None:
    scenario = cut("paper1-case1", 1.0)
    key_file = tmp_path / "gateway.key"
    write_key_file(key_file)
    key = read_key_file(key_file, "test")
    channel = "command-test"
    status_id = DATABASE.get_message_by_name("GwStatus").frame_id
    modes: list[int] = []
    open_loop_health: list[int] = []

    def seen(t_s: float, name: str, estimate: Estimate) -> None:
        if name == "open-loop":
            open_loop_health.append(estimate.health)

    def converging() -> bool:
        return bool(open_loop_health and open_loop_health[-1] & Health.CONVERGING)

    with (
        can.Bus(interface="virtual", channel=channel) as gateway_bus,
        can.Bus(interface="virtual", channel=channel) as controller,
    ):
        notifier = can.Notifier(
            controller,
            [lambda m: modes.append(m.data[0] & 0x0F) if m.arbitration_id == status_id else None],
        )
        config = dataclasses.replace(
            gateway_config(scenario, channel),
            commands=CommandSettings(enabled=True, key_file=str(key_file), max_per_s=100.0),
        )
        gateway = Gateway(config, gateway_bus, on_estimates=seen)
        stop = threading.Event()
        runner = threading.Thread(target=lambda: gateway.run(stop))
        runner.start()
        settled = until(lambda: bool(open_loop_health) and not converging())
        command_id = DATABASE.get_message_by_name("GwCommand").frame_id
        encoder = FrameEncoder(DATABASE)
        for signals in (
            {"Reset": 1, "SelectObserver": 5, "Freshness": 1, "Mac": 0},  # no key: refused
            command_signals(key, command_id, True, 5, 1),  # open-loop, restarted
        ):
            frame_id, data = encoder.encode("GwCommand", signals)
            controller.send(can.Message(arbitration_id=frame_id, data=data, is_extended_id=False))
        restarted = until(converging)
        selected = until(lambda: bool(modes) and modes[-1] == 5)
        stop.set()
        runner.join()
        notifier.stop()
    assert settled, "open-loop never settled"
    assert open_loop_health[0] & Health.CONVERGING  # nothing valid straight after the start
    assert restarted, "the Reset did not restart the observers"
    assert selected and gateway.primary == "open-loop" and gateway.counters.commands == 1
    assert gateway.counters.rejected == {"command-bad-mac": 1}
    assert modes[0] == 1  # GwStatus.Mode: ekf-pe, then open-loop


def test_selecting_an_observer_with_more_estimates_than_the_first_sends_its_frames_too(
    tmp_path: Path,
) -> None:
    """open-loop first (no friction), then ekf-pe selected: GwFriction and its sigmas go out
    from the next tick, on their own cycle (the schedule knows every frame an estimate may go
    in, not only the first observer's)."""
    log = tmp_path / "rig.log"
    scenario = record_rig_log(log, 0.6, speed=50.0)
    key_file = tmp_path / "gateway.key"
    write_key_file(key_file)
    base = gateway_config(scenario, "select-more")
    config = dataclasses.replace(
        base,
        observers=tuple(reversed(base.observers)),
        commands=CommandSettings(enabled=True, key_file=str(key_file), max_per_s=100.0),
    )
    frames = list(can.LogReader(log))
    command_id = DATABASE.get_message_by_name("GwCommand").frame_id
    _, data = FrameEncoder(DATABASE).encode(
        "GwCommand", command_signals(read_key_file(key_file, "test"), command_id, False, 1, 1)
    )
    at = next(m.timestamp for m in frames if m.timestamp - frames[0].timestamp >= 0.3)
    command = can.Message(timestamp=at, arbitration_id=command_id, data=data, is_extended_id=False)
    friction = DATABASE.get_message_by_name("GwFriction").frame_id
    with can.Bus(interface="virtual", channel="select-more") as bus:
        gateway = Gateway(config, bus)
        assert gateway.primary == "open-loop"
        gateway.replay(sorted([*frames, command], key=lambda m: m.timestamp))
    assert gateway.primary == "ekf-pe" and gateway.counters.commands == 1
    sent = [t for t, frame_id, _ in gateway.replayed_frames if frame_id == friction]
    assert sent and min(sent) >= 0.3 and len(sent) >= 0.25 * config.loop.rate_hz / 5


def test_commands_are_refused_unless_enabled() -> None:
    scenario = cut("paper1-case1", 1.0)
    with (
        can.Bus(interface="virtual", channel="commands-off") as gateway_bus,
        can.Bus(interface="virtual", channel="commands-off") as controller,
    ):
        gateway = Gateway(gateway_config(scenario, "commands-off"), gateway_bus)
        stop = threading.Event()
        runner = threading.Thread(target=lambda: gateway.run(stop))
        runner.start()
        frame_id, data = FrameEncoder(DATABASE).encode(
            "GwCommand", {"Reset": 1, "SelectObserver": 5, "Freshness": 1, "Mac": 0}
        )
        controller.send(can.Message(arbitration_id=frame_id, data=data, is_extended_id=False))
        refused = until(lambda: gateway.counters.rejected["command-off"] == 1)
        stop.set()
        runner.join()
    assert refused and gateway.primary == "ekf-pe" and gateway.counters.commands == 0
    assert gateway.counters.received_add_up()


def test_on_the_loops_own_clock_stale_inputs_are_flagged_within_three_loop_periods(
    tmp_path: Path,
) -> None:
    log = tmp_path / "rig.log"
    scenario = record_rig_log(log, 1.0)
    config = gateway_config(scenario, "stale")
    status_id = DATABASE.get_message_by_name("GwStatus").frame_id
    with can.Bus(interface="virtual", channel="stale") as bus:
        gateway = Gateway(config, bus)
        gateway.replay(can.LogReader(log), until_s=1.2)
    period = 1.0 / config.loop.rate_hz
    due = 1.0 + 0.002  # the last wheel frame at 1.0 s; the next was due a cycle later
    flagged = [t for t, frame_id, data in gateway.replayed_frames
               if frame_id == status_id and (data[1] >> 4 | data[2] << 4)]  # fmt: skip
    assert flagged and all(t > due for t in flagged)  # never while the frames came in time
    assert flagged[0] - due <= 3 * period + 1e-9


def test_a_second_sender_on_the_outputs_or_on_an_input_is_counted_and_flagged() -> None:
    scenario = cut("paper1-case1", 1.0)
    status = DATABASE.get_message_by_name("GwStatus")
    flags: list[tuple[int, int]] = []
    encoder = FrameEncoder(DATABASE)
    with (
        can.Bus(interface="virtual", channel="spoof") as gateway_bus,
        can.Bus(interface="virtual", channel="spoof") as spoofer,
    ):
        notifier = can.Notifier(
            spoofer,
            [
                lambda m: (
                    flags.append(
                        (
                            (decoded := DATABASE.decode_message(m.arbitration_id, m.data))[
                                "ForeignSender"
                            ],
                            decoded["InputConflict"],
                        )
                    )
                    if m.arbitration_id == status.frame_id
                    else None
                )
            ],
        )
        gateway = Gateway(gateway_config(scenario, "spoof"), gateway_bus)
        stop = threading.Event()
        runner = threading.Thread(target=lambda: gateway.run(stop))
        runner.start()
        quiet = until(lambda: len(flags) >= 2)
        frame_id, data = encoder.encode(
            "GwSpeed12",
            {"EstWheel1Speed": 0.0, "EstWheel2Speed": 0.0, "EstWheel1SpeedValid": 1,
             "EstWheel2SpeedValid": 1},
        )  # fmt: skip
        spoofer.send(can.Message(arbitration_id=frame_id, data=data, is_extended_id=False))
        foreign = until(lambda: flags[-1][0] == 1)
        frame_id, data = encoder.encode("RigWheelSpeed12", {"Wheel1Speed": 1.0, "Wheel2Speed": 1.0})
        for _ in range(2):  # the same frame twice: one counter, two senders
            spoofer.send(can.Message(arbitration_id=frame_id, data=data, is_extended_id=False))
        conflict = until(lambda: flags[-1][1] == 1)
        cleared = until(lambda: flags[-1] == (0, 0))  # a second after the last sign
        stop.set()
        runner.join()
        notifier.stop()
    assert quiet and flags[0] == (0, 0)
    assert foreign and conflict and cleared
    assert gateway.counters.rejected["foreign-sender"] == 1
    assert gateway.counters.rejected["counter-repeat"] == 1
    assert gateway.counters.received_add_up()


def test_a_wheel_speed_that_jumps_faster_than_the_plant_can_is_left_out_and_flagged() -> None:
    """Wheel 1 reads 40 rad/s, once 200 (2 ms after, with 1 N m on it: the rig's wheel could
    have moved ~1 rad/s; a stall of 0.3 s between the frames would still leave it out), then
    40 again: that sample is not used, counted once, and ``GwInputHealth.InputImplausible``
    flags RigWheelSpeed12 (bit 0) for a second."""
    scenario = cut("paper1-case1", 1.0)
    health_frame = DATABASE.get_message_by_name("GwInputHealth")
    implausible: list[int] = []
    encoder = FrameEncoder(DATABASE)
    steady = {
        "RigWheelSpeed34": {"Wheel3Speed": 40.0, "Wheel4Speed": 40.0},
        "RigRoller": {"RollerSpeed": 22.2, "RollerTorque": 0.0},
        "RigMotorTorque12": {"Motor1Torque": 1.0, "Motor2Torque": 1.0},
        "RigMotorTorque34": {"Motor3Torque": 1.0, "Motor4Torque": 1.0},
    }
    with (
        can.Bus(interface="virtual", channel="jump") as gateway_bus,
        can.Bus(interface="virtual", channel="jump") as rig,
    ):
        notifier = can.Notifier(
            rig,
            [
                lambda m: (
                    implausible.append(
                        DATABASE.decode_message(m.arbitration_id, m.data)["InputImplausible"]
                    )
                    if m.arbitration_id == health_frame.frame_id
                    else None
                )
            ],
        )
        gateway = Gateway(gateway_config(scenario, "jump"), gateway_bus)
        stop = threading.Event()
        runner = threading.Thread(target=lambda: gateway.run(stop))
        runner.start()
        # Its loop first: frames queued while it starts are drained together into the latest
        # values, the jump overwritten before a tick could judge it (seen once, with two test
        # workers compiling the kernels from a cold cache).
        running = until(lambda: bool(implausible))
        for k in range(400):
            wheel = 200.0 if k == 200 else 40.0
            frames = {"RigWheelSpeed12": {"Wheel1Speed": wheel, "Wheel2Speed": 40.0}, **steady}
            for name, signals in frames.items():
                frame_id, data = encoder.encode(name, signals)
                rig.send(can.Message(arbitration_id=frame_id, data=data, is_extended_id=False))
            time.sleep(0.002)
        cleared = until(lambda: bool(implausible) and implausible[-1] == 0)
        stop.set()
        runner.join()
        notifier.stop()
    assert running, "the gateway sent no GwInputHealth"
    assert 1 in implausible  # bit 0: RigWheelSpeed12
    assert cleared
    assert gateway.counters.implausible_samples == 1
    assert gateway.counters.received_add_up()
