"""A live terminal view of one gateway or a fleet, over Zenoh: ``railobs-gateway monitor``.

It subscribes to ``<key>`` (a key expression: ``railobs/**`` for every
gateway, ``railobs/rig/gear1/**`` for one) and shows, per gateway, its
status (primary observer, health, stale inputs, loop overruns and lateness,
frame counters) and each observer's latest speeds, friction coefficients,
creep forces, utilised adhesions (the friction is at least this) and learnt wheel radii.
``--record`` writes every sample it takes as JSON lines, as it takes it. The view
counts, per gateway, the samples lost (gaps in the sequence numbers of its estimates and
status: :mod:`~railobs_gateway.ledger`); ``--ledger`` writes, at the end, what was
received of each gateway's runs and what was lost, with when; ``--recover`` asks a gateway
that keeps a history (``zenoh.history_s``) for the samples a lost link kept from it;
``--plot`` draws every estimate of the last ``WINDOW_SAMPLES`` of each observer, as the
dashboard and the offline figures do (:mod:`railobs.families`). Only then does it keep a
window, of the numbers it will draw: at most ``WINDOW_KEYS`` observers'
``WINDOW_SAMPLES x (1 + 3 estimates)`` floats (10.7 MB for ekf-mu's 22 estimates).

A sample that is not what a gateway publishes (not JSON, a missing field, a
field of the wrong type, another schema version: :func:`~.payload.decode`) is
skipped and counted as malformed, never shown and never recorded: any peer can
publish on the key, and the view must survive it. Samples on other keys under
the expression are not drawn.
A sample under a ``<prefix>/<vehicle>/<unit>`` that holds no liveliness token
(no gateway runs there, or it has gone) is shown and recorded marked as such,
and counted as foreign. Which peers may publish at all is the Zenoh access
control's to say (``--zenoh-config``, ``docs/zenoh-security.md``).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import threading
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import IO, Any

import msgspec
import numpy as np
import zenoh
import zenoh.ext

from railobs.config import positive_seconds
from railobs.exit_status import EXIT_BAD_INPUT
from railobs.families import LOWER_BOUNDS, Drawable, drawable, families_of
from railobs.stopping import stop_on_signals
from railobs_gateway.keys import base_of, is_estimate, is_status, status_key
from railobs_gateway.ledger import Ledger, source_of
from railobs_gateway.payload import EstimatePayload, PayloadError, StatusPayload, decode
from railobs_gateway.zenoh_session import SessionRefusedError, follow_gateways, open_watcher

REFRESH_S = 0.5
Drawn = EstimatePayload | StatusPayload
"""The payloads the view and the plot draw."""
WINDOW_SAMPLES = 20_000
"""Samples of each observer kept for ``--plot``: memory stays bounded however long it runs."""
WINDOW_KEYS = 16
"""Observers kept for ``--plot``; a sample of another is shown, not drawn."""


class EstimateWindow:
    """One observer's last ``WINDOW_SAMPLES`` samples as the plot draws them: a ring of rows
    ``(t_s, values..., sigmas..., valid...)``, NaN where a value is null."""

    def __init__(self, names: tuple[str, ...]) -> None:
        self.names = names
        self.rows = np.empty((WINDOW_SAMPLES, 1 + 3 * len(names)))
        self.count = 0

    def add(self, payload: EstimatePayload) -> None:
        if tuple(payload.values) != self.names:
            return  # another observer's names under the same key: not this window's
        n = len(self.names)
        row = self.rows[self.count % WINDOW_SAMPLES]
        row[0] = payload.t_s
        row[1 : 1 + n] = [_nan_if_none(v) for v in payload.values.values()]
        row[1 + n : 1 + 2 * n] = [_nan_if_none(payload.std.get(k)) for k in self.names]
        row[1 + 2 * n :] = [payload.valid.get(k, False) for k in self.names]
        self.count += 1

    def ordered(self) -> np.ndarray:
        """The rows, oldest first."""
        if self.count <= WINDOW_SAMPLES:
            return self.rows[: self.count]
        split = self.count % WINDOW_SAMPLES
        return np.concatenate((self.rows[split:], self.rows[:split]))


def _nan_if_none(value: float | None) -> float:
    return math.nan if value is None else value


class Seen:
    """What was taken, by key: the latest payload per key for the view, with ``window`` a
    bounded window of each observer's numbers for the plot, each sample written to ``record``
    as it is taken; malformed ones counted, and those under no live gateway's token counted
    as foreign."""

    def __init__(self, record: IO[str] | None = None, window: bool = False) -> None:
        self.ledger = Ledger()
        self.windows: dict[str, EstimateWindow] | None = {} if window else None
        self.latest: dict[str, Drawn] = {}
        self.alive: set[str] = set()
        self.taken = 0
        self.malformed = 0
        self.foreign = 0
        self.lock = threading.Lock()
        self._record = record

    def token(self, base: str, alive: bool) -> None:
        """A gateway's liveliness token appeared (``alive``) or went."""
        with self.lock:
            if alive:
                self.alive.add(base)
            else:
                self.alive.discard(base)
            self.ledger.token(base, alive, time.monotonic())

    def take(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        try:
            payload = decode(key, sample.payload.to_bytes())
        except PayloadError:
            with self.lock:
                self.malformed += 1
            return
        if not isinstance(payload, EstimatePayload | StatusPayload):
            return  # another key under the expression: not drawn
        with self.lock:
            received_s = time.monotonic()
            live = base_of(key) in self.alive
            self.taken += 1
            self.foreign += not live
            self.latest[key] = payload
            self.ledger.take(key, payload, source_of(sample), received_s)
            if self.windows is not None and isinstance(payload, EstimatePayload):
                window = self.windows.get(key)
                if window is None and len(self.windows) < WINDOW_KEYS:
                    window = self.windows[key] = EstimateWindow(tuple(payload.values))
                if window is not None:
                    window.add(payload)
            if self._record is not None:
                line = {"received_s": received_s, "key": key, "live": live, "payload": payload}
                self._record.write(msgspec.json.encode(line).decode() + "\n")


def _number(value: Any, digits: int = 3) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def _percent(share: float | None) -> float | None:
    return None if share is None else 100.0 * share


def _with_std(value: Any, std: Any, digits: int = 3) -> str:
    """``value+-sigma``; a value flagged not valid shows as ``-`` beside its sigma."""
    return f"{_number(value, digits)}±{_number(std, digits)}"


def render(
    latest: Mapping[str, Drawn],
    alive: set[str] | None = None,
    lost: Mapping[str, int] | None = None,
) -> str:
    """The view of the latest payloads; a base not in ``alive`` (when given) is marked, and
    each base's count of samples ``lost`` (when given) shown."""
    lines = []
    bases = sorted({base_of(key) for key in latest if is_status(key) or is_estimate(key)})
    if not bases:
        return "waiting for a gateway ..."
    for base in bases:
        status = latest.get(status_key(base))
        lines.append(_status_line(base, status if isinstance(status, StatusPayload) else None,
                                  alive, None if lost is None else lost.get(base, 0)))  # fmt: skip
        for key in sorted(k for k in latest if is_estimate(k) and base_of(k) == base):
            estimate = latest[key]
            if isinstance(estimate, EstimatePayload):
                lines += _estimate_lines(estimate)
    return "\n".join(lines)


def _status_line(
    base: str, status: StatusPayload | None, alive: set[str] | None, lost: int | None
) -> str:
    mark = "" if alive is None or base in alive else "[NO LIVELINESS TOKEN: not a gateway]  "
    if status is None:
        return f"{mark}{base}  no status yet"
    lost_text = "" if lost is None else f"  lost {lost}"
    counters, loop = status.counters, status.loop
    return (
        f"{mark}{base}  primary {status.primary}  stale "
        f"{','.join(status.stale_inputs) or 'none'}  overruns {loop.overruns}  lateness "
        f"{_number(loop.last_lateness_us, 0)} us  rx {counters.received} rejected "
        f"{sum(counters.rejected.values())} tx CAN {counters.can_published} "
        f"Zenoh {counters.zenoh_published}{lost_text}"
    )


def _estimate_lines(estimate: EstimatePayload) -> list[str]:
    values, std = estimate.values, estimate.std
    speeds = [f"{n.removeprefix('omega_').removesuffix('_radps')} {_number(v, 2)}"
              for n, v in values.items() if n.endswith("_radps")]  # fmt: skip
    mu = [_with_std(v, std.get(n)) for n, v in values.items() if n.startswith("mu_")]
    forces = [_number(v, 1) for n, v in values.items() if n.startswith("creep_force_")]
    bounds = [_with_std(v, std.get(n)) for n, v in values.items() if n.startswith("adhesion_")]
    radii = [_with_std(_percent(v), _percent(std.get(n)), 2)
             for n, v in values.items() if n.startswith("radius_correction_")]  # fmt: skip
    speed = _with_std(values.get("reference_speed_mps"), std.get("reference_speed_mps"))
    lines = [
        f"  {estimate.observer} t {_number(estimate.t_s, 2)} s  health {estimate.health}  "
        f"v {speed} m/s",
        f"    speeds rad/s: {'  '.join(speeds)}",
    ]
    if mu:
        lines.append(f"    mu (- not observable): {'  '.join(mu)}")
    if forces:
        lines.append(f"    creep force N: {'  '.join(forces)}")
    if bounds:
        lines.append(f"    friction at least (utilised adhesion): {'  '.join(bounds)}")
    if radii:
        lines.append(f"    wheel radius off the model's, % (- not learnt): {'  '.join(radii)}")
    return lines


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--key", default="railobs/**", help="key expression of the gateways")
    parser.add_argument("--connect", action="append", help="Zenoh endpoint (repeatable)")
    parser.add_argument("--mode", default="peer", choices=("peer", "client"))
    parser.add_argument(
        "--zenoh-config", type=Path, help="Zenoh configuration file (TLS, authentication)"
    )
    parser.add_argument("--duration", type=positive_seconds, help="stop after this many seconds")
    parser.add_argument("--record", type=Path, help="write every sample taken (JSON lines)")
    parser.add_argument("--plot", type=Path, help="draw the estimates seen (.png)")
    parser.add_argument(
        "--ledger", type=Path, help="write what was received and lost of each gateway (.json)"
    )
    parser.add_argument("--quiet", action="store_true", help="no live view")
    parser.add_argument(
        "--recover", action="store_true",
        help="ask gateways that keep a history (zenoh.history_s) for the samples missed",
    )  # fmt: skip


def run(args: argparse.Namespace) -> int:
    files: dict[str, IO[str]] = {}
    try:
        for option in ("record", "ledger"):  # a file that cannot be written: said at start
            path = getattr(args, option)
            if path is not None:
                try:
                    files[option] = path.open("w", encoding="utf-8")
                except OSError as error:
                    print(f"railobs-gateway monitor: --{option} {path}: {error.strerror}",
                          file=sys.stderr)  # fmt: skip
                    return EXIT_BAD_INPUT
        seen = Seen(files.get("record"), window=args.plot is not None)
        status = _monitor(args, seen)
        if "ledger" in files:
            json.dump(seen.ledger.summary(), files["ledger"])
        return status
    finally:
        for file in files.values():
            file.close()


def _monitor(args: argparse.Namespace, seen: Seen) -> int:
    stop = threading.Event()
    stop_on_signals(stop, "railobs-gateway monitor")
    interactive = sys.stdout.isatty()
    try:
        session = open_watcher(args.mode, args.connect, args.zenoh_config)
    except SessionRefusedError as refused:
        print(f"railobs-gateway monitor: {refused}", file=sys.stderr)
        return EXIT_BAD_INPUT
    with session:
        tokens = follow_gateways(session, args.key, seen.token)
        subscriber = _subscribe(session, args.key, seen.take, args.recover)
        started = time.monotonic()
        while not stop.wait(REFRESH_S if interactive else 1.0):
            if args.duration is not None and time.monotonic() - started >= args.duration:
                break
            if not args.quiet:
                with seen.lock:
                    view = render(dict(seen.latest), set(seen.alive), seen.ledger.lost_by_gateway())
                    malformed = seen.malformed
                print(("\x1b[H\x1b[2J" if interactive else "") + view
                      + (f"\n(malformed samples skipped: {malformed})" if malformed else ""),
                      flush=True)  # fmt: skip
        subscriber.undeclare()
        tokens.undeclare()
    with seen.lock:
        keys = len(seen.latest)
        lost = sum(seen.ledger.lost_by_gateway().values())
        print(f"monitor: {seen.taken} samples from {keys} keys, {lost} lost (gaps in seq), "
              f"{seen.malformed} malformed skipped, {seen.foreign} foreign (no liveliness token)",
              file=sys.stderr)  # fmt: skip
        windows = {k: (w.names, w.ordered().copy()) for k, w in (seen.windows or {}).items()}
    if args.plot is not None:
        plot(windows, args.plot)
    return 0


def _subscribe(
    session: zenoh.Session, key: str, take: Callable[[zenoh.Sample], None], recover: bool
) -> Any:
    """A subscriber to ``key``; with ``recover`` an advanced one that asks each gateway keeping
    a history for the samples it missed (Zenoh's recovery on the publishers' heartbeats)."""
    if not recover:
        return session.declare_subscriber(key, take)
    recovery = zenoh.ext.RecoveryConfig(periodic_queries=None, heartbeat=True)
    return zenoh.ext.declare_advanced_subscriber(
        session, key, take, recovery=recovery, subscriber_detection=True
    )


def plot(windows: Mapping[str, tuple[tuple[str, ...], np.ndarray]], path: Path) -> None:
    """Each observer's window, a panel a family of estimates: solid where valid, in its
    ±2 sigma band, and a bar along the panel's foot where not valid."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels: dict[str, list[tuple[str, str, Drawable]]] = {}
    times: dict[str, np.ndarray] = {}
    for key, (names, rows) in windows.items():
        n = len(names)
        times[key] = t = rows[:, 0]
        for family, members in families_of(names):
            for name in members:
                k = names.index(name)
                shown = drawable(t, rows[:, 1 + k], rows[:, 1 + n + k], rows[:, 1 + 2 * n + k] > 0)
                panels.setdefault(family.title, []).append((key, name, shown))
    figure, axes = plt.subplots(
        max(len(panels), 1), 1, figsize=(10, 2.4 * max(len(panels), 1) + 0.6), sharex=True,
        squeeze=False, constrained_layout=True,
    )  # fmt: skip
    figure.suptitle("what the monitor saw: solid where valid, ±2σ band; bars: not valid")
    for axis, (title, series) in zip(axes[:, 0], panels.items(), strict=False):
        for row, (key, name, shown) in enumerate(series):
            t = times[key]
            style = "--" if name.startswith(LOWER_BOUNDS) else "-"
            (line,) = axis.plot(t, shown.line, style, label=f"{key} {name}", linewidth=0.8)
            axis.fill_between(t, shown.low, shown.high, color=line.get_color(), alpha=0.2, lw=0)
            bars = [(start, max(end - start, 1e-9)) for start, end in shown.not_valid]
            axis.broken_barh(bars, (row * 0.025, 0.02), color=line.get_color(),
                             transform=axis.get_xaxis_transform())  # fmt: skip
        axis.set_title(title, fontsize=9, loc="left")
        axis.legend(fontsize=6, loc="center left", bbox_to_anchor=(1.0, 0.5))
    axes[-1, 0].set_xlabel("gateway time, s")
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=110)
    plt.close(figure)
