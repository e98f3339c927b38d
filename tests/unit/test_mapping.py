"""Mapping files: the shipped rig's is every plant's channel map; a user's converts units and
scales, and each mistake in one is a named error."""

from __future__ import annotations

import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from railobs.canbus.codec import EstimateEncoder, FrameDecoder, FrameEncoder, Reading
from railobs.canbus.mapping import load_mapping, shipped_mapping, shipped_mapping_path
from railobs.config import ConfigError
from railobs.plants import PLANTS, load_plant

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = shipped_mapping_path()
BIN = Path(sys.executable).parent


def _user_mapping(
    tmp_path: Path, old: str = "", new: str = "", dbc_edit: tuple[str, str] = ("", "")
) -> Path:
    """The shipped mapping and DBC copied to ``tmp_path``, with one edit in each."""
    text = SHIPPED.read_text(encoding="utf-8")
    assert old in text
    (tmp_path / "railobs.mapping.toml").write_text(text.replace(old, new, 1), encoding="utf-8")
    dbc = (ROOT / "dbc" / "railobs.dbc").read_text(encoding="utf-8")
    assert dbc_edit[0] in dbc
    (tmp_path / "railobs.dbc").write_text(dbc.replace(*dbc_edit, 1), encoding="utf-8")
    return tmp_path / "railobs.mapping.toml"


def _rejection(path: Path) -> ConfigError:
    with pytest.raises(ConfigError) as caught:
        load_mapping(path)
    assert str(path) in str(caught.value)
    return caught.value


def test_the_shipped_mapping_maps_every_plant_and_every_status_bit() -> None:
    mapping = shipped_mapping()
    assert set(mapping.plants) == set(PLANTS)
    for channel_map in mapping.plants.values():
        assert set(channel_map.input_frames) <= set(mapping.status_frames)
        assert not channel_map.conversions  # the rig's DBC carries every channel as it is
    gear = mapping.plants["running-gear"]
    assert gear.inputs[("RigWheelSpeed12", "Wheel1Speed")] == "omega_lr_radps"
    assert gear.outputs["mu_tl"] == ("GwFriction", "EstWheel4Mu")
    assert gear.std_outputs["omega_lr_radps"] == ("GwSpeedStd", "EstWheel1SpeedStd")


LINE = 'omega_lr_radps = { frame = "RigWheelSpeed12", signal = "Wheel1Speed" }'


def test_a_signal_in_rpm_with_a_gear_ratio_and_sign_arrives_in_rad_per_s(tmp_path: Path) -> None:
    """Wheel 1's speed sent in rpm of a motor turning the other way through a 2:1 gear."""
    path = _user_mapping(
        tmp_path,
        LINE,
        'omega_lr_radps = { frame = "RigWheelSpeed12", signal = "Wheel1Speed", scale = -0.5 }',
        (' SG_ Wheel1Speed : 0|24@1- (0.001,0) [-400|400] "rad/s"',
         ' SG_ Wheel1Speed : 0|24@1- (0.001,0) [-400|400] "rpm"'),
    )  # fmt: skip
    mapping = load_mapping(path)
    gear = mapping.plants["running-gear"]
    encoder = FrameEncoder(mapping.database)
    frame_id, data = encoder.encode("RigWheelSpeed12", {"Wheel1Speed": -200.0, "Wheel2Speed": 20.0})
    reading = FrameDecoder(mapping.database, gear).decode(frame_id, data, 0.0)
    assert isinstance(reading, Reading)
    values = dict(zip(reading.channels, reading.values, strict=True))
    assert math.isclose(values["omega_lr_radps"], 200.0 * 0.5 * math.pi / 30.0, rel_tol=1e-9)
    assert math.isclose(values["omega_ll_radps"], 20.0)


