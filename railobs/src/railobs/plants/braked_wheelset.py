"""Plant B: a wheelset with axle-mounted disc brake units on a roller rig (paper 2).

States ``x = [omega_W, omega_R]`` (rad/s): wheelset and roller. Inputs
``u = [tau_R, c_p]``: the rig's roller torque (N m; it emulates the running
resistance, while the roller inertia emulates the vehicle's mass) and the
brake cylinder pressure (bar). Both speeds are measured.

.. math::

    w = r_W \\omega_W - r_R \\omega_R, \\qquad v = r_R \\omega_R

    J_W \\dot\\omega_W = -\\tau_B - r_W F_x(w, v, \\mu_0)

    J_R \\dot\\omega_R = \\tau_R + r_R F_x(w, v, \\mu_0)

    \\tau_B = \\mu_{BU}(v_W) \\, c_p A_{cyl} \\eta \\, i_{lever} \\, n_{units} \\, r_{disc}
              \\tanh(\\omega_W / \\omega_\\epsilon)

``Fx`` is Polach's law in its 2005 form with the full-scale coefficient sets
interpolated by ``mu0`` (both wheels of the set act as one contact with
twice one wheel's force). The pad friction rises towards standstill,
``mu_BU = mu_BU,nom (1 + g exp(-v_W / v_g))``, the kind of variation paper 2's
``Delta mu_BU`` stands for; the ``tanh`` makes the brake a regularised
Coulomb friction that holds the wheel at standstill.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from railobs.arrays import FloatArray
from railobs.config import bounds
from railobs.contact.polach import CreepForce, FullScaleContact
from railobs.contact.polach_kernel import contact_point
from railobs.plants.base import (
    MAX_FRICTION,
    Plant,
    constant_per_contact,
    level,
    radius_corrections,
    row_by_row,
)
from railobs.plants.channels import PlantChannels

STATE_NAMES = ("omega_wheelset_radps", "omega_roller_radps")
INPUT_NAMES = ("roller_torque_nm", "brake_pressure_bar")
CONTACTS = ("wheelset",)
CHANNELS = PlantChannels(
    wheel_states=(0,),
    reference_states=(1,),
    torque_inputs=(0,),
    pressure_inputs=(1,),
    force_torque_sensors=True,
    demand_channels=("roller_torque_nm", "brake_pressure_bar"),
    input_demand=(0, 1),
    controlled_inputs=(1,),
    torque_controlled=False,
)
"""The wheelset's and the roller's encoders, the roller torque and the brake pressure, a
force-torque sensor; the brake pressure is slide-controlled."""
PASCAL_PER_BAR = 1e5


@dataclass(frozen=True)
class BrakeParams:
    """Two or more disc brake units on the axle."""

    pad_friction_nominal: float = field(metadata=bounds(gt=0, lt=1))
    pad_friction_standstill_gain: float = field(metadata=bounds(ge=0))
    pad_friction_speed_scale_mps: float = field(metadata=bounds(gt=0))
    cylinder_area_m2: float = field(metadata=bounds(gt=0))
    efficiency: float = field(metadata=bounds(gt=0, le=1))
    lever_ratio: float = field(metadata=bounds(gt=0))
    units: int = field(metadata=bounds(ge=1))
    disc_friction_radius_m: float = field(metadata=bounds(gt=0))
    standstill_speed_radps: float = field(metadata=bounds(gt=0))
    """``omega_eps`` of the Coulomb regularisation."""

    def torque_per_bar_per_friction_nm(self) -> float:
        """``A eta i n r``: brake torque per bar and per unit of pad friction (N m / bar)."""
        return (
            PASCAL_PER_BAR
            * self.cylinder_area_m2
            * self.efficiency
            * self.lever_ratio
            * self.units
            * self.disc_friction_radius_m
        )

    def pad_friction(self, wheel_speed_mps: float) -> float:
        """``mu_BU(v_W)``: higher towards standstill."""
        rise = np.exp(-abs(wheel_speed_mps) / self.pad_friction_speed_scale_mps)
        return float(self.pad_friction_nominal * (1.0 + self.pad_friction_standstill_gain * rise))


@dataclass(frozen=True)
class BrakedWheelsetParams:
    """Plant B's parameters (``railobs/params/braked_wheelset.toml``)."""

    wheelset_inertia_kgm2: float = field(metadata=bounds(gt=0))
    roller_inertia_kgm2: float = field(metadata=bounds(gt=0))
    wheel_radius_m: float = field(metadata=bounds(gt=0))
    roller_radius_m: float = field(metadata=bounds(gt=0))
    wheel_load_n: float = field(metadata=bounds(gt=0))
    """Load on each of the two wheels."""
    contact: FullScaleContact
    brake: BrakeParams


