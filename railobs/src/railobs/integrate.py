"""A fixed-step, L-stable integrator for the stiff wheel-rail plants.

The creep-force gradient at small slip makes the wheel-slip mode far faster
(~0.1 ms at rig scale, faster near standstill) than anything a run records,
so explicit methods at millisecond steps oscillate or lock into false slip.
The two-stage Rosenbrock method ROS2 (Verwer, Spee, Blom & Hundsdorfer 1999,
SIAM J. Sci. Comput. 20(4)) is second order and L-stable with the exact
Jacobian, so the fast mode settles onto its quasi-static equilibrium within
one step at any step size:

.. math::

    W = I - \\gamma h J(x_n), \\qquad \\gamma = 1 + 1/\\sqrt{2}

    W k_1 = f(x_n), \\qquad W k_2 = f(x_n + h k_1) - 2 k_1

    x_{n+1} = x_n + \\tfrac{3}{2} h k_1 + \\tfrac{1}{2} h k_2

Inputs are held over a step (the caller evaluates them where it likes, e.g.
at the step's midpoint), which makes each step autonomous.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.linalg import lapack

from railobs.arrays import FloatArray

GAMMA = 1.0 + 1.0 / np.sqrt(2.0)

Field = Callable[[FloatArray], FloatArray]
Linearisation = Callable[[FloatArray], tuple[FloatArray, FloatArray]]


def ros2_step(
    derivative: Field, linearise: Linearisation, x: FloatArray, step_s: float
) -> FloatArray:
    """One ROS2 step from ``x``; ``linearise(x)`` returns ``f(x)`` and ``J(x)`` together."""
    return _ros2(derivative, linearise, x, step_s)[0]


def _ros2(
    derivative: Field, linearise: Linearisation, x: FloatArray, step_s: float
) -> tuple[FloatArray, FloatArray]:
    """The step and its error estimate: the difference from the embedded first-order
    solution ``x_n + h k_1``, ``h (k_1 + k_2) / 2``."""
    rate, jac = linearise(x)
    w = -GAMMA * step_s * jac
    w.flat[:: x.shape[0] + 1] += 1.0  # W = I - gamma h J
    # LAPACK's LU directly: numpy.linalg.solve costs several times more on 2x2 to 5x5 systems.
    lu, pivots, _ = lapack.dgetrf(w)
    k1 = lapack.dgetrs(lu, pivots, rate)[0]
    k2 = lapack.dgetrs(lu, pivots, derivative(x + step_s * k1) - 2.0 * k1)[0]
    x_next = np.asarray(x + step_s * (1.5 * k1 + 0.5 * k2), dtype=float)
    return x_next, np.abs(0.5 * step_s * (k1 + k2))


MAX_HALVINGS = 8
"""A step is split at most into 2^8 = 256 parts."""


def ros2_controlled_step(
    derivative: Field,
    linearise: Linearisation,
    x: FloatArray,
    step_s: float,
    tolerance: Callable[[FloatArray], FloatArray],
    halvings_left: int = MAX_HALVINGS,
) -> tuple[FloatArray, int]:
    """ROS2 over ``step_s``, halved until each part's error estimate is within ``tolerance``
    (per state, ``inf`` where a state is not controlled). Returns the state and the number
    of parts it took."""
    x_next, error = _ros2(derivative, linearise, x, step_s)
    if halvings_left == 0 or bool(np.all(error <= tolerance(x))):
        return x_next, 1
    half = 0.5 * step_s
    middle, first = ros2_controlled_step(
        derivative, linearise, x, half, tolerance, halvings_left - 1
    )
    end, second = ros2_controlled_step(
        derivative, linearise, middle, half, tolerance, halvings_left - 1
    )
    return end, first + second
