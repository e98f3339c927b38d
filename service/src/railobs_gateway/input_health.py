"""The inputs' health, tick by tick: which input frames are stale, which a second sender
follows, which carried an implausible speed, and the gateway's alarms. A state machine of
the gateway's clock alone (``now``, monotonic seconds): no thread, no I/O.

- **Stale, with hysteresis**: a frame is stale once its age passes its timeout plus
  :data:`STALE_GRACE_PERIODS` loop periods, and fresh again only once it has kept its
  deadline for :data:`FRESH_AGAIN_CYCLES` cycles.
- **Alarms** (``GwStatus``'s bits) stay set :data:`ALARM_HOLD_S` after their last sign:
  another node on the gateway's outputs, a second sender on an input, a kernel drop.
- **Reconverging**: while a second sender follows an input, and :data:`RECONVERGE_S` after,
  no estimate is valid.

Bit ``k`` of each mask is input frame ``k`` of the mapping's ``status_frames``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence

from railobs_gateway.receiver import SecondSenders
from railobs_gateway.status_codec import (
    FOREIGN_SENDER_ALARM,
    INPUT_CONFLICT_ALARM,
    KERNEL_DROPS_ALARM,
)

STALE_GRACE_PERIODS = 2
"""A frame is stale once it is this many loop periods later than its cycle time."""
ALARM_HOLD_S = 1.0
"""How long ``ForeignSender``, ``InputConflict`` and ``KernelDrops`` stay set after the last
sign of a second sender or of a kernel drop (wall seconds, **assumed**): long enough for a
controller polling at 10 Hz to see it."""
RECONVERGE_S = 1.0
"""How long after a second sender on an input has gone nothing is valid yet (wall seconds,
**assumed**): the observers take the channel in again. After a second without it, ekf-pe
was 5 sigma off when valid at once, ~4 sigma after its 0.25 s settling time."""
FRESH_AGAIN_CYCLES = 5
"""A stale frame is fresh again once it has kept its deadline this many cycles in a row
(**assumed**): without it the flag flapped 254 times in 26 s under ordinary jitter."""


class InputHealth:
    def __init__(
        self,
        order: Sequence[str],
        timeouts_s: Mapping[str, float],
        period_s: float,
        second: SecondSenders,
    ) -> None:
        """``order``: the input frames in their bits' order; ``timeouts_s``: each watched
        frame's timeout (wall seconds); ``period_s``: the loop's; ``second``: what the
        receiver saw of second senders."""
        self._order = tuple(order)
        self.watched = [name for name in self._order if name in timeouts_s]
        """The frames whose staleness is watched, in bit order."""
        self._stale_after_s = {
            name: timeouts_s[name] + STALE_GRACE_PERIODS * period_s for name in self.watched
        }
        self._fresh_again_after_s = {
            name: FRESH_AGAIN_CYCLES * timeouts_s[name] for name in self.watched
        }
        self._fresh_since_s: dict[str, float] = {}
        self._second = second
        self._implausible_s: dict[str, float] = {}
        self._distrusted_until_s = -math.inf
        self._kernel_dropped_seen = 0
        self._kernel_drop_s = -math.inf
        self.stale = 0
        """The stale mask, as of the last :meth:`update_stale`."""
        self.alarms = 0
        """``GwStatus``'s alarm bits, as of the last :meth:`update_alarms`."""
        self.per_input = (0, 0)
        """``GwInputHealth``'s masks (conflict, implausible), as of :meth:`update_per_input`."""

    def mask(self, frames: Iterable[str]) -> int:
        """The bits of ``frames`` (a frame not in the order has none)."""
        return sum(1 << self._order.index(f) for f in set(frames) if f in self._order)

    def frames_of(self, mask: int) -> list[str]:
        return [name for k, name in enumerate(self._order) if mask & (1 << k)]

    def conflicting_inputs(self, now: float) -> list[str]:
        """The input frames a second sender followed within the hold (a copy: the receiver
        writes the table)."""
        seen = dict(self._second.on_inputs_s)
        return sorted(name for name, t in seen.items() if now - t <= ALARM_HOLD_S)

    def distrust(self, now: float) -> None:
        """A second sender follows an input now: nothing is valid until it has gone and
        :data:`RECONVERGE_S` has passed."""
        self._distrusted_until_s = now + RECONVERGE_S

    def trusted(self, now: float) -> bool:
        return now >= self._distrusted_until_s

    def implausible(self, frame: str, now: float) -> None:
        """A speed in ``frame`` moved faster than the plant can."""
        self._implausible_s[frame] = now

    def implausible_inputs(self, now: float) -> list[str]:
        """The input frames with an implausible speed within the hold."""
        return sorted(f for f, t in self._implausible_s.items() if now - t <= ALARM_HOLD_S)

    def update_stale(self, now: float, frame_ages_s: Sequence[float]) -> bool:
        """Take each watched frame's age (in :attr:`watched`'s order); True if the mask
        changed."""
        mask = self.stale
        for name, age_s in zip(self.watched, frame_ages_s, strict=True):
            bit = 1 << self._order.index(name)
            if age_s > self._stale_after_s[name]:
                mask |= bit
                self._fresh_since_s.pop(name, None)
            elif mask & bit:
                since = self._fresh_since_s.setdefault(name, now)
                if now - since >= self._fresh_again_after_s[name]:
                    mask &= ~bit
                    del self._fresh_since_s[name]
        changed, self.stale = mask != self.stale, mask
        return changed

    def update_alarms(self, now: float, on_inputs: bool, kernel_dropped: int) -> bool:
        """Within the hold: another node on the gateway's outputs, a second sender on an input
        (``on_inputs``), frames the kernel dropped (its running count); True if changed."""
        if kernel_dropped > self._kernel_dropped_seen:
            self._kernel_dropped_seen, self._kernel_drop_s = kernel_dropped, now
        on_outputs = now - self._second.on_outputs_s <= ALARM_HOLD_S
        kernel = now - self._kernel_drop_s <= ALARM_HOLD_S
        alarms = (
            FOREIGN_SENDER_ALARM * on_outputs
            + INPUT_CONFLICT_ALARM * on_inputs
            + KERNEL_DROPS_ALARM * kernel
        )
        changed, self.alarms = alarms != self.alarms, alarms
        return changed

    def update_per_input(self, now: float, conflicts: Iterable[str]) -> bool:
        """Per input frame: a second sender, an implausible speed; True if changed."""
        masks = (self.mask(conflicts), self.mask(self.implausible_inputs(now)))
        changed, self.per_input = masks != self.per_input, masks
        return changed
