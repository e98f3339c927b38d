"""The DBC and the codec: every frame round-trips, every rejection reason is seen."""

from __future__ import annotations

import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from cantools.database.can import Message
from hypothesis import given, settings
from hypothesis import strategies as st

from railobs.canbus.busload import DEFAULT_BITRATE_BPS, LOAD_BUDGET, bus_load, frame_bits_worst_case
from railobs.canbus.channels import ChannelMap
from railobs.canbus.checksum import crc8, frame_checksum
from railobs.canbus.codec import (
    EncodeError,
    EstimateEncoder,
    FrameDecoder,
    FrameEncoder,
    Reading,
    Reject,
    Rejection,
)
from railobs.canbus.database import CHECKSUM, COUNTER, load_database
from railobs.canbus.mapping import shipped_mapping
from railobs.observers import OBSERVERS, Observer, ObserverSettings, build_observer
from railobs.plants import load_plant

ROOT = Path(__file__).resolve().parents[2]
DATABASE = load_database()
CHANNEL_MAPS = shipped_mapping().plants
PAYLOAD = {
    m.name: [s for s in m.signals if s.name not in (COUNTER, CHECKSUM)] for m in DATABASE.messages
}


def every_signal_map() -> ChannelMap:
    """A map that reads every signal of every frame, named ``Frame.Signal``."""
    inputs = {
        (m.name, s.name): f"{m.name}.{s.name}" for m in DATABASE.messages for s in PAYLOAD[m.name]
    }
    return ChannelMap("every-signal", inputs, {}, {})


def raw_frame(message: Message, raw: dict[str, int], counter: int = 0) -> bytes:
    """A frame with raw (unscaled) values and a correct checksum, whatever the values' range."""
    data = bytearray(
        message.encode({**raw, COUNTER: counter, CHECKSUM: 0}, scaling=False, strict=False)
    )
    data[-1] = frame_checksum(message.frame_id, bytes(data))
    return bytes(data)


def signal_values(message: Message) -> st.SearchStrategy[dict[str, float]]:
    """Values on each signal's scale grid across its whole DBC range."""
    fields = {}
    for s in PAYLOAD[message.name]:
        low = math.ceil(s.minimum / s.scale - 1e-9)
        high = math.floor(s.maximum / s.scale + 1e-9)
        fields[s.name] = st.integers(low, high).map(lambda n, scale=s.scale: n * scale)
    return st.fixed_dictionaries(fields)


@pytest.mark.parametrize("message", DATABASE.messages, ids=lambda m: m.name)
@settings(max_examples=150, deadline=None)
@given(data=st.data())
def test_every_frame_round_trips_over_its_full_range(message: Message, data: st.DataObject) -> None:
    values = data.draw(signal_values(message))
    frame_id, payload = FrameEncoder(DATABASE).encode(message.name, values)
    reading = FrameDecoder(DATABASE, every_signal_map()).decode(frame_id, payload, 0.0)
    assert isinstance(reading, Reading), reading
    decoded = dict(zip(reading.channels, reading.values, strict=True))
    for s in PAYLOAD[message.name]:
        assert decoded[f"{message.name}.{s.name}"] == pytest.approx(values[s.name], abs=s.scale / 2)


def test_the_extremes_of_every_signal_round_trip() -> None:
    encoder, decoder = FrameEncoder(DATABASE), FrameDecoder(DATABASE, every_signal_map())
    for message in DATABASE.messages:
        for pick in (min, max):
            values = {s.name: pick(s.minimum, s.maximum) for s in PAYLOAD[message.name]}
            reading = decoder.decode(*encoder.encode(message.name, values), time_s=0.0)
            assert isinstance(reading, Reading), (message.name, reading)
            decoder = FrameDecoder(DATABASE, every_signal_map())  # a fresh counter sequence


def wheel_frame(encoder: FrameEncoder, speed: float = 10.0) -> tuple[int, bytes]:
    return encoder.encode("RigWheelSpeed12", {"Wheel1Speed": speed, "Wheel2Speed": speed})


