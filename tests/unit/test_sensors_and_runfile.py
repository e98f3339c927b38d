"""Sensor models and the run-file format."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from railobs.plants.channels import Sensor
from railobs.runfile import RunFileError, load_run, save_run
from railobs_sim.runner import simulate
from railobs_sim.scenario import load_scenario
from railobs_sim.sensors import EncoderSettings, Sensors, Truth, measure


def _truth(omega: float, seconds: float = 1.0) -> Truth:
    t = np.arange(0, seconds + 1e-9, 0.001)
    state = np.full((t.size, 1), omega)
    return Truth(
        t,
        state,
        ("omega_radps",),
        np.zeros((t.size, 1)),
        ("torque_nm",),
        np.zeros((t.size, 1)),
        np.ones((t.size, 1)),
        ("axle",),
        np.zeros(t.size),  # level
    )


def _encoder_only(encoder: EncoderSettings) -> tuple[tuple[Sensor, ...], Sensors]:
    return (Sensor("omega_radps", "wheel-encoder", 0),), Sensors(wheel_encoder=encoder)


def test_encoder_counts_pulses_over_its_window() -> None:
    encoder = EncoderSettings(
        pulses_per_rev=1024, window_s=0.005, sample_rate_hz=200.0, resolution_radps=1e-6
    )
    layout, sensors = _encoder_only(encoder)
    channel = measure(_truth(37.3), layout, sensors, np.random.default_rng(0))["omega_radps"]
    quantum = 2 * np.pi / (1024 * 0.005)
    assert np.all(np.abs(channel.value - 37.3) <= quantum + 1e-9)
    assert np.mean(channel.value) == pytest.approx(37.3, abs=0.05 * quantum)
    remainders = np.mod(channel.value / quantum, 1.0)
    assert np.all((remainders < 1e-6) | (remainders > 1 - 1e-6))  # whole pulses per window
    np.testing.assert_allclose(np.diff(channel.time_s), 0.005)


def test_noise_and_bus_resolution() -> None:
    encoder = EncoderSettings(
        pulses_per_rev=2**20,
        window_s=0.01,
        sample_rate_hz=1000.0,
        noise_radps=0.5,
        resolution_radps=0.01,
    )
    layout, sensors = _encoder_only(encoder)
    channel = measure(_truth(10.0, seconds=5.0), layout, sensors, np.random.default_rng(1))[
        "omega_radps"
    ]
    assert np.std(channel.value) == pytest.approx(0.5, rel=0.05)
    np.testing.assert_allclose(channel.value / 0.01, np.round(channel.value / 0.01), atol=1e-6)


def test_run_file_round_trip_and_contents(tmp_path: Path) -> None:
    run = simulate(load_scenario("paper1-case2"))
    path = tmp_path / "run.npz"
    save_run(run, path)
    loaded = load_run(path)
    np.testing.assert_array_equal(loaded.state, run.state)
    assert loaded.meta["observer_initial_speed_mps"] == 0.09
    assert loaded.state_names == run.state_names and "omega_roller_radps" in loaded.measurements
    channel = loaded.measurements["creep_force_lr_n"]
    assert channel.time_s.shape == channel.value.shape and np.all(np.diff(channel.time_s) > 0)
    assert np.load(path)["format"] == "railobs-run/1"  # readable without railobs
    assert sorted(loaded.true_corrections) == sorted(  # the wheels' radii, the model's
        f"radius_correction_{wheel}" for wheel in ("lr", "ll", "tr", "tl")
    )
    assert not any(series.any() for series in loaded.true_corrections.values())


def test_a_corrections_truth_survives_the_run_file(tmp_path: Path) -> None:
    run = simulate(load_scenario("paper1-case2"))
    rise = np.linspace(0.0, 0.25, run.time_s.size)
    path = tmp_path / "run.npz"
    save_run(replace(run, true_corrections={"pad_friction_correction": rise}), path)
    loaded = load_run(path)
    np.testing.assert_array_equal(loaded.true_corrections["pad_friction_correction"], rise)
    assert sorted(loaded.measurements) == sorted(run.measurements)


def test_bad_run_files_say_what_is_wrong(tmp_path: Path) -> None:
    with pytest.raises(RunFileError, match="no such run file"):
        load_run(tmp_path / "missing.npz")
    garbage = tmp_path / "garbage.npz"
    garbage.write_bytes(b"not a zip at all")
    with pytest.raises(RunFileError, match="not a run file"):
        load_run(garbage)
    other = tmp_path / "other.npz"
    np.savez(other, x=np.zeros(3))
    with pytest.raises(RunFileError, match="not a railobs-run/1 file"):
        load_run(other)
