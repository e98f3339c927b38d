"""Synthesise paper 3's robust estimator by LMIs (cvxpy) and verify it independently.

    railobs synth robust-lmi -o FILE [--delta-max 5] [--rolling-resistance 0.002]
                             [--variable-bound 1e6] [--parameters locomotive.toml]

Prints gamma and the verification (closed loop stable, L2 gain <= gamma on a
grid of at least 200 values of delta and at the vertices). A failed or
infeasible synthesis, or one that fails its verification, writes nothing.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from railobs.parameters import bundled_path, load_parameters
from railobs.plants.locomotive import LocomotiveParams
from railobs.synthesis import (
    Estimator,
    SynthesisError,
    UncertainModel,
    Verification,
    synthesise,
    uncertain_model,
    verify,
)

GRID_POINTS = 201


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("observer", choices=["robust-lmi"])
    parser.add_argument("-o", "--output", type=Path, required=True)
    parser.add_argument(
        "--delta-max", type=float, default=50.0, help="largest f = |vr| / h, in s/m"
    )
    parser.add_argument(
        "--rolling-resistance", type=float, default=0.002, help="rho of F_R = M rho g v"
    )
    parser.add_argument("--variable-bound", type=float, default=1e6, help="|LMI variable| bound")
    parser.add_argument("--parameters", type=Path, help="locomotive parameter file")


def run(args: argparse.Namespace) -> int:
    if not (args.delta_max > 0 and args.rolling_resistance >= 0 and args.variable_bound > 0):
        print("railobs synth: --delta-max and --variable-bound must be > 0", file=sys.stderr)
        return 2
    path = args.parameters or bundled_path("locomotive")
    params = load_parameters(LocomotiveParams, path)
    model = uncertain_model(
        params, rolling_resistance=args.rolling_resistance, delta_max=args.delta_max
    )
    try:
        estimator = synthesise(model, variable_bound=args.variable_bound)
    except SynthesisError as error:
        print(f"railobs synth: {error}; nothing written", file=sys.stderr)
        return 1
    except ImportError as error:  # installed without the synth extra
        print(f"railobs synth: {error}; nothing written", file=sys.stderr)
        return 2
    check = verify(model, estimator, points=GRID_POINTS)
    poles = np.linalg.eigvals(estimator.a_e)
    print(f"synth robust-lmi: gamma = {estimator.gamma:.6g}")
    print(
        f"  verification on {check.grid_points} values of delta in [{model.delta_min:g}, "
        f"{model.delta_max:g}]: stable {check.stable}, worst L2 gain {check.worst_gain:.6g} "
        f"at delta {check.worst_delta:g} ({'<=' if check.passed else '>'} gamma)"
    )
    print(f"  estimator poles: {', '.join(f'{p:.4g}' for p in poles)} rad/s")
    if not check.passed:
        print("railobs synth: verification failed; nothing written", file=sys.stderr)
        return 1
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(render(estimator, model, check, path, args), encoding="utf-8")
    print(f"  -> {args.output}")
    return 0


def render(
    estimator: Estimator,
    model: UncertainModel,
    check: Verification,
    parameters: Path,
    args: argparse.Namespace,
) -> str:
    def matrix(values: np.ndarray) -> str:
        return (
            "["
            + ", ".join("[" + ", ".join(repr(float(v)) for v in row) + "]" for row in values)
            + "]"
        )

    return "\n".join(
        [
            f"# Written by `railobs synth robust-lmi` from {parameters.name}:",
            f"# delta in [{model.delta_min:g}, {model.delta_max:g}], "
            f"rho = {args.rolling_resistance:g}, |variables| <= {args.variable_bound:g}; "
            "states [omega, vr, sigma0 p], outputs [v, omega].",
            f"# Verified on {check.grid_points} values of delta: stable, worst L2 gain "
            f"{check.worst_gain:.6g} <= gamma.",
            "[estimator]",
            f"gamma = {estimator.gamma!r}",
            f"rolling_resistance = {estimator.rolling_resistance!r}",
            f"a_e = {matrix(estimator.a_e)}",
            f"b_ey = {matrix(estimator.b_ey)}",
            f"b_ew = {matrix(estimator.b_ew)}",
            f"c_e = {matrix(estimator.c_e)}",
            "",
            "# The model it was synthesised for: robust-lmi synthesises anew for another.",
            "[synthesised_for]",
            f"delta_max = {model.delta_max!r}",
            f"variable_bound = {float(args.variable_bound)!r}",
            f"a0 = {matrix(model.a0)}",
            f"a1 = {matrix(model.a1)}",
            f"b = {matrix(model.b)}",
            "",
        ]
    )
