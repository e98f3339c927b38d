"""What a bus must carry for the gateway, checked once: check-mapping refuses, with one line
naming the file, the frame and the signal, what the gateway or the rig would refuse, and
warns of what the gateway runs on but does not publish fully. Protection signals count by
the bytes they occupy, in either byte order."""

from __future__ import annotations

import argparse
import shutil
import threading
import time
from pathlib import Path

import can
import numpy as np
import pytest

from railobs.canbus.codec import EstimateEncoder, FrameDecoder, FrameEncoder, Reading
from railobs.canbus.mapping import load_mapping, shipped_mapping_path
from railobs.config import ConfigError
from railobs_gateway.cli import check_mapping
from railobs_gateway.config import BusSettings, GatewayConfig, ZenohSettings
from railobs_gateway.gateway import Gateway
from railobs_sim.rig import RigEmulator
from railobs_sim.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2]
DBC = ROOT / "dbc" / "railobs.dbc"
VEHICLE = ROOT / "dbc" / "examples"
NO_CYCLE = 'BA_ "GenMsgCycleTime" BO_ 256 2;\n'
SPARE = ' SG_ SpdSpare : 54|2@1+ (1,0) [0|3] "" CONTROLLER\n'
MODE_TABLE = next(
    line
    for line in DBC.read_text(encoding="utf-8").splitlines(True)
    if line.startswith("VAL_ 528 ")
)


def _bus(folder: Path, edits: list[tuple[str, str]]) -> Path:
    """The shipped mapping beside the shipped DBC with ``edits`` (every occurrence)."""
    text = DBC.read_text(encoding="utf-8")
    for old, new in edits:
        assert old in text, old
        text = text.replace(old, new)
    (folder / "railobs.dbc").write_text(text, encoding="utf-8")
    shutil.copy(shipped_mapping_path(), folder / "railobs.mapping.toml")
    return folder / "railobs.mapping.toml"