def rejection(result: Reading | Rejection) -> Reject:
    assert isinstance(result, Rejection), result
    return result.reason


def test_an_unknown_id_is_rejected() -> None:
    decoder = FrameDecoder(DATABASE, CHANNEL_MAPS["running-gear"])
    assert rejection(decoder.decode(0x7FF, bytes(8), 0.0)) is Reject.UNKNOWN_ID


@pytest.mark.parametrize("length", [0, 7, 9])
def test_a_frame_of_the_wrong_length_is_rejected(length: int) -> None:
    frame_id, data = wheel_frame(FrameEncoder(DATABASE))
    decoder = FrameDecoder(DATABASE, CHANNEL_MAPS["running-gear"])
    short_or_long = (data + bytes(8))[:length]
    assert rejection(decoder.decode(frame_id, short_or_long, 0.0)) is Reject.WRONG_LENGTH


@pytest.mark.parametrize("byte", range(8))
def test_a_corrupted_byte_fails_the_checksum(byte: int) -> None:
    frame_id, data = wheel_frame(FrameEncoder(DATABASE))
    corrupted = bytearray(data)
    corrupted[byte] ^= 0x10
    decoder = FrameDecoder(DATABASE, CHANNEL_MAPS["running-gear"])
    assert rejection(decoder.decode(frame_id, bytes(corrupted), 0.0)) is Reject.BAD_CHECKSUM


def test_a_frame_under_another_id_fails_the_checksum() -> None:
    _, data = wheel_frame(FrameEncoder(DATABASE))
    decoder = FrameDecoder(DATABASE, CHANNEL_MAPS["running-gear"])
    other = DATABASE.get_message_by_name("RigWheelSpeed34").frame_id
    assert rejection(decoder.decode(other, data, 0.0)) is Reject.BAD_CHECKSUM


def test_a_repeated_counter_is_rejected_and_the_sequence_goes_on() -> None:
    encoder = FrameEncoder(DATABASE)
    decoder = FrameDecoder(DATABASE, CHANNEL_MAPS["running-gear"])
    first = wheel_frame(encoder)
    assert isinstance(decoder.decode(*first, time_s=0.000), Reading)
    assert rejection(decoder.decode(*first, time_s=0.002)) is Reject.COUNTER_REPEAT
    assert isinstance(decoder.decode(*wheel_frame(encoder), time_s=0.004), Reading)


def test_a_counter_jump_is_rejected_then_the_receiver_resynchronises() -> None:
    encoder = FrameEncoder(DATABASE)
    decoder = FrameDecoder(DATABASE, CHANNEL_MAPS["running-gear"])
    assert isinstance(decoder.decode(*wheel_frame(encoder), time_s=0.000), Reading)
    wheel_frame(encoder)  # lost on the way
    assert rejection(decoder.decode(*wheel_frame(encoder), time_s=0.004)) is Reject.COUNTER_JUMP
    assert isinstance(decoder.decode(*wheel_frame(encoder), time_s=0.006), Reading)


def test_counters_wrap_modulo_16() -> None:
    encoder = FrameEncoder(DATABASE)
    decoder = FrameDecoder(DATABASE, CHANNEL_MAPS["running-gear"])
    results = [decoder.decode(*wheel_frame(encoder), time_s=0.002 * k) for k in range(40)]
    assert all(isinstance(r, Reading) for r in results)


def test_a_sender_that_restarts_after_a_silence_starts_a_new_sequence() -> None:
    decoder = FrameDecoder(DATABASE, CHANNEL_MAPS["running-gear"])
    before = FrameEncoder(DATABASE)
    for k in range(5):
        assert isinstance(decoder.decode(*wheel_frame(before), time_s=0.002 * k), Reading)
    restarted = FrameEncoder(DATABASE)  # counter back at 0
    assert isinstance(decoder.decode(*wheel_frame(restarted), time_s=1.0), Reading)


