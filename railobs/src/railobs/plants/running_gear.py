"""Plant A: the DLR 1:5 running gear with four independently rotating wheels on a roller rig.

States ``x = [omega_lr, omega_ll, omega_tr, omega_tl, omega_R]`` (rad/s):
wheels leading/trailing right/left, and the roller. Inputs: the four in-wheel
motor torques (N m). All five speeds are measured (``C = I``, P1-2).

Forward-positive convention (paper 1 adds the speeds because wheel and
roller turn in opposite directions; this is the same law):

.. math::

    w_{ij} = r_W \\omega_{ij} - r_R \\omega_R, \\qquad v_R = r_R \\omega_R

    J_W \\dot\\omega_{ij} = \\tau_{ij} - r_W F_{x,ij}(w_{ij}, v_R, \\mu_{0,ij})   (P1-9)

    J_R \\dot\\omega_R = r_R \\sum_{ij} F_{x,ij}                              (P1-9)

``Fx`` is Polach's law in paper 1's gradient form (P1-7). The rig has no
longitudinal motion, so the load shift of (P1-1) is absent.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

from railobs.arrays import FloatArray
from railobs.config import bounds
from railobs.contact.polach import (
    CreepForce,
    PolachParams,
    creep_force,
    creep_force_with_partials,
)
from railobs.plants.base import (
    MAX_FRICTION,
    Plant,
    constant_per_contact,
    level,
    radius_corrections,
)
from railobs.plants.channels import PlantChannels
from railobs.plants.running_gear_kernel import rates_and_jacobian

WHEELS = ("lr", "ll", "tr", "tl")
STATE_NAMES = (*(f"omega_{wheel}_radps" for wheel in WHEELS), "omega_roller_radps")
INPUT_NAMES = tuple(f"motor_torque_{wheel}_nm" for wheel in WHEELS)
CHANNELS = PlantChannels(
    wheel_states=(0, 1, 2, 3),
    reference_states=(4,),
    torque_inputs=(0, 1, 2, 3),
    pressure_inputs=(),
    force_torque_sensors=True,
    demand_channels=("motor_torque_nm",),
    input_demand=(0, 0, 0, 0),
    controlled_inputs=(0, 1, 2, 3),
    torque_controlled=True,
)
"""Four wheel encoders and the roller's, the four motor torques, a force-torque sensor in each
wheel module; one torque demand for all four motors, each slip-controlled."""
_WHEEL_INDEX = np.arange(4)


@dataclass(frozen=True)
class RunningGearParams:
    """Plant A's parameters (``railobs/params/running_gear.toml``)."""

    wheel_inertia_kgm2: float = field(metadata=bounds(gt=0))
    roller_inertia_kgm2: float = field(metadata=bounds(gt=0))
    wheel_radius_m: float = field(metadata=bounds(gt=0))
    roller_radius_m: float = field(metadata=bounds(gt=0))
    normal_force_n: float = field(metadata=bounds(gt=0))
    """Load on each wheel."""
    contact: PolachParams

    @functools.cached_property
    def kernel_constants(self) -> FloatArray:
        """What the compiled model needs (:func:`rates_and_jacobian`), in its order."""
        return np.array(
            [
                self.wheel_radius_m,
                self.roller_radius_m,
                self.wheel_inertia_kgm2,
                self.roller_inertia_kgm2,
                self.normal_force_n,
                *self.contact.point_constants,
            ]
        )


def slip(x: FloatArray, params: RunningGearParams) -> tuple[FloatArray, FloatArray]:
    """Slip velocities ``w_ij`` (m/s, four wheels) and the roller surface speed ``v_R`` (m/s).

    ``x`` may be one state or a series of states (rows).
    """
    roller_speed = params.roller_radius_m * x[..., 4:5]
    return params.wheel_radius_m * x[..., :4] - roller_speed, roller_speed


def creep_forces(x: FloatArray, mu0: FloatArray, params: RunningGearParams) -> CreepForce:
    """The four creep forces and their partials; ``mu0`` is the track friction under each wheel."""
    w, v = slip(x, params)
    return creep_force_with_partials(w, v, params.normal_force_n, mu0, params.contact)


def derivative(
    x: FloatArray, u: FloatArray, mu0: FloatArray, params: RunningGearParams
) -> FloatArray:
    """``dx/dt`` of (P1-9) for motor torques ``u`` (N m) and track friction ``mu0``."""
    return linearise(x, u, mu0, params)[0]


