"""Run every observer over seeded variations of the shipped cases and summarise the errors.

    railobs sweep [--plant P ...] [--cases N] [--seed S] [--jobs J] [--radau] [--wide]
                  [--scheduler ADDRESS [--batch B]]
                  [--markdown FILE] [--json FILE] [--figures DIR]
    railobs sweep --brake-tests [--cases N] [--seed S] [--jobs J] [--scheduler ADDRESS]
                  [--markdown FILE]

``--scheduler`` runs the cases on a Dask cluster (``tcp://host:8786``, or ``local`` for a
``LocalCluster`` here of ``--jobs`` workers; :mod:`railobs_sim.distributed`) instead of
``--jobs`` processes; the results are the same. A case that raises there is named with its
error, the others finish, and the command then fails (1).

The variations are :mod:`railobs_sim.sweep`'s, within the ranges the observers were built
against or, ``--wide``, past them. For each observer and metric
the summary gives the worst case, the 95th percentile and the median (for a
coverage, the smallest, the 5th percentile and the median); ``--markdown``
writes it as the page ``docs/sweep.md`` is, ``--json`` every case's metrics,
``--figures`` one figure per plant: each observer's main error against the
varied parameters. The page ends, per plant, with the cases that did worst by name: where a
valid estimate lay most often beyond its 3 sigma, and what was varied there. ``--radau``
checks every variation's simulated truth against SciPy's Radau on the same inputs and
reports how far it is, beside the stated bound (:mod:`railobs_sim.reference`); the command
then fails (1) where a case is beyond it.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import sys
import time
from dataclasses import asdict
from pathlib import Path

from railobs.plants import PLANTS
from railobs_sim.brake_sweep import BrakeCase
from railobs_sim.reference import FORCE_RMS_SHARE_BOUND, SPEED_RMS_BOUND
from railobs_sim.sweep import (
    DESIGN,
    UNEQUIPPED,
    VARY,
    WIDE,
    CaseResult,
    Variation,
    labels_of,
    metric_values,
    run_case,
    run_sweep,
    spread,
    variations,
)

SUMMARY_METRICS = (
    "speed_rms_rel_err_pct",
    "mu_mae",
    "mu_mae_whole_run",
    "mu_mae_observable",
    "creep_force_err_norm",
    "brake_distance_err_m",
    "brake_distance_err_pct",
    "vehicle_speed_max_err_pct",
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--plant", action="append", choices=sorted(VARY), help="default: all")
    parser.add_argument("--cases", type=int, default=24, help="variations per plant (24)")
    parser.add_argument("--seed", type=int, default=2026, help="the variations' seed")
    parser.add_argument(
        "--jobs", type=int, default=os.cpu_count() or 1, help="processes (default: every core)"
    )
    parser.add_argument(
        "--radau",
        action="store_true",
        help="check each case's simulated truth against SciPy's Radau (slower)",
    )
    parser.add_argument(
        "--wide",
        action="store_true",
        help="vary past the ranges the observers were built against (railobs_sim.sweep.WIDE)",
    )
    parser.add_argument(
        "--scheduler", help="a Dask scheduler's address (tcp://host:8786), or 'local'"
    )
    parser.add_argument("--batch", type=int, default=1, help="with --scheduler: cases a task (1)")
    parser.add_argument("--markdown", type=Path, help="write the summary as Markdown here")
    parser.add_argument("--json", type=Path, help="write every case's metrics here")
    parser.add_argument("--figures", type=Path, help="write a figure per plant into this folder")
    parser.add_argument(
        "--brake-tests",
        action="store_true",
        help="sweep the low-adhesion brake test on every reference instead (railobs brake-test)",
    )


def run(args: argparse.Namespace) -> int:
    if args.cases < 1 or args.jobs < 1 or args.batch < 1:
        print("railobs sweep: --cases, --jobs and --batch must be at least 1", file=sys.stderr)
        return 2
    if args.brake_tests:
        return _run_brake_tests(args)
    plants = args.plant or sorted(VARY)
    started = time.perf_counter()
    drawn = {
        plant: variations(plant, args.cases, args.seed, WIDE if args.wide else DESIGN)
        for plant in plants
    }
    if args.scheduler is None:
        results = {
            plant: run_sweep(of_plant, args.jobs, against_radau=args.radau)
            for plant, of_plant in drawn.items()
        }
        failed = 0
    else:
        results, failed = _on_cluster(drawn, args)
    elapsed = time.perf_counter() - started
    text = markdown(results, args)
    print(text)
    print(
        f"railobs sweep: {sum(map(len, results.values()))} cases in {elapsed:.0f} s",
        file=sys.stderr,
    )
    if args.markdown is not None:
        args.markdown.write_text(text + "\n", encoding="utf-8")
    if args.json is not None:
        args.json.write_text(json.dumps(_as_json(results), indent=1) + "\n", encoding="utf-8")
    if args.figures is not None:
        from railobs_sim.plot import plot_sweep

        args.figures.mkdir(parents=True, exist_ok=True)
        for plant, cases in results.items():
            plot_sweep(cases, PLANTS[plant].main_metric, args.figures / f"sweep-{plant}.png")
    beyond = [
        f"{plant} case {r.variation.case}"
        for plant, cases in results.items()
        for r in cases
        if r.integration is not None and not r.integration.within_bound
    ]
    if beyond:
        named = ", ".join(beyond)
        print(f"railobs sweep: truth beyond its bound of Radau: {named}", file=sys.stderr)
        return 1
    if failed:
        print(f"railobs sweep: {failed} cases failed (named above)", file=sys.stderr)
        return 1
    return 0


def _on_cluster(
    cases: dict[str, list[Variation]], args: argparse.Namespace
) -> tuple[dict[str, list[CaseResult]], int]:
    """Every plant's cases in one run on the cluster; the results by plant, and how many
    failed (left out of them)."""
    from railobs_sim.distributed import Failed, run_on_cluster

    every = [v for drawn in cases.values() for v in drawn]
    done = run_on_cluster(
        functools.partial(run_case, against_radau=args.radau), every, args.scheduler,
        name=lambda v: f"{v.plant} case {v.case}", batch=args.batch, workers=args.jobs,
    )  # fmt: skip
    results: dict[str, list[CaseResult]] = {plant: [] for plant in cases}
    for result in done:
        if not isinstance(result, Failed):
            results[result.variation.plant].append(result)
    return results, sum(isinstance(r, Failed) for r in done)


BRAKE_METRICS = (
    ("stopping_distance_extension_pct", False),
    ("adhesion_utilisation", True),
    ("longest_lock_s", False),
    ("vehicle_speed_valid_share", True),
    ("vehicle_speed_max_err_pct", False),
    ("vehicle_speed_max_err_kmh", False),
    ("vehicle_speed_coverage", True),
    ("vehicle_speed_beyond_3sigma", False),
)
"""The brake sweep's figures, and whether the smallest is the worst."""


