"""A bus laid out otherwise than the rig's: other frame ids and wheel speeds that count the other
way, read through a mapping file. The rig emits through it, and the gateway's estimates from it
are those from the shipped mapping."""

from __future__ import annotations

import re
import subprocess
import sys
import threading
import tomllib
from pathlib import Path

import can
import numpy as np
import pytest
from replay_and_eval import replayed_and_evaluated

from railobs.canbus.codec import FrameDecoder, FrameEncoder, Reading
from railobs.canbus.mapping import BusMapping, load_mapping, shipped_mapping, shipped_mapping_path
from railobs.canbus.multiplex import pages_of
from railobs.config import ConfigError
from railobs.observers.base import Health
from railobs.observers.ekf_mu import EkfMu
from railobs_gateway.config import BusSettings, GatewayConfig, ObserverEntry
from railobs_gateway.gateway import Gateway
from railobs_gateway.zenoh_settings import ZenohSettings
from railobs_sim.rig import RigEmulator
from railobs_sim.scenario import parse_scenario

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent
VEHICLE = ROOT / "dbc" / "examples" / "vehicle.mapping.toml"
VEHICLE_FD = ROOT / "dbc" / "examples" / "vehicle-fd.mapping.toml"
ID_SHIFT = 0x40
"""The other bus's rig frames sit this far above the rig's."""
MIRRORED = ("Wheel1Speed", "Wheel2Speed", "Wheel3Speed", "Wheel4Speed", "RollerSpeed")


def _mirrored_bus(folder: Path) -> Path:
    """A DBC whose rig frames are renumbered and a mapping that reads its speeds negated."""
    dbc = (ROOT / "dbc" / "railobs.dbc").read_text(encoding="utf-8")
    dbc = re.sub(
        r"^BO_ (\d+) (Rig\w+):",
        lambda m: f"BO_ {int(m.group(1)) + ID_SHIFT} {m.group(2)}:",
        dbc,
        flags=re.MULTILINE,
    )
    (folder / "vehicle.dbc").write_text(_shift_attributes(dbc), encoding="utf-8")
    mapping = shipped_mapping_path().read_text(encoding="utf-8")
    mapping = mapping.replace('dbc = "railobs.dbc"', 'dbc = "vehicle.dbc"')
    for signal in MIRRORED:
        mapping = re.sub(
            rf'(\{{ frame = "Rig\w+", signal = "{signal}") \}}', r"\1, scale = -1 }", mapping
        )
    path = folder / "vehicle.mapping.toml"
    path.write_text(mapping, encoding="utf-8")
    return path


def _shift_attributes(dbc: str) -> str:
    """Cycle times and comments name frames by id: shift those of the rig frames too."""
    rig_ids = {int(m.group(1)) for m in re.finditer(r"^BO_ (\d+) Rig", dbc, re.MULTILINE)}
    old_ids = {i - ID_SHIFT for i in rig_ids}

    def shifted(match: re.Match[str]) -> str:
        frame_id = int(match.group(2))
        return f"{match.group(1)}{frame_id + ID_SHIFT if frame_id in old_ids else frame_id}"

    return re.sub(r'(BA_ "\w+" BO_ |CM_ BO_ |CM_ SG_ |VAL_ )(\d+)', shifted, dbc)


def _transcoded(
    messages: list[can.Message], source: BusMapping, target: BusMapping
) -> list[can.Message]:
    """The rig's frames as the other bus carries them: each frame's channels re-encoded, at
    the same instant, into the ``target`` frame and page that carry them (its own scaling,
    counter and checksum; a frame that carries more channels has the latest of the others); a
    frame whose channels the other bus lacks is left out."""
    plant = "running-gear"
    decoder = FrameDecoder(source.database, source.plants[plant])
    channel_map = target.plants[plant]
    encoder = FrameEncoder(target.database, channel_map.protections)
    where = {channel: signal for signal, channel in channel_map.inputs.items()}
    latest: dict[str, float] = {}
    out = []
    for message in messages:
        reading = decoder.decode(
            message.arbitration_id, bytes(message.data), 0.0, message.is_extended_id
        )
        assert isinstance(reading, Reading), reading
        latest.update(zip(reading.channels, reading.values, strict=True))
        carried = [c for c in reading.channels if c in where]
        if not carried:
            continue
        ((frame_name, page_signal),) = {where[c] for c in carried[:1]}
        frame = target.database.get_message_by_name(frame_name)
        page = next(p for p in pages_of(frame) if page_signal in p.signals)
        owned = channel_map.protection(frame_name).signals
        payload: dict[str, float] = dict(page.selector)
        for signal in page.signals:
            if signal in owned:
                continue
            channel = channel_map.inputs.get((frame_name, signal))
            conversion = channel_map.conversion((frame_name, signal))
            payload[signal] = (
                0.0 if channel is None else conversion.to_signal(latest.get(channel, 0.0))
            )
        frame_id, data = encoder.encode(frame_name, payload)
        out.append(can.Message(arbitration_id=frame_id, data=data, timestamp=message.timestamp,
                               is_extended_id=bool(frame.is_extended_frame),
                               is_fd=bool(frame.is_fd)))  # fmt: skip
    return out


