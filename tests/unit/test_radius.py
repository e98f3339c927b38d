"""The wheels' radii learnt while they roll freely (:mod:`railobs.observers.radius`)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from railobs.observers.radius import RadiusCalibration, RadiusSettings, WheelRadii

PRIOR = 0.005
SETTINGS = RadiusSettings()


def _fed(
    calibration: RadiusCalibration,
    corrections: list[float],
    seconds: float,
    rng: np.random.Generator,
    *,
    sample_std: float = 0.004,
    rate_hz: float = 500.0,
) -> None:
    """``seconds`` of samples at ``rate_hz``, each wheel's around its correction."""
    wheels = len(corrections)
    taken = np.ones(wheels, dtype=bool)
    gaps = np.full(wheels, 1.0 / rate_hz)
    variances = np.full(wheels, sample_std**2)
    for _ in range(round(seconds * rate_hz)):
        samples = np.array(corrections) + rng.normal(0.0, sample_std, wheels)
        calibration.update(samples, variances, taken, gaps)


def test_before_any_sample_the_radius_is_the_models_to_the_prior() -> None:
    calibration = RadiusCalibration(4, SETTINGS, PRIOR)
    assert not calibration.correction.any()
    np.testing.assert_allclose(calibration.std, np.hypot(PRIOR, SETTINGS.floor_std))
    np.testing.assert_array_equal(calibration.scale, np.ones(4))


def test_free_rolling_learns_each_wheels_radius_to_its_sigma() -> None:
    """Four wheels 0.9 % small to 0.9 % large, samples as noisy as paper 1's encoders at
    5 m/s (0.4 %): within 0.1 % after 2 s, each inside 3 of its sigmas, the sigma below
    the valid limit (5e-4) and the floor never averaged away."""
    calibration = RadiusCalibration(4, SETTINGS, PRIOR)
    truth = [-0.009, -0.002, 0.004, 0.009]
    _fed(calibration, truth, 2.0, np.random.default_rng(1))
    error = calibration.correction - np.array(truth)
    assert np.all(np.abs(error) < 1e-3)
    assert np.all(np.abs(error) < 3 * calibration.std)
    assert np.all(calibration.std < 5e-4) and np.all(calibration.std >= SETTINGS.floor_std)
    np.testing.assert_allclose(calibration.scale, 1.0 + calibration.correction)


def test_a_wheel_that_is_not_taken_keeps_what_it_had() -> None:
    calibration = RadiusCalibration(2, SETTINGS, PRIOR)
    _fed(calibration, [0.005, 0.005], 1.0, np.random.default_rng(2))
    before = calibration.correction.copy()
    calibration.update(
        np.array([0.02, 0.02]), np.full(2, 1e-6), np.array([True, False]), np.full(2, 0.002)
    )
    assert calibration.correction[1] == before[1] and calibration.correction[0] != before[0]


def test_a_changed_radius_is_learnt_anew_not_averaged_in() -> None:
    """A wheel learnt 0.5 % large over 60 s, then changed for one 0.5 % small: the change is
    seen within half of ``check_s`` of free rolling (the correction then flagged not learnt),
    and once learnt again it is the new radius, not a mix on its way over a minute."""
    calibration = RadiusCalibration(1, SETTINGS, PRIOR)
    rng = np.random.default_rng(3)
    _fed(calibration, [0.005], 60.0, rng)
    assert calibration.correction[0] == pytest.approx(0.005, abs=2e-4)
    flagged = []
    for _ in range(60):
        _fed(calibration, [-0.005], 0.05, rng)
        flagged.append(bool(calibration.std[0] > 5e-4))
        if any(flagged) and not flagged[-1]:  # learnt again: the new radius
            assert calibration.correction[0] == pytest.approx(-0.005, abs=5e-4)
    seen_after_s = 0.05 * (flagged.index(True) + 1)
    assert seen_after_s <= 0.5 * SETTINGS.check_s and not flagged[-1]


def test_noise_alone_never_says_the_radius_changed() -> None:
    """Over 120 s of samples around one radius the long sum is never restarted: its
    information only grows to what ``memory_s`` holds, and the correction stays put."""
    calibration = RadiusCalibration(1, SETTINGS, PRIOR)
    rng = np.random.default_rng(4)
    information = []
    for _ in range(12):
        _fed(calibration, [0.003], 10.0, rng)
        information.append(float(calibration.state[0][0]))
    assert all(b >= 0.99 * a for a, b in itertools.pairwise(information))
    assert calibration.correction[0] == pytest.approx(0.003, abs=2e-4)


def test_a_kept_calibration_is_taken_back_as_it_was() -> None:
    learnt = RadiusCalibration(3, SETTINGS, PRIOR)
    _fed(learnt, [-0.004, 0.0, 0.006], 5.0, np.random.default_rng(5))
    correction, std = learnt.kept()
    restored = RadiusCalibration(3, SETTINGS, PRIOR)
    restored.load(correction, std)
    np.testing.assert_allclose(restored.correction, correction, rtol=1e-9)
    np.testing.assert_allclose(restored.std, std, rtol=1e-9)
    partial = RadiusCalibration(2, SETTINGS, PRIOR)
    partial.load(np.array([0.002, np.nan]), np.array([2e-4, np.nan]))
    assert partial.correction[0] == pytest.approx(0.002) and partial.correction[1] == 0.0
    assert partial.std[1] == pytest.approx(np.hypot(PRIOR, SETTINGS.floor_std))


def test_only_free_rolling_new_samples_above_the_least_speed_are_taken() -> None:
    """Wheel 0 rolls freely; 1 carries a force whose slip is 0.1 % of the speed, over
    ``s_free``; 2's sample is old; 3 is below the least speed; 4's force is small in slip
    (a stiff creep) but half the least friction's, a contact that may be saturated; 5
    slips 5 % (its measured speed), though its torque leaves its contact nothing (a slipping
    wheel coasting back). Only 0 learns, and its sample is the reference's speed plus its
    slip over the wheel's surface speed."""
    radii = WheelRadii(tuple(range(6)), 0.1, SETTINGS, PRIOR)
    reference_mps = 5.0
    wheels_radps = np.array([50.4, 50.0, 50.0, 3.0, 50.0, 52.5])
    slope = 1000.0  # N per m/s
    force_n = np.array([0.2, 5.0, 0.0, 0.0, 0.85, 0.0])
    saturated_n = np.array([1.7, 100.0, 1.7, 1.7, 1.7, 1.7])
    new = np.array([True, True, False, True, True, True, True])
    measured = np.append(wheels_radps, 27.8)
    for _ in range(1000):
        radii.take(
            reference_mps,
            measured,
            np.ones(7, dtype=bool),
            (new, np.full(7, 0.002)),
            force_n,
            (slope, saturated_n),
            lambda: np.full(6, 1e-5),
        )
    correction = radii.calibration.correction
    assert correction[0] == pytest.approx((5.0 + 0.2 / slope) / 5.04 - 1.0, rel=1e-3)
    assert not correction[1:].any()
    scaled = radii.at_model_radius(measured)
    assert scaled[0] == pytest.approx(50.4 * (1.0 + correction[0])) and scaled[6] == 27.8