def _run_brake_tests(args: argparse.Namespace) -> int:
    from railobs_sim.brake_sweep import brake_variations, run_brake_case, run_brake_sweep

    started = time.perf_counter()
    drawn = brake_variations(args.cases, args.seed)
    failed = 0
    if args.scheduler is None:
        cases = run_brake_sweep(drawn, args.jobs)
    else:
        from railobs_sim.distributed import Failed, run_on_cluster

        done = run_on_cluster(
            run_brake_case, drawn, args.scheduler, name=lambda v: f"brake test {v.case}",
            batch=args.batch, workers=args.jobs,
        )  # fmt: skip
        cases = [c for c in done if not isinstance(c, Failed)]
        failed = len(done) - len(cases)
    elapsed = time.perf_counter() - started
    text = brake_markdown(cases, args)
    print(text)
    print(f"railobs sweep: {len(cases)} brake tests in {elapsed:.0f} s", file=sys.stderr)
    if args.markdown is not None:
        args.markdown.write_text(text + "\n", encoding="utf-8")
    if args.json is not None:
        rows = [
            {"case": c.variation.case, "parameters": c.variation.parameters, "results": c.results}
            for c in cases
        ]
        args.json.write_text(json.dumps(rows, indent=1) + "\n", encoding="utf-8")
    if failed:
        print(f"railobs sweep: {failed} brake tests failed (named above)", file=sys.stderr)
        return 1
    return 0


