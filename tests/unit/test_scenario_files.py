"""Scenario and parameter files: a mistake is rejected naming the file, key and expectation."""

import tomllib
from pathlib import Path
from typing import Any

import pytest

from railobs.config import ConfigError
from railobs.parameters import bundled_path, load_parameters, read_parameter_file
from railobs.plants import PLANTS
from railobs.plants.running_gear import RunningGearParams
from railobs_sim.scenario import bundled_scenarios, load_scenario

PAPER1 = bundled_scenarios()["paper1-case1"]


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "my-scenario.toml"
    path.write_text(text, encoding="utf-8")
    return path


def _edited(tmp_path: Path, old: str, new: str) -> Path:
    text = PAPER1.read_text(encoding="utf-8")
    assert old in text
    return _write(tmp_path, text.replace(old, new, 1))


def _rejection(path: Path) -> ConfigError:
    with pytest.raises(ConfigError) as caught:
        load_scenario(path)
    assert str(path) in str(caught.value)
    return caught.value


def test_every_shipped_scenario_is_valid() -> None:
    for name, path in bundled_scenarios().items():
        scenario = load_scenario(path)
        assert scenario.name == name
        assert scenario.plant.name in PLANTS


def test_shipped_scenario_found_by_name() -> None:
    assert load_scenario("paper3-case2").plant.name == "locomotive"


def test_unknown_key_with_a_wrong_unit_gets_a_suggestion(tmp_path: Path) -> None:
    error = _rejection(_edited(tmp_path, "duration_s = 18.0", "duration_ms = 18000.0"))
    assert error.key == "scenario.duration_ms"
    assert "did you mean 'duration_s'" in error.message and "seconds" in error.message


def test_typo_in_a_nested_table(tmp_path: Path) -> None:
    error = _rejection(_edited(tmp_path, "slip_threshold_mps = 0.15", "slip_treshold_mps = 0.15"))
    assert error.key == "command.readhesion.slip_treshold_mps"
    assert "slip_threshold_mps" in error.message


def test_missing_field(tmp_path: Path) -> None:
    error = _rejection(_edited(tmp_path, "duration_s = 18.0\n", ""))
    assert error.key == "scenario.duration_s"
    assert "missing" in error.message and "seconds" in error.message


def test_wrong_type(tmp_path: Path) -> None:
    error = _rejection(_edited(tmp_path, "duration_s = 18.0", 'duration_s = "18 s"'))
    assert error.key == "scenario.duration_s" and "expected a number" in error.message


@pytest.mark.parametrize(
    ("old", "new", "key", "words"),
    [
        ("duration_s = 18.0", "duration_s = -1.0", "scenario.duration_s", "greater than 0"),
        ("mu0 = [0.3, 0.3,", "mu0 = [1.3, 0.3,", "track.mu0", "at most 1"),
        (
            "pulses_per_rev = 4096",
            "pulses_per_rev = 0",
            "sensors.wheel_encoder.pulses_per_rev",
            "at least 1",
        ),
        ("step_s = 0.005", "step_s = 0.5", "simulation.step_s", "at most 0.01"),
    ],
)
def test_impossible_values(tmp_path: Path, old: str, new: str, key: str, words: str) -> None:
    error = _rejection(_edited(tmp_path, old, new))
    assert error.key.startswith(key)
    assert words in error.message


def test_unknown_plant(tmp_path: Path) -> None:
    error = _rejection(_edited(tmp_path, 'plant = "running-gear"', 'plant = "runing-gear"'))
    assert error.key == "scenario.plant" and "running-gear" in error.message


def test_plant_override_typo_and_bad_value(tmp_path: Path) -> None:
    error = _rejection(_edited(tmp_path, "[initial]", "[plant]\nwheel_radius = 0.1\n\n[initial]"))
    assert error.key == "plant.wheel_radius" and "wheel_radius_m" in error.message
    error = _rejection(
        _edited(tmp_path, "[initial]", "[plant.contact]\nkalker_c11 = -4.0\n\n[initial]")
    )
    assert error.key == "plant.contact.kalker_c11"


def test_plant_override_takes_effect(tmp_path: Path) -> None:
    path = _edited(tmp_path, "[initial]", "[plant]\nnormal_force_n = 120.0\n\n[initial]")
    assert load_scenario(path).plant.params.normal_force_n == 120.0  # type: ignore[attr-defined]


