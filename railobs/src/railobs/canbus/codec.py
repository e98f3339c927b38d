"""Frames to typed readings and estimates to frames, compiled once from the DBC.

Decoding is all or nothing. A frame is checked, in this order, for a known id,
its DBC length, its checksum, every signal's DBC range and its rolling
counter; the first failure rejects the whole frame with a :class:`Reject`
reason, and the caller counts it. A frame that passes becomes a
:class:`Reading` of channel values (the plant's channel names, through a
:class:`~railobs.canbus.channels.ChannelMap`), so nothing downstream sees a
signal name.

A frame that fails a check before the counter's leaves the sequence as it
was: a corrupt frame injected amid a sender's does not break that sender's.
The rolling counter must advance by one modulo 16. A repeat is rejected; a
jump is rejected too (the frames in between were lost, and this one may be a
stray) and the receiver resynchronises on it, so the next in-sequence frame
passes. After a silence of :data:`RESYNC_CYCLES` cycle times (a sender that
restarted) the next frame starts a new sequence.

Encoding is strict too: a value that is missing, non-finite or outside its
signal's range raises :class:`EncodeError`. Estimates go through
:class:`EstimateEncoder`, which sends an unusable value as 0 with its
``...Valid`` flag cleared, so that no NaN and no clipped number reaches the bus,
and each value's standard deviation in its ``...Std`` signal: the top code
(``NotObservable`` in the DBC) where the observer cannot say (infinite, or no
such estimate), the code below it for "this or more".
"""

from __future__ import annotations

import enum
import math
import sys
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from cantools.database.can import Database, Message, Signal
from cantools.database.errors import DecodeError

from railobs.canbus.channels import ChannelMap, Conversion
from railobs.canbus.database import VALID_SUFFIX
from railobs.canbus.layout import FrameLayout
from railobs.canbus.multiplex import pages_of
from railobs.canbus.protection import RAILOBS, Protection

RESYNC_CYCLES = 10
EVENT_RESYNC_S = 1.0
"""Silence after which an event frame's counter starts a new sequence."""


def signal_range(signal: Signal) -> tuple[float, float]:
    """The signal's physical ``[minimum, maximum]`` from the DBC; an open side is infinite."""
    return (
        -math.inf if signal.minimum is None else float(signal.minimum),
        math.inf if signal.maximum is None else float(signal.maximum),
    )


def encodable_range(signal: Signal) -> tuple[float, float]:
    """What ``signal`` can carry: its DBC range, widened as cantools' own check widens it
    (by a millionth of a step: ``255 * 0.005`` is 1.2750000000000001), within what its raw
    bits can hold (``raw * scale + offset`` over the raw values of its length and sign,
    widened by a quarter of a step, which still rounds to the end's raw value; a float
    signal's bits hold any float)."""
    low, high = signal_range(signal)
    scale, offset = float(signal.scale), float(signal.offset)
    low, high = low - abs(scale) * 1e-6, high + abs(scale) * 1e-6
    if signal.is_float:
        return low, high
    bits = signal.length
    raw_low, raw_high = (
        (-(2 ** (bits - 1)), 2 ** (bits - 1) - 1) if signal.is_signed else (0, 2**bits - 1)
    )
    ends = (raw_low * scale + offset, raw_high * scale + offset)
    quarter_step = abs(scale) / 4.0
    return max(low, min(ends) - quarter_step), min(high, max(ends) + quarter_step)


def _decoded_range(signal: Signal) -> tuple[float, float]:
    """The range a decoded value (``raw * scale + offset`` in floating point) must lie in: the
    DBC's, widened by half a scale step, so that a raw value at the DBC's limit passes
    (``255 * 0.01`` is 2.5500000000000003) and one a step beyond it does not."""
    low, high = signal_range(signal)
    half_step = abs(float(signal.scale)) / 2.0
    return low - half_step, high + half_step


