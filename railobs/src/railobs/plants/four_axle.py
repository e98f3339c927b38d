"""Plant D: paper 3's locomotive with its four axles apart, and the load they shift.

Each axle ``k`` (1 leading, 4 trailing) has its own motor, speed and LuGre contact, under
its own friction ``mu0_k`` (the track's at the axle's position, which the simulator gives).
States ``x = [omega_1..4, v, s, p_1..4]``: the wheels' angular speeds (rad/s), the vehicle's
speed (m/s) and distance travelled (m), each contact's bristle state (m). Inputs: each
motor's torque command (N m), limited by the drive's envelope as plant C's.

.. math::

    J \\dot\\omega_k = n_g T_k - R F_{x,k}, \\qquad J = n_g^2 J_m      (P3-1, P3-15)

    M \\dot v = \\textstyle\\sum_k F_{x,k} - F_R(v) - M g \\sin\\theta(s), \\qquad \\dot s = v
    (P3-2, with the grade ``theta(s)`` by distance travelled: :class:`Grade`)

    F_{x,k} = a_k F_{z,k}, \\quad a_k = \\sigma_0 p_k + \\sigma_1 \\dot p_k + \\sigma_2 v_{r,k},
    \\quad v_{r,k} = R \\omega_k - v                                    (P3-4, P3-5)

A tractive effort ``F = sum F_x,k`` at rail level shifts load from the front of each bogie
to its back and from the front bogie to the rear one (a rigid-body estimate, **assumed**:
centre of gravity at ``h_c`` above the rail, bogie wheelbase ``l_b``, pivots ``l_p`` apart):

.. math::

    F_{z,k} = \\frac{M g}{4} + c_k F, \\qquad
    c_k = -\\frac{h_c}{4 l_b} b_k - \\frac{h_c}{2 l_p} f_k

with ``b_k = +1`` for the leading axle of a bogie and ``-1`` for its trailing one, and
``f_k = +1`` in the front bogie and ``-1`` in the rear: in traction the leading axle of
each bogie unloads, the loads sum to ``M g``. Since each ``F_x,k`` is linear in its load,
``F = (M g / 4) sum a_k / (1 - sum a_k c_k)`` in closed form.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

from railobs.arrays import FloatArray
from railobs.config import bounds
from railobs.contact.polach import full_scale_coefficients
from railobs.plants.base import MAX_FRICTION, Plant, row_by_row
from railobs.plants.channels import PlantChannels
from railobs.plants.four_axle_kernel import rates_and_jacobian
from railobs.plants.locomotive import (
    GRAVITY_MPS2,
    GearedVehicleParams,
    motor_torque_nm,
)
from railobs.resistance import DavisResistance

AXLES = 4
CONTACTS = ("axle1", "axle2", "axle3", "axle4")
STATE_NAMES = (
    *(f"omega_{c}_radps" for c in CONTACTS),
    "vehicle_speed_mps",
    "distance_m",
    *(f"bristle_{c}_m" for c in CONTACTS),
)
INPUT_NAMES = tuple(f"motor_torque_{c}_nm" for c in CONTACTS)
SPEED, DISTANCE, BRISTLES = AXLES, AXLES + 1, slice(AXLES + 2, 2 * AXLES + 2)
CHANNELS = PlantChannels(
    wheel_states=(0, 1, 2, 3),
    reference_states=(),
    torque_inputs=(0, 1, 2, 3),
    pressure_inputs=(),
    force_torque_sensors=False,
    demand_channels=("motor_torque_nm",),
    input_demand=(0, 0, 0, 0),
    controlled_inputs=(0, 1, 2, 3),
    torque_controlled=True,
    body_speed_state=SPEED,
)
"""Each axle's speed sensor and motor torque, and the body's optional accelerometer and
radar; one torque demand drives all four motors."""
BOGIE_END = np.array([1.0, -1.0, 1.0, -1.0])
"""``b_k``: +1 for the leading axle of a bogie."""
FRONT_BOGIE = np.array([1.0, 1.0, -1.0, -1.0])
"""``f_k``: +1 in the front bogie."""


@dataclass(frozen=True)
class Grade:
    """The track's grade by the vehicle's distance travelled, piecewise linear and held past its
    ends: per mille, positive uphill (``tan theta``)."""

    distance_m: tuple[float, ...] = (0.0,)
    per_mille: tuple[float, ...] = (0.0,)

    def pull_mps2(self, distance_m: FloatArray | float) -> FloatArray:
        """``g sin(theta)`` at each distance: the deceleration the grade adds."""
        slope = np.interp(distance_m, self.distance_m, self.per_mille) / 1000.0
        return np.asarray(GRAVITY_MPS2 * slope / np.sqrt(1.0 + slope * slope), dtype=float)


LEVEL = Grade()


@dataclass(frozen=True)
class FourAxleParams(GearedVehicleParams):
    """Plant D's parameters (``railobs/params/four_axle.toml``): plant C's, and where its
    axles are."""

    first_axle_m: float = field(metadata=bounds(ge=0))
    """The leading axle's distance behind the vehicle's front."""
    bogie_wheelbase_m: float = field(metadata=bounds(gt=0))
    """``l_b``: the axles of a bogie apart."""
    bogie_pivots_m: float = field(metadata=bounds(gt=0))
    """``l_p``: the two bogies' pivots apart."""
    centre_of_gravity_m: float = field(metadata=bounds(ge=0))
    """``h_c``: the centre of gravity's height above the rail."""

    def static_axle_load_n(self) -> float:
        """``M g / 4``: each axle's load with no effort to shift it."""
        return self.mass_kg * GRAVITY_MPS2 / AXLES

    def load_shift(self) -> FloatArray:
        """``c_k``: each axle's load change per newton of tractive effort (sums to zero)."""
        h = self.centre_of_gravity_m
        return np.asarray(
            -h / (4.0 * self.bogie_wheelbase_m) * BOGIE_END
            - h / (2.0 * self.bogie_pivots_m) * FRONT_BOGIE,
            dtype=float,
        )

    def axle_positions_m(self) -> FloatArray:
        """Each axle's distance behind the vehicle's front (a Bo'Bo' layout)."""
        leading = self.first_axle_m + np.array([0.0, 0.0, 1.0, 1.0]) * self.bogie_pivots_m
        return np.asarray(leading + np.array([0.0, 1.0, 0.0, 1.0]) * self.bogie_wheelbase_m)

    def resistance(self) -> DavisResistance:
        return DavisResistance(self.mass_kg, AXLES, self.frontal_area_m2)

    @functools.cached_property
    def kernel_constants(self) -> FloatArray:
        """:func:`.four_axle_kernel.rates_and_jacobian`'s constants."""
        return np.array(
            [
                self.wheel_radius_m,
                self.wheel_inertia_kgm2(),
                self.mass_kg,
                self.gear_ratio,
                self.static_axle_load_n(),
                *self.load_shift(),
                *self.friction.kernel_constants(),
                self.drive.max_torque_nm,
                self.drive.max_power_w,
            ]
        )


