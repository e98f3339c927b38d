"""The track's static friction under each contact: over time or over distance, per contact.

A scenario's ``[track]`` gives ``mu0`` piecewise linear over ``time_s`` or over
``distance_m``, the distance the reference (roller surface or vehicle) has
travelled since the start; each contact meets a track given by distance at its own
position, ``x_c`` behind the leading one (a vehicle's axles; a rig's wheels all roll on
one roller). ``[track.offset]`` adds a constant under named contacts (one wheel, or one
side's wheels: a wet rail):

.. math::

    \\mu_{0,c}(t) = \\mathrm{profile}(t \\text{ or } d(t) - x_c) + o_c,
    \\qquad d(t) = \\int_0^t v_{ref}\\, dt

With ``clean_mu0`` (the same rail's friction when clean) each passing axle conditions a
contaminated rail for the axles behind it: the ``k``-th contact to pass a point (``k = 0``
the leading one) sees ``mu + (clean_mu0 - mu) (1 - exp(-k / k_c))``, ``k_c`` the
``conditioning_axles``.

Every ``mu0`` the profile and the offsets can make must lie in ``(0, 1]``.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from railobs.arrays import FloatArray
from railobs.config import ConfigError
from railobs_sim.profiles import PiecewiseLinear


@dataclass(frozen=True)
class Track:
    profile: PiecewiseLinear
    by_distance: bool
    """The profile's abscissa: the reference's travelled distance (m), else time (s)."""
    offset: FloatArray
    """Added to the profile under each contact, in the plant's contact order."""
    positions_m: FloatArray
    """Each contact's distance behind the leading one."""
    conditioning: FloatArray
    """Each contact's share of the clean rail's friction regained, ``1 - exp(-k / k_c)``."""
    clean_mu0: float | None
    """The rail's friction when clean; None: no conditioning."""

    @classmethod
    def build(
        cls,
        time_s: tuple[float, ...] | None,
        distance_m: tuple[float, ...] | None,
        mu0: tuple[float, ...],
        offsets: object,
        contact_names: tuple[str, ...],
        *,
        source: str,
        positions_m: FloatArray | None = None,
        clean_mu0: float | None = None,
        conditioning_axles: float = 3.0,
    ) -> Track:
        """The validated track of ``[track]``: one abscissa, offsets under known contacts."""
        if (time_s is None) == (distance_m is None):
            raise ConfigError(source, "track", "give mu0 over time_s or over distance_m, not both")
        abscissa = time_s if time_s is not None else distance_m
        assert abscissa is not None
        profile = PiecewiseLinear.from_lists(abscissa, mu0, source=source, key="track.mu0")
        if not isinstance(offsets, Mapping):
            raise ConfigError(source, "track.offset", "expected a table of contact = offset")
        offset = np.zeros(len(contact_names))
        for contact, value in offsets.items():
            key = f"track.offset.{contact}"
            if contact not in contact_names:
                raise ConfigError(
                    source, key, f"no such contact; the plant's are {', '.join(contact_names)}"
                )
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ConfigError(source, key, f"expected a number, got {value!r}")
            offset[contact_names.index(contact)] = float(value)
            low, high = min(mu0) + float(value), max(mu0) + float(value)
            if low <= 0.0 or high > 1.0:
                range_text = f"{low:g}..{high:g}"
                raise ConfigError(
                    source, key, f"makes mu0 {range_text} under {contact}; it must be in (0, 1]"
                )
        behind = np.zeros(len(contact_names)) if positions_m is None else np.asarray(positions_m)
        behind = behind - behind.min()
        rank = np.argsort(np.argsort(behind, kind="stable"), kind="stable")
        conditioning = (
            np.zeros(len(contact_names))
            if clean_mu0 is None
            else 1.0 - np.exp(-rank / conditioning_axles)
        )
        return cls(profile, distance_m is not None, offset, behind, conditioning, clean_mu0)

    @functools.cached_property
    def _per_contact(self) -> bool:
        """Whether the contacts see the profile at different places, or conditioned."""
        return self.clean_mu0 is not None or (self.by_distance and bool(self.positions_m.any()))

    def mu0(self, t_s: float, distance_m: float) -> FloatArray:
        """Each contact's ``mu0`` at time ``t_s``, the leading contact ``distance_m`` along
        the track."""
        if not self._per_contact:
            return self.profile(distance_m if self.by_distance else t_s) + self.offset
        return self.sample(np.array([t_s]), np.array([distance_m]))[0]

    def sample(self, times_s: FloatArray, distances_m: FloatArray) -> FloatArray:
        """``(N, contacts)``: each contact's ``mu0`` at each of ``times_s`` / ``distances_m``."""
        if not self._per_contact:
            along = self.profile.sample(distances_m if self.by_distance else times_s)
            return np.asarray(along[:, None] + self.offset[None, :], dtype=float)
        if self.by_distance:
            where = distances_m[:, None] - self.positions_m[None, :]
            seen = self.profile.sample(where.ravel()).reshape(where.shape)
        else:
            seen = np.repeat(self.profile.sample(times_s)[:, None], self.offset.size, axis=1)
        if self.clean_mu0 is not None:
            seen = seen + (self.clean_mu0 - seen) * self.conditioning[None, :]
        return np.asarray(seen + self.offset[None, :], dtype=float)

    def at_start(self) -> float:
        """The friction at the start, averaged over the contacts."""
        return float(self.profile(0.0) + self.offset.mean())
