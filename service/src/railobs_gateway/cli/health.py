"""Exit 0 if the gateway a config describes answers its Zenoh queryable: a health check.

railobs-gateway health [--config gateway.toml] [--timeout S]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from railobs.config import ConfigError
from railobs.exit_status import EXIT_BAD_INPUT
from railobs_gateway.config import load_config
from railobs_gateway.keys import info_key
from railobs_gateway.payload import InfoPayload, PayloadError, decode


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", type=Path)
    parser.add_argument("--timeout", type=float, default=3.0)


def run(args: argparse.Namespace) -> int:
    import zenoh

    from railobs_gateway.zenoh_session import session_config, zenoh_reason

    try:
        config = load_config(args.config)
    except (ConfigError, OSError) as error:
        print(f"railobs-gateway health: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    endpoints = [*config.zenoh.listen, *config.zenoh.connect]
    key = info_key(config.zenoh.base_key)
    try:
        zenoh_config = session_config("client", [], endpoints, False, config.zenoh.config_file)
        # The gateway's access control is for the links it accepts; on this outbound client
        # it would refuse the check's own query.
        zenoh_config.insert_json5("access_control/enabled", "false")
        with zenoh.open(zenoh_config) as session:
            # The first answer will do: the query's end can take until the timeout.
            answers = (r.ok for r in session.get(key, timeout=args.timeout) if r.ok is not None)
            answer = next(answers, None)
    except zenoh.ZError as error:
        print(f"railobs-gateway health: {zenoh_reason(error)}", file=sys.stderr)
        return 1
    if answer is None:
        print(f"railobs-gateway health: no answer on {key}", file=sys.stderr)
        return 1
    try:
        info = decode(key, answer.payload.to_bytes())
    except PayloadError as error:
        print(f"railobs-gateway health: {key} answered what no gateway does: {error}",
              file=sys.stderr)  # fmt: skip
        return 1
    assert isinstance(info, InfoPayload)  # decode's type for an info key
    status = info.status
    print(f"railobs-gateway health: ok, {status.counters.ticks} ticks, primary {status.primary}")
    return 0
