"""Plant C: a locomotive's longitudinal dynamics with LuGre wheel-rail friction (paper 3).

All ``n_w`` axles are powered and behave alike, so one axle stands for all.
States ``x = [omega, v, p]``: wheel angular speed (rad/s), vehicle speed
(m/s), LuGre bristle state (m). Input: the motor torque command per motor
(N m), limited by the drive's envelope (starting torque, then constant
power). Only the wheel (motor) speed is measured on a real vehicle.

.. math::

    J \\dot\\omega = n_g T_m - R F_x, \\qquad J = n_g^2 J_m       (P3-1, P3-15)

    M \\dot v = n_w F_x - F_R(v)                                 (P3-2)

    v_r = R\\omega - v, \\quad F_x = (\\sigma_0 p + \\sigma_1 \\dot p + \\sigma_2 v_r) F_z,
    \\quad \\dot p = v_r - \\sigma_0 \\frac{|v_r|}{h(v_r)} p            (P3-4, P3-5)

with ``F_R`` the Davis resistance (P3-3) and ``F_z = M g / n_w``. The track's
``mu0`` sets LuGre's ``mu_s = mu0`` and ``mu_c = A(mu0) mu0``, ``A`` from
Polach's full-scale sets.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from railobs.arrays import FloatArray
from railobs.config import bounds
from railobs.contact.lugre import LuGreParams, lumped_contact
from railobs.contact.polach import FullScaleContact, full_scale_coefficients
from railobs.plants.base import (
    MAX_FRICTION,
    Plant,
    constant_per_contact,
    level,
    radius_corrections,
    row_by_row,
)
from railobs.plants.channels import PlantChannels
from railobs.plants.drive_kernel import envelope
from railobs.resistance import DavisResistance

STATE_NAMES = ("omega_wheel_radps", "vehicle_speed_mps", "bristle_m")
INPUT_NAMES = ("motor_torque_nm",)
CONTACTS = ("axle",)
CHANNELS = PlantChannels(
    wheel_states=(0,),
    reference_states=(),
    torque_inputs=(0,),
    pressure_inputs=(),
    force_torque_sensors=False,
    demand_channels=("motor_torque_nm",),
    input_demand=(0,),
    controlled_inputs=(0,),
    torque_controlled=True,
)
"""A locomotive measures only its motors' speed and torque: no axle gives the true speed."""
GRAVITY_MPS2 = 9.81


@dataclass(frozen=True)
class DriveParams:
    """Each motor's torque envelope: ``|T| <= min(T_max, P_max / |omega_m|)``."""

    max_torque_nm: float = field(metadata=bounds(gt=0))
    max_power_w: float = field(metadata=bounds(gt=0))


@dataclass(frozen=True)
class GearedVehicleParams:
    """What a locomotive's longitudinal model needs however its axles are counted: the
    vehicle, its motors behind their gears, its drives' envelope and its LuGre contact."""

    mass_kg: float = field(metadata=bounds(gt=0))
    wheel_radius_m: float = field(metadata=bounds(gt=0))
    gear_ratio: float = field(metadata=bounds(gt=0))
    motor_inertia_kgm2: float = field(metadata=bounds(gt=0))
    frontal_area_m2: float = field(metadata=bounds(gt=0))
    drive: DriveParams
    friction: LuGreParams
    polach_reference: FullScaleContact
    """The Polach contact the LuGre parameters are fitted to (``railobs fit-lugre``)."""

    def wheel_inertia_kgm2(self) -> float:
        """``J = n_g^2 J_m`` (P3-15)."""
        return self.gear_ratio**2 * self.motor_inertia_kgm2


@dataclass(frozen=True)
class LocomotiveParams(GearedVehicleParams):
    """Plant C's parameters (``railobs/params/locomotive.toml``)."""

    axles: int = field(metadata=bounds(ge=1))

    def axle_load_n(self) -> float:
        """``F_z = M g / n_w``."""
        return self.mass_kg * GRAVITY_MPS2 / self.axles

    def wheel_load_n(self) -> float:
        """The load on one wheel, ``F_z / 2``."""
        return self.axle_load_n() / 2.0

    def resistance(self) -> DavisResistance:
        return DavisResistance(self.mass_kg, self.axles, self.frontal_area_m2)


def motor_torque_nm(
    command_nm: float, omega_wheel_radps: float, params: GearedVehicleParams
) -> float:
    """The torque the drive delivers for a command: clipped to its envelope
    (:func:`railobs.plants.drive_kernel.envelope`)."""
    return _envelope(command_nm, omega_wheel_radps, params)[0]


def _envelope(
    command_nm: float, omega_wheel_radps: float, params: GearedVehicleParams
) -> tuple[float, float]:
    drive = params.drive
    return envelope(
        float(command_nm), float(omega_wheel_radps), params.gear_ratio, drive.max_torque_nm,
        drive.max_power_w,
    )  # fmt: skip


@dataclass(frozen=True)
class _Contact:
    """The axle's creep force at one state, with what the Jacobian needs."""

    force_n: float
    bristle_rate_mps: float
    dpdot_dvr: float
    dpdot_dp: float
    dforce_dvr: float
    dforce_dp: float


def _contact(x: FloatArray, mu0: float, params: LocomotiveParams) -> _Contact:
    """LuGre at state ``x`` under ``F_z = M g / n_w``; ``mu_c = A(mu0) mu0``."""
    vr = params.wheel_radius_m * float(x[0]) - float(x[1])
    mu_c = full_scale_coefficients(mu0).friction_ratio_A * mu0
    unit = lumped_contact(vr, float(x[2]), mu0, mu_c, params.friction)
    fz = params.axle_load_n()
    return _Contact(
        force_n=unit.adhesion * fz,
        bristle_rate_mps=unit.bristle_rate_mps,
        dpdot_dvr=unit.dpdot_dvr,
        dpdot_dp=unit.dpdot_dp,
        dforce_dvr=fz * unit.dadhesion_dvr,
        dforce_dp=fz * unit.dadhesion_dp,
    )