def _rig_frames(mapping: BusMapping, seconds: float, *, noise: bool = True) -> list[can.Message]:
    """What the rig sends of paper 1's case through ``mapping`` in ``seconds``; without
    ``noise`` its sensors are exact (their noise draws depend on which channels it samples)."""
    with (ROOT / "sim" / "scenarios" / "paper1-case1.toml").open("rb") as file:
        document = tomllib.load(file)
    document["scenario"]["duration_s"] = seconds
    if not noise:
        for sensor in document["sensors"].values():
            for key in [k for k in sensor if k.startswith("noise_")]:
                sensor[key] = 0.0
    scenario = parse_scenario(document, source="paper1-case1")
    sent = can.BufferedReader()
    with can.Bus(interface="virtual", channel=f"mirror-{id(mapping)}") as rig_bus:
        RigEmulator(scenario, rig_bus, speed=50.0, mapping=mapping, listener=sent).run(
            threading.Event()
        )
    heard = []
    while (message := sent.get_message(0.0)) is not None:
        heard.append(message)
    return heard


def _replayed(messages: list[can.Message], mapping_path: Path | None) -> dict[float, np.ndarray]:
    config = GatewayConfig(
        bus=BusSettings(mapping=None if mapping_path is None else str(mapping_path)),
        observers=(ObserverEntry("ekf-mu", initial_speed_mps=0.1, initial_mu0=0.3),),
        zenoh=ZenohSettings(enabled=False),
    )
    rows: dict[float, np.ndarray] = {}
    with can.Bus(interface="virtual", channel="mirror-replay") as bus:
        gateway = Gateway(config, bus, on_estimates=lambda t, _, e: rows.__setitem__(t, e.values))
        counters = gateway.replay(messages)
    assert counters.received_add_up() and not counters.rejected, counters
    return rows


def test_the_rig_emits_through_another_mapping_the_values_it_emits_through_the_shipped(
    tmp_path: Path,
) -> None:
    mirrored = load_mapping(_mirrored_bus(tmp_path))
    shipped = shipped_mapping()
    ours, theirs = _rig_frames(shipped, 0.2), _rig_frames(mirrored, 0.2)
    assert {m.arbitration_id for m in theirs} == {m.arbitration_id + ID_SHIFT for m in ours}
    plant = "running-gear"
    decoded = [
        list(
            (r.frame, r.channels, r.values)
            for m in frames
            if isinstance(
                r := FrameDecoder(mapping.database, mapping.plants[plant]).decode(
                    m.arbitration_id, bytes(m.data), 0.0
                ),
                Reading,
            )
        )
        for frames, mapping in ((ours, shipped), (theirs, mirrored))
    ]
    assert len(decoded[0]) == len(ours) and decoded[0] == decoded[1]
    wheel = next(m for m in theirs if m.arbitration_id == 0x100 + ID_SHIFT)
    raw = mirrored.database.get_message_by_name("RigWheelSpeed12").decode(wheel.data)
    assert raw["Wheel1Speed"] < 0  # on that bus a forward wheel counts negative


@pytest.mark.parametrize("bus", ["mirrored", "example vehicle", "example vehicle, CAN FD out"])
def test_the_gateway_estimates_through_another_mapping_what_it_does_through_the_shipped(
    tmp_path: Path, bus: str
) -> None:
    """Paper 1's rig replayed through the shipped mapping and, frame for frame at the same
    instants, through another bus's: the estimates agree to 1e-9. The example vehicle has no
    load cells: its frictions and utilised adhesions are published for the nominal load, the
    shipped rig's for the load its cells measure (the nominal one here, read to +-0.2 N of
    85 N), so those agree to 1 %."""
    path = {"mirrored": None, "example vehicle": VEHICLE}.get(bus, VEHICLE_FD)
    path = _mirrored_bus(tmp_path) if path is None else path
    ours = _rig_frames(shipped_mapping(), 2.0)
    theirs = _transcoded(ours, shipped_mapping(), load_mapping(path))
    shipped_rows, other_rows = _replayed(ours, None), _replayed(theirs, path)
    assert shipped_rows.keys() == other_rows.keys() and len(shipped_rows) > 900
    frictions = np.array([name.startswith(("mu_", "adhesion_")) for name in EkfMu.estimate_names])
    has_cells = "normal_force_lr_n" in load_mapping(path).plants["running-gear"].inputs.values()
    exact = ~frictions if not has_cells else np.ones_like(frictions)
    for t, values in shipped_rows.items():
        np.testing.assert_allclose(other_rows[t][exact], values[exact], atol=1e-9, rtol=0)
        np.testing.assert_allclose(other_rows[t][frictions], values[frictions], rtol=0.01)


