"""The simulator's truth against SciPy's Radau: the integrator's error, nothing else.

The fixed-step simulator (:mod:`railobs_sim.stepper`) is the truth every
observer is scored against, so it is checked against ``solve_ivp(Radau)`` at
tight tolerances on the same inputs: the run's commands are replayed through
Radau, restarted at every controller period (the slip control would otherwise
switch at slightly different instants and dominate the difference). They are
asked again of a demand source at each period with the run's own state then
(:func:`replay`), and the plant applies its actuators' limits to them
continuously (a drive's power limit falls with its speed), as the simulator
does. :func:`integration_error` gives
the largest differences in the speeds and creep forces.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from railobs.arrays import FloatArray
from railobs.runfile import Run
from railobs_sim.demand import DemandSource
from railobs_sim.scenario import Scenario

Commands = Callable[[float, FloatArray], FloatArray]
SPEED_RMS_BOUND = 0.01
"""The stated bound on the truth's speeds: within this RMS of Radau (rad/s, m/s) ..."""
FORCE_RMS_SHARE_BOUND = 0.005
"""... and its creep forces within this RMS share of the normal force. Both hold over the
robustness sweep (``railobs sweep --radau``, ``docs/sweep.md``); the largest differences,
at an input's step, are reported beside them and not bounded."""


def replay(scenario: Scenario, run: Run) -> Commands:
    """The commands the simulator gave over ``run``: a fresh demand source asked at each
    controller period, in order, with the run's state then (so its slip control takes the
    decisions the simulator's took). Held applied inputs would not do: the plant's
    actuator limits depend on its state within a period."""
    source = DemandSource(scenario)
    rate = run.meta["output_rate_hz"]

    def command(t_s: float, _x: FloatArray) -> FloatArray:
        index = min(round(t_s * rate), len(run.time_s) - 1)
        return source(t_s, np.asarray(run.state[index], dtype=float))

    return command


def radau(scenario: Scenario, command: Commands, end_s: float | None = None) -> FloatArray:
    """The plant's states on the output grid, driven by ``command`` with ``solve_ivp(Radau)``
    restarted at every controller period (rtol 1e-7, atol 1e-9). The reference's travelled
    distance is integrated beside them, for a track whose friction is given over distance."""
    plant = scenario.plant
    period = DemandSource(scenario).period_s
    duration = scenario.settings.scenario.duration_s if end_s is None else end_s
    rate = scenario.settings.simulation.output_rate_hz
    output_times = np.arange(round(duration * rate) + 1) / rate
    x = plant.initial_state(scenario.settings.initial.speed_mps)
    n = len(x)
    zero = float(plant.reference_speed_mps(np.zeros(n)))
    speed_gradient = np.array([float(plant.reference_speed_mps(row)) - zero for row in np.eye(n)])
    y = np.append(x, 0.0)
    states = [x]
    for k in range(round(duration / period)):
        t0, t1 = k * period, (k + 1) * period
        u = command(t0, y[:n])

        def field(t: float, y: FloatArray, u: FloatArray = u) -> FloatArray:
            mu0 = scenario.track.mu0(t, y[n])
            return np.append(plant.derivative(y[:n], u, mu0), plant.reference_speed_mps(y[:n]))

        def jacobian(t: float, y: FloatArray, u: FloatArray = u) -> FloatArray:
            full = np.zeros((n + 1, n + 1))
            full[:n, :n] = plant.linearise(y[:n], u, scenario.track.mu0(t, y[n]))[1]
            full[n, :n] = speed_gradient
            return full

        inside = output_times[(output_times > t0 + 1e-12) & (output_times <= t1 + 1e-12)]
        segment = solve_ivp(
            field, (t0, t1), y, method="Radau", jac=jacobian, t_eval=inside, rtol=1e-7, atol=1e-9
        )
        states.extend(segment.y[:n].T)
        y = segment.y[:, -1]
    return np.array(states)


@dataclass(frozen=True)
class IntegrationError:
    """The fixed-step run against Radau on the same inputs."""

    speed_max: float
    """Largest speed difference, in the states' units (rad/s, m/s)."""
    speed_rms: float
    force_max_share: float
    """Largest creep-force difference, as a share of the contact's normal force ..."""
    force_rms_share: float
    """... and its RMS."""

    @property
    def within_bound(self) -> bool:
        """Whether the run is within the stated bound of Radau (:data:`SPEED_RMS_BOUND`,
        :data:`FORCE_RMS_SHARE_BOUND`)."""
        return self.speed_rms <= SPEED_RMS_BOUND and self.force_rms_share <= FORCE_RMS_SHARE_BOUND


def integration_error(scenario: Scenario, run: Run) -> IntegrationError:
    """How far ``run`` (simulated from ``scenario``) is from Radau on its own inputs."""
    reference = radau(scenario, replay(scenario, run), float(run.time_s[-1]))
    rows = min(len(run.state), len(reference))
    plant = scenario.plant
    speeds = [i for i, n in enumerate(plant.state_names) if n.endswith(("_radps", "_mps"))]
    difference = run.state[:rows, speeds] - reference[:rows, speeds]
    forces = np.array([plant.creep_force_n(reference[k], run.mu0[k]) for k in range(rows)])
    force_share = np.abs(run.creep_force_n[:rows] - forces) / run.normal_force_n[:rows]
    return IntegrationError(
        speed_max=float(np.abs(difference).max()),
        speed_rms=float(np.sqrt(np.mean(difference**2))),
        force_max_share=float(force_share.max()),
        force_rms_share=float(np.sqrt(np.mean(force_share**2))),
    )