def derivative(
    x: FloatArray, u: FloatArray, mu0: FloatArray, params: LocomotiveParams
) -> FloatArray:
    """``dx/dt`` for a motor torque command ``u[0]`` (N m per motor)."""
    contact = _contact(x, float(mu0[0]), params)
    torque = motor_torque_nm(float(u[0]), float(x[0]), params)
    resistance = params.resistance().force_n(float(x[1]))
    return np.array(
        [
            (params.gear_ratio * torque - params.wheel_radius_m * contact.force_n)
            / params.wheel_inertia_kgm2(),
            (params.axles * contact.force_n - resistance) / params.mass_kg,
            contact.bristle_rate_mps,
        ]
    )


def jacobian(x: FloatArray, u: FloatArray, mu0: FloatArray, params: LocomotiveParams) -> FloatArray:
    """``d(dx/dt)/dx``, analytic (including the drive's constant-power branch)."""
    contact = _contact(x, float(mu0[0]), params)
    R, J, M = params.wheel_radius_m, params.wheel_inertia_kgm2(), params.mass_kg
    dtorque_domega = torque_slope(float(u[0]), float(x[0]), params)
    dfx_domega = contact.dforce_dvr * R
    dfx_dv = -contact.dforce_dvr
    dres_dv = params.resistance().slope_n_per_mps(float(x[1]))
    return np.array(
        [
            [
                (params.gear_ratio * dtorque_domega - R * dfx_domega) / J,
                -R * dfx_dv / J,
                -R * contact.dforce_dp / J,
            ],
            [
                params.axles * dfx_domega / M,
                (params.axles * dfx_dv - dres_dv) / M,
                params.axles * contact.dforce_dp / M,
            ],
            [contact.dpdot_dvr * R, -contact.dpdot_dvr, contact.dpdot_dp],
        ]
    )


def torque_slope(command_nm: float, omega_wheel_radps: float, params: GearedVehicleParams) -> float:
    """``dT/domega`` of the envelope: nonzero only where the power limit clips the command."""
    return _envelope(command_nm, omega_wheel_radps, params)[1]


@dataclass(frozen=True)
class LocomotivePlant:
    """Plant C bound to its parameters, as the simulator drives it."""

    params: LocomotiveParams
    name: str = "locomotive"
    state_names: tuple[str, ...] = STATE_NAMES
    input_names: tuple[str, ...] = INPUT_NAMES
    contact_names: tuple[str, ...] = CONTACTS
    channels: PlantChannels = CHANNELS

    def derivative(self, x: FloatArray, u: FloatArray, mu0: FloatArray) -> FloatArray:
        return derivative(x, u, mu0, self.params)

    def linearise(
        self, x: FloatArray, u: FloatArray, mu0: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        return derivative(x, u, mu0, self.params), jacobian(x, u, mu0, self.params)

    def applied_input(self, x: FloatArray, u: FloatArray) -> FloatArray:
        return np.array([motor_torque_nm(float(u[0]), float(x[0]), self.params)])

    def creep_force_n(self, x: FloatArray, mu0: FloatArray) -> FloatArray:
        return row_by_row(
            lambda state, mu: np.array([_contact(state, float(mu[0]), self.params).force_n]),
            x,
            mu0,
        )

    def normal_force_n(self, x: FloatArray, mu0: FloatArray) -> FloatArray:
        return constant_per_contact(np.array([self.params.axle_load_n()]), x)

    def contact_positions_m(self) -> FloatArray:
        return np.zeros(len(self.contact_names))

    def reference_speed_mps(self, x: FloatArray) -> FloatArray:
        return np.asarray(x[..., 1], dtype=float)

    def wheel_speed_mps(self, x: FloatArray) -> FloatArray:
        return np.asarray(self.params.wheel_radius_m * x[..., 0:1], dtype=float)

    def max_rates(self, x: FloatArray, u: FloatArray) -> FloatArray:
        """Wheel ``(n_g |T| + R mu_max F_z) / J``; vehicle ``(n_w mu_max F_z + F_R) / M``;
        the bristle unbounded."""
        p = self.params
        force = MAX_FRICTION * p.axle_load_n()
        torque = abs(motor_torque_nm(float(u[0]), float(x[0]), p))
        resistance = abs(p.resistance().force_n(float(x[1])))
        return np.array(
            [
                (p.gear_ratio * torque + p.wheel_radius_m * force) / p.wheel_inertia_kgm2(),
                (p.axles * force + resistance) / p.mass_kg,
                np.inf,
            ]
        )

    def grade_pull_mps2(self, x: FloatArray) -> FloatArray:
        return level(x)

    def initial_state(self, speed_mps: float) -> FloatArray:
        return np.array([speed_mps / self.params.wheel_radius_m, speed_mps, 0.0])

    def true_corrections(self, x: FloatArray, told: Plant) -> dict[str, FloatArray]:
        """The axle's wheel radius over the one the observers are told, less 1."""
        if not isinstance(told, LocomotivePlant):
            raise TypeError(f"a locomotive's observers are told a {told.name} plant")
        radius, told_radius = self.params.wheel_radius_m, told.params.wheel_radius_m
        return radius_corrections(CONTACTS, radius, told_radius, np.atleast_2d(x))
