"""Wheel-rail contact and friction laws: Polach's creep-force law and LuGre."""
