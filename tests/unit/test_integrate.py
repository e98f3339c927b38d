"""ROS2: second order, L-stable, and convergent on the stiff running gear."""

import numpy as np
import pytest
from scipy.linalg import expm

from railobs.integrate import ros2_step
from railobs.plants import load_plant

STIFF = np.array([[-1.0, 1.0], [0.0, -1e5]])


def _integrate_linear(
    matrix: np.ndarray, x0: np.ndarray, step_s: float, duration_s: float
) -> np.ndarray:
    x = x0.copy()
    for _ in range(round(duration_s / step_s)):
        x = ros2_step(lambda y: matrix @ y, lambda y: (matrix @ y, matrix), x, step_s)
    return x


def test_second_order_on_a_smooth_linear_system() -> None:
    rotation = np.array([[0.0, 1.0], [-4.0, -0.2]])
    x0 = np.array([1.0, 0.0])
    exact = expm(rotation * 2.0) @ x0
    errors = [
        np.linalg.norm(_integrate_linear(rotation, x0, h, 2.0) - exact) for h in (0.02, 0.01, 0.005)
    ]
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(orders > 1.9)


@pytest.mark.parametrize(("lambda_h", "bound"), [(-1e3, 1e-3), (-1e6, 1e-6)])
def test_l_stable_the_fast_mode_is_damped_in_one_step(lambda_h: float, bound: float) -> None:
    """The amplification R(lambda h) tends to 0 as lambda h -> -inf (explicit methods blow up)."""
    fast = np.array([[lambda_h / 0.01]])
    assert abs(_integrate_linear(fast, np.array([1.0]), 0.01, 0.01)[0]) < bound


def test_slow_mode_is_accurate_beside_a_stiff_one() -> None:
    slow = _integrate_linear(STIFF, np.array([1.0, 0.0]), 0.01, 1.0)
    assert slow[0] == pytest.approx(np.exp(-1.0), rel=1e-3)


def test_step_size_convergence_on_the_running_gear() -> None:
    """Plant A, smooth torque profile, slipping start: the error falls with the step."""
    plant = load_plant("running-gear")
    mu0 = np.full(4, 0.3)

    def run(step_s: float) -> np.ndarray:
        x = plant.initial_state(0.5).copy()
        x[:2] *= 1.05  # the leading wheels start slipping
        for n in range(round(0.4 / step_s)):
            t = n * step_s
            u = np.full(4, 2.6 * np.sin(np.pi * (t + 0.5 * step_s) / 0.4))
            x = ros2_step(
                lambda y, u=u: plant.derivative(y, u, mu0),
                lambda y, u=u: plant.linearise(y, u, mu0),
                x,
                step_s,
            )
        return x

    reference = run(1.25e-4)
    errors = np.array([np.max(np.abs(run(h) - reference)) for h in (0.01, 0.005, 0.0025)])
    assert np.all(np.isfinite(errors))
    assert np.all(errors[1:] < errors[:-1] / 2.5)  # at least ~order 1.3; ROS2 is nominally 2
    assert errors[0] < 1e-2  # rad/s at 10 ms steps: far below any encoder's resolution
