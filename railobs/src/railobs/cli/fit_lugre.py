"""Fit LuGre's parameters to Polach's creep-force law (paper 3, eq. 14) and write them.

    railobs fit-lugre [--parameters locomotive.toml] -o lugre.toml

The Polach reference and the held values (``sigma1``, ``L``) come from the
locomotive's parameter file (bundled unless ``--parameters`` names
another); the fit starts from the tyre literature's values. The output
is a ``[friction]`` table in the parameter-file form, every value with its
provenance, ready to replace the one in the plant's file.
"""

from __future__ import annotations

import argparse
from dataclasses import fields
from pathlib import Path

from railobs.contact.fit import (
    DEFAULT_CONDITIONS,
    DEFAULT_SLIP_RATIOS,
    DEFAULT_SPEEDS_MPS,
    LuGreFit,
    fit_lugre,
    literature_start,
)
from railobs.parameters import bundled_path, load_parameters
from railobs.plants.locomotive import LocomotiveParams

FITTED = ("sigma0_per_m", "sigma2_s_per_m", "stribeck_velocity_mps", "stribeck_exponent")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--parameters",
        type=Path,
        default=None,
        help="locomotive parameter file (default: the bundled one)",
    )
    parser.add_argument("-o", "--output", type=Path, required=True, help="file to write (.toml)")


def run(args: argparse.Namespace) -> int:
    path = args.parameters or bundled_path("locomotive")
    params = load_parameters(LocomotiveParams, path)
    start = literature_start(params.friction)
    fit = fit_lugre(params.polach_reference, params.wheel_load_n(), start)
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(render(fit, path), encoding="utf-8")
    points = len(DEFAULT_CONDITIONS) * len(DEFAULT_SPEEDS_MPS) * len(DEFAULT_SLIP_RATIOS)
    print(
        f"fit-lugre: RMS residual {fit.rms_residual:.4f}, max {fit.max_residual:.4f} "
        f"(adhesion coefficient, {points} points), {fit.iterations} iterations"
        f"{'' if fit.converged else ', NOT converged'} -> {args.output}"
    )
    for name in FITTED:
        print(f"  {name} = {getattr(fit.params, name):.6g}")
    return 0 if fit.converged else 1


def render(fit: LuGreFit, parameters: Path) -> str:
    """The fit as a ``[friction]`` table in the parameter-file form."""
    reason = (
        f"railobs fit-lugre: Nelder-Mead to Polach 2005 dry and wet, RMS residual "
        f"{fit.rms_residual:.4f}"
    )
    lines = [
        f"# Written by `railobs fit-lugre` from {parameters.name}.",
        f"# RMS residual {fit.rms_residual:.6f}, max {fit.max_residual:.6f} (adhesion).",
        "[friction]",
    ]
    for field in fields(fit.params):
        value = getattr(fit.params, field.name)
        provenance = (
            f'source = "{reason}"'
            if field.name in FITTED
            else 'assumed = "held, not fitted: see railobs.contact.fit"'
        )
        lines.append(f"{field.name} = {{ value = {value!r}, {provenance} }}")
    return "\n".join(lines) + "\n"
