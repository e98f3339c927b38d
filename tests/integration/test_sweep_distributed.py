"""``railobs sweep --scheduler``: the cases on a Dask cluster give the local run's metrics bit
for bit, a case that raises is reported while the others finish, and a worker killed
mid-sweep loses no case."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import threading

import pytest
from dask.distributed import LocalCluster

from railobs_sim.distributed import Failed, run_on_cluster
from railobs_sim.sweep import CaseResult, Variation, run_case, run_sweep, variations

PLANT = "locomotive"
"""The plant whose cases run quickest (~3 s a case here)."""
CASES = 4


def _metrics(results: list[CaseResult | Failed[Variation]]) -> list[str]:
    """Each case's metrics, NaN and all, as text to compare exactly."""
    return [json.dumps(r.metrics, sort_keys=True) for r in results if isinstance(r, CaseResult)]


def _name(v: Variation) -> str:
    return f"{v.plant} case {v.case}"


@pytest.fixture(scope="module")
def drawn() -> list[Variation]:
    return variations(PLANT, CASES, 2031)


@pytest.fixture(scope="module")
def local(drawn: list[Variation]) -> list[CaseResult]:
    return run_sweep(drawn, jobs=1)


def test_a_sweep_on_a_cluster_equals_the_local_one_and_names_a_case_that_raises(
    drawn: list[Variation], local: list[CaseResult]
) -> None:
    broken = dataclasses.replace(
        drawn[1], document={**drawn[1].document, "simulation": {"step_s": "fast"}}
    )
    remote = run_on_cluster(
        run_case, [drawn[0], broken, *drawn[2:]], "local", name=_name, workers=2
    )
    assert isinstance(remote[1], Failed) and "step_s" in remote[1].error
    assert remote[1].case.case == broken.case
    assert len(_metrics(remote)) == CASES - 1
    assert _metrics(remote) == _metrics([local[0], *local[2:]])


def test_a_worker_killed_mid_sweep_loses_no_case(
    drawn: list[Variation], local: list[CaseResult]
) -> None:
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True) as cluster:
        killed = threading.Event()
        kills: list[str] = []

        def kill_one() -> None:
            while not killed.is_set():
                nannies = list(cluster.workers.values())
                running = cluster.scheduler.tasks and any(
                    ts.state == "processing" for ts in cluster.scheduler.tasks.values()
                )
                if running and nannies and nannies[0].process is not None:
                    os.kill(nannies[0].process.pid, signal.SIGKILL)  # mid-task, no goodbye
                    kills.append(str(nannies[0].worker_address))
                    killed.set()
                    return
                killed.wait(0.05)

        killer = threading.Thread(target=kill_one, daemon=True)
        killer.start()
        remote = run_on_cluster(run_case, drawn, cluster.scheduler_address, name=_name)
        killed.set()
        killer.join()
    assert kills, "no worker was killed while a case ran"
    assert len(remote) == CASES and not any(isinstance(r, Failed) for r in remote)
    assert _metrics(remote) == _metrics(local)