class Reject(enum.Enum):
    """Why a frame was rejected; the value is the name counters and logs use."""

    NOT_A_DATA_FRAME = "not-a-data-frame"
    UNKNOWN_ID = "unknown-id"
    WRONG_LENGTH = "wrong-length"
    BAD_CHECKSUM = "bad-checksum"
    COUNTER_REPEAT = "counter-repeat"
    COUNTER_JUMP = "counter-jump"
    OUT_OF_RANGE = "out-of-range"


class EncodeError(ValueError):
    """A value that the DBC cannot carry (missing, non-finite or out of range)."""


@dataclass(frozen=True, slots=True)
class Reading:
    """One accepted frame: its channels' values at the frame's time."""

    frame: str
    """The frame's DBC name."""
    time_s: float
    channels: tuple[str, ...]
    values: tuple[float, ...]


@dataclass(frozen=True, slots=True)
class Rejection:
    reason: Reject
    frame: str | None
    """The frame's DBC name, when its id is known."""
    detail: str


@dataclass
class _Sequence:
    last_counter: int | None = None
    last_time_s: float = -math.inf


@dataclass(frozen=True)
class _RxPage:
    """What one page of a frame (:mod:`railobs.canbus.multiplex`; a plain frame has one)
    carries: the signals to range-check and the channels to read."""

    ranges: tuple[tuple[str, float, float], ...]
    channel_signals: tuple[str, ...]
    channels: tuple[str, ...]
    conversions: tuple[Conversion, ...]
    """Each channel signal's value to its channel's (the mapping's unit and scale)."""
    missing: tuple[tuple[str, tuple[float, ...], float], ...] = ()
    """Each signal with "not available" or "error" codes: the codes as decoded values, and
    half its scale (how near a decoded value is to a code)."""


@dataclass(frozen=True)
class _RxFrame:
    message: Message
    layout: FrameLayout
    resync_s: float
    protection: Protection
    multiplexer: str | None
    """The signal whose value says which page arrived; None for a plain frame."""
    pages: Mapping[int, _RxPage]
    """By the multiplexer's value (a plain frame's one page: 0)."""


def _rx_page(message: Message, signals: Sequence[str], channel_map: ChannelMap) -> _RxPage:
    mapped = [
        (signal, channel_map.inputs[(message.name, signal)])
        for signal in signals
        if (message.name, signal) in channel_map.inputs
    ]
    coded = {
        s.name: s for s in message.signals if (message.name, s.name) in channel_map.missing_codes
    }
    return _RxPage(
        ranges=tuple(
            (s.name, *_decoded_range(s))
            for s in message.signals
            if s.name in signals and s.minimum is not None and s.maximum is not None
        ),
        channel_signals=tuple(signal for signal, _ in mapped),
        channels=tuple(channel for _, channel in mapped),
        conversions=tuple(channel_map.conversion((message.name, s)) for s, _ in mapped),
        missing=tuple(
            (
                name,
                tuple(
                    float(code) * float(signal.scale) + float(signal.offset)
                    for code in channel_map.missing_codes[(message.name, name)]
                ),
                abs(float(signal.scale)) / 2.0,
            )
            for name, signal in coded.items()
            if name in signals
        ),
    )


def _coded(page: _RxPage, decoded: Mapping[str, float]) -> tuple[str, ...]:
    """The signals of ``page`` that carry a "not available" or "error" code."""
    return tuple(
        name
        for name, codes, near in page.missing
        if any(abs(float(decoded[name]) - code) <= near for code in codes)
    )


def _read(
    page: _RxPage, decoded: Mapping[str, float], missing: tuple[str, ...]
) -> tuple[tuple[str, ...], tuple[float, ...]]:
    """The channels ``page`` carries and their values, but those ``missing``."""
    if not missing:  # every frame but one with a code: no filtering
        return page.channels, tuple(
            conversion.to_channel(float(decoded[signal]))
            for signal, conversion in zip(page.channel_signals, page.conversions, strict=True)
        )
    pairs = [
        (channel, conversion.to_channel(float(decoded[signal])))
        for signal, channel, conversion in zip(
            page.channel_signals, page.channels, page.conversions, strict=True
        )
        if signal not in missing
    ]
    return tuple(c for c, _ in pairs), tuple(v for _, v in pairs)


