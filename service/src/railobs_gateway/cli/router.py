"""A Zenoh router for a fleet of gateways and its watchers, where no ``zenohd`` is installed.

railobs-gateway router [--config ROUTER.json5] [--listen E]... [--connect E]...

Zenoh's own router (``zenohd``) takes the same configuration file; this one is for a host
with only the Python packages. Its mode is ``router``, multicast scouting off; ``--listen``
and ``--connect`` are set over the file's endpoints (``docs/fleet.md``: two routers, each
gateway a client of both, the routers linked). It runs until SIGINT or SIGTERM.
"""

from __future__ import annotations

import argparse
import sys
import threading
from pathlib import Path

from railobs.config import ConfigError
from railobs.exit_status import EXIT_BAD_INPUT
from railobs.stopping import stop_on_signals


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", type=Path, help="Zenoh configuration file (JSON5)")
    parser.add_argument("--listen", action="append", default=[], help="endpoint (repeatable)")
    parser.add_argument("--connect", action="append", default=[], help="endpoint (repeatable)")


def run(args: argparse.Namespace) -> int:
    import zenoh

    from railobs_gateway.zenoh_session import session_config, zenoh_reason

    stop = threading.Event()
    stop_on_signals(stop, "railobs-gateway router")
    file = None if args.config is None else str(args.config)
    try:
        config = session_config("router", args.listen, args.connect, False, file)
    except ConfigError as error:
        print(f"railobs-gateway router: --config {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except zenoh.ZError as error:
        print(f"railobs-gateway router: {file}: {zenoh_reason(error)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        session = zenoh.open(config)
    except zenoh.ZError as error:
        print(f"railobs-gateway router: cannot open: {zenoh_reason(error)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    with session:
        print(f"railobs-gateway router: {session.zid()} listening", file=sys.stderr, flush=True)
        stop.wait()
    return 0
