"""How fast the offline simulator runs paper 1's 18 s scenario at 1 kHz output, and how well.

Figures, each measured in this run:

- real-time factor: simulated seconds per wall-clock second (target: >= 50 on one core);
- against a baseline: SciPy's stiff Radau solver with the same analytic Jacobian, restarted at
  every controller period (what one writes with ``solve_ivp`` when a sampled controller drives
  the plant), on the same scenario;
- accuracy: railobs-sim's commands replayed through Radau at tight tolerances, so that the
  difference is the integrator's alone (the threshold-based slip control would otherwise
  switch at slightly different instants and dominate it).

Run with ``make bench``. Never a pass/fail test: it prints.
"""

from __future__ import annotations

import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # one core: no BLAS threads for tiny solves

import numpy as np

from railobs.runfile import Run
from railobs_sim.demand import DemandSource
from railobs_sim.reference import radau, replay
from railobs_sim.runner import simulate
from railobs_sim.scenario import Scenario, load_scenario

SCENARIO = "paper1-case1"
REPEATS = 5


def best_time_s(scenario: Scenario) -> tuple[float, Run]:
    best = np.inf
    for _ in range(REPEATS):
        started = time.perf_counter()
        run = simulate(scenario)
        best = min(best, time.perf_counter() - started)
    return best, run


def main() -> None:
    scenario = load_scenario(SCENARIO)
    duration = scenario.settings.scenario.duration_s
    ours_s, run = best_time_s(scenario)
    started = time.perf_counter()
    radau(scenario, DemandSource(scenario))
    baseline_s = time.perf_counter() - started
    reference = radau(scenario, replay(scenario, run))
    ours = run.state
    rows = min(len(ours), len(reference))
    wheel_error = np.max(np.abs(ours[:rows, :4] - reference[:rows, :4]))
    rms_error = np.sqrt(np.mean((ours[:rows, :4] - reference[:rows, :4]) ** 2))
    wheel_radius = scenario.plant.params.wheel_radius_m  # type: ignore[attr-defined]
    settings = scenario.settings.simulation
    step_ms = settings.step_s * 1e3
    print(
        f"scenario {SCENARIO}: {duration:.0f} s, {settings.output_rate_hz:.0f} Hz output, "
        f"ROS2 step {step_ms:g} ms"
    )
    print(
        f"  railobs-sim            {ours_s:7.3f} s   real-time factor "
        f"{duration / ours_s:6.1f}x  (target >= 50x)"
    )
    print(
        f"  baseline Radau/segment {baseline_s:7.3f} s   real-time factor "
        f"{duration / baseline_s:6.1f}x"
    )
    print(f"  railobs-sim against the baseline: {baseline_s / ours_s:.1f}x faster")
    print(
        f"  wheel speed against Radau on the same commands: max {wheel_error:.4f} rad/s "
        f"({wheel_error * wheel_radius * 1e3:.2f} mm/s), RMS {rms_error:.5f} rad/s"
    )


if __name__ == "__main__":
    main()