def motor_torques_nm(
    commands_nm: FloatArray, omega_radps: FloatArray, params: FourAxleParams
) -> FloatArray:
    """The torque each drive delivers for its command: clipped to its envelope (plant C's)."""
    return np.array(
        [
            motor_torque_nm(float(c), float(w), params)
            for c, w in zip(commands_nm, omega_radps, strict=True)
        ]
    )


def _evaluate(
    x: FloatArray, u: FloatArray, mu0: FloatArray, params: FourAxleParams, grade: Grade = LEVEL
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """The kernel's ``(dx/dt, Jacobian, a_k, F_z,k)`` (:mod:`.four_axle_kernel`): LuGre at
    each axle, ``mu_c = A(mu0_k) mu0_k``, loads shifted by the effort; the grade's pull joins
    the running resistance (its change with distance is left out of the Jacobian: over a
    step of 2 ms at 30 m/s a grade changing by 20 per mille in 100 m moves it by 1e-5 g)."""
    mu_s = np.asarray(mu0, dtype=float)
    resistance = params.resistance()
    speed = float(x[SPEED])
    pull_n = params.mass_kg * float(grade.pull_mps2(float(x[DISTANCE])))
    return rates_and_jacobian(
        np.asarray(x, dtype=float),
        np.asarray(u, dtype=float),
        mu_s,
        _coulomb_friction(tuple(mu_s.tolist())),
        resistance.force_n(speed) + pull_n,
        resistance.slope_n_per_mps(speed),
        params.kernel_constants,
    )


@functools.lru_cache(maxsize=256)
def _coulomb_friction(mu0: tuple[float, ...]) -> FloatArray:
    """``mu_c = A(mu0) mu0`` per contact (the track's friction changes only now and then)."""
    return np.array([full_scale_coefficients(m).friction_ratio_A * m for m in mu0])


def derivative(
    x: FloatArray, u: FloatArray, mu0: FloatArray, params: FourAxleParams, grade: Grade = LEVEL
) -> FloatArray:
    """``dx/dt`` for the motor torque commands ``u`` (N m per motor) on ``grade``."""
    return _evaluate(x, u, mu0, params, grade)[0]


def jacobian(x: FloatArray, u: FloatArray, mu0: FloatArray, params: FourAxleParams) -> FloatArray:
    """``d(dx/dt)/dx``, analytic: each contact's ``a_k`` depends on its ``omega_k``, ``v`` and
    ``p_k``; the effort's ``dF = sum_k F_z,k da_k / (1 - sum a c)`` moves every load."""
    return _evaluate(x, u, mu0, params)[1]


def _forces(
    x: FloatArray, mu0: FloatArray, params: FourAxleParams
) -> tuple[FloatArray, FloatArray]:
    """Each axle's creep force and load at ``x`` (the torques do not enter them)."""
    _, _, adhesion, normal = _evaluate(x, np.zeros(AXLES), mu0, params)
    return adhesion * normal, normal


@dataclass(frozen=True)
class FourAxlePlant:
    """Plant D bound to its parameters, as the simulator drives it."""

    params: FourAxleParams
    grade: Grade = LEVEL
    """The track's, which the scenario gives the true plant (``[track.grade]``) and never
    the observers' model."""
    name: str = "four-axle"
    state_names: tuple[str, ...] = STATE_NAMES
    input_names: tuple[str, ...] = INPUT_NAMES
    contact_names: tuple[str, ...] = CONTACTS
    channels: PlantChannels = CHANNELS

    def derivative(self, x: FloatArray, u: FloatArray, mu0: FloatArray) -> FloatArray:
        return derivative(x, u, mu0, self.params, self.grade)

    def linearise(
        self, x: FloatArray, u: FloatArray, mu0: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        rate, jac, _, _ = _evaluate(x, u, mu0, self.params, self.grade)
        return rate, jac

    def grade_pull_mps2(self, x: FloatArray) -> FloatArray:
        return self.grade.pull_mps2(np.asarray(x[..., DISTANCE], dtype=float))

    def applied_input(self, x: FloatArray, u: FloatArray) -> FloatArray:
        return motor_torques_nm(u, x[:AXLES], self.params)

    def creep_force_n(self, x: FloatArray, mu0: FloatArray) -> FloatArray:
        return row_by_row(lambda state, mu: _forces(state, mu, self.params)[0], x, mu0)

    def normal_force_n(self, x: FloatArray, mu0: FloatArray) -> FloatArray:
        return row_by_row(lambda state, mu: _forces(state, mu, self.params)[1], x, mu0)

    def contact_positions_m(self) -> FloatArray:
        return self.params.axle_positions_m()

    def reference_speed_mps(self, x: FloatArray) -> FloatArray:
        return np.asarray(x[..., SPEED], dtype=float)

    def wheel_speed_mps(self, x: FloatArray) -> FloatArray:
        return np.asarray(self.params.wheel_radius_m * x[..., :AXLES], dtype=float)

    def max_rates(self, x: FloatArray, u: FloatArray) -> FloatArray:
        """Wheels ``(n_g |T_k| + R mu_max F_z,max) / J``, the vehicle's
        ``(mu_max M g + F_R) / M``; distance and bristles unbounded here."""
        p = self.params
        heaviest = (
            p.static_axle_load_n()
            + np.abs(p.load_shift()) * MAX_FRICTION * p.mass_kg * GRAVITY_MPS2
        )
        torques = np.abs(motor_torques_nm(u, x[:AXLES], p))
        resistance = abs(p.resistance().force_n(float(x[SPEED])))
        rates = np.full(2 * AXLES + 2, np.inf)
        rates[:AXLES] = (
            p.gear_ratio * torques + p.wheel_radius_m * MAX_FRICTION * heaviest
        ) / p.wheel_inertia_kgm2()
        rates[SPEED] = (MAX_FRICTION * p.mass_kg * GRAVITY_MPS2 + resistance) / p.mass_kg
        return rates

    def initial_state(self, speed_mps: float) -> FloatArray:
        x = np.zeros(2 * AXLES + 2)
        x[:AXLES] = speed_mps / self.params.wheel_radius_m
        x[SPEED] = speed_mps
        return x

    def true_corrections(self, x: FloatArray, told: Plant) -> dict[str, FloatArray]:
        """The train's mass, which ``axles-ekf`` learns."""
        del told
        return {"mass_kg": np.full(np.shape(x)[0], self.params.mass_kg)}
