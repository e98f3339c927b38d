"""Running resistance: the Davis formula in the SI form of paper 3 (P3-3).

.. math::

    F_R = 6.4\\cdot10^{-3} M + 129 n_w + 9.1\\cdot10^{-5} M |v_{kmh}| + 0.045 A v_{kmh}^2

with ``M`` in kg, ``n_w`` axles, ``A`` the frontal area in m^2, ``v_kmh`` in
km/h and ``F_R`` in N. With ``v`` in m/s the speed terms are
``3.276e-4 M |v|`` and ``0.5832 A v^2`` (a rounded m/s form, 3.29e-4 and 0.575, is up to
1.4 % off; the km/h form is the source and is what this module evaluates).
The force opposes the motion; its sign is smoothed over ``|v| < 0.05 m/s``
so that it never drives a vehicle at rest.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from railobs.units import KMH_PER_MPS

SIGN_SMOOTHING_MPS = 0.05


@dataclass(frozen=True)
class DavisResistance:
    """Davis resistance of one vehicle."""

    mass_kg: float
    axles: int
    frontal_area_m2: float

    def magnitude_n(self, speed_mps: float) -> float:
        """``F_R`` of (P3-3) at ``|v|``, in N."""
        v_kmh = abs(speed_mps) * KMH_PER_MPS
        return (
            6.4e-3 * self.mass_kg
            + 129.0 * self.axles
            + 9.1e-5 * self.mass_kg * v_kmh
            + 0.045 * self.frontal_area_m2 * v_kmh**2
        )

    def force_n(self, speed_mps: float) -> float:
        """The resistance with the sign of the motion (N), smooth through standstill."""
        return self.magnitude_n(speed_mps) * math.tanh(speed_mps / SIGN_SMOOTHING_MPS)

    def slope_n_per_mps(self, speed_mps: float) -> float:
        """``dF_R/dv`` of :meth:`force_n`."""
        sign = math.tanh(speed_mps / SIGN_SMOOTHING_MPS)
        v_kmh = abs(speed_mps) * KMH_PER_MPS
        dmag_dabs = (9.1e-5 * self.mass_kg + 2 * 0.045 * self.frontal_area_m2 * v_kmh) * KMH_PER_MPS
        dsign = (1.0 - sign * sign) / SIGN_SMOOTHING_MPS
        direction = math.copysign(1.0, speed_mps) if speed_mps else 0.0
        return dmag_dabs * direction * sign + self.magnitude_n(speed_mps) * dsign
