"""``railobs-gateway``: the daemon, its live monitor and its tools, one module a command
(:mod:`railobs.cli.dispatch`).

    railobs-gateway [run] [--config gateway.toml] [-i socketcan] [-c vcan0] [-b BITRATE]
                    [--rate HZ] [--time-scale X] [--duration S] [--log-json]
    railobs-gateway monitor [--key 'railobs/**'] [--connect tcp/127.0.0.1:7447] [--duration S]
                    [--mode peer|client] [--zenoh-config ZENOH.json5]
                    [--record FILE.jsonl] [--plot FILE.png]
    railobs-gateway dashboard [--key 'railobs/**'] [--host 127.0.0.1] [--port 8050]
                    [--mode peer|client] [--connect E] [--zenoh-config Z.json5] [--window-s 30]
    railobs-gateway router [--config ROUTER.json5] [--listen E]... [--connect E]...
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

COMMANDS = {
    "run": "railobs_gateway.cli.run",
    "monitor": "railobs_gateway.cli.monitor",
    "dashboard": "railobs_gateway.cli.dashboard",
    "router": "railobs_gateway.cli.router",
    "self-check": "railobs_gateway.cli.self_check",
    "replay": "railobs_gateway.cli.replay",
    "health": "railobs_gateway.cli.health",
    "check-mapping": "railobs_gateway.cli.check_mapping",
    "schema": "railobs_gateway.cli.schema",
}


def main(argv: Sequence[str] | None = None) -> int:
    description = "The gateway daemon, its live monitor and its tools."
    return dispatch("railobs-gateway", description, COMMANDS, argv, default="run")


if __name__ == "__main__":
    sys.exit(main())
