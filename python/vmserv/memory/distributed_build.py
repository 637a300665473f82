"""The memory build on a Dask cluster (dask.distributed).

:func:`build_memory_distributed` runs :func:`vmserv.memory.build.build_memory` with its tasks
(the features of an image, the verification of a batch of pairs) on Dask workers: a local
cluster of ``workers`` processes (one thread each) started for the build and closed after it, or
a running scheduler at ``scheduler`` (``tcp://host:8786``). This process stays the only writer
of the SQLite store: it submits tasks (a bounded number in flight, so that a large base is never
held in memory), and commits each result in its own transaction as it arrives, exactly as the
serial build commits. A killed build therefore resumes as a serial one does, and since every
task is a pure function of its inputs (a pair's RANSAC seed comes from its names), the memory
is the serial build's: same images, features, pairs, edges and match counts.

The workers receive the image bytes and the features, never a path, so that a remote cluster
needs no shared file system; they need vmserv installed (the same version).
"""

from __future__ import annotations

import contextlib
import logging
import os
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

from vmserv.memory.build import BuildReport, build_memory
from vmserv.schema import check_int

__all__ = ["DaskRunner", "build_memory_distributed"]

_log = logging.getLogger(__name__)


class DaskRunner:
    """Runs build tasks on a Dask cluster, results in the order they complete.

    Parameters
    ----------
    client : distributed.Client
        A connected client.
    in_flight : int
        Tasks submitted ahead of the results consumed (default: 4 a worker thread, at least 4).
    """

    def __init__(self, client: Any, in_flight: int | None = None) -> None:
        self.client = client
        if in_flight is None:
            threads = sum(client.nthreads().values()) or 1
            in_flight = max(4, 4 * threads)
        self.in_flight = check_int(in_flight, "in_flight", 1)

    def map_unordered(self, fn: Callable[..., Any], items: Iterable[tuple]) -> Iterator[Any]:
        """``fn(*item)`` of every item on the cluster, yielded as each completes."""
        from distributed import as_completed

        items = iter(items)
        pending: deque = deque()
        done = as_completed()

        def submit_one() -> bool:
            item = next(items, None)
            if item is None:
                return False
            # pure=False: two equal items are two tasks (their results are committed twice
            # only if submitted twice, which the build never does).
            done.add(self.client.submit(fn, *item, pure=False))
            pending.append(None)
            return True

        while len(pending) < self.in_flight and submit_one():
            pass
        for future in done:
            pending.popleft()
            result = future.result()  # a task's exception is raised here, in the client
            future.release()
            submit_one()
            yield result


@contextlib.contextmanager
def dask_client(workers: int | None = None, scheduler: str | None = None) -> Iterator[Any]:
    """A client of a local cluster of ``workers`` processes, or of the running ``scheduler``.

    Raises
    ------
    ValueError
        Neither or both given, a bad worker count, or no scheduler answering at the address.
    """
    if (workers is None) == (scheduler is None):
        raise ValueError("distributed build: give either workers or scheduler (one of them)")
    try:
        from distributed import Client, LocalCluster
    except ImportError as exc:  # pragma: no cover - a dependency of the package
        raise ValueError(f"distributed build: dask.distributed is not installed ({exc})") from None
    if scheduler is not None:
        if not isinstance(scheduler, str) or not scheduler.strip():
            raise ValueError(
                f"--scheduler: expected an address such as tcp://host:8786, got {scheduler!r}"
            )
        try:
            client = Client(scheduler, timeout="5s")
        except (OSError, TimeoutError) as exc:
            raise ValueError(
                f"--scheduler: no Dask scheduler answers at {scheduler} ({exc})"
            ) from None
        try:
            yield client
        finally:
            client.close()
        return
    check_int(workers, "workers", 1, 256)
    # One thread a worker (the tasks are CPU-bound Python with OpenCV); OpenCV's own threads
    # limited likewise, so that N workers use about N cores.
    env = {"OMP_NUM_THREADS": "1", "OPENCV_FOR_THREADS_NUM": "1", "OMP_WAIT_POLICY": "PASSIVE"}
    old = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    try:
        cluster = LocalCluster(
            n_workers=int(workers),
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            silence_logs=logging.WARNING,
        )
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    try:
        client = Client(cluster)
        try:
            yield client
        finally:
            client.close()
    finally:
        cluster.close()


def build_memory_distributed(
    source: str | Path,
    out: str | Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    in_flight: int | None = None,
    **options: Any,
) -> BuildReport:
    """:func:`~vmserv.memory.build.build_memory` with its tasks on a Dask cluster.

    Parameters
    ----------
    source, out
        As ``build_memory``.
    workers : int, optional
        Start a local cluster of this many worker processes (closed after the build).
    scheduler : str, optional
        Use the running cluster of this scheduler address instead.
    in_flight : int, optional
        Tasks submitted ahead (see :class:`DaskRunner`).
    **options
        The other options of ``build_memory`` (settings, pairs, codec, index, progress...).
    """
    if "runner" in options:
        raise ValueError("distributed build: the runner is the Dask cluster")
    with dask_client(workers, scheduler) as client:
        _log.info("distributed build: %s", client)
        return build_memory(source, out, runner=DaskRunner(client, in_flight=in_flight), **options)
