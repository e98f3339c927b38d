"""The pieces every published standard deviation is built from, on signals whose answer is known."""

import numpy as np
import pytest

from railobs.integrate import ros2_controlled_step, ros2_step
from railobs.observers.uncertainty import (
    Consistency,
    DriftBound,
    FrictionConfidence,
    SensorNoise,
    UncertaintySettings,
    passed_noise,
    std_limits,
)

SETTINGS = UncertaintySettings()
DT_S = 0.002


def test_a_consistent_filter_keeps_its_covariance_and_shows_no_excess() -> None:
    rng = np.random.default_rng(1)
    consistency = Consistency(2, SETTINGS)
    variance = np.array([0.04, 1e-4])
    for _ in range(5000):  # 10 s of innovations exactly as the filter predicts them
        consistency.update(rng.normal(0.0, np.sqrt(variance)), variance, np.ones(2, bool), DT_S)
    assert 1.0 <= consistency.factor < 1.3
    assert (consistency.excess < 0.5 * np.sqrt(variance)).all()


def test_a_bias_appearing_in_one_channel_shows_as_excess_within_50_ms() -> None:
    rng = np.random.default_rng(2)
    consistency = Consistency(1, SETTINGS)
    used = np.ones(1, bool)
    for _ in range(5000):
        consistency.update(rng.normal(0.0, 0.2, 1), np.array([0.9]), used, DT_S)
    for _ in range(25):  # a wheel slipping away: its innovation jumps to 1.5 rad/s
        consistency.update(1.5 + rng.normal(0.0, 0.2, 1), np.array([0.9]), used, DT_S)
    assert consistency.excess[0] > 0.5 * 1.5


def test_an_offset_hidden_in_larger_noise_shows_as_excess_once_its_mean_stands_out() -> None:
    """A braked wheel the filter thinks grips better than it does: its innovations are off by
    0.35 rad/s in encoder noise of 0.55 rad/s, so their mean squares hardly move (0.42
    against 0.30), but their mean over ``T_c`` does."""
    rng = np.random.default_rng(4)
    consistency = Consistency(1, SETTINGS)
    used = np.ones(1, bool)
    quiet = []
    for _ in range(10000):
        consistency.update(rng.normal(0.0, 0.55, 1), np.array([0.9]), used, DT_S)
        quiet.append(consistency.excess[0])
    assert np.mean(np.array(quiet[5000:]) > 0) < 0.02  # noise alone, once usual: hardly ever
    for _ in range(1000):  # 2 s, four times T_c
        consistency.update(-0.35 + rng.normal(0.0, 0.55, 1), np.array([0.9]), used, DT_S)
    assert 0.25 < consistency.excess[0] < 0.45


def test_a_sensor_noisier_than_its_z_passes_its_noise_on_as_far_as_the_filter_follows_it() -> None:
    """A roller encoder with 0.03 rad/s of noise against a ``Z`` of 0.003: a filter following
    it (``K`` ~0.9) passes most of it on; one that hardly follows it (``K`` ~0.01) hardly any;
    a sensor as noisy as its ``Z`` says, none."""
    rng = np.random.default_rng(5)
    consistency = Consistency(2, SETTINGS)
    z = np.array([1e-5, 1e-5])
    prior = np.array([9e-5, 1e-7])
    for _ in range(10_000):
        consistency.update(rng.normal(0.0, 0.03, 2), prior + z, np.ones(2, bool), DT_S)
    following, ignoring = np.sqrt(
        passed_noise(prior, z, np.zeros(2), consistency.usual_mean_square)
    )
    assert 0.8 * 0.9 * 0.03 < following < 1.1 * 0.9 * 0.03
    assert ignoring < 0.001
    honest = passed_noise(prior, np.full(2, 0.03**2), np.zeros(2), np.full(2, 0.03**2) + prior)
    assert np.all(honest == 0.0)


