"""Every observer: the shared step contract, and the Kalman filters against filterpy."""

import copy
import functools

import numpy as np
import pytest
from filterpy.kalman import ExtendedKalmanFilter, KalmanFilter

from railobs.evaluation import latest_values
from railobs.observers import (
    OBSERVERS,
    Health,
    ObserverSettings,
    build_observer,
    load_tuned_file,
    load_tuning_for,
)
from railobs.observers.base import Observer, measured_estimates
from railobs.observers.ekf_pe import EkfPe, EkfPeTuning
from railobs.observers.uncertainty import std_limits
from railobs.plants import load_plant
from railobs.plants.running_gear import linearise
from railobs.runfile import Run
from railobs_sim.runner import simulate
from railobs_sim.scenario import load_scenario

SCENARIO_OF_PLANT = {
    "running-gear": "paper1-case1",
    "braked-wheelset": "paper2-wet-80",
    "locomotive": "paper3-case2",
    "four-axle": "four-axle-case2",
}
COMBINATIONS = [(name, plant) for name, kind in OBSERVERS.items() for plant in kind.plants]


@functools.cache
def _run(scenario: str) -> Run:
    return simulate(load_scenario(scenario))


SETTLED_BY_S = 1.5
"""After ``settle_s`` (0.25 s) a filter waits until its innovations are what its covariance
predicts: here by 0.93 s (ekf-pe, with no lag compensation), 0.85 s (ekf-mu)."""


def _observer(name: str, plant_name: str, *, speed_factor: float = 1.0):  # type: ignore[no-untyped-def]
    run = _run(SCENARIO_OF_PLANT[plant_name])
    return build_observer(
        name,
        load_plant(plant_name),
        settings=ObserverSettings(),
        tuning=None,
        initial_speed_mps=float(run.meta["observer_initial_speed_mps"]) * speed_factor,
        initial_mu0=float(run.meta["observer_initial_mu0"]),
    ), run


def _drive(observer, run: Run, end_s: float, gap: tuple[float, float] | None = None):  # type: ignore[no-untyped-def]
    ticks = 0.002 * np.arange(1, round(end_s / 0.002) + 1)
    u, u_age = latest_values(run.measurements, observer.input_names, ticks)
    y, y_age = latest_values(run.measurements, observer.measurement_names, ticks)
    if gap is not None:
        inside = (ticks > gap[0]) & (ticks <= gap[1])
        y[inside] = np.nan
        u_age[inside] += 1.0  # the inputs go stale too
    return ticks, [
        observer.step(float(t), u[k], u_age[k], y[k], y_age[k]) for k, t in enumerate(ticks)
    ]


def _speed_error(run: Run, observer, ticks: np.ndarray, estimates) -> np.ndarray:  # type: ignore[no-untyped-def]
    names = [n for n in run.state_names if n in observer.estimate_names and n.endswith("_radps")]
    columns = [observer.estimate_names.index(n) for n in names]
    truth = np.column_stack([np.interp(ticks, run.time_s, run.state_of(n)) for n in names])
    values = np.array([e.values[columns] for e in estimates])
    return np.max(np.abs(values - truth) / (np.abs(truth) + 1.0), axis=1)


def _within_limits(observer: Observer, estimate) -> np.ndarray:  # type: ignore[no-untyped-def]
    """Which of the estimate's values have a standard deviation within their kind's limit."""
    floor, share = std_limits(
        observer.estimate_names, observer.settings.uncertainty, observer.wheel_load_n
    )
    return estimate.std <= np.maximum(floor, share * np.abs(estimate.values))


@pytest.mark.parametrize(("name", "plant"), COMBINATIONS)
def test_a_50_ms_gap_is_flagged_and_recovered(name: str, plant: str) -> None:
    observer, run = _observer(name, plant)
    ticks, estimates = _drive(observer, run, 4.0, gap=(2.0, 2.05))
    assert all(np.isfinite(e.values).all() for e in estimates)
    in_gap = [e for t, e in zip(ticks, estimates, strict=True) if 2.0 < t <= 2.05]
    if observer.input_names:
        assert all(e.health & Health.INPUT_STALE for e in in_gap)
    if observer.measurement_names:
        assert all(e.health & Health.NO_MEASUREMENT for e in in_gap)
    if observer.measurement_names:  # what a silent measurement rests on is a guess ...
        resting = np.zeros(len(observer.estimate_names), dtype=bool)
        for dependents in measured_estimates(observer.measurement_names, observer.estimate_names):
            resting[dependents] = True
        late = [
            e
            for t, e in zip(ticks, estimates, strict=True)
            if 2.0 + observer.settings.max_unmeasured_s + 0.004 < t <= 2.05
        ]
        assert late and not any(e.valid[resting].any() for e in late)
    for e in in_gap:  # ... the rest is valid where it can say it is close enough
        assert not (e.valid & ~_within_limits(observer, e)).any()
    with_gap = _speed_error(run, observer, ticks, estimates)
    undisturbed, _ = _observer(name, plant)
    without_gap = _speed_error(run, undisturbed, ticks, _drive(undisturbed, run, 4.0)[1])
    assert with_gap[(ticks > 2.0) & (ticks < 2.3)].max() < 0.05  # no run-away while blind
    assert np.abs(with_gap - without_gap)[ticks > 2.5].max() < 2e-3  # and the gap is forgotten


