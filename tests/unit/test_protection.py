"""End-to-end protection per frame: railobs' own, AUTOSAR E2E Profile 2, none; as a mapping
file sets it, on the example vehicle bus (``dbc/examples``)."""

from __future__ import annotations

from pathlib import Path

import pytest

from railobs.canbus.checksum import crc8, crc8h2f, frame_checksum
from railobs.canbus.codec import FrameDecoder, FrameEncoder, Reading, Reject, Rejection
from railobs.canbus.mapping import load_mapping
from railobs.config import ConfigError

ROOT = Path(__file__).resolve().parents[2]
VEHICLE = ROOT / "dbc" / "examples" / "vehicle.mapping.toml"
MAPPING = load_mapping(VEHICLE)
GEAR = MAPPING.plants["running-gear"]
WHEELS = {"LeftFrontSpeed": -12.34, "RightFrontSpeed": 12.5}


def _encoder() -> FrameEncoder:
    return FrameEncoder(MAPPING.database, GEAR.protections)


class _Decoder:
    """The vehicle's input frames have 29-bit ids."""

    def __init__(self) -> None:
        self._decoder = FrameDecoder(MAPPING.database, GEAR)

    def decode(self, frame_id: int, data: bytes, time_s: float) -> Reading | Rejection:
        return self._decoder.decode(frame_id, data, time_s, extended=True)


def _decoder() -> _Decoder:
    return _Decoder()


def test_an_extended_id_is_not_the_standard_id_of_the_same_number() -> None:
    frame_id, data = _encoder().encode("VehRoller", {"RollerPage": 0, "RollerSpeed": 1.0})
    assert frame_id > 0x7FF
    result = FrameDecoder(MAPPING.database, GEAR).decode(frame_id & 0x7FF, data, 0.0)
    assert isinstance(result, Rejection) and result.reason is Reject.UNKNOWN_ID
    assert isinstance(_decoder().decode(frame_id, data, 0.0), Reading)


def test_the_crcs_check_values() -> None:
    assert crc8(b"123456789") == 0x4B  # CRC-8/SAE-J1850
    assert crc8h2f(b"123456789") == 0xDF  # CRC-8H2F (AUTOSAR)


def test_a_profile_2_frame_carries_its_crc_in_byte_0_and_its_counter_in_byte_1() -> None:
    encoder, decoder = _encoder(), _decoder()
    ids = GEAR.protection("VehWheelSpeedFront").data_ids
    for k in range(20):  # past the counter's wrap
        frame_id, data = encoder.encode("VehWheelSpeedFront", WHEELS)
        assert data[1] & 0x0F == k % 16
        assert data[0] == crc8h2f(data[1:] + bytes((ids[k % 16],)))
        reading = decoder.decode(frame_id, data, 0.002 * k)
        assert isinstance(reading, Reading), reading
        values = dict(zip(reading.channels, reading.values, strict=True))
        assert values == pytest.approx({"omega_ll_radps": 12.34, "omega_lr_radps": 12.5})


def test_a_profile_2_frame_altered_or_sent_under_another_data_id_list_is_rejected() -> None:
    encoder, decoder = _encoder(), _decoder()
    frame_id, data = encoder.encode("VehWheelSpeedFront", WHEELS)
    altered = bytearray(data)
    altered[3] ^= 0x01
    result = decoder.decode(frame_id, bytes(altered), 0.0)
    assert isinstance(result, Rejection) and result.reason is Reject.BAD_CHECKSUM
    rear_ids = GEAR.protection("VehWheelSpeedRear").data_ids
    forged = bytearray(data)
    forged[0] = crc8h2f(bytes(forged[1:]) + bytes((rear_ids[forged[1] & 0x0F],)))
    result = decoder.decode(frame_id, bytes(forged), 0.0)
    assert isinstance(result, Rejection) and result.reason is Reject.BAD_CHECKSUM


def test_a_profile_2_counter_that_repeats_is_rejected() -> None:
    encoder, decoder = _encoder(), _decoder()
    frame_id, data = encoder.encode("VehWheelSpeedFront", WHEELS)
    assert isinstance(decoder.decode(frame_id, data, 0.0), Reading)
    result = decoder.decode(frame_id, data, 0.002)
    assert isinstance(result, Rejection) and result.reason is Reject.COUNTER_REPEAT


def test_railobs_protection_under_other_signal_names_and_a_frame_without_any() -> None:
    encoder, decoder = _encoder(), _decoder()
    torques = {"LeftFrontTorque": 0.0026, "RightFrontTorque": -0.0018}
    frame_id, data = encoder.encode(
        "VehTorques", {**torques, "LeftRearTorque": 0.001, "RightRearTorque": 0.0}
    )
    # the last of its 16 bytes (CAN FD), over its whole 29-bit id
    assert data[-1] == frame_checksum(frame_id, data, extended=True)
    assert data[-1] != frame_checksum(frame_id & 0xFFFF, data)
    reading = decoder.decode(frame_id, data, 0.0)
    assert isinstance(reading, Reading)
    values = dict(zip(reading.channels, reading.values, strict=True))
    expected = {"motor_torque_ll_nm": 2.6, "motor_torque_lr_nm": -1.8, "motor_torque_tl_nm": 1.0,
                "motor_torque_tr_nm": 0.0}  # fmt: skip
    assert values == pytest.approx(expected)
    tampered = bytearray(data)
    tampered[0] ^= 0x10
    assert isinstance(decoder.decode(frame_id, bytes(tampered), 0.0), Rejection)
    frame_id, data = encoder.encode("VehRoller", {"RollerPage": 0, "RollerSpeed": 27.5})
    for t_s in (0.0, 0.002):  # no counter: the same frame twice is two readings
        reading = decoder.decode(frame_id, data, t_s)
        assert isinstance(reading, Reading) and reading.values == pytest.approx((27.5,))


