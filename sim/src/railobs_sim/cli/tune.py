"""Tune an observer over several cases at once, minimising the worst (paper 1, eq. 12).

    railobs tune CASE... --observer NAME -o TUNED.toml [--evaluations N] [--start TUNED.toml]

Each CASE is a scenario (file or shipped name) or a run file; the result is
a tuned file that ``railobs eval --tuning`` and the gateway read.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from tqdm import tqdm

from railobs.observers import OBSERVERS, load_tuning_for
from railobs.runfile import Run
from railobs.tuning import render_tuned_file, tune
from railobs_sim.evaluate import build_for, load_target


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("cases", nargs="+", help="scenarios or run files, tuned together")
    parser.add_argument("--observer", required=True, choices=sorted(OBSERVERS))
    parser.add_argument("-o", "--output", type=Path, required=True, help="tuned file to write")
    parser.add_argument("--evaluations", type=int, default=300, help="objective evaluations")
    parser.add_argument("--start", type=Path, help="a tuned file to start from")


def run(args: argparse.Namespace) -> int:
    kind = OBSERVERS[args.observer]
    tuning_type = kind.tuning_type()
    if tuning_type is None:
        print(f"railobs tune: observer {args.observer!r} has nothing to tune", file=sys.stderr)
        return 2
    targets = [load_target(case) for case in args.cases]
    scenarios = {id(run): scenario for run, scenario in targets}
    start: Any = tuning_type()
    if args.start is not None:
        start = load_tuning_for(args.observer, args.start)

    def factory(tuning: Any, recorded: Run) -> Any:
        return build_for(args.observer, scenarios[id(recorded)], recorded, tuning)

    with tqdm(
        total=args.evaluations,
        desc="tune",
        unit="eval",
        file=sys.stderr,
        disable=not sys.stderr.isatty(),
    ) as bar:

        def progress(count: int, value: float) -> None:
            bar.update(1)
            bar.set_postfix(worst=f"{value:.4g}")

        result = tune(
            start,
            [r for r, _ in targets],
            factory,
            max_evaluations=args.evaluations,
            progress=progress,
        )
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(render_tuned_file(args.observer, result, args.cases), encoding="utf-8")
    print(
        f"tune {args.observer}: worst-case objective {result.initial_objective:.5g} -> "
        f"{result.objective:.5g} in {result.evaluations} evaluations -> {args.output}"
    )
    return 0