@pytest.mark.parametrize(("name", "plant"), COMBINATIONS)
def test_ten_percent_initial_error_is_survived(name: str, plant: str) -> None:
    observer, run = _observer(name, plant, speed_factor=1.1)
    ticks, estimates = _drive(observer, run, 3.0)
    assert all(np.isfinite(e.values).all() for e in estimates)
    error = _speed_error(run, observer, ticks, estimates)
    if observer.measurement_names:  # a closed loop converges; the open loop only stays bounded
        assert error[ticks > 2.0].max() < 0.2 * error[0] + 0.01


@pytest.mark.parametrize(("name", "plant"), COMBINATIONS)
def test_nothing_is_valid_until_settled_after_a_start_and_after_a_restart(
    name: str, plant: str
) -> None:
    observer, run = _observer(name, plant)
    settle_s = observer.settings.settle_s
    ticks, estimates = _drive(observer, run, 2.0)
    converging = np.array([bool(e.health & Health.CONVERGING) for e in estimates])
    valid = np.array([e.valid.any() for e in estimates])
    assert converging[ticks < settle_s - 1e-6].all() and not (valid & converging).any()
    assert not converging[ticks >= SETTLED_BY_S].any()  # settle_s, and what the NIS asks
    if observer.measurement_names:
        assert valid[ticks > 1.0].all()
    else:  # a model without feedback cannot say how far it has drifted: never valid
        assert not valid.any()

    observer.restart()  # at 2 s, mid-run: the beliefs it was built with are long out of date
    later = 2.0 + ticks
    u, u_age = latest_values(run.measurements, observer.input_names, later)
    y, y_age = latest_values(run.measurements, observer.measurement_names, later)
    again = [observer.step(float(t), u[k], u_age[k], y[k], y_age[k]) for k, t in enumerate(later)]
    converging = np.array([bool(e.health & Health.CONVERGING) for e in again])
    assert converging[ticks < settle_s - 1e-6].all()
    assert not any(e.valid.any() for e in again[: int(settle_s / 0.002) - 1])
    assert not any(e.valid.any() for e, c in zip(again, converging, strict=True) if c)
    assert not converging[ticks >= SETTLED_BY_S].any()
    error = _speed_error(run, observer, later, again)
    if observer.measurement_names:
        settled = ~converging
        assert error[settled].max() < 0.05, error[settled].max()
    if type(observer)._start_from is not Observer._start_from:  # took over from the measurements
        assert error[0] < 0.05, error[0]
        for c, contact in enumerate(run.contact_names):  # so the first creep forces are sane
            name = f"creep_force_{contact}_n"  # (from its belief, ekf-pe's first was -2570 N)
            if name in observer.estimate_names:
                truth = np.interp(later[0], run.time_s, run.creep_force_n[:, c])
                first = again[0].values[observer.estimate_names.index(name)]
                assert abs(first - truth) < run.normal_force_n[0, c], (name, first, truth)


def test_a_restart_keeps_the_inputs_it_held_and_predicts_with_them_while_they_are_stale() -> None:
    """After a Reset with the torques stale (a loop overrun under load), the model is driven
    by the last good torques, not by none: zeroed, the wheels' model coasted while the rig
    drove them, and the first valid wheel speed was 1-5 rad/s low."""
    observer, run = _observer("ekf-mu", "running-gear")
    ticks, _ = _drive(observer, run, 1.0)
    held = latest_values(run.measurements, observer.input_names, ticks[-1:])[0][0, :4]
    observer.restart()
    later = ticks[-1] + 0.002 * np.arange(1, 101)
    u, u_age = latest_values(run.measurements, observer.input_names, later)
    y, y_age = latest_values(run.measurements, observer.measurement_names, later)
    u_age[:, :4] = 1.0  # the torques stale from the Reset on
    steps = [observer.step(float(t), u[k], u_age[k], y[k], y_age[k]) for k, t in enumerate(later)]
    assert all(e.health & Health.INPUT_STALE for e in steps)
    np.testing.assert_array_equal(observer._held_inputs[:4], held)
    wheels = observer.estimate_names.index("omega_lr_radps")
    truth = np.interp(later[-1], run.time_s, run.state_of("omega_lr_radps"))
    assert abs(steps[-1].values[wheels] - truth) < 0.2