@pytest.mark.parametrize("raw_speed", [400_001, -400_001, 2**23 - 1, -(2**23)])
def test_a_value_outside_its_range_is_rejected_whole(raw_speed: int) -> None:
    message = DATABASE.get_message_by_name("RigWheelSpeed12")
    data = raw_frame(message, {"Wheel1Speed": 1000, "Wheel2Speed": raw_speed})
    decoder = FrameDecoder(DATABASE, CHANNEL_MAPS["running-gear"])
    result = decoder.decode(message.frame_id, data, 0.0)
    assert rejection(result) is Reject.OUT_OF_RANGE
    assert isinstance(result, Rejection) and "Wheel2Speed" in result.detail


def test_the_encoder_refuses_what_the_bus_cannot_carry() -> None:
    encoder = FrameEncoder(DATABASE)
    with pytest.raises(EncodeError, match="not a number"):
        encoder.encode("RigWheelSpeed12", {"Wheel1Speed": math.nan, "Wheel2Speed": 0.0})
    for infinite in (math.inf, -math.inf):
        with pytest.raises(EncodeError, match=r"Wheel2Speed: -?inf is not a number"):
            encoder.encode("RigWheelSpeed12", {"Wheel1Speed": 0.0, "Wheel2Speed": infinite})
    with pytest.raises(EncodeError, match=r"RigWheelSpeed12\.Wheel1Speed: 401\.0 is outside"):
        encoder.encode("RigWheelSpeed12", {"Wheel1Speed": 401.0, "Wheel2Speed": 0.0})
    with pytest.raises(EncodeError, match=r"RigWheelSpeed12\.Wheel3Speed: 1\.0 is outside"):
        encoder.encode("RigWheelSpeed12", {"Wheel1Speed": 0.0, "Wheel3Speed": 1.0})
    with pytest.raises(EncodeError, match="RigWheelSpeed12"):
        encoder.encode("RigWheelSpeed12", {"Wheel1Speed": 1.0})


def test_the_checksum_is_crc8_sae_j1850() -> None:
    assert crc8(b"123456789") == 0x4B  # the catalogued check value


def observer_on(name: str, plant: str) -> Observer:
    return build_observer(
        name,
        load_plant(plant),
        settings=ObserverSettings(),
        tuning=None,
        initial_speed_mps=1.0,
        initial_mu0=0.3,
    )


def estimate_readings(
    plant: str, values: np.ndarray, valid: np.ndarray, std: np.ndarray | None = None
) -> dict[str, float]:
    names = observer_on("ekf-pe", plant).estimate_names
    sigma = np.full(len(names), 0.01) if std is None else std
    frames = EstimateEncoder(FrameEncoder(DATABASE), CHANNEL_MAPS[plant], names).encode(
        values, valid, sigma
    )
    decoder = FrameDecoder(DATABASE, every_signal_map())
    decoded: dict[str, float] = {}
    for frame_id, data in frames:
        reading = decoder.decode(frame_id, data, 0.0)
        assert isinstance(reading, Reading), reading
        decoded |= {
            c.split(".")[1]: v for c, v in zip(reading.channels, reading.values, strict=True)
        }
    return decoded