def test_the_vehicle_rigs_own_frames_are_all_used_and_a_lost_page_is_seen_stale() -> None:
    """The rig through the vehicle mapping (its roller speed on one page of a multiplexed frame,
    its torques in one CAN FD frame) replayed into the gateway: every frame is used and no
    input is stale. Without the roller speed's page after 1 s, VehRoller is stale although its
    other page keeps coming, and the observer says it updates without that measurement."""
    vehicle = load_mapping(VEHICLE)
    frames = _rig_frames(vehicle, 2.0)
    assert any(m.is_fd and len(m.data) == 16 for m in frames)
    config = GatewayConfig(
        bus=BusSettings(mapping=str(VEHICLE)),
        observers=(ObserverEntry("ekf-mu", initial_speed_mps=0.1, initial_mu0=0.3),),
        zenoh=ZenohSettings(enabled=False),
    )
    roller = vehicle.database.get_message_by_name("VehRoller")
    start_s = frames[0].timestamp
    for lose_page in (False, True):
        sent = [
            m
            for m in frames
            if not (
                lose_page
                and m.arbitration_id == roller.frame_id
                and roller.decode(m.data)["RollerPage"] == 0
                and m.timestamp - start_s > 1.0
            )
        ]
        health: list[int] = []
        with can.Bus(interface="virtual", channel="vehicle-replay") as bus:
            gateway = Gateway(config, bus, on_estimates=lambda t, _, e, out=health: out.append(
                e.health))  # fmt: skip
            counters = gateway.replay(sent)
        assert counters.received_add_up() and not counters.rejected, counters
        temperature_pages = sum(
            m.arbitration_id == roller.frame_id and roller.decode(m.data)["RollerPage"] == 1
            for m in sent
        )
        assert counters.received == len(sent) and counters.ignored == temperature_pages > 900
        stale = gateway.status().stale_inputs
        assert stale == (["VehRoller"] if lose_page else []), stale
        assert bool(health[-1] & Health.MEASUREMENT_STALE) is lose_page


def _channel_values(frames: list[can.Message], mapping: BusMapping) -> dict[str, list[float]]:
    decoder = FrameDecoder(mapping.database, mapping.plants["running-gear"])
    values: dict[str, list[float]] = {}
    for message in frames:
        reading = decoder.decode(
            message.arbitration_id, bytes(message.data), 0.0, message.is_extended_id
        )
        assert isinstance(reading, Reading), reading
        for channel, value in zip(reading.channels, reading.values, strict=True):
            values.setdefault(channel, []).append(value)
    return values


def test_the_example_vehicle_bus_carries_what_the_rig_bus_does() -> None:
    """Paper 1's rig through the example vehicle mapping (Profile 2, Motorola, other scalings,
    kN.m, negated wheels): every channel the vehicle bus has, sample for sample, to the rig
    bus's resolution (exact sensors: which channels the rig samples changes its noise draws)."""
    vehicle = load_mapping(VEHICLE)
    ours = _channel_values(_rig_frames(shipped_mapping(), 0.2, noise=False), shipped_mapping())
    theirs = _channel_values(_rig_frames(vehicle, 0.2, noise=False), vehicle)
    assert set(theirs) == {c for c in ours if "_force_" not in c}  # the vehicle has no F/T
    shipped = shipped_mapping()
    for channel, values in theirs.items():
        frame, signal = shipped.plants["running-gear"].signal_of(channel) or ("", "")
        step = shipped.database.get_message_by_name(frame).get_signal_by_name(signal).scale
        # within half a step of the rig bus's coarser scaling (its torques: 0.01 N m)
        np.testing.assert_allclose(values, ours[channel], atol=step / 2 + 1e-9, rtol=0,
                                   err_msg=channel)  # fmt: skip


