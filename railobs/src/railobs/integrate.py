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

from railobs.contact.polach import FloatArray

GAMMA = 1.0 + 1.0 / np.sqrt(2.0)

Field = Callable[[FloatArray], FloatArray]
Linearisation = Callable[[FloatArray], tuple[FloatArray, FloatArray]]


def ros2_step(
    derivative: Field, linearise: Linearisation, x: FloatArray, step_s: float
) -> FloatArray:
    """One ROS2 step from ``x``; ``linearise(x)`` returns ``f(x)`` and ``J(x)`` together."""
    rate, jac = linearise(x)
    w = -GAMMA * step_s * jac
    w.flat[:: x.shape[0] + 1] += 1.0  # W = I - gamma h J
    # LAPACK's LU directly: numpy.linalg.solve costs several times more on 2x2 to 5x5 systems.
    lu, pivots, _ = lapack.dgetrf(w)
    k1 = lapack.dgetrs(lu, pivots, rate)[0]
    k2 = lapack.dgetrs(lu, pivots, derivative(x + step_s * k1) - 2.0 * k1)[0]
    return np.asarray(x + step_s * (1.5 * k1 + 0.5 * k2), dtype=float)
