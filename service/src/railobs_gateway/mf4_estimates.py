"""An observer's estimates as an ASAM MDF4 file, for CANape, INCA or asammdf's viewer.

One channel per estimate with its unit, beside it ``<name>.valid`` (1 valid, 0 not) and
``<name>.std`` (its standard deviation in the same unit; infinite where the observer cannot
say), all on the estimates' own time base. Writing needs asammdf (``python-can[mf4]``); where it
is missing the caller gets a :class:`Mf4UnavailableError` that says so.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from railobs.arrays import FloatArray
from railobs.cli.dispatch import MissingDependencyError


class Mf4UnavailableError(MissingDependencyError):
    """asammdf is not installed."""


def write_estimates_mf4(
    path: Path,
    observer: str,
    names: Sequence[str],
    units: Sequence[str],
    time_s: FloatArray,
    values: FloatArray,
    valid: np.ndarray,
    std: FloatArray,
) -> None:
    """``values``, ``valid`` and ``std`` are ``(ticks, estimates)``, in ``names`` order."""
    try:
        from asammdf import MDF, Signal
    except ImportError as error:
        raise Mf4UnavailableError(
            f"writing {path} needs asammdf: pip install 'python-can[mf4]' ({error})"
        ) from None
    signals = []
    for k, (name, unit) in enumerate(zip(names, units, strict=True)):
        prefix = f"{observer}.{name}"
        signals += [
            Signal(values[:, k], time_s, name=prefix, unit=unit),
            Signal(valid[:, k].astype(np.uint8), time_s, name=f"{prefix}.valid"),
            Signal(std[:, k], time_s, name=f"{prefix}.std", unit=unit),
        ]
    mdf = MDF(version="4.10")
    mdf.append(signals, comment=f"railobs-gateway: {observer}'s estimates")
    mdf.save(path, overwrite=True)