class FrameDecoder:
    """Decodes the frames a channel map names into readings; one instance per receiver."""

    def __init__(self, database: Database, channel_map: ChannelMap) -> None:
        self._frames: dict[tuple[int, bool], _RxFrame] = {}
        for message in database.messages:
            cycle_s = (message.cycle_time or 0) / 1000.0
            pages = pages_of(message)
            self._frames[(message.frame_id, bool(message.is_extended_frame))] = _RxFrame(
                message=message,
                layout=FrameLayout(message),
                resync_s=RESYNC_CYCLES * cycle_s if cycle_s else EVENT_RESYNC_S,
                protection=channel_map.protection(message.name),
                multiplexer=next(iter(pages[0].selector), None),
                pages={
                    next(iter(page.selector.values()), 0): _rx_page(
                        message, (*page.selector, *page.signals), channel_map
                    )
                    for page in pages
                },
            )
        self._sequences = {key: _Sequence() for key in self._frames}

    def decode(
        self, frame_id: int, data: bytes, time_s: float, extended: bool = False
    ) -> Reading | Rejection:
        """Check and decode one frame received at ``time_s`` (seconds, any monotonic origin);
        ``extended``: a 29-bit id (an 11-bit one is another frame, even with the same number)."""
        frame = self._frames.get((frame_id, extended))
        if frame is None:
            kind = "extended id" if extended else "id"
            return Rejection(Reject.UNKNOWN_ID, None, f"{kind} 0x{frame_id:03X} is not in the DBC")
        message = frame.message
        if len(data) != message.length:
            return Rejection(
                Reject.WRONG_LENGTH,
                message.name,
                f"{len(data)} bytes, the DBC says {message.length}",
            )
        protection = frame.protection
        expected = protection.expected(frame_id, data, extended)
        if expected is not None and data[protection.checksum_byte] != expected:
            return Rejection(
                Reject.BAD_CHECKSUM,
                message.name,
                f"checksum 0x{data[protection.checksum_byte]:02X}, computed 0x{expected:02X}",
            )
        try:
            decoded = frame.layout.unpack(data)
        except DecodeError as error:  # a multiplexer value the DBC does not define
            return Rejection(Reject.OUT_OF_RANGE, message.name, str(error))
        page = frame.pages[0 if frame.multiplexer is None else int(decoded[frame.multiplexer])]
        missing = _coded(page, decoded) if page.missing else ()
        for name, low, high in page.ranges:
            value = float(decoded[name])
            if not low <= value <= high and name not in missing:
                if protection.counter is not None:  # the sender's own, in its sequence: the
                    # next good frame follows it (a foreign one leaves the sequence alone)
                    self._follow(frame, int(decoded[protection.counter]), time_s)
                return Rejection(
                    Reject.OUT_OF_RANGE,
                    message.name,
                    f"{name} = {value:g} outside [{low:g}, {high:g}]",
                )
        if protection.counter is not None:
            rejection = self._check_sequence(frame, int(decoded[protection.counter]), time_s)
            if rejection is not None:
                return rejection
        return Reading(
            message.name,
            time_s,
            *_read(page, decoded, missing),
        )

    def _follow(self, frame: _RxFrame, counter: int, time_s: float) -> None:
        """Take ``counter`` as the sequence's last where it follows it: a frame refused for
        its values, but its sender's, in order, must not make the next one a jump."""
        sequence = self._sequences[(frame.message.frame_id, bool(frame.message.is_extended_frame))]
        previous = sequence.last_counter
        if previous is not None:
            step = (counter - previous) % frame.protection.counter_modulus
            if 1 <= step <= frame.protection.max_delta_counter:
                sequence.last_counter, sequence.last_time_s = counter, time_s

    def _check_sequence(self, frame: _RxFrame, counter: int, time_s: float) -> Rejection | None:
        sequence = self._sequences[(frame.message.frame_id, bool(frame.message.is_extended_frame))]
        previous, silent_s = sequence.last_counter, time_s - sequence.last_time_s
        sequence.last_counter, sequence.last_time_s = counter, time_s
        if previous is None or silent_s > frame.resync_s:
            return None
        protection = frame.protection
        step = (counter - previous) % protection.counter_modulus
        if step == 0:
            return Rejection(Reject.COUNTER_REPEAT, frame.message.name, f"counter {counter} again")
        if step > protection.max_delta_counter:
            return Rejection(
                Reject.COUNTER_JUMP,
                frame.message.name,
                f"counter {counter} after {previous}",
            )
        return None