def test_missing_and_stale_measurements_are_masked() -> None:
    observer, _ = _observer("ekf-pe", "running-gear")
    u, y = np.full(4, 1.0), observer.x.copy()
    fresh = np.zeros(5)
    estimate = observer.step(0.002, u, np.zeros(4), np.where(np.arange(5) == 1, np.nan, y), fresh)
    assert estimate.health & Health.MEASUREMENT_STALE
    assert np.isnan(estimate.innovation[1]) and np.isfinite(estimate.innovation[[0, 2, 3, 4]]).all()
    stale = fresh.copy()
    stale[4] = 1.0
    estimate = observer.step(0.004, u, np.zeros(4), y, stale)
    assert not estimate.used_measurements[4] and estimate.used_measurements[:4].all()


def test_a_held_sample_is_not_new_and_a_sample_after_a_gap_is() -> None:
    observer, _ = _observer("wheel-speed", "locomotive")
    speed = np.array([10.0])
    ages_and_new = [(0.001, True), (0.003, False), (0.005, False), (0.001, True), (np.inf, False)]
    ages_and_new += [(np.nan, False), (0.001, True)]  # missing, then a sample again
    for k, (age, new) in enumerate(ages_and_new):
        observer.step(0.002 * (k + 1), np.empty(0), np.empty(0), speed, np.array([age]))
        is_new, gaps_s = observer.new_samples()
        assert bool(is_new[0]) is new, (k, age)
        assert np.isnan(gaps_s[0]) is not new
        if k == 0:
            assert gaps_s[0] == observer.settings.period_s  # the first: no sample before
    observer.step(0.016, np.empty(0), np.empty(0), speed, np.array([0.0005]))
    assert observer.new_samples()[1][0] == pytest.approx(0.001 + 0.002 - 0.0005)


@pytest.mark.parametrize("name", ["wheel-speed", "robust-lmi"])
def test_a_wheel_speed_followed_sample_by_sample_is_covered_on_a_slower_encoder(name: str) -> None:
    """500 Hz ticks on a 100 Hz encoder whose error is white, 0.05 rad/s: the published sigma
    comes from new samples only, each held one no look at the error (counted, they made it
    sqrt(5) too small, and the truth was outside +-2 sigma 19 % of the time on the sweep)."""
    observer, _ = _observer(name, "locomotive")
    rng = np.random.default_rng(3)
    omega, noise = observer.estimate_names.index("omega_wheel_radps"), 0.05
    truth = observer._estimates()[omega]
    no_torque = np.zeros(len(observer.input_names))
    errors, sigmas = [], []
    sample = truth
    for k in range(2500):  # 5 s, at a steady speed with no torque
        if k % 5 == 0:
            sample = truth + rng.normal(0.0, noise)
        age = np.array([0.002 * (k % 5)])
        estimate = observer.step(0.002 * (k + 1), no_torque, no_torque, np.array([sample]), age)
        if k >= 500:
            errors.append(estimate.values[omega] - truth)
            sigmas.append(estimate.std[omega])
    assert np.mean(np.abs(errors) <= 2.0 * np.array(sigmas)) >= 0.9
    assert np.median(sigmas) >= noise


def _filter_state(observer) -> tuple[np.ndarray, np.ndarray]:  # type: ignore[no-untyped-def]
    """``(x, P)``: disturbance-kf's filterpy EKF's, or ekf-mu's own."""
    if hasattr(observer, "ekf"):
        return observer.ekf.x, observer.ekf.P
    return observer.x, observer.p


@pytest.mark.parametrize(
    ("name", "plant"), [("disturbance-kf", "braked-wheelset"), ("ekf-mu", "running-gear")]
)
def test_a_sample_is_taken_once_however_long_it_is_held(name: str, plant: str) -> None:
    """Steps faster than the encoders (500 Hz on the wheelset's 100 Hz, 1 kHz on the rig's
    500 Hz): a held sample is no new look at the speeds, so over the steps it is held the
    filter moves as with no sample at all (taken at every step, one sample's noise counted
    as several, and the covariance shrank to match)."""
    observer, run = _observer(name, plant)
    ticks, _ = _drive(observer, run, 1.0)
    t = float(ticks[-1])
    u, u_age = latest_values(run.measurements, observer.input_names, np.array([t]))
    y, _ = latest_values(run.measurements, observer.measurement_names, np.array([t]))
    count = len(observer.measurement_names)
    observer.step(t + 0.002, u[0], u_age[0], y[0], np.zeros(count))  # a new sample now
    held, missing = observer, copy.deepcopy(observer)
    for k in range(1, 5):
        age = np.full(count, 0.002 * k)
        held.step(t + 0.002 * (k + 1), u[0], u_age[0], y[0], age)
        assert not held.new_samples()[0].any()
        missing.step(t + 0.002 * (k + 1), u[0], u_age[0], np.full(count, np.nan), age)
    for kept, predicted in zip(_filter_state(held), _filter_state(missing), strict=True):
        np.testing.assert_array_equal(kept, predicted)


