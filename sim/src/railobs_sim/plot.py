"""The figure a rig engineer expects of a run (paper 1, Fig. 3 style).

Four panels over time: speeds (wheels' circumference and the roller or
vehicle), creep forces per contact, friction (the track's ``mu0`` and the
adhesion each contact uses, ``Fx / Fz``), and the commands.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes

from railobs.evaluation import EstimateSeries
from railobs.families import LOWER_BOUNDS, drawable, families_of
from railobs.plants import PLANTS
from railobs.runfile import Run
from railobs.units import KMH_PER_MPS
from railobs_sim.sweep import CaseResult, labels_of, metric_values

if TYPE_CHECKING:
    from railobs_sim.brake_test import BrakeRun

NOT_VALID_BAR = 0.025
"""The height of a not-valid bar, as a share of the panel's height."""


def plot_run(run: Run, path: Path) -> None:
    """Draw ``run`` into ``path`` (PNG, or any format matplotlib knows by the suffix)."""
    kind = PLANTS[str(run.meta["plant"])]
    full_scale = kind.full_scale
    speed_scale, speed_unit = (KMH_PER_MPS, "km/h") if full_scale else (1.0, "m/s")
    force_scale, force_unit = (1e-3, "kN") if full_scale else (1.0, "N")
    t = run.time_s

    fig, axes = plt.subplots(4, 1, sharex=True, figsize=(10.5, 10), constrained_layout=True)
    fig.suptitle(f"{run.meta.get('scenario', '')}: {run.meta.get('description', '')}", fontsize=10)

    speed_ax, force_ax, friction_ax, input_ax = axes
    for c, contact in enumerate(run.contact_names):
        speed_ax.plot(t, run.wheel_speed_mps[:, c] * speed_scale, lw=1, label=f"wheel {contact}")
    speed_ax.plot(
        t, run.reference_speed_mps * speed_scale, "k--", lw=1.2, label=kind.reference_speed
    )
    speed_ax.set_ylabel(f"speed [{speed_unit}]")

    for c, contact in enumerate(run.contact_names):
        force_ax.plot(t, run.creep_force_n[:, c] * force_scale, lw=1, label=contact)
    force_ax.set_ylabel(f"creep force [{force_unit}]")

    adhesion = run.creep_force_n / run.normal_force_n
    alike = bool(np.all(run.mu0 == run.mu0[:, :1]))  # a rig's wheels on one roller, one track
    if alike:
        friction_ax.plot(t, run.mu0[:, 0], "k--", lw=1.2, label="track mu0")
    for c, contact in enumerate(run.contact_names):
        (line,) = friction_ax.plot(t, np.abs(adhesion[:, c]), lw=1, label=f"|Fx/Fz| {contact}")
        if not alike:  # each contact meets the track at its own place, or an offset
            friction_ax.plot(t, run.mu0[:, c], "--", color=line.get_color(), lw=1.0,
                             label=f"mu0 {contact}")  # fmt: skip
    friction_ax.set_ylabel("friction [-]")

    _plot_inputs(input_ax, run)
    input_ax.set_xlabel("time [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _plot_inputs(ax: Axes, run: Run) -> None:
    pressure = [i for i, name in enumerate(run.input_names) if name.endswith("_bar")]
    torque = [i for i in range(len(run.input_names)) if i not in pressure]
    for i in torque:
        ax.plot(run.time_s, run.input[:, i], lw=1, label=run.input_names[i])
    ax.set_ylabel("torque [N m]")
    if pressure:
        twin = ax.twinx()
        for i in pressure:
            twin.plot(run.time_s, run.input[:, i], "r", lw=1, label=run.input_names[i])
        twin.set_ylabel("pressure [bar]", color="r")
        twin.legend(loc="lower left", bbox_to_anchor=(1.06, 0.0), fontsize=7)


def plot_estimates(run: Run, estimates: EstimateSeries, path: Path) -> None:
    """Every estimate the observer publishes against the truth, a panel a family
    (:mod:`railobs.families`): each solid where it was valid, in its ±2 sigma band, the
    truth dotted where the run knows it, and along each panel's foot a bar in the estimate's
    colour over the stretches it was not valid (not drawn there)."""
    t = estimates.time_s
    groups = families_of(estimates.names)
    fig, axes = plt.subplots(
        len(groups), 1, sharex=True, figsize=(10.5, 2.4 * len(groups) + 0.6),
        constrained_layout=True, squeeze=False,
    )  # fmt: skip
    fig.suptitle(
        f"{run.meta.get('scenario', '')}: estimates (solid, ±2σ band) against truth (dotted); "
        "bars along each foot: not valid",
        fontsize=10,
    )
    for ax, (family, names) in zip(axes[:, 0], groups, strict=True):
        for k, name in enumerate(names):
            column = estimates.names.index(name)
            shown = drawable(t, estimates.column(name), estimates.std_of(name),
                             estimates.valid[:, column])  # fmt: skip
            style = "--" if name.startswith(LOWER_BOUNDS) else "-"
            (line,) = ax.plot(t, shown.line, style, lw=1, label=name)
            colour = line.get_color()
            ax.fill_between(t, shown.low, shown.high, color=colour, alpha=0.2, lw=0)
            truth = _truth(run, name)
            if truth is not None:
                ax.plot(run.time_s, truth, ":", lw=1.2, color=colour)
            mark_not_valid(ax, shown.not_valid, k, colour)
        ax.set_title(family.title, fontsize=9, loc="left")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7)
    axes[-1, 0].set_xlabel("time [s]")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def mark_not_valid(ax: Axes, stretches: list[tuple[float, float]], row: int, colour: str) -> None:
    """A bar along the panel's foot, row ``row`` from the bottom, over each stretch."""
    bars = [(start, max(end - start, 1e-9)) for start, end in stretches]
    height = NOT_VALID_BAR
    ax.broken_barh(bars, (row * height, 0.8 * height), color=colour,
                   transform=ax.get_xaxis_transform())  # fmt: skip