def brake_torque_nm(
    omega_wheelset_radps: float, pressure_bar: float, params: BrakedWheelsetParams
) -> float:
    """``tau_B``, signed with the wheel's rotation (it always opposes it)."""
    brake = params.brake
    wheel_speed = params.wheel_radius_m * omega_wheelset_radps
    return (
        brake.torque_per_bar_per_friction_nm()
        * brake.pad_friction(wheel_speed)
        * max(pressure_bar, 0.0)
        * float(np.tanh(omega_wheelset_radps / brake.standstill_speed_radps))
    )


def creep_force(x: FloatArray, mu0: float, params: BrakedWheelsetParams) -> CreepForce:
    """The wheelset's creep force (both wheels) and its partials."""
    fx, d_w, d_v, d_mu0 = wheelset_force(x, mu0, params)
    return CreepForce(np.array([fx]), np.array([d_w]), np.array([d_v]), np.array([d_mu0]))


def wheelset_force(
    x: FloatArray, mu0: float, params: BrakedWheelsetParams
) -> tuple[float, float, float, float]:
    """:func:`creep_force` as floats, ``(Fx, dFx/dw, dFx/dv, dFx/dmu0)``: what the models'
    steps ask of it, a dozen times a step, without four arrays each time."""
    w = params.wheel_radius_m * x[0] - params.roller_radius_m * x[1]
    v = params.roller_radius_m * x[1]
    constants = params.contact.point_constants_at(mu0)
    fx, d_w, d_v, d_mu0 = contact_point(w, v, params.wheel_load_n, mu0, constants)
    return 2.0 * fx, 2.0 * d_w, 2.0 * d_v, 2.0 * d_mu0


def derivative(
    x: FloatArray, u: FloatArray, mu0: FloatArray, params: BrakedWheelsetParams
) -> FloatArray:
    """``dx/dt`` for roller torque ``u[0]`` (N m) and brake pressure ``u[1]`` (bar)."""
    fx = wheelset_force(x, float(mu0[0]), params)[0]
    tau_b = brake_torque_nm(float(x[0]), float(u[1]), params)
    return np.array(
        [
            (-tau_b - params.wheel_radius_m * fx) / params.wheelset_inertia_kgm2,
            (u[0] + params.roller_radius_m * fx) / params.roller_inertia_kgm2,
        ]
    )


def jacobian(
    x: FloatArray, u: FloatArray, mu0: FloatArray, params: BrakedWheelsetParams
) -> FloatArray:
    """``d(dx/dt)/dx``, analytic."""
    _, dfx_dw, dfx_dv, _ = wheelset_force(x, float(mu0[0]), params)
    rW, rR = params.wheel_radius_m, params.roller_radius_m
    dfx_dwheel = dfx_dw * rW
    dfx_droller = rR * (dfx_dv - dfx_dw)
    dtau_dwheel = _brake_torque_slope(float(x[0]), float(u[1]), params)
    JW, JR = params.wheelset_inertia_kgm2, params.roller_inertia_kgm2
    return np.array(
        [
            [(-dtau_dwheel - rW * dfx_dwheel) / JW, -rW * dfx_droller / JW],
            [rR * dfx_dwheel / JR, rR * dfx_droller / JR],
        ]
    )


