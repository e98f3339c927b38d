"""The wheels' learnt radii, kept across restarts in an optional file (``calibration.file``).

A wheel's radius is learnt while it rolls freely (:mod:`railobs.observers.radius`); kept, a
restarted gateway has it at once instead of after the next stretch of coasting. The file is
JSON::

    {"format": "railobs-radii/1", "plant": "running-gear",
     "observers": {"ekf-mu": {"lr": {"correction": -0.008, "std": 0.00014}, ...}}}

``correction`` is the radius over the model's, less 1, and ``std`` its sigma. It is written
atomically (a sibling ``.partial`` written and flushed to disk, then renamed over the file) by a
thread of its own (:class:`RadiusKeeper`), every ``calibration.save_interval_s`` while the
radii change and once more when the gateway stops: the loop never waits on a disk.

At start-up each observer that learns radii (:attr:`~railobs.observers.Observer.learnt_radii`)
takes its contacts' from the file (:func:`load_radii`). A file that is not there is a first
start. One that cannot be read, is another plant's, or holds a value that cannot be a radius's
is not used: the gateway says why in its log and starts from the prior, its radius corrections
flagged not valid until learnt again. A kept radius is only a start: one that the wheel's free
rolling contradicts (a wheel changed meanwhile) is learnt anew within ``radius.check_s``.
"""

from __future__ import annotations

import json
import logging
import math
import os
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from railobs.observers import Observer

log = logging.getLogger(__name__)

FORMAT = "railobs-radii/1"
MAX_CORRECTION = 0.1
"""A kept correction beyond ``+-`` this is not a radius's (a 10 % worn wheel is scrap)."""


def radii_document(plant: str, observers: Sequence[Observer]) -> dict[str, Any]:
    """What the file holds for the radii ``observers`` have learnt now."""
    kept: dict[str, Any] = {}
    for observer in observers:
        learnt = observer.learnt_radii
        if learnt is None:
            continue
        contacts, calibration = learnt
        correction, std = calibration.kept()
        kept[observer.name] = {
            contact: {"correction": float(c), "std": float(s)}
            for contact, c, s in zip(contacts, correction, std, strict=True)
        }
    return {"format": FORMAT, "plant": plant, "observers": kept}


def write_radii(path: Path, document: dict[str, Any]) -> None:
    """Write ``document`` to ``path`` atomically: a reader sees the old file or the new one."""
    staged = path.with_name(path.name + ".partial")
    with staged.open("w", encoding="utf-8") as out:
        json.dump(document, out, indent=1)
        out.write("\n")
        out.flush()
        os.fsync(out.fileno())
    staged.replace(path)


def load_radii(path: Path, plant: str, observers: Sequence[Observer]) -> int:
    """Give each observer the radii ``path`` keeps for it; returns how many contacts took
    one (0 where there is no usable file, the reason logged)."""
    try:
        document = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        log.info("calibration.file %s: none yet, the wheels' radii start from the model's", path)
        return 0
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        log.warning("calibration.file %s: unreadable (%s), not used", path, error)
        return 0
    problem = _problem(document, plant)
    if problem is not None:
        log.warning("calibration.file %s: %s, not used", path, problem)
        return 0
    taken = 0
    for observer in observers:
        learnt = observer.learnt_radii
        kept = document["observers"].get(observer.name)
        if learnt is None or kept is None:
            continue
        contacts, calibration = learnt
        correction = np.full(len(contacts), math.nan)
        std = np.full(len(contacts), math.nan)
        for i, contact in enumerate(contacts):
            entry = kept.get(contact)
            bad = _entry_problem(entry)
            if entry is None:
                continue
            if bad is not None:
                log.warning(
                    "calibration.file %s: %s %s: %s, not used", path, observer.name, contact, bad
                )
                continue
            correction[i], std[i] = entry["correction"], entry["std"]
        calibration.load(correction, std)
        taken += int(np.isfinite(correction).sum())
    return taken


def _problem(document: object, plant: str) -> str | None:
    if not isinstance(document, dict) or document.get("format") != FORMAT:
        return f"not a {FORMAT} file"
    if document.get("plant") != plant:
        return f"kept for plant {document.get('plant')!r}, not {plant!r}"
    if not isinstance(document.get("observers"), dict) or not all(
        isinstance(v, dict) for v in document["observers"].values()
    ):
        return "its observers are not a table of tables"
    return None


def _entry_problem(entry: object) -> str | None:
    if entry is None:
        return None
    if not isinstance(entry, dict):
        return "not a table"
    correction, std = entry.get("correction"), entry.get("std")
    if not (isinstance(correction, int | float) and isinstance(std, int | float)):
        return "correction and std must be numbers"
    if not (abs(correction) <= MAX_CORRECTION and 0 < std < math.inf):
        return f"correction {correction} or std {std} is no radius's"
    return None


class RadiusKeeper:
    """Writes the observers' learnt radii to ``path`` every ``interval_s`` while they change,
    and once more on :meth:`close`, from a thread of its own."""

    def __init__(
        self, path: Path, plant: str, observers: Sequence[Observer], interval_s: float
    ) -> None:
        self._path, self._plant, self._observers = path, plant, list(observers)
        self._interval_s = interval_s
        self._stop = threading.Event()
        self._written: dict[str, Any] | None = None
        self.failures = 0
        """Writes that failed (each logged)."""
        self._thread = threading.Thread(target=self._run, name="radius-keeper", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def close(self) -> None:
        """Stop, writing what is learnt now."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)
        self._write()

    def _run(self) -> None:
        while not self._stop.wait(self._interval_s):
            self._write()

    def _write(self) -> None:
        document = radii_document(self._plant, self._observers)
        if document == self._written or not document["observers"]:
            return
        try:
            write_radii(self._path, document)
        except OSError as error:
            self.failures += 1
            log.warning("calibration.file %s: not written (%s)", self._path, error)
            return
        self._written = document
