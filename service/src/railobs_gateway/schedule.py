"""When each output goes: the gateway's output schedule, computed once from the loop's rate.

Each output frame at its DBC cycle time in whole loop ticks (at least one, an event frame's
too); the Zenoh estimates at ``zenoh.publish_rate_hz`` and the status at
``zenoh.status_rate_hz``, in whole ticks as well. Something due every ``n`` ticks goes on the
ticks ``k`` with ``k = phase (mod n)``. The frames that share a cycle are spread over it, the
``j``-th of ``m`` at phase ``j n // m``: a tick encodes one or two frames instead of one tick
in ten encoding a dozen (at 1 kHz that tick took twice the others' work). Each frame carries
the estimate of the tick it goes on.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from cantools.database.can import Database

from railobs.canbus.database import cycle_time_s


def every_ticks(period_s: float, rate_hz: float) -> int:
    """``period_s`` in whole ticks of a loop at ``rate_hz``, at least one."""
    return max(1, round(period_s * rate_hz))


@dataclass(frozen=True)
class OutputSchedule:
    frame_ticks: Mapping[str, int]
    """Each output frame's cycle, in loop ticks."""
    frame_phases: Mapping[str, int]
    """Each output frame's phase within its cycle, in loop ticks."""
    estimate_ticks: int
    """The Zenoh estimates' period, in loop ticks."""
    status_ticks: int
    """The Zenoh status' period, in loop ticks."""

    @classmethod
    def build(
        cls,
        database: Database,
        frames: Iterable[str],
        rate_hz: float,
        estimates_hz: float,
        status_hz: float,
    ) -> OutputSchedule:
        """``frames`` in the order they are spread over a shared cycle."""
        ticks = {name: every_ticks(cycle_time_s(database, name) or 0.0, rate_hz) for name in frames}
        sharing: dict[int, list[str]] = {}
        for name, cycle in ticks.items():
            sharing.setdefault(cycle, []).append(name)
        phases = {
            name: j * cycle // len(names)
            for cycle, names in sharing.items()
            for j, name in enumerate(names)
        }
        return cls(
            ticks,
            phases,
            every_ticks(1.0 / estimates_hz, rate_hz),
            every_ticks(1.0 / status_hz, rate_hz),
        )

    def frame_due(self, tick: int, name: str) -> bool:
        return (tick - self.frame_phases[name]) % self.frame_ticks[name] == 0

    def due(self, tick: int, frames: Iterable[str]) -> list[str]:
        """Those of ``frames`` due on ``tick``."""
        ticks, phases = self.frame_ticks, self.frame_phases
        return [name for name in frames if (tick - phases[name]) % ticks[name] == 0]

    def estimates_due(self, tick: int) -> bool:
        return tick % self.estimate_ticks == 0

    def status_due(self, tick: int) -> bool:
        return tick % self.status_ticks == 0