@dataclass(frozen=True)
class _TxLayout:
    """What :meth:`FrameEncoder.encode` needs of a frame, looked up once."""

    layout: FrameLayout
    ranges: Mapping[str, tuple[float, float]]
    """Each signal's :func:`encodable_range`, an infinite end as the largest float: a value
    within it is then finite too."""
    protection: Protection
    owned: Mapping[str, float]
    """The protection's signals, 0 until they are set (counter and checksum)."""
    frame_id: int
    extended: bool


_LARGEST = sys.float_info.max


class FrameEncoder:
    """Encodes frames by DBC name with their rolling counter and checksum; one per sender."""

    def __init__(
        self, database: Database, protections: Mapping[str, Protection] | None = None
    ) -> None:
        """``protections``: frame name to its end-to-end protection (default: railobs')."""
        self._database = database
        self._protections = protections or {}
        self._counters: dict[str, int] = {}
        self._frames: dict[str, _TxLayout] = {}

    def message(self, name: str) -> Message:
        return self._database.get_message_by_name(name)

    def encode(self, name: str, values: Mapping[str, float]) -> tuple[int, bytes]:
        """``(frame id, data)`` of frame ``name`` carrying ``values`` (every payload signal).

        Each value is checked here against what its signal can carry (:func:`encodable_range`),
        or is one of its value table's codes, as cantools' own check (``strict``) would; then
        packed unchecked (:class:`~railobs.canbus.layout.FrameLayout`): cantools' checks and codec
        walk took three quarters of a frame's encoding, and the gateway encodes a dozen frames
        in one tick."""
        frame = self._frames.get(name)
        if frame is None:
            frame = self._frames[name] = self._prepared(name)
        ranges = frame.ranges
        for signal, value in values.items():
            low, high = ranges.get(signal, _NO_RANGE)
            if not low <= value <= high:  # NaN and infinity too
                _check_outside(name, frame.layout, signal, value, low, high)
        protection = frame.protection
        counter = self._counters.get(name, 0)
        carried = {**values, **frame.owned}
        if protection.counter is not None:
            carried[protection.counter] = counter
        try:
            data = frame.layout.pack(carried)
        except Exception as error:  # a signal left out (KeyError), a code its bits cannot hold
            raise EncodeError(f"{name}: {error!r}") from error
        if protection.counter is not None:
            self._counters[name] = (counter + 1) % protection.counter_modulus
        return frame.frame_id, protection.signed(frame.frame_id, data, frame.extended)

    def _prepared(self, name: str) -> _TxLayout:
        message = self.message(name)
        protection = self._protections.get(name, RAILOBS)
        return _TxLayout(
            layout=FrameLayout(message),
            ranges={
                s.name: (max(low, -_LARGEST), min(high, _LARGEST))
                for s in message.signals
                for low, high in (encodable_range(s),)
            },
            protection=protection,
            owned=dict.fromkeys(protection.signals, 0),
            frame_id=message.frame_id,
            extended=bool(message.is_extended_frame),
        )


_NO_RANGE = (math.nan, math.nan)
"""A signal the frame does not have: no value is within it."""


def _check_outside(
    name: str, layout: FrameLayout, signal: str, value: float, low: float, high: float
) -> None:
    """Raise for ``value`` of ``name.signal`` outside ``[low, high]``, unless it is one of the
    signal's value-table codes."""
    if not math.isfinite(value):
        raise EncodeError(f"{name}.{signal}: {value} is not a number the bus can carry")
    if not _is_code(layout, signal, value):
        raise EncodeError(f"{name}.{signal}: {value} is outside [{low}, {high}]")