def brake_markdown(cases: list[BrakeCase], args: argparse.Namespace) -> str:
    """Per reference and figure, worst / p95 / median over the cases, and the estimates'
    with and without an accelerometer apart."""
    lines = [
        "# Brake-test sweep",
        "",
        f"`railobs sweep --brake-tests --cases {args.cases} --seed {args.seed}`: the "
        "low-adhesion stop on every reference, default settings, on seeded variations "
        "(`railobs_sim.brake_sweep` lists what varies). Worst / 95th percentile / median over "
        "the cases (for a share or a utilisation, the smallest / 5th percentile / median).",
        "",
        "| reference | cases | figure | worst | p95 | median |",
        "|---|---|---|---|---|---|",
    ]
    groups = [
        ("truth", "all", cases),
        ("fastest-axle", "all", cases),
        ("estimates", "all", cases),
        ("estimates", "with accelerometer", _with(cases, "accelerometer", "yes")),
        ("estimates", "without accelerometer", _with(cases, "accelerometer", "no")),
        ("estimates", "with radar", _with(cases, "radar", "yes")),
    ]
    for reference, label, chosen in groups:
        for metric, smaller_is_worse in BRAKE_METRICS:
            values = [c.results[reference][metric] for c in chosen]
            if all(v is None for v in values):
                continue
            cells = _spread_cells(values, smaller_is_worse=smaller_is_worse)
            lines.append(
                f"| {reference} | {label} ({len(chosen)}) | {metric} | " + " | ".join(cells) + " |"
            )
    shorter = sum(
        c.results["estimates"]["stopping_distance_m"]
        < c.results["fastest-axle"]["stopping_distance_m"]
        for c in cases
    )
    lines += [
        "",
        f"The stop on the estimates was shorter than on the fastest axle in {shorter} of "
        f"{len(cases)} cases.",
    ]
    return "\n".join(lines)


def _with(cases: list[BrakeCase], parameter: str, value: str) -> list[BrakeCase]:
    return [c for c in cases if c.variation.parameters.get(parameter) == value]


def _as_json(results: dict[str, list[CaseResult]]) -> list[dict[str, object]]:
    return [
        {
            "plant": plant,
            "case": r.variation.case,
            "base": r.variation.base,
            "parameters": r.variation.parameters,
            "metrics": r.metrics,
            "integration": None if r.integration is None else asdict(r.integration),
        }
        for plant, cases in results.items()
        for r in cases
    ]


def _cell(value: float | None) -> str:
    return "-" if value is None else f"{value:.3g}"


def _spread_cells(values: list[float | None], *, smaller_is_worse: bool = False) -> list[str]:
    summary = spread(values, smaller_is_worse=smaller_is_worse)
    if summary is None:
        return ["-", "-", "-"]
    return [_cell(summary.worst), _cell(summary.p95), _cell(summary.median)]


def _per_estimate(cases: list[CaseResult], observer: str, key: str) -> list[str]:
    """The names of the estimates that ``key`` (a per-estimate metric) has for ``observer``."""
    names: dict[str, None] = {}
    for case in cases:
        names.update(dict.fromkeys(case.metrics.get(observer, {}).get(key, {})))
    return list(names)


def markdown(results: dict[str, list[CaseResult]], args: argparse.Namespace) -> str:
    wide = " --wide" if args.wide else ""
    lines = [
        "# Robustness sweep" + (", past the design ranges" if args.wide else ""),
        "",
        f"`railobs sweep{wide} --cases {args.cases} --seed {args.seed}`: each plant's observers, "
        "default settings, on seeded variations of the shipped cases "
        "(`railobs_sim.sweep` lists what varies). Worst / 95th percentile / median "
        "over the cases; for a coverage (the share of ticks whose truth lies within the "
        "estimate's published +-2 sigma) the smallest / 5th percentile / median.",
        "",
        "The cases run on `--jobs` processes here, or on a Dask cluster with `--scheduler` "
        "(the same metrics, bit for bit: [sweep-cluster.md](sweep-cluster.md)).",
    ]
    for plant, cases in results.items():
        lines += ["", f"## {plant} ({len(cases)} cases)", ""]
        lines += ["| observer | metric | worst | p95 | median |", "|---|---|---|---|---|"]
        for observer in labels_of(cases):
            for metric in SUMMARY_METRICS:
                values = metric_values(cases, observer, metric)
                if all(v is None for v in values):
                    continue
                lines.append(
                    f"| {observer} | {metric} | " + " | ".join(_spread_cells(values)) + " |"
                )
        lines += [
            "",
            "Per estimate: coverage of +-2 sigma, the share of ticks flagged not valid, and "
            "the largest error while flagged valid (its unit; speeds in m/s also in % above "
            "10 km/h), and the share of valid ticks more than 3 sigma off.",
            "",
            "| observer | estimate | coverage (min / p5 / median) | not valid (median) "
            "| worst valid error | worst valid error % | valid beyond 3 sigma (worst) |",
            "|---|---|---|---|---|---|---|",
        ]
        for observer in labels_of(cases):
            for name in _per_estimate(cases, observer, "not_valid_share"):
                coverage = _spread_cells(
                    metric_values(cases, observer, f"coverage:{name}"), smaller_is_worse=True
                )
                not_valid = spread(metric_values(cases, observer, f"not_valid_share:{name}"))
                worst = spread(metric_values(cases, observer, f"valid_max_err:{name}"))
                worst_pct = spread(metric_values(cases, observer, f"valid_max_err_pct:{name}"))
                beyond = spread(metric_values(cases, observer, f"valid_beyond_3sigma:{name}"))
                lines.append(
                    f"| {observer} | {name} | {' / '.join(coverage)} | "
                    f"{_cell(not_valid.median if not_valid else None)} | "
                    f"{_cell(worst.worst if worst else None)} | "
                    f"{_cell(worst_pct.worst if worst_pct else None)} | "
                    f"{_cell(beyond.worst if beyond else None)} |"
                )
        lines += _worst_cases(cases)
        lines += _radau_table(cases)
    return "\n".join(lines)


