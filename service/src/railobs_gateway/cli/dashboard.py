"""A live view of one gateway or a fleet in a browser, over Zenoh: ``railobs-gateway dashboard``.

    railobs-gateway dashboard [--key 'railobs/**'] [--host 127.0.0.1] [--port 8050]
                              [--mode peer|client] [--connect E] [--zenoh-config Z.json5]
                              [--window-s 30] [--duration S]

It subscribes to ``--key`` as the terminal monitor does (the same session settings, TLS and
access control through ``--zenoh-config``), and serves a page at ``http://HOST:PORT/`` that
plots what it hears (:mod:`railobs_gateway.dashboard`). It binds to loopback unless ``--host``
says otherwise; the page has no authentication of its own (``docs/dashboard.md``). Port 0
takes a free port; the URL it serves is the first line it prints.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import ipaddress
import signal
import sys
import time
from pathlib import Path

import zenoh

from railobs.config import positive_seconds
from railobs.exit_status import EXIT_BAD_INPUT
from railobs_gateway.ledger import source_of
from railobs_gateway.zenoh_session import SessionRefusedError, follow_gateways, open_watcher

NEEDS = "the dashboard needs aiohttp: pip install 'railobs-gateway[dashboard]'"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--key", default="railobs/**", help="key expression of the gateways")
    parser.add_argument("--host", default="127.0.0.1", help="address to serve on (loopback)")
    parser.add_argument("--port", type=int, default=8050, help="port to serve on (0: any)")
    parser.add_argument("--connect", action="append", help="Zenoh endpoint (repeatable)")
    parser.add_argument("--mode", default="peer", choices=("peer", "client"))
    parser.add_argument(
        "--zenoh-config", type=Path, help="Zenoh configuration file (TLS, authentication)"
    )
    parser.add_argument(
        "--window-s", type=positive_seconds, default=30.0, help="seconds each plot shows"
    )
    parser.add_argument("--duration", type=positive_seconds, help="stop after this many seconds")


def run(args: argparse.Namespace) -> int:
    try:
        import aiohttp  # noqa: F401
    except ImportError:
        print(f"railobs-gateway dashboard: {NEEDS}", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        session = open_watcher(args.mode, args.connect, args.zenoh_config)
    except SessionRefusedError as refused:
        print(f"railobs-gateway dashboard: {refused}", file=sys.stderr)
        return EXIT_BAD_INPUT
    with session:
        return asyncio.run(_serve(args, session))


async def _serve(args: argparse.Namespace, session: zenoh.Session) -> int:
    from aiohttp import web

    from railobs_gateway.dashboard.server import Dashboard

    dashboard = Dashboard(args.window_s)
    fleet = dashboard.fleet
    tokens = follow_gateways(session, args.key, fleet.token)
    subscriber = session.declare_subscriber(
        args.key,
        lambda s: fleet.take(str(s.key_expr), s.payload.to_bytes(), time.monotonic(), source_of(s)),
    )
    runner = web.AppRunner(dashboard.app(), access_log=None)
    await runner.setup()
    try:
        site = web.TCPSite(runner, args.host, args.port)
        await site.start()
    except OSError as error:
        await runner.cleanup()
        print(f"railobs-gateway dashboard: cannot serve on {args.host}:{args.port}: "
              f"{error.strerror}", file=sys.stderr)  # fmt: skip
        return EXIT_BAD_INPUT
    host, port = runner.addresses[0][:2]
    print(f"dashboard: http://{_url_host(host)}:{port}/ (Zenoh key {args.key})", flush=True)
    if not _is_loopback(args.host):
        print(f"railobs-gateway dashboard: serving beyond loopback on {args.host}: anyone who "
              "reaches it sees every estimate; the page has no authentication "
              "(docs/dashboard.md)", file=sys.stderr)  # fmt: skip
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for signum in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(signum, stop.set)
    broadcaster = asyncio.create_task(dashboard.broadcast_forever())
    with contextlib.suppress(TimeoutError):
        await asyncio.wait_for(stop.wait(), args.duration)
    broadcaster.cancel()
    await runner.cleanup()
    subscriber.undeclare()
    tokens.undeclare()
    print(f"dashboard: {fleet.taken} samples from {len(fleet.gateways)} gateways, "
          f"{fleet.malformed} malformed skipped, {fleet.foreign} foreign (no liveliness "
          f"token), {fleet.over_limits} over the limits, {dashboard.browser_drops} frames "
          "dropped for slow browsers", file=sys.stderr)  # fmt: skip
    return 0


def _is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _url_host(host: str) -> str:
    return f"[{host}]" if ":" in host else host
