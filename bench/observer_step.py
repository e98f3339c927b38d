"""The cost of one observer step, each against a baseline measured in the same run.

- ``ekf-pe`` against filterpy's ``ExtendedKalmanFilter`` running the same model (plant A's
  vectorised NumPy linearisation, the same implicit-Euler prediction, filterpy's predict and
  update; the friction estimator left out of the baseline, so the ratio is conservative).
  ekf-pe's own step runs compiled by Numba (``railobs.observers.ekf_pe_kernel``), loaded from
  its cache before timing starts. Targets: ekf-pe at least 3x faster, under 50 us a step.
- ``robust-lmi``: target under 10 us a step.
- ``open-loop`` on each plant, and every other observer on its plant, for the tick budget.

Each observer is stepped over recorded measurements of its shipped scenario; the figure is
the best of several repeats (microseconds per step). Run with ``make bench``.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import time
from collections.abc import Callable

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from railobs.contact.polach import creep_force_with_partials
from railobs.evaluation import latest_values
from railobs.observers import Observer, ObserverSettings, build_observer
from railobs.observers.ekf_pe import EkfPeTuning
from railobs_sim.runner import simulate
from railobs_sim.scenario import load_scenario

STEPS = 3000
REPEATS = 7
OTHERS = (
    ("ekf-mu", "paper1-case1"),
    ("disturbance-kf", "paper2-wet-80"),
    ("pe-pi", "paper2-wet-80"),
    ("mass-ekf", "paper3-case2"),
    ("wheel-speed", "paper3-case2"),
    ("axles-ekf", "brake-test-wet-60"),
)
"""Every other observer, timed on its plant's scenario for the tick budget."""


