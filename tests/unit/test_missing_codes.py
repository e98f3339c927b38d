"""A sensor's "not available" code: the frame is used, that channel is not; its estimates go
not valid while the others carry on, and no counter jump follows. A frame rejected for one
bad value does not make the next good one a jump either."""

from __future__ import annotations

import shutil
import threading
import tomllib
from pathlib import Path

import can
import numpy as np

from railobs.canbus.codec import FrameDecoder, FrameEncoder, Reading, Reject, Rejection
from railobs.canbus.mapping import BusMapping, load_mapping, shipped_mapping_path
from railobs_gateway.config import BusSettings, GatewayConfig, LoopSettings, ZenohSettings
from railobs_gateway.gateway import Gateway
from railobs_sim.rig import RigEmulator
from railobs_sim.scenario import parse_scenario, resolve

ROOT = Path(__file__).resolve().parents[2]
LINE = 'omega_lr_radps = { frame = "RigWheelSpeed12", signal = "Wheel1Speed" }'
NOT_AVAILABLE = 0x7FFFFF
"""Wheel1Speed's top raw code (24 bits, signed): 8388.607 rad/s, far outside its range."""
SPEEDS_ID = 0x100


def _mapping(folder: Path, codes: bool) -> Path:
    text = shipped_mapping_path().read_text(encoding="utf-8")
    assert LINE in text
    if codes:
        text = text.replace(LINE, LINE.replace(" }", f", not_available = {NOT_AVAILABLE} }}"))
    (folder / "railobs.mapping.toml").write_text(text, encoding="utf-8")
    shutil.copy(ROOT / "dbc" / "railobs.dbc", folder / "railobs.dbc")
    return folder / "railobs.mapping.toml"


def _with_wheel1_raw(mapping: BusMapping, data: bytes, raw: int) -> bytes:
    """``data`` of RigWheelSpeed12 with Wheel1Speed's raw bits ``raw``, signed again."""
    message = mapping.database.get_message_by_name("RigWheelSpeed12")
    values = message.decode(data, decode_choices=False, scaling=False)
    values["Wheel1Speed"] = raw
    patched = bytearray(message.encode(values, scaling=False, strict=False))
    protection = mapping.plants["running-gear"].protection("RigWheelSpeed12")
    return protection.signed(message.frame_id, patched)


def _three_frames(mapping: BusMapping) -> list[bytes]:
    encoder = FrameEncoder(mapping.database, mapping.plants["running-gear"].protections)
    frames = [
        encoder.encode("RigWheelSpeed12", {"Wheel1Speed": 10.0, "Wheel2Speed": 11.0})[1]
        for _ in range(3)
    ]
    frames[1] = _with_wheel1_raw(mapping, frames[1], NOT_AVAILABLE)
    return frames


def test_a_not_available_code_leaves_out_its_channel_and_the_sequence_runs_on(
    tmp_path: Path,
) -> None:
    mapping = load_mapping(_mapping(tmp_path, codes=True))
    decoder = FrameDecoder(mapping.database, mapping.plants["running-gear"])
    first, coded, last = (
        decoder.decode(SPEEDS_ID, data, 0.002 * k) for k, data in enumerate(_three_frames(mapping))
    )
    assert isinstance(first, Reading) and first.channels == ("omega_lr_radps", "omega_ll_radps")
    assert isinstance(coded, Reading) and coded.channels == ("omega_ll_radps",)
    assert coded.values == (11.0,)
    assert isinstance(last, Reading) and len(last.channels) == 2  # no counter jump


def test_without_the_code_the_frame_is_refused_and_the_next_good_one_is_no_jump(
    tmp_path: Path,
) -> None:
    mapping = load_mapping(_mapping(tmp_path, codes=False))
    decoder = FrameDecoder(mapping.database, mapping.plants["running-gear"])
    first, coded, last = (
        decoder.decode(SPEEDS_ID, data, 0.002 * k) for k, data in enumerate(_three_frames(mapping))
    )
    assert isinstance(first, Reading)
    assert isinstance(coded, Rejection) and coded.reason is Reject.OUT_OF_RANGE
    assert isinstance(last, Reading)


class _Frames(can.Listener):
    def __init__(self) -> None:
        self.messages: list[can.Message] = []

    def on_message_received(self, msg: can.Message) -> None:
        self.messages.append(msg)


def test_a_wheel_not_available_for_a_second_goes_not_valid_and_the_others_carry_on(
    tmp_path: Path,
) -> None:
    path = resolve("paper1-case1")
    document = tomllib.loads(path.read_text(encoding="utf-8"))
    document["scenario"]["duration_s"] = 5.0
    scenario = parse_scenario(document, source=str(path))
    recorded = _Frames()
    with can.Bus(interface="virtual", channel="na-rig") as bus:
        RigEmulator(scenario, bus, speed=50.0, listener=recorded).run(threading.Event())
    mapping_path = _mapping(tmp_path, codes=True)
    mapping = load_mapping(mapping_path)
    start = recorded.messages[0].timestamp
    for message in recorded.messages:  # wheel 1's sensor says "not available" from 3 to 4 s
        if message.arbitration_id == SPEEDS_ID and 3.0 <= message.timestamp - start < 4.0:
            message.data = bytearray(_with_wheel1_raw(mapping, bytes(message.data), NOT_AVAILABLE))
    config = GatewayConfig(
        bus=BusSettings(interface="virtual", channel="na-gateway", mapping=str(mapping_path)),
        loop=LoopSettings(rate_hz=500.0),
        zenoh=ZenohSettings(enabled=False),
    )
    valid: list[tuple[float, bool, bool]] = []
    with can.Bus(interface="virtual", channel="na-gateway") as bus:
        gateway = Gateway(config, bus, on_estimates=lambda t, name, e: valid.append(
            (t, bool(e.valid[0]), bool(e.valid[1]))))  # fmt: skip
        names = gateway.estimate_names(gateway.primary)
        assert names[:2] == ("omega_lr_radps", "omega_ll_radps")
        counters = gateway.replay(recorded.messages)
    assert counters.received == len(recorded.messages) == counters.used
    assert sum(counters.rejected.values()) == 0  # no counter jump, nothing out of range
    t = np.array([row[0] for row in valid]) - valid[0][0]
    lr, ll = np.array([row[1] for row in valid]), np.array([row[2] for row in valid])
    during = (t > 3.2) & (t < 3.9)
    assert during.any() and not lr[during].any()  # wheel 1: not valid while not available
    assert ll[during].all()  # wheel 2 carries on
    after = t > 4.6
    assert after.any() and lr[after].all()  # and wheel 1 is back