def _is_code(layout: FrameLayout, signal: str, value: float) -> bool:
    """Whether ``value`` is one of ``signal``'s value-table codes (which may lie outside its
    range, as cantools allows)."""
    codes = layout.codes.get(signal)
    return codes is not None and layout.raw(signal, value) in codes


def spare_signals(
    message: Message, channel_map: ChannelMap, page: Collection[str] | None = None
) -> list[Signal]:
    """The signals of an output frame (of its ``page``'s signals, where given) that are
    neither an estimate slot (a signal with its ``Valid`` sibling), such a sibling, nor the
    protection's."""
    names = {s.name for s in message.signals if page is None or s.name in page}
    slots = {n for n in names if f"{n}{VALID_SUFFIX}" in names}
    taken = (
        slots
        | {f"{n}{VALID_SUFFIX}" for n in slots}
        | set(channel_map.protection(message.name).signals)
    )
    return [s for s in message.signals if s.name in names and s.name not in taken]


def default_value(signal: Signal) -> float:
    """What a spare signal carries: its DBC initial value (``GenSigStartValue``), else 0
    where its range holds 0, else its minimum."""
    if signal.raw_initial is not None:
        return float(signal.raw_initial) * float(signal.scale) + float(signal.offset)
    low = signal.minimum if signal.minimum is not None else 0.0
    high = signal.maximum if signal.maximum is not None else 0.0
    return 0.0 if low <= 0.0 <= high else float(low)


@dataclass(frozen=True)
class _TxFrame:
    name: str
    positions: tuple[int, ...]
    """For each signal below, the estimate's index; -1 where the plant has no such estimate."""
    signals: tuple[str, ...]
    ranges: tuple[tuple[float, float], ...]
    conversions: tuple[Conversion, ...]
    """Each signal's channel value to the signal's (the mapping's, inverted)."""
    defaults: Mapping[str, float]
    """What each spare signal carries (:func:`spare_signals`), and the multiplexer's value
    of a multiplexed frame's page."""


@dataclass(frozen=True)
class _StdFrame:
    name: str
    positions: tuple[int, ...]
    """For each signal below, the estimate's index; -1 where the plant has no such estimate."""
    signals: tuple[str, ...]
    not_observable: tuple[float, ...]
    """The top code's physical value: the signal's maximum."""
    at_least: tuple[float, ...]
    """The code below it: this standard deviation or more."""
    factors: tuple[float, ...]
    """Each value signal's ``|factor|``: a standard deviation in the channel's unit over it
    is the signal's."""


def _estimate_positions(
    outputs: Mapping[str, tuple[str, str]], estimate_names: Sequence[str]
) -> dict[str, dict[str, int]]:
    """Frame to signal to the index of the estimate it carries."""
    by_frame: dict[str, dict[str, int]] = {}
    for index, name in enumerate(estimate_names):
        target = outputs.get(name)
        if target is not None:
            by_frame.setdefault(target[0], {})[target[1]] = index
    return by_frame