def test_estimates_reach_their_signals_and_unusable_ones_go_out_flagged() -> None:
    names = observer_on("ekf-pe", "running-gear").estimate_names
    # speeds, frictions, creep forces, the vehicle speed, the utilised adhesions
    values = np.array(
        [30.0, math.nan, 30.0, 500.0, 20.0, *(0.3,) * 4, *(5.0,) * 4, 4.0, *(0.2,) * 4]
    )
    assert len(values) == len(names)
    valid = np.ones(len(names), dtype=bool)
    valid[names.index("mu_tl")] = False
    decoded = estimate_readings("running-gear", values, valid)
    assert decoded["EstWheel1Speed"] == pytest.approx(30.0) and decoded["EstWheel1SpeedValid"] == 1
    assert decoded["EstWheel2Speed"] == 0 and decoded["EstWheel2SpeedValid"] == 0  # NaN
    assert decoded["EstWheel4Speed"] == 0 and decoded["EstWheel4SpeedValid"] == 0  # out of range
    assert decoded["EstWheel4Mu"] == 0 and decoded["EstWheel4MuValid"] == 0  # flagged invalid
    assert decoded["EstWheel1Mu"] == pytest.approx(0.3) and decoded["EstWheel1MuValid"] == 1
    assert decoded["EstVehicleSpeed"] == pytest.approx(4.0)
    assert decoded["EstWheel3Adhesion"] == pytest.approx(0.2) and decoded["EstWheel3AdhesionValid"]


def test_each_standard_deviation_goes_out_as_it_is_saturated_or_not_observable() -> None:
    names = observer_on("ekf-pe", "running-gear").estimate_names
    values = np.array([*(30.0,) * 4, 20.0, *(0.3,) * 4, *(5.0,) * 4, 4.0, *(0.2,) * 4])
    std = np.full(len(names), 0.02)
    std[names.index("adhesion_ll")] = 0.3  # beyond GwAdhesionStd's range
    std[names.index("omega_ll_radps")] = 7.0  # beyond GwSpeedStd's range
    std[names.index("mu_tl")] = math.inf  # the observer cannot say
    std[names.index("mu_tr")] = math.nan
    std[names.index("creep_force_lr_n")] = 3.3
    decoded = estimate_readings("running-gear", values, np.ones(len(names), dtype=bool), std)
    assert decoded["EstWheel1SpeedStd"] == pytest.approx(0.02)
    assert decoded["EstWheel2SpeedStd"] == pytest.approx(2.54)  # "this or more"
    assert decoded["EstWheel1MuStd"] == pytest.approx(0.02)
    assert decoded["EstWheel4MuStd"] == pytest.approx(0.255)  # NotObservable
    assert decoded["EstWheel3MuStd"] == pytest.approx(0.255)
    assert decoded["EstWheel1CreepForceStd"] == pytest.approx(3.5)  # 0.5 N steps
    assert decoded["EstVehicleSpeedStd"] == pytest.approx(0.02)
    assert decoded["EstWheel1AdhesionStd"] == pytest.approx(0.02)
    assert decoded["EstWheel2AdhesionStd"] == pytest.approx(0.254)  # "this or more"


def test_a_plant_without_a_slot_sends_it_as_not_observable_for_cantools_too() -> None:
    names = observer_on("pe-pi", "braked-wheelset").estimate_names
    encoder = EstimateEncoder(FrameEncoder(DATABASE), CHANNEL_MAPS["braked-wheelset"], names)
    count = len(names)
    frames = dict(encoder.encode(np.ones(count), np.ones(count, dtype=bool), np.full(count, 0.01)))
    friction = DATABASE.get_message_by_name("GwFrictionStd")
    decoded = DATABASE.decode_message(friction.frame_id, frames[friction.frame_id])
    assert decoded["EstWheel1MuStd"] == pytest.approx(0.01)
    assert [decoded[f"EstWheel{k}MuStd"] for k in (2, 3, 4)] == ["NotObservable"] * 3


@pytest.mark.parametrize("observer", sorted(OBSERVERS))
def test_every_observer_reads_its_channels_from_the_bus(observer: str) -> None:
    for plant in OBSERVERS[observer].plants:
        built = observer_on(observer, plant)
        on_bus = set(CHANNEL_MAPS[plant].inputs.values())
        assert set(built.input_names) <= on_bus
        assert set(built.measurement_names) <= on_bus
        published = set(CHANNEL_MAPS[plant].outputs) & set(built.estimate_names)
        assert "reference_speed_mps" in published


