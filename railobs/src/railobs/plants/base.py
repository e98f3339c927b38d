"""What the simulator and the observers need of a plant, whichever plant it is."""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

import numpy as np

from railobs.arrays import FloatArray
from railobs.plants.channels import PlantChannels


class Plant(Protocol):
    """A plant bound to its parameters: pure dynamics plus the quantities a run records.

    ``mu0`` is the track's static friction under each contact (shape
    ``(len(contact_names),)``): an exogenous input that the track profile sets.
    """

    @property
    def name(self) -> str:
        """The plant's registry name (``running-gear``, ...)."""
        ...

    @property
    def state_names(self) -> tuple[str, ...]:
        """State names, with units."""
        ...

    @property
    def input_names(self) -> tuple[str, ...]:
        """Input names, with units."""
        ...

    @property
    def contact_names(self) -> tuple[str, ...]:
        """The wheels (plant A) or the wheelset or axle that touch the rail."""
        ...

    @property
    def channels(self) -> PlantChannels:
        """Which states and inputs are sensor and demand channels."""
        ...

    def derivative(self, x: FloatArray, u: FloatArray, mu0: FloatArray) -> FloatArray:
        """``dx/dt``."""
        ...

    def linearise(
        self, x: FloatArray, u: FloatArray, mu0: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """``dx/dt`` and its analytic Jacobian ``d(dx/dt)/dx``, in one evaluation."""
        ...

    def applied_input(self, x: FloatArray, u: FloatArray) -> FloatArray:
        """The inputs the plant actually receives for commands ``u`` (actuator limits)."""
        ...

    def creep_force_n(self, x: FloatArray, mu0: FloatArray) -> FloatArray:
        """Creep force per contact (N), positive against positive slip.

        Takes one state ``(n_x,)`` with ``mu0`` ``(n_c,)``, or a series
        ``(N, n_x)`` with ``(N, n_c)``, returning ``(n_c,)`` or ``(N, n_c)``.
        """
        ...

    def normal_force_n(self, x: FloatArray, mu0: FloatArray) -> FloatArray:
        """Normal force per contact (N), shapes as :meth:`creep_force_n`'s (a load that the
        effort shifts between axles depends on the state)."""
        ...

    def contact_positions_m(self) -> FloatArray:
        """Each contact's distance behind the first (m): where it meets a track given by
        distance. Zero for a rig's wheels, which all roll on one roller."""
        ...

    def reference_speed_mps(self, x: FloatArray) -> FloatArray:
        """The speed the wheels roll over, roller surface or vehicle (m/s): ``()`` or ``(N,)``."""
        ...

    def wheel_speed_mps(self, x: FloatArray) -> FloatArray:
        """Circumferential speed of each contact's wheel (m/s): ``(n_c,)`` or ``(N, n_c)``."""
        ...

    def initial_state(self, speed_mps: float) -> FloatArray:
        """The state rolling without slip at ``speed_mps``."""
        ...

    def grade_pull_mps2(self, x: FloatArray) -> FloatArray:
        """``g sin(theta)`` at each state of ``x`` (``(n_x,)`` or ``(N, n_x)``): the grade's
        pull on the body where it is, as a body accelerometer feels it (0: level, or a rig)."""
        ...

    def true_corrections(self, x: FloatArray, told: Plant) -> dict[str, FloatArray]:
        """The true value, per state of the series ``x`` ``(N, n_x)``, of each dimensionless
        correction an observer told ``told`` (the same plant with the parameters the observers
        believe) estimates, by its estimate's name; none where the observers estimate none."""
        ...

    def max_rates(self, x: FloatArray, u: FloatArray) -> FloatArray:
        """The largest ``|dx/dt|`` of each state at ``x`` with inputs ``u`` that any
        friction up to :data:`MAX_FRICTION` allows (``inf`` where nothing bounds it): a
        measured speed changing faster is not the plant's."""
        ...


MAX_FRICTION = 1.0
"""No wheel-rail (or wheel-roller) contact transmits more than its normal force."""


def row_by_row(
    single: Callable[[FloatArray, FloatArray], FloatArray], x: FloatArray, mu0: FloatArray
) -> FloatArray:
    """Apply a one-state function to a series of states ``(N, n_x)`` with ``mu0`` ``(N, n_c)``.

    For plants whose contact law is scalar (the full-scale coefficients
    follow each instant's ``mu0``); a one-state call passes straight through.
    """
    if x.ndim == 1:
        return single(x, mu0)
    return np.array([single(row, m) for row, m in zip(x, mu0, strict=True)])


def radius_correction_name(contact: str) -> str:
    """The estimate of ``contact``'s wheel radius over the model's, less 1
    (:mod:`railobs.observers.radius`)."""
    return "radius_correction_" + contact


def radius_corrections(
    contacts: tuple[str, ...], radius_m: float, told_radius_m: float, x: FloatArray
) -> dict[str, FloatArray]:
    """Each contact's true radius correction over the series ``x``: its wheel's ``radius_m``
    over the ``told_radius_m`` the observers believe, less 1."""
    correction = np.full(np.shape(x)[0], radius_m / told_radius_m - 1.0)
    return {radius_correction_name(contact): correction for contact in contacts}


def level(x: FloatArray) -> FloatArray:
    """No grade's pull at any state of ``x``: a rig, or a level track."""
    return np.zeros(np.shape(x)[:-1])


def constant_per_contact(value_n: FloatArray, x: FloatArray) -> FloatArray:
    """A per-contact value that no state changes, for one state ``(n_x,)`` or a series
    ``(N, n_x)``."""
    return np.asarray(np.broadcast_to(value_n, (*x.shape[:-1], value_n.size)), dtype=float).copy()
