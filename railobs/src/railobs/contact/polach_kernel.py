"""Polach's creep force at one contact, compiled by Numba: the fixed-rate paths (the
observers' step, the simulator's step) evaluate one to four contacts at a time, where NumPy's
per-call overhead would dominate. The equations: :func:`railobs.contact.polach.creep_force_point`.
"""

from __future__ import annotations

from numba import types

from railobs.compiled import compiled
from railobs.contact.polach import creep_force_point

contact_point = compiled(
    types.float64, types.float64, types.float64, types.float64, types.UniTuple(types.float64, 6)
)(creep_force_point)
"""One contact's ``(Fx, dFx/dw, dFx/dv, dFx/dmu0)``, compiled."""