def _recorded(scenario_name: str, names: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
    run = simulate(load_scenario(scenario_name))
    ticks = 0.002 * np.arange(1, STEPS + 1)
    values, ages = latest_values(run.measurements, names, ticks)
    return values, ages


def observer_run(name: str, scenario_name: str) -> Callable[[], float]:
    """One timed run of observer ``name`` built anew over its scenario's recording: its
    microseconds a step."""
    scenario = load_scenario(scenario_name)

    def build() -> Observer:
        return build_observer(
            name,
            scenario.plant,
            settings=ObserverSettings(),
            tuning=None,
            initial_speed_mps=scenario.settings.initial.speed_mps,
            initial_mu0=0.3,
        )

    names = build()
    u, u_age = _recorded(scenario_name, names.input_names)
    y, y_age = _recorded(scenario_name, names.measurement_names)

    def run() -> float:
        observer = build()
        started = time.perf_counter()
        for k in range(STEPS):
            observer.step(0.002 * (k + 1), u[k], u_age[k], y[k], y_age[k])
        return (time.perf_counter() - started) / STEPS * 1e6

    return run


def best_interleaved(runs: dict[str, Callable[[], float]]) -> dict[str, float]:
    """Each run's best of :data:`REPEATS`, the runs taken in turn within each repeat, so a
    host whose speed drifts (a shared one does, by up to 2x over minutes) slows all alike."""
    best = dict.fromkeys(runs, np.inf)
    for _ in range(REPEATS):
        for label, run in runs.items():
            best[label] = min(best[label], run())
    return best


def time_observer(name: str, scenario_name: str) -> float:
    return best_interleaved({name: observer_run(name, scenario_name)})[name]


def filterpy_run() -> Callable[[], float]:
    """One timed run of filterpy's EKF with plant A's model, as one would write it with that
    library: its microseconds a step."""
    scenario = load_scenario("paper1-case1")
    params = scenario.plant.params  # type: ignore[attr-defined]
    tuning = EkfPeTuning()
    names_u = tuple(f"motor_torque_{w}_nm" for w in ("lr", "ll", "tr", "tl"))
    names_y = (*(f"omega_{w}_radps" for w in ("lr", "ll", "tr", "tl")), "omega_roller_radps")
    u, _ = _recorded("paper1-case1", names_u)
    y, _ = _recorded("paper1-case1", names_y)
    q_rate, dt = np.diag(tuning.process_noise), 0.002
    mu0 = np.full(4, 0.3)

    def fx_jacobian(x: np.ndarray, torques: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        w = params.wheel_radius_m * x[:4] - params.roller_radius_m * x[4]
        v = params.roller_radius_m * x[4]
        c = creep_force_with_partials(w, v, params.normal_force_n, mu0, params.contact)
        rate = np.empty(5)
        rate[:4] = (torques - params.wheel_radius_m * c.force_n) / params.wheel_inertia_kgm2
        rate[4] = params.roller_radius_m * c.force_n.sum() / params.roller_inertia_kgm2
        jac = np.zeros((5, 5))
        d_wheel = c.d_slip_velocity * params.wheel_radius_m
        d_roller = params.roller_radius_m * (c.d_reference_speed - c.d_slip_velocity)
        jac[np.arange(4), np.arange(4)] = (
            -params.wheel_radius_m * d_wheel / params.wheel_inertia_kgm2
        )
        jac[:4, 4] = -params.wheel_radius_m * d_roller / params.wheel_inertia_kgm2
        jac[4, :4] = params.roller_radius_m * d_wheel / params.roller_inertia_kgm2
        jac[4, 4] = params.roller_radius_m * d_roller.sum() / params.roller_inertia_kgm2
        return rate, jac

    class PlantEkf(ExtendedKalmanFilter):  # type: ignore[misc]
        def predict_x(self, torques: np.ndarray) -> None:
            rate, jac = fx_jacobian(self.x, torques)
            self.F = np.linalg.inv(np.eye(5) - dt * jac)
            self.x = self.x + dt * (self.F @ rate)
            self.Q = self.F @ (q_rate * dt) @ self.F.T

    def run() -> float:
        ekf = PlantEkf(dim_x=5, dim_z=5)
        ekf.x = np.array([1.0, 1.0, 1.0, 1.0, 0.1 / 0.18])
        ekf.P = np.eye(5) * 0.1
        ekf.R = np.diag(tuning.measurement_noise)
        started = time.perf_counter()
        for k in range(STEPS):
            ekf.predict(u=u[k])
            ekf.update(y[k], HJacobian=lambda x: np.eye(5), Hx=lambda x: x)
        return (time.perf_counter() - started) / STEPS * 1e6

    return run


def main() -> None:
    best = best_interleaved(
        {
            "baseline": filterpy_run(),
            "ekf-pe": observer_run("ekf-pe", "paper1-case1"),
            "robust-lmi": observer_run("robust-lmi", "paper3-case2"),
        }
    )
    baseline, ekf, lmi = best["baseline"], best["ekf-pe"], best["robust-lmi"]
    print(f"observer step cost, best of {REPEATS} x {STEPS} steps on recorded measurements:")
    print(f"  filterpy EKF, same model (baseline) {baseline:7.1f} us")
    print(
        f"  ekf-pe                              {ekf:7.1f} us   {baseline / ekf:4.1f}x faster "
        f"than the baseline (target >= 3x, < 50 us)"
    )
    print(
        f"  robust-lmi                          {lmi:7.1f} us   {baseline / lmi:4.1f}x faster "
        f"than the baseline (target < 10 us)"
    )
    for plant, scenario in (
        ("running-gear", "paper1-case1"),
        ("braked-wheelset", "paper2-wet-80"),
        ("locomotive", "paper3-case2"),
        ("four-axle", "four-axle-case2"),
    ):
        cost = time_observer("open-loop", scenario)
        print(f"  open-loop on {plant:22s} {cost:7.1f} us   {baseline / cost:4.1f}x")
    print("  the others, each on its plant (a tick's budget: 1000 us at 1 kHz, 2000 at 500 Hz):")
    for name, scenario in OTHERS:
        cost = time_observer(name, scenario)
        print(f"  {name:35s} {cost:7.1f} us   {baseline / cost:4.1f}x")


if __name__ == "__main__":
    main()