def _edited(tmp_path: Path, old: str, new: str) -> Path:
    text = VEHICLE.read_text(encoding="utf-8")
    assert old in text
    path = tmp_path / "vehicle.mapping.toml"
    path.write_text(text.replace(old, new, 1), encoding="utf-8")
    (tmp_path / "vehicle.dbc").write_bytes((VEHICLE.parent / "vehicle.dbc").read_bytes())
    return path


@pytest.mark.parametrize(
    ("old", "new", "key", "words"),
    [
        ('e2e = "none"', 'e2e = "crc16"', "frames.VehRoller.e2e", "railobs, profile2, none"),
        ('counter = "FrontCounter"', 'counter = "FrontAlive"', "frames.VehWheelSpeedFront.counter",
         "no signal 'FrontAlive'"),
        ('checksum = "FrontCrc"', 'checksum = "FrontCounter"',
         "frames.VehWheelSpeedFront.counter", "is the checksum too"),
        ('counter = "FrontCounter"', 'counter = "FrontCounter"\nmax_delta_counter = 16',
         "frames.VehWheelSpeedFront.max_delta_counter", "a step of 1 to 15"),
        ("data_ids = [0x31, 0x47, ", "data_ids = [", "frames.VehWheelSpeedFront.data_ids",
         "16 data ids"),
        ("data_ids = [0x31,", "data_ids = [0x131,", "frames.VehWheelSpeedFront.data_ids",
         "0-255"),
        ('[frames.VehRoller]\ne2e = "none"', "[frames.VehRoller]", "frames.VehRoller.counter",
         "no signal 'Counter'"),
        ("[frames.VehRoller]", "[frames.VehRollerX]", "frames.VehRollerX", "not in the DBC"),
        ('e2e = "none"', 'e2e = "none"\ncrc = 1', "frames.VehRoller.crc", "unknown key"),
        ('counter = "TorqueAlive"', 'counter = "TorqueCrc"', "frames.VehTorques.counter",
         "is the checksum too"),
    ],
)  # fmt: skip
def test_a_mistake_in_a_frames_protection_is_a_named_error(
    tmp_path: Path, old: str, new: str, key: str, words: str
) -> None:
    with pytest.raises(ConfigError) as caught:
        load_mapping(_edited(tmp_path, old, new))
    assert caught.value.key == key and words in caught.value.message, caught.value


def test_a_max_delta_counter_takes_that_many_frames_lost_and_no_more(tmp_path: Path) -> None:
    """AUTOSAR E2E's MaxDeltaCounter: 3 lets two frames in a row be lost."""
    mapping = load_mapping(
        _edited(
            tmp_path, 'counter = "FrontCounter"', 'counter = "FrontCounter"\nmax_delta_counter = 3'
        )
    )
    gear = mapping.plants["running-gear"]
    encoder = FrameEncoder(mapping.database, gear.protections)
    decoder = FrameDecoder(mapping.database, gear)
    sent = [encoder.encode("VehWheelSpeedFront", WHEELS) for _ in range(10)]
    outcomes = [
        decoder.decode(frame_id, data, 0.002 * k, extended=True)
        for k, (frame_id, data) in enumerate(sent)
        if k not in (1, 2, 5, 6, 7)  # two lost, then three lost
    ]
    kinds = [o.reason if isinstance(o, Rejection) else "read" for o in outcomes]
    assert kinds == ["read", "read", "read", Reject.COUNTER_JUMP, "read"]


def test_an_8_bit_counter_counts_modulo_256(tmp_path: Path) -> None:
    dbc = (ROOT / "dbc" / "railobs.dbc").read_text(encoding="utf-8")
    old = ' SG_ Counter : 48|4@1+ (1,0) [0|15] "" GATEWAY\n SG_ Checksum : 56|8@1+'
    assert old in dbc
    (tmp_path / "railobs.dbc").write_text(
        dbc.replace(old, old.replace("48|4@1+ (1,0) [0|15]", "48|8@1+ (1,0) [0|255]"), 1),
        encoding="utf-8",
    )
    mapping_file = tmp_path / "railobs.mapping.toml"
    mapping_file.write_bytes((ROOT / "dbc" / "railobs.mapping.toml").read_bytes())
    mapping = load_mapping(mapping_file)
    gear = mapping.plants["running-gear"]
    encoder = FrameEncoder(mapping.database, gear.protections)
    decoder = FrameDecoder(mapping.database, gear)
    values = {"Wheel1Speed": 1.0, "Wheel2Speed": 2.0}
    read = [
        decoder.decode(*encoder.encode("RigWheelSpeed12", values), 0.002 * k) for k in range(300)
    ]
    assert all(isinstance(r, Reading) for r in read)  # through 16 and round 256, no jump
    counter = mapping.database.get_message_by_name("RigWheelSpeed12")
    _, data = encoder.encode("RigWheelSpeed12", values)
    assert counter.decode(data)["Counter"] == 300 % 256
