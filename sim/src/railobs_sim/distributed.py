"""Sweep cases on a Dask cluster: ``railobs sweep --scheduler ADDRESS`` (``docs/sweep.md``).

``dask.distributed`` directly, not joblib's Dask backend: its futures give each case's
result or error as it comes (a case that raises is reported with its id while the others
finish), its scheduler reruns the tasks of a worker lost mid-run, and its ``as_completed``
drives the progress bar; joblib would hide all three behind one ``Parallel`` call.

Batching. Dask's overhead is about 1 ms a task; a sweep case simulates a scenario and scores
every observer of its plant on it, 1-10 s (``docs/sweep.md``), so one case a task is far
above the 100 ms floor and keeps a lost worker's loss to the cases it held. ``batch`` puts
more cases in a task for sweeps of cheaper cases.

Results equal a local run's bit for bit: a case is a pure function of its variation (its
seeds are in its document), and the results come back in the variations' order.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Generic, TypeVar

LOCAL = "local"
"""The address that means a ``LocalCluster`` on this machine, a worker a core."""
RETRIES = 2
"""How often a task that raised is tried again (a case that raises on every try is
reported); a task whose worker was lost is rerun by the scheduler, beside these."""

V = TypeVar("V")
R = TypeVar("R")


@dataclass(frozen=True)
class Failed(Generic[V]):
    """A case that raised on a worker: which, and the error."""

    case: V
    error: str


def run_on_cluster(
    run_one: Callable[[V], R],
    cases: Sequence[V],
    scheduler: str,
    *,
    name: Callable[[V], str],
    batch: int = 1,
    workers: int | None = None,
) -> list[R | Failed[V]]:
    """``run_one`` of every case on the Dask scheduler at ``scheduler`` (``tcp://host:8786``,
    or :data:`LOCAL`: a ``LocalCluster`` of ``workers``, a core each if None), ``batch`` cases
    a task, in the cases' order; a case that raised is a :class:`Failed` in its place, named
    on stderr with ``name(case)``."""
    try:
        from dask.distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise SystemExit(
            "railobs sweep --scheduler needs Dask: pip install 'railobs-sim[distributed]'"
        ) from None
    from tqdm import tqdm

    batches = [list(cases[k : k + batch]) for k in range(0, len(cases), batch)]
    cluster = (
        LocalCluster(n_workers=workers, threads_per_worker=1, processes=True)
        if scheduler == LOCAL
        else None
    )
    with Client(cluster if cluster is not None else scheduler) as client:
        futures = {
            client.submit(_run_batch, run_one, chunk, pure=False, retries=RETRIES): k
            for k, chunk in enumerate(batches)
        }
        done: dict[int, list[R | Failed[V]]] = {}
        with tqdm(total=len(cases), unit="case", file=sys.stderr, desc="sweep") as bar:
            for future in as_completed(futures):
                k = futures[future]
                if future.status == "error":  # the batch raised on every try
                    error = repr(future.exception())
                    done[k] = [Failed(case, error) for case in batches[k]]
                else:
                    done[k] = future.result()
                for result in done[k]:
                    if isinstance(result, Failed):
                        print(f"railobs sweep: {name(result.case)} failed on a worker: "
                              f"{result.error}", file=sys.stderr)  # fmt: skip
                bar.update(len(batches[k]))
    if cluster is not None:
        cluster.close()
    return [result for k in range(len(batches)) for result in done[k]]


def _run_batch(run_one: Callable[[V], R], chunk: list[V]) -> list[R | Failed[V]]:
    """On a worker: each case of ``chunk``, one that raises a :class:`Failed` (the others
    still run)."""
    results: list[R | Failed[V]] = []
    for case in chunk:
        try:
            results.append(run_one(case))
        except Exception as error:  # noqa: BLE001 - any case's error is reported, not raised
            results.append(Failed(case, f"{type(error).__name__}: {error}"))
    return results