def _truth(run: Run, name: str) -> np.ndarray | None:
    """The run's truth of estimate ``name``, where it has one."""
    if name in run.state_names:
        return run.state_of(name)
    if name in ("reference_speed_mps", "vehicle_speed_mps"):
        return run.reference_speed_mps
    contact = next(
        (c for c in run.contact_names if name.endswith(f"_{c}") or f"_{c}_" in name), None
    )
    if contact is None:
        return None
    column = run.contact_names.index(contact)
    if name.startswith("mu_"):
        return run.mu0[:, column]
    if name.startswith("creep_force_"):
        return run.creep_force_n[:, column]
    if name.startswith("adhesion_"):
        return np.abs(run.creep_force_n[:, column] / run.normal_force_n[:, column])
    return None


def plot_sweep(cases: list[CaseResult], metric: str, path: Path) -> None:
    """Each observer's ``metric`` against every numeric parameter the sweep varied."""
    plant = cases[0].variation.plant
    parameters = sorted(
        {k for c in cases for k, v in c.variation.parameters.items() if isinstance(v, float)}
    )
    fig, axes = plt.subplots(
        1,
        len(parameters),
        sharey=True,
        figsize=(2.6 * len(parameters), 3.2),
        squeeze=False,
        constrained_layout=True,
    )
    fig.suptitle(f"{plant}: {metric} over {len(cases)} sweep cases", fontsize=10)
    for observer in labels_of(cases):
        errors = metric_values(cases, observer, metric)
        if all(e is None for e in errors):
            continue
        for ax, parameter in zip(axes[0], parameters, strict=True):
            points = [
                (c.variation.parameters[parameter], e)
                for c, e in zip(cases, errors, strict=True)
                if e is not None and parameter in c.variation.parameters
            ]
            if points:
                x, y = zip(*points, strict=True)
                ax.scatter(x, y, s=12, label=observer)
    for ax, parameter in zip(axes[0], parameters, strict=True):
        ax.set_xlabel(parameter)
        ax.set_yscale("log")
        ax.grid(True, alpha=0.3)
    axes[0][0].set_ylabel(metric)
    axes[0][-1].legend(fontsize=7)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_brake_test(runs: Mapping[str, BrakeRun], path: Path, title: str) -> None:
    """The stops side by side, one column per reference: the vehicle speed and the reference
    the slide control acted on, each axle's slip, the torque commands, and the friction each
    axle saw."""
    fig, axes = plt.subplots(
        4, len(runs), sharex="col", sharey="row", figsize=(5.0 * len(runs), 10),
        constrained_layout=True, squeeze=False,
    )  # fmt: skip
    fig.suptitle(f"{title}: the stop on each reference", fontsize=10)
    for column, (source, braked) in enumerate(runs.items()):
        run = braked.run
        t = run.time_s
        speed_ax, slip_ax, torque_ax, friction_ax = axes[:, column]
        speed_ax.set_title(source, fontsize=10)
        speed_ax.plot(t, run.reference_speed_mps * KMH_PER_MPS, "k", lw=1.2, label="vehicle")
        reference = drawable(
            braked.reference_time_s, braked.reference_speed_mps * KMH_PER_MPS,
            braked.reference_std_mps * KMH_PER_MPS, np.isfinite(braked.reference_speed_mps),
        )  # fmt: skip
        speed_ax.plot(braked.reference_time_s, reference.line, "C3--", lw=1,
                      label="reference, ±2σ (bar: not valid)")  # fmt: skip
        speed_ax.fill_between(braked.reference_time_s, reference.low, reference.high,
                              color="C3", alpha=0.2, lw=0)  # fmt: skip
        mark_not_valid(speed_ax, reference.not_valid, 0, "C3")
        slip = run.wheel_speed_mps - run.reference_speed_mps[:, None]
        for c, contact in enumerate(run.contact_names):
            slip_ax.plot(t, slip[:, c] * KMH_PER_MPS, lw=0.8, label=contact)
            torque_ax.plot(t, run.input[:, c] * 1e-3, lw=0.8, label=contact)
            friction_ax.plot(t, run.mu0[:, c], lw=1.0, label=contact)
        speed_ax.set_ylabel("speed [km/h]")
        slip_ax.set_ylabel("slip [km/h]")
        torque_ax.set_ylabel("motor torque [kN m]")
        friction_ax.set_ylabel("track friction [-]")
        friction_ax.set_xlabel("time [s]")
        for ax in axes[:, column]:
            ax.grid(True, alpha=0.3)
        speed_ax.legend(fontsize=7)
        slip_ax.legend(fontsize=7, ncol=2)
    fig.savefig(path, dpi=110)
    plt.close(fig)
