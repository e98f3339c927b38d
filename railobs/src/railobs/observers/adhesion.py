"""The utilised adhesion: a lower bound on the friction, known wherever the creep force is.

A contact transmits at most its friction times its load, ``|F_x| <= mu F_z``, so whatever the
friction, the adhesion it uses now,

    a = |F_x| / F_z,

is at most it: "the available friction is at least this". Unlike the friction itself, which is
observable only while the contact uses most of it, ``a`` is known whenever the force is, and a
controller can hold its demand at or below it. Its deviation is the force's and the load's:

    sigma_a^2 = (sigma_F / F_z)^2 + (a epsilon_Fz)^2,

``epsilon_Fz`` the relative uncertainty of the load the observer takes (the model's nominal one
or a load cell's). ``a`` is valid exactly while the creep force is: the base class
(:class:`~railobs.observers.base.Observer`) publishes it for every observer whose estimates
name ``adhesion_<contact>`` beside ``creep_force_<contact>_n``, from that force.
"""

from __future__ import annotations

PREFIX = "adhesion_"


def adhesion_name(force_name: str) -> str | None:
    """``adhesion_<contact>`` for ``creep_force_<contact>_n``; None for any other name."""
    if force_name.startswith("creep_force_") and force_name.endswith("_n"):
        return PREFIX + force_name[len("creep_force_") : -len("_n")]
    return None


def with_adhesion(names: tuple[str, ...]) -> tuple[str, ...]:
    """``names``, then the utilised adhesion of each creep force among them, in their order."""
    return (*names, *(a for a in map(adhesion_name, names) if a is not None))
