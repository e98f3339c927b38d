"""Multiplexed frames and CAN FD frames, as the example vehicle bus (``dbc/examples``) carries
them: the roller speed on one page of a multiplexed frame, the four torques in one 16-byte CAN
FD frame; what a mapping may do with them, and how long their channels may go unrefreshed."""

from __future__ import annotations

from pathlib import Path

import pytest

from railobs.canbus.busload import frame_bits_worst_case
from railobs.canbus.codec import FrameDecoder, FrameEncoder, Reading, Reject, Rejection
from railobs.canbus.mapping import load_mapping
from railobs.canbus.multiplex import Page, pages_of
from railobs.config import ConfigError

ROOT = Path(__file__).resolve().parents[2]
VEHICLE = ROOT / "dbc" / "examples" / "vehicle.mapping.toml"
MAPPING = load_mapping(VEHICLE)
GEAR = MAPPING.plants["running-gear"]
ROLLER = MAPPING.database.get_message_by_name("VehRoller")
TORQUES = {"RightFrontTorque": 0.001, "LeftFrontTorque": -0.002, "RightRearTorque": 0.003,
           "LeftRearTorque": -0.004}  # fmt: skip


def _decode(frame_id: int, data: bytes, time_s: float = 0.0) -> Reading | Rejection:
    return FrameDecoder(MAPPING.database, GEAR).decode(frame_id, data, time_s, extended=True)


def test_a_multiplexed_frame_has_a_page_per_multiplexer_value_and_a_plain_one_a_single_page() -> (
    None
):
    assert pages_of(ROLLER) == (
        Page({"RollerPage": 0}, ("RollerSpeed",)),
        Page({"RollerPage": 1}, ("RollerTemperature",)),
    )
    wheels = MAPPING.database.get_message_by_name("VehWheelSpeedFront")
    (page,) = pages_of(wheels)
    assert page.selector == {} and set(page.signals) == {s.name for s in wheels.signals}


def test_each_page_of_a_multiplexed_frame_reads_its_own_channels() -> None:
    encoder = FrameEncoder(MAPPING.database, GEAR.protections)
    frame_id, speed_page = encoder.encode("VehRoller", {"RollerPage": 0, "RollerSpeed": 31.5})
    _, temperature_page = encoder.encode("VehRoller", {"RollerPage": 1, "RollerTemperature": 41})
    reading = _decode(frame_id, speed_page)
    assert isinstance(reading, Reading)
    assert reading.channels == ("omega_roller_radps",) and reading.values == pytest.approx((31.5,))
    reading = _decode(frame_id, temperature_page)
    assert isinstance(reading, Reading) and reading.channels == ()  # a page nothing is read from


def test_a_page_the_dbc_does_not_define_is_rejected_out_of_range() -> None:
    frame_id, data = FrameEncoder(MAPPING.database, GEAR.protections).encode(
        "VehRoller", {"RollerPage": 0, "RollerSpeed": 1.0}
    )
    forged = bytearray(data)
    forged[3] = 7  # RollerPage: no such page
    result = _decode(frame_id, bytes(forged))
    assert isinstance(result, Rejection) and result.reason is Reject.OUT_OF_RANGE
    assert "multiplexer" in result.detail


def test_a_can_fd_frame_carries_all_four_torques_and_a_classic_length_is_rejected() -> None:
    frame_id, data = FrameEncoder(MAPPING.database, GEAR.protections).encode("VehTorques", TORQUES)
    assert len(data) == 16
    reading = _decode(frame_id, data)
    assert isinstance(reading, Reading)
    assert dict(zip(reading.channels, reading.values, strict=True)) == pytest.approx({
        "motor_torque_lr_nm": 1.0, "motor_torque_ll_nm": -2.0, "motor_torque_tr_nm": 3.0,
        "motor_torque_tl_nm": -4.0})  # fmt: skip
    result = _decode(frame_id, data[:8])
    assert isinstance(result, Rejection) and result.reason is Reject.WRONG_LENGTH
    assert MAPPING.carries_fd


def test_a_channel_may_go_unrefreshed_for_its_frames_cycle_times_its_pages() -> None:
    assert GEAR.timeouts_s["VehRoller"] == pytest.approx(2 * ROLLER.cycle_time / 1000.0)
    assert GEAR.timeouts_s["VehTorques"] == pytest.approx(0.002)


