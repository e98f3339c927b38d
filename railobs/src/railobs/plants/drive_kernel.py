"""A traction drive's envelope at one speed, compiled: what plants C and D share."""

from __future__ import annotations

from numba import types

from railobs.compiled import compiled

F8 = types.float64


@compiled(F8)
def _sign(value: float) -> float:
    return 1.0 if value > 0.0 else (-1.0 if value < 0.0 else 0.0)


@compiled(F8, F8, F8, F8, F8)
def envelope(
    command_nm: float, omega_wheel_radps: float, gear_ratio: float, max_torque_nm: float,
    max_power_w: float,
) -> tuple[float, float]:  # fmt: skip
    """``(T, dT/domega)``: the command clipped to ``min(T_max, P_max / |omega_m|)``, and the
    slope, nonzero only where the power limit clips it
    (``T = sgn(cmd) P / (n_g |omega|)``, ``dT/domega = -sgn(cmd) sgn(omega) P / (n_g omega^2)``)."""
    omega_motor = abs(gear_ratio * omega_wheel_radps)
    limit = min(max_torque_nm, max_power_w / max(omega_motor, 1e-9))
    torque = min(max(command_nm, -limit), limit)
    if abs(command_nm) <= limit or limit >= max_torque_nm:
        return torque, 0.0
    slope = (
        -_sign(command_nm) * _sign(omega_wheel_radps) * max_power_w
        / (gear_ratio * omega_wheel_radps * omega_wheel_radps)
    )  # fmt: skip
    return torque, slope