def _brake_torque_slope(omega: float, pressure_bar: float, params: BrakedWheelsetParams) -> float:
    """``d tau_B / d omega_W`` through the ``tanh`` and the pad friction's speed dependence."""
    brake = params.brake
    rW = params.wheel_radius_m
    per_bar_unit_friction = brake.torque_per_bar_per_friction_nm()
    pressure = max(pressure_bar, 0.0)
    tanh = float(np.tanh(omega / brake.standstill_speed_radps))
    mu_bu = brake.pad_friction(rW * omega)
    dmu = (
        -brake.pad_friction_nominal
        * brake.pad_friction_standstill_gain
        * np.exp(-abs(rW * omega) / brake.pad_friction_speed_scale_mps)
        * np.sign(omega)
        * rW
        / brake.pad_friction_speed_scale_mps
    )
    dtanh = (1.0 - tanh * tanh) / brake.standstill_speed_radps
    return per_bar_unit_friction * pressure * float(dmu * tanh + mu_bu * dtanh)


@dataclass(frozen=True)
class BrakedWheelsetPlant:
    """Plant B bound to its parameters, as the simulator drives it."""

    params: BrakedWheelsetParams
    name: str = "braked-wheelset"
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
        return u

    def creep_force_n(self, x: FloatArray, mu0: FloatArray) -> FloatArray:
        return row_by_row(
            lambda state, mu: creep_force(state, float(mu[0]), self.params).force_n, x, mu0
        )

    def normal_force_n(self, x: FloatArray, mu0: FloatArray) -> FloatArray:
        return constant_per_contact(np.array([2.0 * self.params.wheel_load_n]), x)

    def contact_positions_m(self) -> FloatArray:
        return np.zeros(len(self.contact_names))

    def reference_speed_mps(self, x: FloatArray) -> FloatArray:
        return np.asarray(self.params.roller_radius_m * x[..., 1], dtype=float)

    def wheel_speed_mps(self, x: FloatArray) -> FloatArray:
        return np.asarray(self.params.wheel_radius_m * x[..., 0:1], dtype=float)

    def max_rates(self, x: FloatArray, u: FloatArray) -> FloatArray:
        """Wheelset ``(|tau_B| + r_W mu_max F_z) / J_W``; roller
        ``(|tau_R| + r_R mu_max F_z) / J_R``."""
        p = self.params
        force = MAX_FRICTION * 2.0 * p.wheel_load_n
        brake = abs(brake_torque_nm(float(x[0]), float(u[1]), p))
        return np.array(
            [
                (brake + p.wheel_radius_m * force) / p.wheelset_inertia_kgm2,
                (abs(float(u[0])) + p.roller_radius_m * force) / p.roller_inertia_kgm2,
            ]
        )

    def grade_pull_mps2(self, x: FloatArray) -> FloatArray:
        return level(x)

    def initial_state(self, speed_mps: float) -> FloatArray:
        return np.array(
            [speed_mps / self.params.wheel_radius_m, speed_mps / self.params.roller_radius_m]
        )

    def true_corrections(self, x: FloatArray, told: Plant) -> dict[str, FloatArray]:
        """``Delta mu_BU``: the pads' friction over the one the observers are told, less 1, at
        the wheel's speed (the observers scale their pads' nominal friction by ``1 + Delta
        mu_BU``; told no rise towards standstill, the rise is part of it); and the wheelset's
        radius over the one told, less 1."""
        if not isinstance(told, BrakedWheelsetPlant):
            raise TypeError(f"a braked wheelset's observers are told a {told.name} plant")
        true_brake, told_brake = self.params.brake, told.params.brake
        wheel_mps = self.wheel_speed_mps(np.atleast_2d(x))[:, 0]
        pads = [true_brake.pad_friction(v) / told_brake.pad_friction(v) - 1.0 for v in wheel_mps]
        radius, told_radius = self.params.wheel_radius_m, told.params.wheel_radius_m
        return {
            "pad_friction_correction": np.array(pads),
            **radius_corrections(CONTACTS, radius, told_radius, np.atleast_2d(x)),
        }
