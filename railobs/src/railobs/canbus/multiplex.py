"""A frame's pages: what one instance of it carries, for multiplexed frames as for plain ones.

A multiplexed frame (``SG_ Page M`` and ``SG_ Speed m0`` in the DBC) carries on each
instance the frame's plain signals and the signals of one value of its multiplexer:
a page. A sender sends its pages in turn, one a cycle, so each page's signals are
refreshed every ``cycle * pages``; a receiver reads only the page that arrived
(cantools decodes it so). A plain frame is one page with no multiplexer. One
multiplexer per frame, not nested, is what railobs reads.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any


class MultiplexError(ValueError):
    """A frame multiplexed more deeply than one multiplexer of plain signals."""


@dataclass(frozen=True)
class Page:
    selector: Mapping[str, int]
    """The multiplexer signal and its value for this page; empty for a plain frame."""
    signals: tuple[str, ...]
    """The payload signals this page carries (the multiplexer not among them)."""


def pages_of(message: Any) -> tuple[Page, ...]:
    """``message``'s pages (a cantools ``Message``), in the DBC's multiplexer order."""
    plain = [s for s in message.signal_tree if isinstance(s, str)]
    multiplexers = [s for s in message.signal_tree if not isinstance(s, str)]
    if not multiplexers:
        return (Page({}, tuple(plain)),)
    if len(multiplexers) > 1 or len(multiplexers[0]) != 1:
        raise MultiplexError(f"{message.name} has more than one multiplexer")
    ((multiplexer, branches),) = multiplexers[0].items()
    pages = []
    for value, branch in sorted(branches.items()):
        if not all(isinstance(s, str) for s in branch):
            raise MultiplexError(f"{message.name} is multiplexed within a multiplexed page")
        pages.append(Page({multiplexer: int(value)}, (*plain, *branch)))
    return tuple(pages)


def page_count(message: Any) -> int:
    """How many instances it takes to refresh every signal of ``message``."""
    return len(pages_of(message))