def test_absurd_measurements_never_give_a_non_finite_estimate() -> None:
    observer, _ = _observer("ekf-pe", "running-gear")
    for k, value in enumerate([1e300, -1e300, 1e308]):
        with np.errstate(over="ignore", invalid="ignore"):  # the overflow is the point
            estimate = observer.step(
                0.002 * (k + 1), np.ones(4), np.zeros(4), np.full(5, value), np.zeros(5)
            )
        assert np.isfinite(estimate.values).all()


@pytest.mark.parametrize("name", ["ekf-pe", "ekf-mu"])
def test_a_covariance_gone_non_finite_is_a_rejected_step_not_a_crash(name: str) -> None:
    observer, _ = _observer(name, "running-gear")
    speeds = observer.x[:5].copy()
    inputs = np.ones(len(observer.input_names))
    good = observer.step(0.002, inputs, 0.0 * inputs, speeds, np.zeros(5))
    observer.p = np.full(observer.p.shape, np.nan)  # S = P + Z is then not positive definite
    estimate = observer.step(0.004, inputs, 0.0 * inputs, speeds, np.zeros(5))
    assert estimate.health & Health.REJECTED
    np.testing.assert_array_equal(estimate.values, good.values)  # the last good step, held


def test_the_wheelsets_friction_is_known_in_full_slide_and_not_at_a_slip_that_may_be_0() -> None:
    """disturbance-kf's friction at the edge of adhesion: what friction the force would need
    at a slip 2 sigma nearer 0. Braking at the least friction that carries the force, it was
    said within 0.03 while the track's was 0.13 higher (coverage 0.895 over the sweep)."""
    observer, _ = _observer("disturbance-kf", "braked-wheelset")
    model, prior = observer.model, observer.settings.uncertainty.mu_prior_std
    p = model.params
    roller_radps = 20.0 / p.roller_radius_m

    def at_slip(slip_mps: float) -> np.ndarray:
        return np.array([(20.0 + slip_mps) / p.wheel_radius_m, roller_radps])

    sliding = model.edge_std(at_slip(-2.0), 0.0, 0.02, prior)  # far past adhesion's peak
    creeping = model.edge_std(at_slip(-0.002), 0.0, 0.02, prior)  # within 2 sigma of rolling
    assert sliding == 0.0
    assert creeping == prior


def test_vectors_of_the_wrong_length_are_a_clear_error() -> None:
    observer, _ = _observer("ekf-mu", "running-gear")  # 8 inputs: 4 torques, 4 wheel loads
    speeds = observer.x[:5].copy()
    with pytest.raises(ValueError, match=r"ekf-mu: 4 inputs, expected motor_torque_lr_nm, "):
        observer.step(0.002, np.ones(4), np.zeros(4), speeds, np.zeros(5))
    with pytest.raises(ValueError, match="ekf-mu: 4 measurement ages, expected omega_lr_radps"):
        observer.step(0.002, np.ones(8), np.zeros(8), speeds, np.zeros(4))


def test_time_must_advance() -> None:
    observer, _ = _observer("ekf-pe", "running-gear")
    observer.step(0.002, np.ones(4), np.zeros(4), observer.x.copy(), np.zeros(5))
    with pytest.raises(ValueError, match="time must advance"):
        observer.step(0.002, np.ones(4), np.zeros(4), observer.x.copy(), np.zeros(5))


def test_registry_refuses_what_does_not_fit(tmp_path) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ValueError, match="unknown observer"):
        build_observer(
            "ekf-xyz",
            load_plant("running-gear"),
            settings=ObserverSettings(),
            tuning=None,
            initial_speed_mps=1.0,
            initial_mu0=0.3,
        )
    with pytest.raises(ValueError, match=r"observes running-gear, not 'locomotive'"):
        build_observer(
            "ekf-pe",
            load_plant("locomotive"),
            settings=ObserverSettings(),
            tuning=None,
            initial_speed_mps=1.0,
            initial_mu0=0.3,
        )
    tuned = tmp_path / "tuned.toml"
    tuned.write_text('observer = "ekf-pe"\n[tuning]\ngain_leading_whel = 1.0\n', encoding="utf-8")
    from railobs.config import ConfigError

    with pytest.raises(ConfigError, match=r"tuning\.gain_leading_whel: unknown key; did you mean"):
        load_tuned_file(tuned)
    tuned.write_text('observer = "ekf-pe"\n', encoding="utf-8")
    assert load_tuning_for("ekf-pe", tuned) is not None
    with pytest.raises(ConfigError, match=r"observer: tuned for 'ekf-pe', not 'ekf-mu'"):
        load_tuning_for("ekf-mu", tuned)


class _PlantEkf(ExtendedKalmanFilter):  # type: ignore[misc]
    """filterpy's EKF with ekf-pe's prediction: implicit Euler on plant A."""

    def __init__(self, params, mu0: np.ndarray, dt_s: float, q_rate: np.ndarray) -> None:  # type: ignore[no-untyped-def]
        super().__init__(dim_x=5, dim_z=5)
        self.params, self.mu0, self.dt_s, self.q_rate = params, mu0, dt_s, q_rate

    def predict_x(self, u: np.ndarray) -> None:
        rate, jac = linearise(self.x, u, self.mu0, self.params)
        self.F = np.linalg.inv(np.eye(5) - self.dt_s * jac)
        self.x = self.x + self.dt_s * (self.F @ rate)
        self.Q = self.F @ (self.q_rate * self.dt_s) @ self.F.T  # ekf-pe adds Q before propagating