def test_every_mapped_signal_is_in_the_dbc() -> None:
    for channel_map in CHANNEL_MAPS.values():
        mapped = [
            *channel_map.inputs,
            *channel_map.outputs.values(),
            *channel_map.commands.values(),
        ]
        for frame, signal in mapped:
            assert signal in {s.name for s in DATABASE.get_message_by_name(frame).signals}


def test_every_cyclic_frame_fits_the_bus_budget() -> None:
    assert frame_bits_worst_case(8) == 135
    assert 7400 <= DEFAULT_BITRATE_BPS / frame_bits_worst_case(8) < 7410
    load = bus_load(DATABASE, DEFAULT_BITRATE_BPS)
    assert 0.3 < load < LOAD_BUDGET  # every cyclic frame of rig and gateway counted
    assert bus_load(DATABASE, 500_000) > LOAD_BUDGET  # the same schedule would not fit 500 kbit/s


def test_every_frame_has_a_counter_a_checksum_and_a_cycle_time_unless_it_is_an_event() -> None:
    for message in DATABASE.messages:
        names = [s.name for s in message.signals]
        assert COUNTER in names and CHECKSUM in names, message.name
        assert message.senders, message.name
        if message.name != "GwCommand":  # the one event frame
            assert message.cycle_time, message.name


def test_cantools_dump_reads_the_dbc_cleanly() -> None:
    cantools = shutil.which("cantools", path=str(Path(sys.executable).parent))
    assert cantools is not None
    done = subprocess.run(
        [cantools, "dump", str(ROOT / "dbc" / "railobs.dbc")], capture_output=True, text=True
    )
    assert done.returncode == 0 and done.stderr == ""
    for message in DATABASE.messages:
        assert f"Name:           {message.name}\n" in done.stdout


def test_the_installed_package_carries_the_dbc() -> None:
    from importlib.resources import files

    packaged = files("railobs.canbus").joinpath("railobs.dbc").read_bytes()
    assert packaged == (ROOT / "dbc" / "railobs.dbc").read_bytes()


def test_a_closed_loop_rig_takes_a_command_for_every_plant_input() -> None:
    for plant, channel_map in CHANNEL_MAPS.items():
        assert set(channel_map.commands) == set(load_plant(plant).input_names)


def test_an_estimate_below_a_range_that_starts_at_zero_goes_out_flagged_not_as_an_error() -> None:
    names = observer_on("ekf-pe", "running-gear").estimate_names
    values = np.full(len(names), 1.0)
    values[names.index("mu_lr")] = -0.1  # GwFriction's range is [0, 2]
    decoded = estimate_readings("running-gear", values, np.ones(len(names), dtype=bool))
    assert decoded["EstWheel1Mu"] == 0 and decoded["EstWheel1MuValid"] == 0
    assert decoded["EstWheel2MuValid"] == 1


def test_only_the_frames_asked_for_are_encoded_and_advance_their_counters() -> None:
    names = observer_on("ekf-pe", "running-gear").estimate_names
    encoder = EstimateEncoder(FrameEncoder(DATABASE), CHANNEL_MAPS["running-gear"], names)
    values, valid = np.ones(len(names)), np.ones(len(names), dtype=bool)
    std = np.full(len(names), 0.01)
    speeds = DATABASE.get_message_by_name("GwSpeed12").frame_id
    assert [f for f, _ in encoder.encode(values, valid, std, ["GwSpeed12"])] == [speeds]
    frames = dict(encoder.encode(values, valid, std))
    assert frames[speeds][6] & 0x0F == 1  # GwSpeed12's second frame
    assert frames[DATABASE.get_message_by_name("GwFriction").frame_id][6] & 0x0F == 0


def test_every_observer_has_a_code_in_gw_status_mode() -> None:
    from railobs.observers import OBSERVERS

    choices = DATABASE.get_message_by_name("GwStatus").get_signal_by_name("Mode").choices
    assert choices is not None
    assert set(OBSERVERS) <= {str(name) for name in choices.values()}