def test_an_output_is_converted_back_to_its_signal_and_its_sigma_with_it(tmp_path: Path) -> None:
    path = _user_mapping(
        tmp_path,
        'reference_speed_mps = { frame = "GwVehicleSpeed", signal = "EstVehicleSpeed" }',
        'reference_speed_mps = { frame = "GwVehicleSpeed", signal = "EstVehicleSpeed", '
        "offset = 1 }",
        (' SG_ EstVehicleSpeed : 0|24@1- (0.001,0) [-150|150] "m/s"',
         ' SG_ EstVehicleSpeed : 0|24@1- (0.001,0) [-150|150] "km/h"'),
    )  # fmt: skip
    mapping = load_mapping(path)
    gear = mapping.plants["running-gear"]
    names = ("reference_speed_mps",)
    encoder = EstimateEncoder(FrameEncoder(mapping.database), gear, names)
    frames = dict(encoder.encode(np.array([11.0]), np.array([True]), np.array([0.2])))
    message = mapping.database.get_message_by_name("GwVehicleSpeed")
    decoded = message.decode(frames[message.frame_id])
    assert math.isclose(decoded["EstVehicleSpeed"], (11.0 - 1.0) * 3.6, abs_tol=1e-3)
    std = mapping.database.get_message_by_name("GwSpeedStd")
    assert math.isclose(
        std.decode(frames[std.frame_id])["EstVehicleSpeedStd"], 0.2 * 3.6, abs_tol=0.02
    )


@pytest.mark.parametrize(
    ("old", "new", "key", "words"),
    [
        (LINE, LINE.replace("RigWheelSpeed12", "RigWheelSpeed99"),
         "plants.running-gear.inputs.omega_lr_radps.frame", "not in the DBC"),
        (LINE, LINE.replace("Wheel1Speed", "Wheel9Speed"),
         "plants.running-gear.inputs.omega_lr_radps.signal", "has no signal 'Wheel9Speed'"),
        (LINE, LINE.replace("omega_lr_radps", "omega_xx_radps"),
         "plants.running-gear.inputs.omega_xx_radps", "has no such channel"),
        (LINE, LINE.replace("omega_lr_radps", "reference_speed_mps"),
         "plants.running-gear.inputs.reference_speed_mps", "has no such channel"),
        (LINE, 'omega_lr_radps = { frame = "RigMotorTorque12", signal = "Motor1Torque" }',
         "plants.running-gear.inputs.omega_lr_radps.signal", "does not convert"),
        (LINE, LINE.replace(" }", ", scale = 0 }"),
         "plants.running-gear.inputs.omega_lr_radps.scale", "must not be 0"),
        (LINE, LINE.replace(" }", ', scale = "x" }'),
         "plants.running-gear.inputs.omega_lr_radps.scale", "finite number"),
        (LINE, LINE.replace(" }", ", gain = 2 }"),
         "plants.running-gear.inputs.omega_lr_radps.gain", "unknown key"),
        (LINE, 'omega_lr_radps = { frame = "GwSpeed12", signal = "EstWheel1Speed" }',
         "plants.running-gear.inputs.omega_lr_radps", "also an output frame"),
        ("[plants.running-gear.inputs]", "[plants.tram.inputs]", "plants.tram", "no such plant"),
        ('dbc = "railobs.dbc"', 'dbc = ""', "dbc", "file name"),
        ('GwSpeed12 = "GwSpeedStd"', 'GwSpeed12 = "GwSpeedStdd"', "std_frames.GwSpeed12",
         "not in the DBC"),
        ('status_frames = ["RigWheelSpeed12", ', 'status_frames = [', "status_frames",
         "lacks input frame 'RigWheelSpeed12'"),
        ("[std_frames]", "colour = 1\n[std_frames]", "colour", "unknown key"),
    ],
)  # fmt: skip
def test_a_mistake_in_a_mapping_is_a_named_error(
    tmp_path: Path, old: str, new: str, key: str, words: str
) -> None:
    error = _rejection(_user_mapping(tmp_path, old, new))
    assert error.key == key and words in error.message, error


def test_a_frame_longer_than_classic_can_carries_is_a_named_error(tmp_path: Path) -> None:
    path = _user_mapping(
        tmp_path, dbc_edit=("BO_ 256 RigWheelSpeed12: 8 RIG", "BO_ 256 RigWheelSpeed12: 12 RIG")
    )
    error = _rejection(path)
    assert error.key.endswith(".frame") and "classic CAN" in error.message, error


def test_a_missing_dbc_is_a_clear_error(tmp_path: Path) -> None:
    path = _user_mapping(tmp_path, 'dbc = "railobs.dbc"', 'dbc = "vehicle.dbc"')
    with pytest.raises(ValueError, match=r"vehicle\.dbc"):
        load_mapping(path)