WORST_CASES = 5


def _worst_cases(cases: list[CaseResult]) -> list[str]:
    """For the plant's default observer (and it without its optional sensors), the cases whose
    valid estimates lay most often beyond 3 sigma and those whose +-2 sigma covered the truth
    least, each with the estimate, both figures and what the case varied."""
    default = PLANTS[cases[0].variation.plant].default_observer if cases else ""
    rows = [
        (metrics["valid_beyond_3sigma"].get(name), coverage, case, observer, name)
        for case in cases
        for observer, metrics in case.metrics.items()
        if observer in (default, default + UNEQUIPPED)
        for name, coverage in metrics["coverage"].items()
    ]
    by_beyond = sorted((r for r in rows if r[0]), key=lambda r: -float(r[0] or 0.0))
    by_coverage = sorted(rows, key=lambda r: r[1])
    lines = []
    for title, chosen in (
        ("most often beyond 3 sigma while valid", by_beyond),
        ("least covered by their +-2 sigma", by_coverage),
    ):
        lines += [
            "",
            f"`{default}`: the {WORST_CASES} (case, estimate) {title}, and what each case varied.",
            "",
            "| case | observer | estimate | valid beyond 3 sigma | coverage | varied |",
            "|---|---|---|---|---|---|",
        ]
        for beyond, coverage, case, observer, name in chosen[:WORST_CASES]:
            lines.append(
                f"| {case.variation.document['scenario']['name']} | {observer} | {name} | "
                f"{_cell(beyond)} | {_cell(coverage)} | {_varied(case)} |"
            )
        if not chosen:
            lines.append("| none | | | | | |")
    return lines


def _varied(case: CaseResult) -> str:
    return ", ".join(
        f"{k} {v:.3g}" if isinstance(v, float) else f"{k} {v}"
        for k, v in case.variation.parameters.items()
    )


RADAU_ROWS = (
    ("speed_rms", "speeds, RMS (rad/s, m/s)", SPEED_RMS_BOUND),
    ("speed_max", "speeds, largest (rad/s, m/s)", None),
    ("force_rms_share", "creep forces, RMS (share of the normal force)", FORCE_RMS_SHARE_BOUND),
    ("force_max_share", "creep forces, largest (share of the normal force)", None),
)


def _radau_table(cases: list[CaseResult]) -> list[str]:
    """The truth against Radau (rtol 1e-7) over the cases, if it was checked."""
    checked = [r.integration for r in cases if r.integration is not None]
    if not checked:
        return []
    within = sum(e.within_bound for e in checked)
    lines = [
        "",
        "The simulator's truth against SciPy's Radau (rtol 1e-7, atol 1e-9) on the same "
        f"inputs: within the stated bound in {within} of {len(checked)} cases.",
        "",
        "| difference | worst | p95 | median | bound |",
        "|---|---|---|---|---|",
    ]
    for key, label, bound in RADAU_ROWS:
        values: list[float | None] = [getattr(e, key) for e in checked]
        lines.append(f"| {label} | " + " | ".join(_spread_cells(values)) + f" | {_cell(bound)} |")
    return lines