def _encoder(rng: np.random.Generator, noise_radps: float, seconds: float) -> np.ndarray:
    """500 Hz samples of a wheel spinning up and slowing in a slip control's cycles (no model
    knows this truth): its acceleration jumps by 100 rad/s^2 eight times a second, on top of
    a slower swing; with white noise."""
    t = np.arange(0.0, seconds, DT_S)
    cycles = 3.0 * (2.0 * np.abs(2.0 * ((4.0 * t) % 1.0) - 1.0) - 1.0)  # a triangle, +-48 rad/s^2
    truth = 5.0 * t + 1.5 * np.sin(2 * np.pi * 1.5 * t) + cycles
    return truth + rng.normal(0.0, noise_radps, t.size)


@pytest.mark.parametrize("noise_radps", [0.1, 0.2, 0.6])
def test_a_sensors_noise_is_learnt_from_its_samples_whatever_its_truth(noise_radps: float) -> None:
    """Within 15 % of the variance after 5 s, at half, once and three times the encoders'
    usual noise, on a truth that steps (a slip cut and restored) as well as curves."""
    samples = _encoder(np.random.default_rng(7), noise_radps, 5.0)
    noise = SensorNoise(np.array([1e-4]), SETTINGS.usual_innovation_time_s)
    used = np.ones(1, bool)
    for sample in samples:
        noise.update(np.array([sample]), np.zeros(1), used, DT_S)
    assert noise.variance[0] == pytest.approx(noise_radps**2, rel=0.15)


def test_a_held_sample_is_not_counted_again_and_the_floor_holds() -> None:
    """At twice the sensor's rate each sample is seen twice, the second time older by a step:
    the variance learnt is the one learnt at the sensor's rate. A sensor quieter than the
    floor gives the floor."""
    samples = _encoder(np.random.default_rng(8), 0.3, 3.0)
    at_rate = SensorNoise(np.array([1e-4]), SETTINGS.usual_innovation_time_s)
    twice = SensorNoise(np.array([1e-4]), SETTINGS.usual_innovation_time_s)
    used = np.ones(1, bool)
    for sample in samples:
        at_rate.update(np.array([sample]), np.zeros(1), used, DT_S)
        twice.update(np.array([sample]), np.zeros(1), used, DT_S / 2)
        twice.update(np.array([sample]), np.array([DT_S / 2]), used, DT_S / 2)
    assert twice.variance[0] == pytest.approx(at_rate.variance[0], rel=1e-9)
    floored = SensorNoise(np.array([0.04]), SETTINGS.usual_innovation_time_s)
    for sample in _encoder(np.random.default_rng(9), 0.05, 2.0):
        floored.update(np.array([sample]), np.zeros(1), used, DT_S)
    assert floored.variance[0] == 0.04


def test_too_small_a_covariance_is_scaled_up() -> None:
    rng = np.random.default_rng(3)
    consistency = Consistency(1, SETTINGS)
    for _ in range(2000):  # the real noise is three times what S says
        consistency.update(rng.normal(0.0, 0.03, 1), np.array([1e-4]), np.ones(1, bool), DT_S)
    assert 2.5 < consistency.factor < 3.5


@pytest.mark.parametrize("returns_to_belief", [False, True])
def test_friction_is_observed_only_while_the_contact_uses_it(returns_to_belief: bool) -> None:
    confidence = FrictionConfidence(np.array([0.3]), SETTINGS, returns_to_belief=returns_to_belief)
    mu, none, partial = np.array([0.3]), np.zeros(1), np.array([85.0])
    at_start = confidence.std(mu, none, partial)[0]
    for _ in range(2500):  # 5 s in full slide: the force is the friction's
        confidence.update(np.ones(1), mu, DT_S)
    sliding = confidence.std(mu, none, partial)[0]
    for _ in range(2500):  # 5 s coasting: the force says nothing of it
        confidence.update(np.zeros(1), mu, DT_S)
    coasting = confidence.std(mu, none, partial)[0]
    load_share = 0.3 * SETTINGS.wheel_load_std_rel
    assert at_start > SETTINGS.mu_prior_std
    assert sliding < np.hypot(SETTINGS.mu_seen_std, load_share) * 1.05
    assert coasting > 2 * SETTINGS.max_mu_std  # not observable now


