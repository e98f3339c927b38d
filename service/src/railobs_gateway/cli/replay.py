"""Run the configured observers over a recorded log as fast as possible.

    railobs-gateway replay LOG [--config gateway.toml] [--csv ESTIMATES.csv] [--mf4 EST.mf4]

``Gateway.replay``: the log's frames through the receiver's checks, the loop's ticks on the
log's own clock; the primary observer's estimates to CSV (each value, its valid flag and its
sigma: :func:`write_csv`) or MDF4 (with units, validity and sigma; MDF4 needs asammdf).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import can
import numpy as np
from can.io.blf import BLFParseError

from railobs.config import ConfigError
from railobs.exit_status import EXIT_BAD_INPUT
from railobs.logcheck import checked_frames
from railobs.units import unit_symbol
from railobs_gateway.config import load_config
from railobs_gateway.gateway import Gateway


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("log", type=Path, help="candump .log, .asc, .blf or .mf4")
    parser.add_argument("--config", type=Path)
    parser.add_argument("--csv", type=Path, help="write the primary observer's estimates")
    parser.add_argument(
        "--mf4", type=Path, help="write them as MDF4, with units, validity and sigma"
    )


def run(args: argparse.Namespace) -> int:
    kept: list[tuple[float, Any]] = []
    try:
        config = load_config(args.config)
        if not args.log.is_file():
            raise ValueError(f"{args.log}: no such log file")
        with can.Bus(interface="virtual", channel="railobs-replay") as bus:
            primary = config.observers[0].name

            def keep(t_s: float, name: str, estimate: Any) -> None:
                if name == primary:
                    kept.append((t_s, estimate))

            gateway = Gateway(config, bus, on_estimates=keep)
            counters = gateway.replay(
                checked_frames(lambda: can.LogReader(args.log), args.log, (BLFParseError,))
            )
        names = gateway.estimate_names(primary)
        if args.mf4 is not None:
            from railobs_gateway.mf4_estimates import write_estimates_mf4

            write_estimates_mf4(
                args.mf4, primary, names, [unit_symbol(n) for n in names],
                np.array([t for t, _ in kept]), np.array([e.values for _, e in kept]),
                np.array([e.valid for _, e in kept]), np.array([e.std for _, e in kept]),
            )  # fmt: skip
    except (ConfigError, ValueError, OSError, RuntimeError) as error:
        print(f"railobs-gateway replay: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if args.csv is not None:
        write_csv(args.csv, names, kept)
    print(f"railobs-gateway replay: {args.log}: {counters.summary()}")
    return 0


def write_csv(path: Path, names: tuple[str, ...], kept: list[tuple[float, Any]]) -> None:
    """``t_s``, each estimate, then each one's ``<name>_valid`` (1 or 0) and ``<name>_std``
    (in its unit; ``inf`` where the observer cannot say)."""
    header = ["t_s", *names, *(f"{n}_valid" for n in names), *(f"{n}_std" for n in names)]
    rows = [
        ",".join(
            [
                f"{t:.6f}",
                *(f"{v:.9g}" for v in e.values),
                *("1" if ok else "0" for ok in e.valid),
                *(f"{sigma:.6g}" for sigma in e.std),
            ]
        )
        for t, e in kept
    ]
    path.write_text("\n".join([",".join(header), *rows]) + "\n", encoding="utf-8")