def test_command_for_an_input_the_plant_lacks(tmp_path: Path) -> None:
    error = _rejection(
        _edited(
            tmp_path,
            "motor_torque_nm = [",
            "brake_pressure_bar = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]\nmotor_torque_nm = [",
        )
    )
    assert error.key == "command.brake_pressure_bar" and "motor_torque_nm" in error.message


def test_profile_lengths_and_order(tmp_path: Path) -> None:
    error = _rejection(_edited(tmp_path, "mu0 = [0.3, 0.3, 0.2,", "mu0 = [0.3, 0.2,"))
    assert error.key == "track.mu0" and "8 values for 9 times" in error.message
    error = _rejection(_edited(tmp_path, "time_s = [0.0, 3.0, 3.05,", "time_s = [0.0, 3.0, 2.05,"))
    assert "must not decrease" in error.message


def test_a_grade_only_where_the_plant_has_one_and_only_by_increasing_distance(
    tmp_path: Path,
) -> None:
    grade = "\n[track.grade]\ndistance_m = [0.0, 100.0]\nper_mille = [0.0, 20.0]\n"
    error = _rejection(_write(tmp_path, PAPER1.read_text(encoding="utf-8") + grade))
    assert error.key == "track.grade" and "four-axle" in error.message
    four_axle = bundled_scenarios()["four-axle-case2"].read_text(encoding="utf-8")
    load_scenario(_write(tmp_path, four_axle + grade))
    error = _rejection(_write(tmp_path, four_axle + grade.replace("100.0", "0.0")))
    assert error.key == "track.grade.distance_m" and "increasing" in error.message
    error = _rejection(_write(tmp_path, four_axle + grade.replace("[0.0, 20.0]", "[20.0]")))
    assert error.key == "track.grade" and "one value each" in error.message
    error = _rejection(_write(tmp_path, four_axle + grade.replace("20.0]", "200.0]")))
    assert error.key == "track.grade.per_mille"


def test_sensor_faster_than_the_output_grid(tmp_path: Path) -> None:
    error = _rejection(_edited(tmp_path, "sample_rate_hz = 500.0", "sample_rate_hz = 5000.0"))
    assert error.key == "sensors.wheel_encoder.sample_rate_hz"


def test_controller_period_must_be_whole_steps(tmp_path: Path) -> None:
    error = _rejection(_edited(tmp_path, "period_s = 0.01", "period_s = 0.0125"))
    assert error.key == "command.readhesion.period_s"


def test_broken_toml_and_missing_file(tmp_path: Path) -> None:
    error = _rejection(_write(tmp_path, "[scenario\nname = 1"))
    assert "not valid TOML" in error.message
    with pytest.raises(ConfigError, match="no such file or shipped scenario"):
        load_scenario("paper9-case7")


@pytest.mark.parametrize("name", PLANTS)
def test_every_parameter_has_its_provenance(name: str) -> None:
    values, provenance = read_parameter_file(bundled_path(PLANTS[name].parameter_file))
    assert provenance and all(entry.reason.strip() for entry in provenance)
    assert len(provenance) == _leaves(values)
    load_parameters(PLANTS[name].params_cls, bundled_path(PLANTS[name].parameter_file))


def _leaves(table: dict[str, Any]) -> int:
    return sum(_leaves(v) if isinstance(v, dict) else 1 for v in table.values())


def test_parameter_value_without_a_reason_is_rejected(tmp_path: Path) -> None:
    text = bundled_path("running_gear").read_text(encoding="utf-8")
    broken = text.replace(
        'wheel_radius_m = { value = 0.1, source = "paper 1, Table 1" }',
        "wheel_radius_m = { value = 0.1 }",
    )
    path = tmp_path / "params.toml"
    path.write_text(broken, encoding="utf-8")
    with pytest.raises(ConfigError) as caught:
        load_parameters(RunningGearParams, path)
    assert caught.value.key == "wheel_radius_m" and "source" in caught.value.message


def test_plant_a_values_are_paper1_table1() -> None:
    params = load_parameters(RunningGearParams, bundled_path("running_gear"))
    assert (params.wheel_inertia_kgm2, params.roller_inertia_kgm2) == (0.0244, 2.42)
    assert params.contact.friction_ratio_A * 0.3 == pytest.approx(0.11)
    with bundled_path("running_gear").open("rb") as handle:
        assert "assumed" in tomllib.load(handle)["normal_force_n"]