def _check_mapping(mapping: Path, capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    status = check_mapping.run(argparse.Namespace(config=None, mapping=mapping))
    return status, capsys.readouterr().err


def _gateway(mapping: Path) -> Gateway:
    config = GatewayConfig(
        bus=BusSettings(interface="virtual", channel="gateway-bus", mapping=str(mapping)),
        zenoh=ZenohSettings(enabled=False),
    )
    with can.Bus(interface="virtual", channel="gateway-bus") as bus:
        return Gateway(config, bus)


MISTAKES = {
    "two output frames under one id number": (
        [("BO_ 512 GwSpeed12:", f"BO_ {0x80000000 | 0x201} GwSpeed12:")],
        "have one id, 0x201",
    ),
    "a DBC without GwStatus": (
        [("BO_ 528 GwStatus:", "BO_ 528 GwState:")],
        "lacks the gateway's own frame GwStatus",
    ),
    "an estimate without its Valid sibling": (
        [("EstWheel1SpeedValid", "EstWheel1SpeedOk")],
        "GwSpeed12.EstWheel1Speed has no EstWheel1SpeedValid",
    ),
    "an input frame with no cycle time": (
        [(NO_CYCLE, "")],
        "RigWheelSpeed12 has no cycle time",
    ),
}


@pytest.mark.parametrize("mistake", MISTAKES)
def test_check_mapping_refuses_first_what_the_gateway_or_the_rig_would(
    mistake: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    edits, words = MISTAKES[mistake]
    mapping = _bus(tmp_path, edits)
    status, said = _check_mapping(mapping, capsys)
    assert status == 2
    lines = said.strip().splitlines()
    assert len(lines) == 1 and str(mapping) in lines[0] and words in lines[0], said
    with pytest.raises(ConfigError) as refused:
        _gateway(mapping)
    assert words in str(refused.value)
    try:  # the rig needs none of the gateway's own frames: it refuses only the mapping's
        rig_mapping = load_mapping(mapping)
    except ConfigError as error:
        assert words in str(error)
    else:
        with can.Bus(interface="virtual", channel="rig-bus") as bus:
            RigEmulator(load_scenario("paper1-case1"), bus, mapping=rig_mapping)


WARNINGS = {
    "a spare signal in an output frame": (
        [(' SG_ EstWheel1SpeedValid : 52|1@1+', SPARE + ' SG_ EstWheel1SpeedValid : 52|1@1+')],
        "GwSpeed12.SpdSpare is no estimate slot (no SpdSpareValid): sent as its initial value 0",
    ),
    "an estimate with no sigma signal": (
        [(' SG_ EstWheel1SpeedStd : 0|8@1+ (0.01,0) [0|2.55] "rad/s" CONTROLLER\n', ""),
         ("CM_ SG_ 518 EstWheel1SpeedStd", "CM_ SG_ 518 EstWheel2SpeedStd"),
         ('VAL_ 518 EstWheel1SpeedStd 255 "NotObservable" ;\n', "")],
        "omega_lr_radps's sigma is not published on CAN: GwSpeedStd has no EstWheel1SpeedStd",
    ),
    "no Mode value table": (
        [(MODE_TABLE, "")],
        "GwStatus.Mode has no value table",
    ),
}  # fmt: skip


@pytest.mark.parametrize("case", WARNINGS)
def test_what_the_gateway_runs_on_but_does_not_publish_fully_is_a_warning(
    case: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    edits, words = WARNINGS[case]
    mapping = _bus(tmp_path, edits)
    status, said = _check_mapping(mapping, capsys)
    assert status == 0, said
    assert any(words in line and "warning" in line for line in said.splitlines()), said
    gateway = _gateway(mapping)  # it runs: every output frame encodes
    names = gateway.estimate_names(gateway.primary)
    frames = gateway.core.parts.estimate_encoder().encode(
        np.zeros(len(names)), np.ones(len(names), bool), np.full(len(names), 0.1)
    )
    assert frames


def _motorola(text: str, old: str, new: str) -> str:
    assert old in text, old
    return text.replace(old, new)


@pytest.mark.parametrize(
    ("folder", "mapping_name", "dbc", "edits", "frame", "values"),
    [
        # railobs': the checksum in the last byte
        (ROOT / "dbc", "railobs.mapping.toml", "railobs.dbc",
         [(" SG_ Counter : 48|4@1+ (1,0) [0|15] \"\" GATEWAY\n SG_ Checksum : 56|8@1+",
           " SG_ Counter : 51|4@0+ (1,0) [0|15] \"\" GATEWAY\n SG_ Checksum : 63|8@0+")],
         "RigWheelSpeed12", {"Wheel1Speed": 12.5, "Wheel2Speed": -3.25}),
        # AUTOSAR profile 2: the CRC in byte 0, the counter in byte 1
        (VEHICLE, "vehicle.mapping.toml", "vehicle.dbc",
         [(" SG_ FrontCounter : 8|4@1+", " SG_ FrontCounter : 11|4@0+"),
          (" SG_ FrontCrc : 0|8@1+", " SG_ FrontCrc : 7|8@0+")],
         "VehWheelSpeedFront", {"RightFrontSpeed": 12.5, "LeftFrontSpeed": -3.25}),
    ],
)  # fmt: skip
def test_protection_signals_in_motorola_notation_are_taken_where_they_occupy_the_right_bytes(
    tmp_path: Path,
    folder: Path,
    mapping_name: str,
    dbc: str,
    edits: list[tuple[str, str]],
    frame: str,
    values: dict[str, float],
) -> None:
    text = (folder / dbc).read_text(encoding="utf-8")
    for old, new in edits:
        text = _motorola(text, old, new)
    (tmp_path / dbc).write_text(text, encoding="utf-8")
    shutil.copy(folder / mapping_name, tmp_path / mapping_name)
    intel, motorola = load_mapping(folder / mapping_name), load_mapping(tmp_path / mapping_name)
    plant = next(iter(intel.plants))
    sent = {}
    for name, mapping in (("intel", intel), ("motorola", motorola)):
        encoder = FrameEncoder(mapping.database, mapping.plants[plant].protections)
        sent[name] = [encoder.encode(frame, values) for _ in range(3)]  # the counter rolls
    assert sent["motorola"] == sent["intel"]  # the same bytes on the bus
    decoder = FrameDecoder(motorola.database, motorola.plants[plant])
    for frame_id, data in sent["motorola"]:
        extended = frame_id > 0x7FF
        assert isinstance(decoder.decode(frame_id, data, 0.0, extended), Reading)


def test_the_estimate_encoder_sends_a_spare_signal_at_its_initial_value(tmp_path: Path) -> None:
    mapping = load_mapping(
        _bus(tmp_path, [(' SG_ EstWheel1SpeedValid : 52|1@1+', SPARE
                         + ' SG_ EstWheel1SpeedValid : 52|1@1+'),
                        ('BA_DEF_ BO_ "GenMsgCycleTime" INT 0 65535;',
                         'BA_DEF_ BO_ "GenMsgCycleTime" INT 0 65535;\n'
                         'BA_DEF_ SG_ "GenSigStartValue" INT 0 65535;'),
                        ('BA_ "GenMsgCycleTime" BO_ 512 10;',
                         'BA_ "GenMsgCycleTime" BO_ 512 10;\nBA_ "GenSigStartValue" SG_ 512 '
                         'SpdSpare 2;')])
    )  # fmt: skip
    channel_map = mapping.plants["running-gear"]
    names = tuple(channel_map.outputs)
    encoder = EstimateEncoder(FrameEncoder(mapping.database), channel_map, names)
    frames = encoder.encode(np.zeros(len(names)), np.ones(len(names), bool), np.zeros(len(names)))
    speed_id = mapping.database.get_message_by_name("GwSpeed12").frame_id
    data = next(d for i, d in frames if i == speed_id)
    assert mapping.database.decode_message(speed_id, data)["SpdSpare"] == 2


FD_FRAME = 0x18FF0200
FD_EDITS = [
    ("BO_ 512 GwSpeed12: 8 GATEWAY", f"BO_ {0x80000000 | FD_FRAME} GwSpeed12: 12 GATEWAY"),
    ('BA_ "GenMsgCycleTime" BO_ 512 10;', f'BA_ "GenMsgCycleTime" BO_ {0x80000000 | FD_FRAME} 10;\n'
     f'BA_ "VFrameFormat" BO_ {0x80000000 | FD_FRAME} 15;'),
    ('BA_DEF_ BO_ "GenMsgSendType"', 'BA_DEF_ BO_ "VFrameFormat" ENUM "StandardCAN","ExtendedCAN",'
     '"reserved","reserved","reserved","reserved","reserved","reserved","reserved","reserved",'
     '"reserved","reserved","reserved","reserved","StandardCAN_FD","ExtendedCAN_FD";\n'
     'BA_DEF_ BO_ "GenMsgSendType"'),
    ("CM_ SG_ 512 ", f"CM_ SG_ {0x80000000 | FD_FRAME} "),
]  # fmt: skip
"""GwSpeed12 as a 29-bit CAN FD frame of 12 bytes, its checksum in the last (bits 88-95)."""


def test_estimates_go_out_in_a_29_bit_can_fd_frame_as_the_dbc_says(tmp_path: Path) -> None:
    text = DBC.read_text(encoding="utf-8")
    block = text[text.index("BO_ 512 GwSpeed12:") :]
    block = block[: block.index("\n\n")]
    edits = [(block, block.replace("Checksum : 56|8@1+", "Checksum : 88|8@1+")), *FD_EDITS]
    mapping_path = _bus(tmp_path, edits)
    mapping = load_mapping(mapping_path)
    assert mapping.carries_fd  # the gateway opens its bus for CAN FD
    config = GatewayConfig(
        bus=BusSettings(interface="virtual", channel="fd-out", mapping=str(mapping_path)),
        zenoh=ZenohSettings(enabled=False),
    )
    heard: list[can.Message] = []
    with (
        can.Bus(interface="virtual", channel="fd-out") as bus,
        can.Bus(interface="virtual", channel="fd-out") as tap,
    ):
        gateway = Gateway(config, bus)
        stop = threading.Event()
        runner = threading.Thread(target=lambda: gateway.run(stop))
        runner.start()
        try:
            deadline = time.monotonic() + 30.0
            while time.monotonic() < deadline and len(heard) < 3:
                message = tap.recv(0.1)
                if message is not None and message.arbitration_id == FD_FRAME:
                    heard.append(message)
        finally:
            stop.set()
            runner.join()
    assert len(heard) == 3 and all(m.is_extended_id and m.is_fd for m in heard)
    decoder = FrameDecoder(
        mapping.database, mapping.plants["running-gear"].outputs_as_inputs()
    )  # as a controller reads them: checksum, counter and ranges
    read = [decoder.decode(m.arbitration_id, bytes(m.data), 0.01 * k, True)
            for k, m in enumerate(heard)]  # fmt: skip
    assert all(isinstance(r, Reading) for r in read), read
    assert gateway.counters.can_send_failures == 0


MUX_SPEEDS = """BO_ 512 GwSpeed12: 8 GATEWAY
 SG_ SpeedPage M : 54|2@1+ (1,0) [0|1] "" CONTROLLER
 SG_ EstWheel1Speed m0 : 0|24@1- (0.001,0) [-400|400] "rad/s" CONTROLLER
 SG_ EstWheel1SpeedValid m0 : 52|1@1+ (1,0) [0|1] "" CONTROLLER
 SG_ EstWheel2Speed m1 : 0|24@1- (0.001,0) [-400|400] "rad/s" CONTROLLER
 SG_ EstWheel2SpeedValid m1 : 52|1@1+ (1,0) [0|1] "" CONTROLLER
 SG_ Counter : 48|4@1+ (1,0) [0|15] "" CONTROLLER
 SG_ Checksum : 56|8@1+ (1,0) [0|255] "" CONTROLLER
"""
"""GwSpeed12 as two pages: wheel 1's speed on page 0, wheel 2's on page 1, in the same bits."""


def test_estimates_in_a_multiplexed_frame_go_out_a_page_each_time(tmp_path: Path) -> None:
    text = DBC.read_text(encoding="utf-8")
    block = text[text.index("BO_ 512 GwSpeed12:") :]
    block = block[: block.index("\n\n") + 1]
    mapping = load_mapping(_bus(tmp_path, [(block, MUX_SPEEDS)]))
    channel_map = mapping.plants["running-gear"]
    names = ("omega_lr_radps", "omega_ll_radps")
    encoder = EstimateEncoder(FrameEncoder(mapping.database), channel_map, names)
    decoder = FrameDecoder(mapping.database, channel_map.outputs_as_inputs())
    speeds_id = mapping.database.get_message_by_name("GwSpeed12").frame_id
    read = []
    for k in range(4):
        frames = encoder.encode(
            np.array([10.0, 20.0]), np.ones(2, bool), np.zeros(2), {"GwSpeed12"}
        )
        ((frame_id, data),) = frames
        assert frame_id == speeds_id
        reading = decoder.decode(frame_id, data, 0.01 * k)
        assert isinstance(reading, Reading)
        read.append(dict(zip(reading.channels, reading.values, strict=True)))
    assert read[0] == read[2] == {"omega_lr_radps": 10.0, "omega_lr_radps_valid": 1.0}
    assert read[1] == read[3] == {"omega_ll_radps": 20.0, "omega_ll_radps_valid": 1.0}