def _edited(tmp_path: Path, mapping_edit: tuple[str, str], dbc_edit: tuple[str, str]) -> Path:
    text = VEHICLE.read_text(encoding="utf-8")
    dbc = (VEHICLE.parent / "vehicle.dbc").read_text(encoding="utf-8")
    assert mapping_edit[0] in text and dbc_edit[0] in dbc
    dbc = dbc.replace(*dbc_edit, 1)
    if NESTED in dbc_edit[1]:
        dbc = dbc.replace(
            " SG_ RollerTemperature m1 ", NESTED_SIGNALS + " SG_ RollerTemperature m1 "
        )
    (tmp_path / "vehicle.dbc").write_text(dbc, encoding="utf-8")
    path = tmp_path / "vehicle.mapping.toml"
    path.write_text(text.replace(*mapping_edit, 1), encoding="utf-8")
    return path


def test_a_timeout_given_in_the_mapping_overrides_the_cycle_time(tmp_path: Path) -> None:
    path = _edited(tmp_path, ('e2e = "none"', 'e2e = "none"\ntimeout_ms = 25'), ("", ""))
    assert load_mapping(path).plants["running-gear"].timeouts_s["VehRoller"] == 0.025


NESTED = """SG_MUL_VAL_ 2566848674 RollerSpeed RollerPage 0-0;
SG_MUL_VAL_ 2566848674 RollerTemperature RollerPage 1-1;
SG_MUL_VAL_ 2566848674 SubPage RollerPage 1-1;
SG_MUL_VAL_ 2566848674 SubTemperature SubPage 0-0;
"""
"""Extended multiplexing: page 1 of VehRoller multiplexed again (with the signals below)."""
NESTED_SIGNALS = """ SG_ SubPage m1M : 40|4@1+ (1,0) [0|1] ""  GATEWAY
 SG_ SubTemperature m0 : 44|4@1+ (1,0) [0|15] ""  GATEWAY
"""
ESTIMATE = 'omega_lr_radps = { frame = "GwSpeed12", signal = "EstWheel1Speed" }'
COMMAND = 'motor_torque_lr_nm = { frame = "CtrlTorqueCommand12", signal = "Motor1TorqueCommand" }'


@pytest.mark.parametrize(
    ("mapping_edit", "dbc_edit", "key", "words"),
    [
        (('e2e = "none"', 'e2e = "none"\ntimeout_ms = 0'), ("", ""),
         "frames.VehRoller.timeout_ms", "above 0"),
        ((ESTIMATE, ESTIMATE.replace("GwSpeed12", "VehRoller").replace(
            "EstWheel1Speed", "RollerSpeed")), ("", ""),
         "plants.running-gear.inputs.omega_roller_radps", "also an output frame"),
        ((COMMAND, COMMAND.replace("CtrlTorqueCommand12", "VehRoller").replace(
            "Motor1TorqueCommand", "RollerSpeed")), ("", ""),
         "plants.running-gear.commands.motor_torque_lr_nm.frame", "multiplexed"),
        (("", ""), ("BO_ 2566848674 VehRoller: 8 RIG", "BO_ 2566848674 VehRoller: 12 RIG"),
         "plants.running-gear.inputs.omega_roller_radps.frame", "classic CAN frame carries"),
        (("", ""), ("BO_ 2566848676 VehTorques: 16 RIG", "BO_ 2566848676 VehTorques: 18 RIG"),
         "plants.running-gear.inputs.motor_torque_lr_nm.frame", "a CAN FD frame carries one of"),
        (("", ""), ("VAL_ 518 ", NESTED + "VAL_ 518 "),
         "plants.running-gear.inputs.omega_roller_radps.frame", "one multiplexer"),
    ],
)  # fmt: skip
def test_what_a_mapping_cannot_do_with_fd_and_multiplexed_frames_is_a_named_error(
    tmp_path: Path,
    mapping_edit: tuple[str, str],
    dbc_edit: tuple[str, str],
    key: str,
    words: str,
) -> None:
    with pytest.raises(ConfigError) as caught:
        load_mapping(_edited(tmp_path, mapping_edit, dbc_edit))
    assert caught.value.key == key and words in caught.value.message, caught.value


def test_a_can_fd_frame_takes_the_bus_longer_than_a_classic_one_of_its_length() -> None:
    """Worst-case bits at the nominal rate (docs in :mod:`railobs.canbus.busload`)."""
    assert frame_bits_worst_case(8, fd=True) == 147 > frame_bits_worst_case(8) == 135
    assert frame_bits_worst_case(16, extended=True, fd=True) == 251
    assert frame_bits_worst_case(64, fd=True) == 712
    with pytest.raises(ValueError, match="CAN FD"):
        frame_bits_worst_case(10, fd=True)