def linearise(
    x: FloatArray, u: FloatArray, mu0: FloatArray, params: RunningGearParams
) -> tuple[FloatArray, FloatArray]:
    """``dx/dt`` and its Jacobian ``d(dx/dt)/dx``, analytic through Polach's partials."""
    rate, jac, _ = rates_and_jacobian(
        np.asarray(x, dtype=float),
        np.asarray(u, dtype=float),
        np.asarray(mu0, dtype=float),
        params.kernel_constants,
    )
    return rate, jac


def mu0_jacobian(x: FloatArray, mu0: FloatArray, params: RunningGearParams) -> FloatArray:
    """``d(dx/dt)/dmu0`` (5 x 4): how each wheel's friction moves the states."""
    d_mu0 = creep_forces(x, mu0, params).d_mu0
    jac = np.zeros((5, 4))
    jac[_WHEEL_INDEX, _WHEEL_INDEX] = -params.wheel_radius_m * d_mu0 / params.wheel_inertia_kgm2
    jac[4, :] = params.roller_radius_m * d_mu0 / params.roller_inertia_kgm2
    return jac


def kinetic_energy_j(x: FloatArray, params: RunningGearParams) -> float:
    """Rotational energy of wheels and roller (J); its rate is input power minus friction loss."""
    return 0.5 * (
        params.wheel_inertia_kgm2 * float(np.sum(x[:4] ** 2))
        + params.roller_inertia_kgm2 * float(x[4]) ** 2
    )


@dataclass(frozen=True)
class RunningGearPlant:
    """Plant A bound to its parameters, as the simulator drives it."""

    params: RunningGearParams
    name: str = "running-gear"
    state_names: tuple[str, ...] = STATE_NAMES
    input_names: tuple[str, ...] = INPUT_NAMES
    contact_names: tuple[str, ...] = WHEELS
    channels: PlantChannels = CHANNELS

    def derivative(self, x: FloatArray, u: FloatArray, mu0: FloatArray) -> FloatArray:
        return derivative(x, u, mu0, self.params)

    def linearise(
        self, x: FloatArray, u: FloatArray, mu0: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        return linearise(x, u, mu0, self.params)

    def applied_input(self, x: FloatArray, u: FloatArray) -> FloatArray:
        return u

    def creep_force_n(self, x: FloatArray, mu0: FloatArray) -> FloatArray:
        w, v = slip(x, self.params)
        return creep_force(w, v, self.params.normal_force_n, mu0, self.params.contact)

    def normal_force_n(self, x: FloatArray, mu0: FloatArray) -> FloatArray:
        return constant_per_contact(np.full(4, self.params.normal_force_n), x)

    def contact_positions_m(self) -> FloatArray:
        return np.zeros(len(self.contact_names))

    def reference_speed_mps(self, x: FloatArray) -> FloatArray:
        return np.asarray(self.params.roller_radius_m * x[..., 4], dtype=float)

    def wheel_speed_mps(self, x: FloatArray) -> FloatArray:
        return np.asarray(self.params.wheel_radius_m * x[..., :4], dtype=float)

    def max_rates(self, x: FloatArray, u: FloatArray) -> FloatArray:
        """Wheels ``(|T| + r_W mu_max F_z) / J_W``; roller ``4 r_R mu_max F_z / J_R``."""
        p, force = self.params, MAX_FRICTION * self.params.normal_force_n
        wheels = (np.abs(np.asarray(u, dtype=float)) + p.wheel_radius_m * force) / (
            p.wheel_inertia_kgm2
        )
        return np.append(wheels, 4.0 * p.roller_radius_m * force / p.roller_inertia_kgm2)

    def grade_pull_mps2(self, x: FloatArray) -> FloatArray:
        return level(x)

    def initial_state(self, speed_mps: float) -> FloatArray:
        wheel = speed_mps / self.params.wheel_radius_m
        return np.array([wheel, wheel, wheel, wheel, speed_mps / self.params.roller_radius_m])

    def true_corrections(self, x: FloatArray, told: Plant) -> dict[str, FloatArray]:
        """Each wheel's radius over the one the observers are told, less 1."""
        if not isinstance(told, RunningGearPlant):
            raise TypeError(f"the running gear's observers are told a {told.name} plant")
        radius, told_radius = self.params.wheel_radius_m, told.params.wheel_radius_m
        return radius_corrections(WHEELS, radius, told_radius, x)