def test_ekf_pe_is_filterpys_ekf_when_the_estimator_is_off() -> None:
    run = _run("paper1-case1")
    plant = load_plant("running-gear")
    tuning = EkfPeTuning(
        gain_leading_wheel=1e-300,
        gain_leading_roller=1e-300,
        gain_trailing_wheel=1e-300,
        gain_trailing_roller=1e-300,
    )
    ours = EkfPe(ObserverSettings(), plant.params, tuning, 0.1, 0.3)  # type: ignore[attr-defined]
    theirs = _PlantEkf(plant.params, np.full(4, 0.3), 0.002, np.diag(tuning.process_noise))  # type: ignore[attr-defined]
    theirs.x, theirs.P, theirs.R = ours.x.copy(), ours.p.copy(), np.diag(tuning.measurement_noise)
    ticks = 0.002 * np.arange(1, 1501)
    u, u_age = latest_values(run.measurements, ours.input_names, ticks)
    y, y_age = latest_values(run.measurements, ours.measurement_names, ticks)
    for k, t in enumerate(ticks):
        ours.step(float(t), u[k], u_age[k], y[k], y_age[k])
        theirs.predict(u=u[k])
        theirs.update(y[k], HJacobian=lambda x: np.eye(5), Hx=lambda x: x)
        np.testing.assert_allclose(ours.x, theirs.x, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(ours.p, theirs.P, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("used", [(0, 1, 2, 3), (4,), (1, 3, 4)])
def test_ekf_pe_update_with_a_subset_is_filterpys(used: tuple[int, ...]) -> None:
    """The compiled update with measurements missing: filterpy's with ``H`` selecting rows."""
    observer, run = _observer("ekf-pe", "running-gear")
    _drive(observer, run, 0.4)  # a covariance with correlations
    y = latest_values(run.measurements, observer.measurement_names, np.array([0.402]))[0]
    theirs = KalmanFilter(dim_x=5, dim_z=len(used))
    theirs.x, theirs.P = observer.x.copy(), observer.p.copy()
    theirs.H = np.eye(5)[list(used)]
    theirs.R = np.diag(np.array(observer.tuning.measurement_noise)[list(used)])
    measurements = y[0] + 0.05
    usable = np.isin(np.arange(5), used)
    innovation, nis = observer._correct(np.where(usable, measurements, 0.0), usable)
    theirs.update(measurements[list(used)])
    np.testing.assert_allclose(observer.x, theirs.x, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(observer.p, theirs.P, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(innovation, theirs.y, rtol=1e-12)
    assert nis == pytest.approx(float(theirs.y @ theirs.SI @ theirs.y), rel=1e-9)


def test_ekf_mu_takes_again_a_wheel_it_has_lost_and_never_one_it_has_not() -> None:
    """The lost wheels' rule on innovations whose answer is known: 10 s of innovations as the
    filter predicts them take no wheel; a wheel whose innovations stand 1.5 sqrt(S) off 0 (a
    start at a friction the track does not have: the wheel spins up unseen) is taken again
    from its encoder within 30 ms, uncorrelated, its friction as uncertain as the belief."""
    from railobs.observers import ekf_mu_kernel as kernel
    from railobs.observers.ekf_mu import EkfMuTuning
    from railobs.observers.uncertainty import running_mean_weight

    tuning = EkfMuTuning()
    weight = running_mean_weight(0.002, tuning.lost_wheel_time_s)
    rng = np.random.default_rng(3)
    x = np.array([10.0, 10.0, 10.0, 10.0, 5.5, 0.3, 0.3, 0.3, 0.3])
    p = np.full((9, 9), 1e-4) + np.eye(9) * 1e-3
    variance, usable = np.full(5, 0.05), np.ones(5, bool)
    lost = (np.zeros(4), np.zeros(4))
    args = (variance, usable, x + 2.0, np.full(5, 0.04), weight, tuning.lost_wheel_sigmas, 0.01)
    for _ in range(5000):
        innovation = rng.normal(0.0, np.sqrt(variance))
        x_new, p_new, lost, taken = kernel.reacquire(x, p, lost, innovation, *args)
        assert taken == 0
    steps = 0
    while True:
        steps += 1
        innovation = rng.normal(0.0, np.sqrt(variance))
        innovation[1] += 1.5 * np.sqrt(variance[1])
        x_new, p_new, lost, taken = kernel.reacquire(x, p, lost, innovation, *args)
        if taken:
            break
    assert steps * 0.002 <= 0.03
    assert x_new[1] == x[1] + 2.0 and p_new[1, 1] == 0.04
    assert np.count_nonzero(p_new[1]) == 1 and np.count_nonzero(p_new[:, 6]) == 1
    assert p_new[6, 6] == 0.01
    assert np.array_equal(np.delete(x_new, 1), np.delete(x, 1))


def test_ekf_mu_change_test_alarms_at_its_false_alarm_rate_and_on_a_lasting_shift() -> None:
    """The change test over ``T_change`` on innovations whose answer is known: on 100 s of the
    filter's own (white) innovations of the four wheels it alarms 0.07 times a wheel-second
    (measured; 10^-3 of the windows, one every ``T_change / 7``); a wheel whose innovations
    stand 0.6 sqrt(S) off 0 (a friction 0.04 below the filter's, braked at its limit) alarms
    within 0.1 s, its friction's variance raised to the belief's and nothing else moved; the
    roller's, every wheel's. Between the hold's bound and the raise's, the change is held and
    ``P`` left alone."""
    from scipy.stats import chi2

    from railobs.observers import ekf_mu_kernel as kernel
    from railobs.observers.ekf_mu import EkfMuTuning
    from railobs.observers.uncertainty import running_mean_weight

    tuning = EkfMuTuning()
    weight = running_mean_weight(0.002, tuning.change_time_s)
    threshold = float(chi2.isf(tuning.change_false_alarm, 1))
    rng = np.random.default_rng(5)
    p = np.full((9, 9), 1e-6) + np.eye(9) * 1e-5
    variance = np.full(5, 0.05)
    wheels_only, every_speed = np.array([True] * 4 + [False]), np.ones(5, bool)

    def test(window, shifted: int | None, usable, bounds=(threshold, threshold)):  # type: ignore[no-untyped-def]
        innovation = rng.normal(0.0, np.sqrt(variance))
        if shifted is not None:
            innovation[shifted] += 0.6 * np.sqrt(variance[shifted])
        return detect(window, innovation, usable, bounds)

    def detect(window, innovation, usable, bounds):  # type: ignore[no-untyped-def]
        """The kernel's covariance, window and changes, on copies of ``p`` and ``window``."""
        p_new, window, changed = p.copy(), np.array(window), np.zeros(4, bool)
        kernel.detect_changes(
            p_new, window, innovation, variance, usable, weight, bounds, 0.01, changed
        )
        return p_new, window, changed

    window = (np.zeros(5), np.zeros(5))
    alarms = 0
    for _ in range(50_000):
        _, window, changed = test(window, None, wheels_only)
        alarms += int(changed.sum())
    assert 0.03 <= alarms / (4 * 100.0) <= 0.15
    settled = window[1]
    for shifted, frictions in ((2, [7]), (4, [5, 6, 7, 8])):
        window = (np.zeros(5), settled)
        steps = 0
        while True:
            steps += 1
            p_new, window, changed = test(window, shifted, every_speed)
            if changed.any():
                break
        assert steps * 0.002 <= 0.1
        assert np.flatnonzero(changed).tolist() == [f - 5 for f in frictions]
        raised = [9 * f + f for f in frictions]
        assert np.all(p_new.ravel()[raised] == 0.01)
        assert np.array_equal(np.delete(p_new.ravel(), raised), np.delete(p.ravel(), raised))
    standoff = np.sqrt(threshold * settled[2]) * 1.01
    window = (np.array([0.0, 0.0, standoff, 0.0, 0.0]) / (1.0 - weight), settled)
    held = detect(window, np.zeros(5), wheels_only, (threshold, 4 * threshold))
    assert held[2].tolist() == [False, False, True, False] and np.array_equal(held[0], p)


def test_ekf_mu_publishes_its_friction_for_the_load_its_wheel_modules_measure() -> None:
    """The creep force depends on friction and load only as their product: told by its load
    cells that a wheel carries 0.9 of the nominal load, ekf-mu publishes that wheel's
    friction over 0.9, and nothing else changes. Without the cells (a vehicle lacks them) it
    publishes for the nominal load, and no step is flagged for an input missing."""
    from railobs.observers.ekf_mu import LOAD_NAMES

    run = _run("paper1-case1")
    results = []
    for loads_n in (None, 0.9 * 85.0):
        observer, _ = _observer("ekf-mu", "running-gear")
        ticks = 0.002 * np.arange(1, 1001)
        u, u_age = latest_values(run.measurements, observer.input_names, ticks)
        y, y_age = latest_values(run.measurements, observer.measurement_names, ticks)
        loads = [observer.input_names.index(name) for name in LOAD_NAMES]
        u[:, loads] = np.nan if loads_n is None else loads_n
        u_age[:, loads] = np.inf if loads_n is None else 0.0
        estimates = [
            observer.step(float(t), u[k], u_age[k], y[k], y_age[k]) for k, t in enumerate(ticks)
        ]
        assert not any(e.health & Health.INPUT_STALE for e in estimates)
        results.append(np.array([e.values for e in estimates]))
    without, with_cells = results
    mu = [observer.estimate_names.index(f"mu_{w}") for w in ("lr", "ll", "tr", "tl")]
    bounds = [observer.estimate_names.index(f"adhesion_{w}") for w in ("lr", "ll", "tr", "tl")]
    np.testing.assert_allclose(with_cells[:, bounds], without[:, bounds] / 0.9, rtol=1e-12)
    others = [i for i in range(len(observer.estimate_names)) if i not in mu + bounds]
    np.testing.assert_array_equal(with_cells[:, others], without[:, others])
    np.testing.assert_allclose(with_cells[:, mu], without[:, mu] / 0.9, rtol=1e-12)


def test_ekf_mu_walks_a_friction_slowly_only_where_it_sets_the_force() -> None:
    """The friction's random walk is ``q_seen`` where the friction sets the contact's whole
    force (wheels sliding at 0.5 m/s: their force ``mu F_z`` times Polach's falling friction
    and slowly rising ``arctan``, 0.94 of ``mu0 F_z``; weighted by that, as before, 6 % of
    the walk counted unseen, 4 times ``q_seen``) and ``q_mu`` where it sets none of it
    (wheels rolling without slip)."""
    from railobs.observers import ekf_mu_kernel as kernel
    from railobs.observers.ekf_mu import EkfMuTuning

    tuning = EkfMuTuning()
    params = load_plant("running-gear").params
    roller_radps = 2.0 / params.roller_radius_m
    sliding, rolling = (2.0 + 0.5) / params.wheel_radius_m, 2.0 / params.wheel_radius_m
    x = np.array([sliding, rolling, sliding, rolling, roller_radps, 0.05, 0.05, 0.15, 0.15])
    q_seen, q_mu = tuning.seen_friction_noise_per_s, tuning.friction_noise_per_s
    _, p, _, contacts = kernel.predict(
        x,
        np.zeros((9, 9)),
        np.zeros(4),
        params.kernel_constants,
        np.array(tuning.process_noise),
        (q_seen, q_mu),
        0.002,
        (tuning.mu_min, tuning.mu_max),
    )
    assert np.all(abs(contacts[[0, 2], 3]) / params.normal_force_n < 0.95)
    walk = np.diag(p)[5:] / 0.002
    np.testing.assert_allclose(walk[[0, 2]], q_seen, rtol=0.15)
    np.testing.assert_allclose(walk[[1, 3]], q_mu, rtol=1e-9)


def test_ekf_mu_says_a_wheel_grips_beyond_its_limit_only_at_it_and_towards_less_slip() -> None:
    """Braking (slip < 0) at the limit of a friction of 0.2: innovations standing off 4
    deviations towards a faster wheel (less slip) mean it grips beyond it; the same towards
    more slip, or at a contact whose force the friction does not set, do not."""
    from railobs.observers import ekf_mu_kernel as kernel

    x = np.array([99.0, 99.0, 99.0, 99.0, 55.3, 0.2, 0.2, 0.2, 0.2])
    at_limit = np.tile([-16.0, 0.0, 0.0, 80.0], (4, 1))  # Fx, dFx/dw, dFx/dv, dFx/dmu0
    creeping = np.tile([-16.0, 2e4, -2e4, 0.0], (4, 1))
    slip = -0.05

    def grips(contacts: np.ndarray, standoff: float) -> bool:
        lost = (np.full(4, standoff * 0.1), np.full(4, 0.01))  # mean / sqrt(variance)
        return bool(kernel._grips_beyond_its_limit(contacts, x, lost, 0, slip, 3.0))

    assert grips(at_limit, 4.0)
    assert not grips(at_limit, -4.0)
    assert not grips(at_limit, 2.0)
    assert not grips(creeping, 4.0)


def test_ekf_mu_does_not_know_a_slips_sign_its_innovations_say_may_be_wrong() -> None:
    """A wheel 0.03 m/s slower than the roller, braked at ``mu F_z``: with ``P`` alone the
    slip's sign is known and the creep force said to within a few newtons; with that wheel's
    innovations standing 0.7 rad/s off (its excess: the filter may have it on the wrong side
    of the roller) the force's sigma is at least the force, and so not valid."""
    from railobs.observers import ekf_mu_kernel as kernel

    params = load_plant("running-gear").params
    radii = (params.wheel_radius_m, params.roller_radius_m)
    roller_radps = 0.07 / params.roller_radius_m
    wheel_radps = (0.07 - 0.03) / params.wheel_radius_m
    x = np.array([wheel_radps] * 4 + [roller_radps] + [0.4] * 4)
    p = np.diag([1e-4] * 5 + [1e-4] * 4)
    contacts = kernel.rates_and_jacobian(x[:5], np.zeros(4), x[5:], params.kernel_constants)[2]
    sigmas = []
    for wheel_excess in (0.0, 0.7):
        excess = np.array([wheel_excess, 0.0, 0.0, 0.0, 0.0])
        sigmas.append(
            kernel.estimate_std(
                p,
                1.0,
                excess,
                np.zeros(5),
                contacts,
                x,
                x[5:].copy(),
                params.kernel_constants,
                np.ones(4),
                np.full(4, 0.01),
                radii,
                (np.zeros(4), np.ones(4)),  # no wheel lost, none gripping
                (3.0, 0.1),
                np.zeros(4),  # the wheels' radii known
                np.zeros(4, dtype=bool),  # no change detected
                np.zeros(4),  # the frictions still
            )
        )
    force = abs(contacts[0, 0])
    assert force > 20.0
    assert sigmas[0][9] < 0.25 * force
    assert sigmas[1][9] >= force
    np.testing.assert_allclose(sigmas[1][10:13], sigmas[0][10:13])


@pytest.mark.parametrize(("slip_mps", "observable_unlearnt"), [(0.02, False), (0.08, True)])
def test_ekf_mu_a_radius_not_yet_learnt_hides_a_friction_the_slip_would_tell(
    slip_mps: float, observable_unlearnt: bool
) -> None:
    """Wheels at 3 m/s on a friction of 0.31: slipping 0.02 m/s (89 % of the friction used)
    the friction is known to 0.005 with the radius learnt, and not observable with it the
    model's to 0.5 % (0.015 m/s of slip); slipping 0.08 m/s (saturated) it is observable
    either way: there the force hardly depends on the slip."""
    from railobs.observers import ekf_mu_kernel as kernel

    params = load_plant("running-gear").params
    radii = (params.wheel_radius_m, params.roller_radius_m)
    x = np.array(
        [(3.0 + slip_mps) / params.wheel_radius_m] * 4 + [3.0 / params.roller_radius_m] + [0.31] * 4
    )
    contacts = kernel.rates_and_jacobian(x[:5], np.zeros(4), x[5:], params.kernel_constants)[2]
    sigmas = [
        kernel.estimate_std(
            np.diag([1e-5] * 9),
            1.0,
            np.zeros(5),
            np.zeros(5),
            contacts,
            x,
            x[5:].copy(),
            params.kernel_constants,
            np.ones(4),
            np.full(4, 0.01),
            radii,
            (np.zeros(4), np.ones(4)),
            (3.0, 0.1),
            np.full(4, radius_slip_mps),
            np.zeros(4, dtype=bool),
            np.zeros(4),
        )
        for radius_slip_mps in (0.0, params.wheel_radius_m * x[0] * 0.005)
    ]
    limit = ObserverSettings().uncertainty.max_mu_std
    assert sigmas[0][5] < limit
    assert (sigmas[1][5] <= limit) == observable_unlearnt
    assert sigmas[1][9] >= sigmas[0][9]  # the force is no surer either


FORCE_OBSERVERS = [
    ("ekf-pe", "running-gear"),
    ("ekf-mu", "running-gear"),
    ("pe-pi", "braked-wheelset"),
    ("disturbance-kf", "braked-wheelset"),
    ("mass-ekf", "locomotive"),
    ("axles-ekf", "four-axle"),
    *(("open-loop", plant) for plant in SCENARIO_OF_PLANT),
]


def test_every_observer_with_a_creep_force_publishes_its_utilised_adhesion() -> None:
    with_forces = set()
    for name, plant in COMBINATIONS:
        names = _observer(name, plant)[0].estimate_names
        forces = [n for n in names if n.startswith("creep_force_")]
        assert [n for n in names if n.startswith("adhesion_")] == [
            "adhesion_" + n.removeprefix("creep_force_").removesuffix("_n") for n in forces
        ], name
        if forces:
            with_forces.add((name, plant))
    assert with_forces == set(FORCE_OBSERVERS)


@pytest.mark.parametrize(("name", "plant"), FORCE_OBSERVERS)
def test_the_utilised_adhesion_is_each_force_over_its_load_and_valid_exactly_while_it_is(
    name: str, plant: str
) -> None:
    observer, run = _observer(name, plant)
    names = observer.estimate_names
    forces = [i for i, n in enumerate(names) if n.startswith("creep_force_")]
    bounds = [names.index(n.replace("creep_force_", "adhesion_")[:-2]) for n in
              (names[i] for i in forces)]  # fmt: skip
    _, estimates = _drive(observer, run, 6.0)
    valid = np.array([e.valid[bounds] for e in estimates])
    assert (valid == np.array([e.valid[forces] for e in estimates])).all()
    if name in ("open-loop", "pe-pi"):  # open-loop's forces have no sigma, and pe-pi's
        assert not valid.any()  # is never within its limit on the wet rail's first 6 s
    else:
        assert valid.any() and not valid.all()  # both seen: the test can fail
    late = estimates[-1]
    loads = np.array([np.interp(late.time_s, run.time_s, f) for f in run.normal_force_n.T])
    np.testing.assert_allclose(
        late.values[bounds], np.abs(late.values[forces]) / loads, rtol=0.01
    )  # the model's load: the plant's at the end of these runs
    assert (late.std[bounds] >= late.std[forces] / loads / 1.01).all()
