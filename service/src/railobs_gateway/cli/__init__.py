"""``railobs-gateway``: the daemon, its live monitor and its tools, one module a command
(:mod:`railobs.cli.dispatch`).

    railobs-gateway [run] [--config gateway.toml] [-i socketcan] [-c vcan0] [-b BITRATE]
                    [--rate HZ] [--time-scale X] [--duration S] [--log-json]
    railobs-gateway monitor [--key 'railobs/**'] [--connect tcp/127.0.0.1:7447] [--duration S]
                    [--mode peer|client] [--zenoh-config ZENOH.json5]
                    [--record FILE.jsonl] [--plot FILE.png]
    railobs-gateway dashboard [--key 'railobs/**'] [--host 127.0.0.1] [--port 8050]
                    [--mode peer|client] [--connect E] [--zenoh-config Z.json5] [--window-s 30]
    railobs-gateway self-check [--config gateway.toml]
    railobs-gateway replay LOG [--config gateway.toml] [--csv ESTIMATES.csv] [--mf4 EST.mf4]
    railobs-gateway health [--config gateway.toml]
    railobs-gateway check-mapping [--config gateway.toml] [--mapping MAPPING.toml]
    railobs-gateway schema [--json] [-o FILE]

Without a command it runs the daemon (``run``): ``railobs-gateway --config F``.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from railobs.cli.dispatch import dispatch
from railobs_gateway.cli import (
    check_mapping,
    dashboard,
    health,
    monitor,
    replay,
    run,
    schema,
    self_check,
)

COMMANDS = {
    "run": run,
    "monitor": monitor,
    "dashboard": dashboard,
    "self-check": self_check,
    "replay": replay,
    "health": health,
    "check-mapping": check_mapping,
    "schema": schema,
}


def main(argv: Sequence[str] | None = None) -> int:
    description = "The gateway daemon, its live monitor and its tools."
    return dispatch("railobs-gateway", description, COMMANDS, argv, default="run")


if __name__ == "__main__":
    sys.exit(main())
