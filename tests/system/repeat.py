"""Run the system tier several times in a row and report each test's pass count.

    tests/system/vm/run.sh .venv/bin/python tests/system/repeat.py N [PYTEST ARG...]

``make test-repeat N=10`` does this in one VM boot (``HOGS=2`` beside two busy loops). A
flaky test shows as fewer passes than runs; the exit status is 0 only if every test passed
in every run (a skip counts as not passed: the tier did not run).
"""

from __future__ import annotations

import sys
import tempfile
import time
import xml.etree.ElementTree as ElementTree
from collections import Counter
from pathlib import Path

import pytest

SYSTEM = Path(__file__).resolve().parent


def outcomes(junit: Path) -> dict[str, str]:
    """``test id -> passed | failed | error | skipped`` from pytest's JUnit XML."""
    result = {}
    for case in ElementTree.parse(junit).iter("testcase"):
        name = f"{case.get('classname')}::{case.get('name')}"
        kinds = [child.tag for child in case if child.tag in ("failure", "error", "skipped")]
        result[name] = {"failure": "failed", "error": "error", "skipped": "skipped"}.get(
            kinds[0] if kinds else "", "passed"
        )
    return result


def main(runs: int, pytest_args: list[str]) -> int:
    passes: Counter[str] = Counter()
    seen: set[str] = set()
    with tempfile.TemporaryDirectory() as tmp:
        for run in range(1, runs + 1):
            junit = Path(tmp) / f"run{run}.xml"
            started = time.monotonic()
            # In this process: NumPy, SciPy and cantools are imported once, not once a run (a
            # minute and a half in the emulated guest). Each run is a pytest session of its
            # own, fixtures and all; the processes under test start anew every time.
            pytest.main(
                ["-p", "no:cacheprovider", "-q", f"--junitxml={junit}", str(SYSTEM), *pytest_args]
            )
            result = outcomes(junit) if junit.exists() else {}
            seen |= result.keys()
            passes.update(name for name, outcome in result.items() if outcome == "passed")
            failed = sorted(name for name, outcome in result.items() if outcome != "passed")
            print(
                f"repeat: run {run}/{runs}: {len(result) - len(failed)} of {len(result)} passed "
                f"in {time.monotonic() - started:.0f} s" + (f"; not: {failed}" if failed else ""),
                flush=True,
            )
    print(f"repeat: each test's passes over {runs} runs")
    for name in sorted(seen):
        print(f"  {passes[name]:3d}/{runs}  {name}")
    return 0 if seen and all(passes[name] == runs for name in seen) else 1


if __name__ == "__main__":
    if len(sys.argv) < 2 or not sys.argv[1].isdigit() or int(sys.argv[1]) < 1:
        print(f"usage: {sys.argv[0]} N [PYTEST ARG...]", file=sys.stderr)
        sys.exit(2)
    sys.exit(main(int(sys.argv[1]), sys.argv[2:]))