def test_an_estimate_returning_to_its_belief_is_known_only_in_the_share_it_is_held_off() -> None:
    """A contact used half the time over ``T_mu``: an integral that holds what it saw knows
    the friction to within the observed limit, an estimate halfway back to its belief only
    to half the belief's uncertainty (on a friction of 0.05, low enough for a load it is not
    told to leave it observable)."""
    holding, returning = (
        FrictionConfidence(np.array([0.05]), SETTINGS, returns_to_belief=r) for r in (False, True)
    )
    mu, none, partial = np.array([0.05]), np.zeros(1), np.array([85.0])
    for k in range(5000):  # 10 s, in full slide every other 10 ms
        used = np.ones(1) * ((k // 5) % 2)
        holding.update(used, mu, DT_S)
        returning.update(used, mu, DT_S)
    assert holding.std(mu, none, partial)[0] < SETTINGS.max_mu_std
    assert returning.std(mu, none, partial)[0] > 0.5 * SETTINGS.mu_prior_std


def test_a_friction_estimate_on_its_way_is_uncertain_by_how_far_it_moves() -> None:
    confidence = FrictionConfidence(np.array([0.3]), SETTINGS, returns_to_belief=False)
    for k in range(500):  # falling from 0.3 to 0.2 over one second, fully used
        confidence.update(np.ones(1), np.array([0.3 - 0.1 * k / 500]), DT_S)
    moving = confidence.std(np.array([0.2]), np.zeros(1), np.array([85.0]))[0]
    assert moving > SETTINGS.max_mu_std  # not valid while it is still moving


def test_a_model_following_speed_drifts_as_far_as_its_mass_may_be_off() -> None:
    bound = DriftBound(0.02, SETTINGS)
    for _ in range(10_000):  # 20 s braking at 1 m/s^2
        bound.update(-1.0, DT_S)
    lightest = 1.0 - 2 * SETTINGS.mass_std_rel  # 2 sigma light: it brakes 1 / 0.8 times harder
    drift_2sigma = (1.0 / lightest - 1.0) * 1.0 + SETTINGS.resistance_std_mps2
    expected = drift_2sigma * (1 - np.exp(-0.02 * 20.0)) / 0.02
    assert abs(bound.bound - expected) < 0.01 * expected
    assert bound.std == bound.bound / 2


def test_the_limit_of_each_kind() -> None:
    names = ("omega_lr_radps", "reference_speed_mps", "mu_lr", "creep_force_lr_n", "pad_x")
    floor, share = std_limits(names, SETTINGS, wheel_load_n=85.0)
    assert floor.tolist() == [0.04, 0.04, 0.02, 0.02 * 85.0, 0.05]
    assert share.tolist() == [0.015, 0.015, 0.0, 0.25, 0.0]


def test_a_controlled_step_halves_only_where_the_error_estimate_asks() -> None:
    rate = -2000.0  # a stiff decay, like a wheel's slip mode

    def derivative(x: np.ndarray) -> np.ndarray:
        return rate * x

    def linearise(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return rate * x, np.array([[rate]])

    x0 = np.array([1.0])
    loose, parts = ros2_controlled_step(
        derivative, linearise, x0, 0.005, lambda x: np.array([np.inf])
    )
    assert parts == 1 and loose == ros2_step(derivative, linearise, x0, 0.005)
    tight, parts = ros2_controlled_step(
        derivative, linearise, x0, 0.005, lambda x: np.array([1e-4])
    )
    exact = np.exp(rate * 0.005)
    assert parts > 1
    assert abs(tight[0] - exact) < abs(loose[0] - exact)
