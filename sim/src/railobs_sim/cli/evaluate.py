"""``railobs eval``: run an observer over a recording or a scenario and score it against the
truth.

    railobs eval TARGET --observer NAME [--scenario S] [--tuning FILE] [--rate HZ] [--json]
                 [--plot FILE.png]

TARGET is what :func:`railobs_sim.evaluate.load_target` reads; for a CAN log ``--scenario``
names the rig (its plant model, sensors and the observer's beliefs).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from railobs.canbus.mapping import load_mapping
from railobs.exit_status import EXIT_BAD_INPUT
from railobs.observers import OBSERVERS, load_tuning_for
from railobs.runfile import RunFileError
from railobs_sim.evaluate import build_for, load_target, score
from railobs_sim.plot import plot_estimates


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("target", help="run file (.npz), scenario file or shipped scenario name")
    parser.add_argument("--observer", required=True, choices=sorted(OBSERVERS))
    parser.add_argument("--scenario", help="for a CAN log: the scenario that describes the rig")
    parser.add_argument("--mapping", type=Path, help="for a CAN log: its bus's mapping file")
    parser.add_argument("--tuning", type=Path, help="a tuned file (railobs tune) for the observer")
    parser.add_argument("--rate", type=float, default=500.0, help="observer rate, Hz (100-2000)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--plot", type=Path, help="draw estimates against the truth (.png)")


def run(args: argparse.Namespace) -> int:
    try:
        mapping = None if args.mapping is None else load_mapping(args.mapping)
        recorded, scenario = load_target(args.target, args.scenario, mapping)
        tuning = None if args.tuning is None else load_tuning_for(args.observer, args.tuning)
        observer = build_for(args.observer, scenario, recorded, tuning, args.rate)
    except (RunFileError, ValueError) as error:
        print(f"railobs eval: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if "log_frames" in recorded.meta:
        frames = recorded.meta["log_frames"]
        rejected = ", ".join(f"{reason} {n}" for reason, n in sorted(frames["rejected"].items()))
        print(
            f"railobs eval: {args.target}: {frames['received']} frames, {frames['used']} used, "
            f"{frames['ignored']} of other nodes, rejected: {rejected or 'none'}",
            file=sys.stderr,
        )
    metrics, estimates = score(observer, recorded)
    if args.json:
        print(json.dumps(metrics.as_dict()))
    else:
        for key, value in metrics.as_dict().items():
            shown = (
                "-" if value is None else (f"{value:.4g}" if isinstance(value, float) else value)
            )
            print(f"{key:28s} {shown}")
    if args.plot is not None:
        plot_estimates(recorded, estimates, args.plot)
    return 0 if metrics.finite else 1