def test_check_mapping_prints_the_resolved_table_and_the_bus_load(tmp_path: Path) -> None:
    shown = subprocess.run(
        [str(BIN / "railobs-gateway"), "check-mapping"], capture_output=True, text=True, timeout=60
    )
    assert shown.returncode == 0, shown.stderr
    assert "RigWheelSpeed12" in shown.stdout and "0x100 (11)" in shown.stdout
    assert "; sigma GwSpeedStd.EstWheel1SpeedStd" in shown.stdout  # each estimate's sigma
    assert " railobs " in shown.stdout  # each frame's protection
    assert "running-gear: bus load" in shown.stdout
    broken = _user_mapping(tmp_path, LINE, LINE.replace("Wheel1Speed", "Wheel9Speed"))
    refused = subprocess.run(
        [str(BIN / "railobs-gateway"), "check-mapping", "--mapping", str(broken)],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert refused.returncode == 2
    assert "Wheel9Speed" in refused.stderr
    assert shutil.which("railobs-gateway", path=str(BIN))


def test_the_installed_mapping_is_the_repositorys() -> None:
    assert SHIPPED.read_bytes() == (ROOT / "dbc" / "railobs.mapping.toml").read_bytes()


@pytest.mark.parametrize("dbc", sorted(ROOT.glob("dbc/**/*.dbc")), ids=lambda p: p.name)
def test_every_observer_has_one_code_for_its_mode_and_its_selection(dbc: Path) -> None:
    """``GwStatus.Mode`` says which observer the frames carry and ``GwCommand.SelectObserver``
    picks one by the same code: both tables name every observer, with the same codes."""
    import cantools

    from railobs.observers import OBSERVERS

    database = cantools.database.load_file(str(dbc))
    mode = database.get_message_by_name("GwStatus").get_signal_by_name("Mode").choices
    select = database.get_message_by_name("GwCommand").get_signal_by_name("SelectObserver")
    modes = {int(code): str(name) for code, name in mode.items() if int(code) != 0}
    selections = {int(code): str(name) for code, name in select.choices.items() if int(code)}
    assert modes == selections
    assert sorted(modes.values()) == sorted(OBSERVERS)


@pytest.mark.parametrize(
    ("entry", "radius_m"),
    [("", None), (", radius_m = 0.25", 0.25)],  # the plant's roller radius, then the mapping's
)
def test_a_speed_in_km_per_h_feeds_a_rad_per_s_channel_through_a_radius(
    tmp_path: Path, entry: str, radius_m: float | None
) -> None:
    line = 'omega_roller_radps = { frame = "RigRoller", signal = "RollerSpeed" }'
    path = _user_mapping(
        tmp_path, line, line.replace(" }", f"{entry} }}"),
        dbc_edit=('RollerSpeed : 0|24@1- (0.001,0) [-400|400] "rad/s"',
                  'RollerSpeed : 0|24@1- (0.001,0) [-400|400] "km/h"'),
    )  # fmt: skip
    mapping = load_mapping(path)
    if radius_m is None:
        radius_m = load_plant("running-gear").params.roller_radius_m
    channel_map = mapping.plants["running-gear"]
    decoder = FrameDecoder(mapping.database, channel_map)
    encoder = FrameEncoder(mapping.database)
    frame_id, data = encoder.encode("RigRoller", {"RollerSpeed": 36.0, "RollerTorque": 0.0})
    reading = decoder.decode(frame_id, data, 0.0)
    assert isinstance(reading, Reading)
    speed = dict(zip(reading.channels, reading.values, strict=True))["omega_roller_radps"]
    assert speed == pytest.approx(10.0 / radius_m)  # 36 km/h = 10 m/s


def test_a_radius_where_none_turns_is_a_named_error(tmp_path: Path) -> None:
    line = 'omega_roller_radps = { frame = "RigRoller", signal = "RollerSpeed" }'
    error = _rejection(_user_mapping(tmp_path, line, line.replace(" }", ", radius_m = 0.3 }")))
    assert error.key.endswith("omega_roller_radps.radius_m") and "km/h or m/s" in error.message