@pytest.mark.parametrize(
    ("old", "new", "words"),
    [
        ("BO_ 529 GwCounters:", "BO_ 529 GwCountersX:", "lacks the gateway's own frame GwCounters"),
        ("BO_ 512 GwSpeed12:", f"BO_ {0x80000000 | 0x201} GwSpeed12:",
         "have one id, 0x201"),
    ],
)  # fmt: skip
def test_the_gateway_refuses_a_bus_it_cannot_send_its_own_frames_on(
    tmp_path: Path, old: str, new: str, words: str
) -> None:
    dbc = (VEHICLE.parent / "vehicle.dbc").read_text(encoding="utf-8")
    assert old in dbc
    (tmp_path / "vehicle.dbc").write_text(dbc.replace(old, new), encoding="utf-8")
    mapping = tmp_path / "vehicle.mapping.toml"
    mapping.write_bytes(VEHICLE.read_bytes())
    config = GatewayConfig(
        bus=BusSettings(mapping=str(mapping)), zenoh=ZenohSettings(enabled=False)
    )
    with (
        can.Bus(interface="virtual", channel="refused") as bus,
        pytest.raises(ConfigError) as caught,
    ):
        Gateway(config, bus)
    assert caught.value.key.split(".")[0] in ("dbc", "plants") and words in caught.value.message


def test_cantools_decodes_the_vehicle_bus_into_the_values_we_read() -> None:
    """What the rig puts on the example bus, as candump would log it, through ``cantools
    decode`` of the vehicle DBC: the same signals our decoder reads, before the mapping's
    conversion, the CAN FD torques and both pages of the multiplexed roller frame too."""
    vehicle = load_mapping(VEHICLE)
    frames = _rig_frames(vehicle, 0.1)
    lines = [  # candump -L: "##" and a flags digit (1: bit-rate switch) before CAN FD data
        f"({m.timestamp:.6f}) vcan0 {m.arbitration_id:08X}#{'#1' if m.is_fd else ''}"
        f"{bytes(m.data).hex().upper()}"
        for m in frames
    ]
    assert any(m.is_fd for m in frames)
    done = subprocess.run(
        [str(BIN / "cantools"), "decode", "--single-line", str(VEHICLE.parent / "vehicle.dbc")],
        input="\n".join(lines) + "\n", capture_output=True, text=True, timeout=120, check=True,
    )  # fmt: skip
    decoded = [line for line in done.stdout.splitlines() if " :: " in line]
    assert len(decoded) == len(frames)
    for signal in ("RollerSpeed", "RollerTemperature", "LeftRearTorque"):  # both pages, FD
        assert any(re.search(rf"\b{signal}: ", line) for line in decoded), signal
    gear = vehicle.plants["running-gear"]
    decoder = FrameDecoder(vehicle.database, gear)
    for line, message in zip(decoded, frames, strict=True):
        reading = decoder.decode(message.arbitration_id, bytes(message.data), 0.0, True)
        assert isinstance(reading, Reading), (line, reading)
        signals = dict(re.findall(r"(\w+): (-?[\d.e+-]+)", line.split(" :: ", 1)[1]))
        for channel, value in zip(reading.channels, reading.values, strict=True):
            signal = gear.signal_of(channel)
            assert signal is not None
            conversion = gear.conversion(signal)
            assert conversion.to_channel(float(signals[signal[1]])) == pytest.approx(value)


def test_a_bus_too_slow_for_the_mapped_frames_is_refused_at_start_up() -> None:
    """Paper 1's running gear takes about half of 1 Mbit/s: at 500 kbit/s it does not fit."""
    config = GatewayConfig(bus=BusSettings(bitrate=500_000), zenoh=ZenohSettings(enabled=False))
    with (
        can.Bus(interface="virtual", channel="too-slow") as bus,
        pytest.raises(ConfigError) as caught,
    ):
        Gateway(config, bus)
    assert caught.value.key == "plants" and "the budget is 60 %" in caught.value.message


def test_the_can_fd_vehicle_bus_replays_as_it_evaluates_its_estimates_in_29_bit_fd_frames(
    tmp_path: Path,
) -> None:
    gateway, replayed, evaluated = replayed_and_evaluated(VEHICLE_FD, tmp_path, 5.0)
    np.testing.assert_allclose(replayed, evaluated, atol=1e-9, rtol=0)
    speeds = load_mapping(VEHICLE_FD).database.get_message_by_name("GwSpeed12")
    assert speeds.is_extended_frame and speeds.is_fd
    sent = [data for _, frame_id, data in gateway.replayed_frames if frame_id == speeds.frame_id]
    assert len(sent) > 400 and all(len(data) == 12 for data in sent)
    decoded = [speeds.decode(data) for data in sent]  # cantools reads them; the wheels turn
    assert sum(d["EstWheel1SpeedValid"] for d in decoded) > 0.1 * len(decoded)  # once they spin