class EstimateEncoder:
    """An observer's estimates and their standard deviations to the gateway's output frames.

    A value the observer flags invalid, a non-finite value or one outside its
    signal's range goes out as 0 with its valid flag cleared; a spare signal (no estimate
    slot) as its DBC initial value. A multiplexed frame goes a page each time it is due,
    in the DBC's order (each page refreshed every cycle time times the pages, as the rig
    sends its multiplexed inputs). A standard
    deviation goes out as it is up to its signal's last code but one, as that
    code ("this or more") beyond it, and as the top code (``NotObservable``)
    when it is infinite or the plant has no such estimate.
    """

    def __init__(
        self, encoder: FrameEncoder, channel_map: ChannelMap, estimate_names: Sequence[str]
    ) -> None:
        self._encoder = encoder
        self._frames: list[tuple[str, list[_TxFrame]]] = []
        """Each value frame's pages (a plain frame's one), sent in turn, one each time."""
        self._next_page: dict[str, int] = {}
        for frame_name, used in _estimate_positions(channel_map.outputs, estimate_names).items():
            message = encoder.message(frame_name)
            pages = []
            for page in pages_of(message):
                names = set(page.signals)
                flagged = [
                    s
                    for s in message.signals
                    if s.name in names and f"{s.name}{VALID_SUFFIX}" in names
                ]
                spare = spare_signals(message, channel_map, names)
                pages.append(
                    _TxFrame(
                        name=frame_name,
                        positions=tuple(used.get(s.name, -1) for s in flagged),
                        signals=tuple(s.name for s in flagged),
                        ranges=tuple(signal_range(s) for s in flagged),
                        conversions=tuple(
                            channel_map.conversion((frame_name, s.name)) for s in flagged
                        ),
                        defaults={
                            **{s.name: default_value(s) for s in spare},
                            **{k: float(v) for k, v in page.selector.items()},
                        },
                    )
                )
            self._frames.append((frame_name, pages))
        self._std_frames = []
        std_outputs = channel_map.std_outputs
        value_signal = {std: channel_map.outputs[name] for name, std in std_outputs.items()}
        for frame_name, used in _estimate_positions(std_outputs, estimate_names).items():
            message = encoder.message(frame_name)
            owned = channel_map.protection(frame_name).signals
            carried = [s for s in message.signals if s.name not in owned]
            factors = []
            for s in carried:
                of = value_signal.get((frame_name, s.name))
                factors.append(abs(channel_map.conversion(of).factor) if of else 1.0)
            self._std_frames.append(
                _StdFrame(
                    name=frame_name,
                    positions=tuple(used.get(s.name, -1) for s in carried),
                    signals=tuple(s.name for s in carried),
                    not_observable=tuple(signal_range(s)[1] for s in carried),
                    at_least=tuple(signal_range(s)[1] - float(s.scale) for s in carried),
                    factors=tuple(factors),
                )
            )
        self.frame_names: tuple[str, ...] = tuple(name for name, _ in self._frames) + tuple(
            f.name for f in self._std_frames
        )
        """Every output frame's name, value frames first."""

    def encode(
        self,
        values: np.ndarray,
        valid: np.ndarray,
        std: np.ndarray,
        only: Collection[str] | None = None,
    ) -> list[tuple[int, bytes]]:
        """The output frames (all, or those named in ``only``) for one step's ``values``,
        ``valid`` and ``std`` (estimate order). Only what is encoded advances its frame's
        counter."""
        frames = self._value_frames(values.tolist(), valid.tolist(), only)
        sigmas = std.tolist()  # plain floats: indexing an array a value at a time costs more
        for frame in self._std_frames:
            if only is not None and frame.name not in only:
                continue
            payload = {}
            for signal, position, top, below_top, factor in zip(
                frame.signals,
                frame.positions,
                frame.not_observable,
                frame.at_least,
                frame.factors,
                strict=True,
            ):
                sigma = sigmas[position] / factor if position >= 0 else math.inf
                payload[signal] = min(max(sigma, 0.0), below_top) if math.isfinite(sigma) else top
            frames.append(self._encoder.encode(frame.name, payload))
        return frames

    def _value_frames(
        self, values: list[float], valid: list[bool], only: Collection[str] | None
    ) -> list[tuple[int, bytes]]:
        frames = []
        for name, pages in self._frames:
            if only is not None and name not in only:
                continue
            page = self._next_page.get(name, 0)
            frame = pages[page]
            if len(pages) > 1:
                self._next_page[name] = (page + 1) % len(pages)
            payload: dict[str, float] = dict(frame.defaults)
            for signal, position, (low, high), conversion in zip(
                frame.signals, frame.positions, frame.ranges, frame.conversions, strict=True
            ):
                value = conversion.to_signal(values[position]) if position >= 0 else math.nan
                usable = position >= 0 and valid[position] and low <= value <= high
                payload[signal] = value if usable else 0.0
                payload[f"{signal}{VALID_SUFFIX}"] = 1.0 if usable else 0.0
            frames.append(self._encoder.encode(frame.name, payload))
        return frames
