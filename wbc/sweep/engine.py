"""The Dask engine: a cluster to run on, and tasks streamed through it as they finish.

By default a ``dask.distributed.LocalCluster`` is started with one single-threaded worker
process per core (``--workers N`` for another count), its scratch files in the sweep's
scratch folder; ``--scheduler tcp://HOST:8786`` connects to a running cluster instead (see
docs/sweeps.md for ``dask scheduler`` and ``dask worker``). One run is one task. At most
:data:`WINDOW_PER_THREAD` tasks per worker thread are in flight, so that a sweep of any size
keeps a bounded memory on the client and the scheduler; results are handed over in batches
of those that have finished (each batch becomes one part of the results). A task whose
worker died is handed over as a failure, never dropped.
"""

from __future__ import annotations

import contextlib
import logging
import os
import sys
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn, TypeVar

from wbc.exceptions import WbcError

if TYPE_CHECKING:
    from dask.typing import Key
    from distributed import Client, Future
    from tqdm import tqdm

__all__ = ["WINDOW_PER_THREAD", "check_scheduler", "connect", "stream"]

WINDOW_PER_THREAD = 4

Task = TypeVar("Task", bound=tuple[Any, ...])
"""A task: a named tuple whose first field is its id."""
Result = TypeVar("Result")


def default_workers() -> int:
    """The cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def check_scheduler(address: str) -> None:
    """Refuse a scheduler address Dask cannot read (checked before anything is written).

    Raises:
        WbcError: No scheme Dask knows, or a ``tcp``/``tls`` address without a port.
    """
    from distributed.comm.addressing import parse_address
    from distributed.comm.registry import get_backend

    try:
        scheme, location = parse_address(address)
        backend = get_backend(scheme)
        if scheme in ("tcp", "tls"):
            backend.get_address_host_port(location)
    except ValueError as exc:
        raise WbcError(
            f"--scheduler {address}: not a Dask scheduler address ({exc}); give tcp://HOST:PORT"
        ) from None


@contextlib.contextmanager
def connect(
    scheduler: str | None = None, workers: int | None = None, scratch: Path | None = None
) -> Iterator[Client]:
    """A Dask client on a new local cluster, or on the scheduler at ``scheduler``.

    Args:
        scheduler: Address of a running scheduler (``tcp://host:8786``), or None.
        workers: Worker processes of the local cluster (default: the cores).
        scratch: Folder for the local workers' files (and the isolated runs' working
            directory).

    Raises:
        WbcError: The scheduler address is invalid or cannot be reached.
    """
    from distributed import Client, LocalCluster

    from wbc.sweep.isolation import SCRATCH_VARIABLE

    if not logging.getLogger().isEnabledFor(logging.INFO):  # wbc -v shows Dask's log
        logging.getLogger("distributed").setLevel(logging.ERROR)

    if scheduler is not None:
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise WbcError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from exc
        with client:
            yield client
        return
    env = {SCRATCH_VARIABLE: str(scratch)} if scratch is not None else {}
    cluster = LocalCluster(
        n_workers=workers or default_workers(),
        threads_per_worker=1,
        processes=True,
        dashboard_address=None,
        local_directory=None if scratch is None else str(scratch),
        silence_logs=logging.ERROR,
        env=env,
    )
    with cluster, Client(cluster) as client:
        yield client


def _progress(total: int, done: int, description: str, enabled: bool | None) -> tqdm[NoReturn]:
    from tqdm import tqdm

    from wbc.progress import progress_enabled

    return tqdm(
        total=total,
        initial=done,
        desc=description,
        unit="run",
        file=sys.stderr,
        disable=not progress_enabled(enabled),
        smoothing=0.05,
    )


def stream(
    client: Client,
    function: Callable[[Task], Result],
    tasks: Sequence[Task],
    on_batch: Callable[[list[tuple[Task, Result]]], None],
    on_failure: Callable[[Task, str], Result],
    description: str,
    skipped: int = 0,
    progress: bool | None = None,
) -> None:
    """Run ``function(task)`` for every task on the cluster; hand over ``(task, result)``
    pairs in batches as they finish.

    Args:
        client: A Dask client.
        function: The task function (a module-level function, it never raises).
        tasks: The tasks; each has a ``key`` made from its first field (its id).
        on_batch: Called with each batch of finished ``(task, result)`` pairs.
        on_failure: The result of a task whose worker died: ``on_failure(task, message)``.
        description: Label of the progress bar.
        skipped: Tasks already done before (counted in the progress bar's total).
        progress: Show a progress bar (count, rate and ETA): True or False to force, None
            for "on a terminal" (:func:`wbc.progress.progress_enabled`).
    """
    from distributed import as_completed

    if not tasks:
        return
    threads = sum(client.nthreads().values()) or 1
    window = WINDOW_PER_THREAD * threads
    pending = iter(tasks)
    by_key: dict[Key, Task] = {}

    def submit(task: Task) -> Future:
        future = client.submit(function, task, key=f"{description}-{task[0]}", pure=False)
        by_key[future.key] = task
        return future

    first = [submit(task) for _, task in zip(range(window), pending, strict=False)]
    finished = as_completed(first)
    batch: list[tuple[Task, Result]] = []
    with _progress(len(tasks) + skipped, skipped, description, progress) as bar:
        for future in finished:
            task = by_key.pop(future.key)
            if future.status == "finished":
                batch.append((task, future.result()))
            else:
                try:
                    message = f"the worker failed: {future.exception()!r}"
                except Exception as exc:  # cancelled: the scheduler lost it
                    message = f"the task was lost: {exc!r}"
                batch.append((task, on_failure(task, message)))
            future.release()
            following = next(pending, None)
            if following is not None:
                finished.add(submit(following))
            if not finished.has_ready():
                on_batch(batch)
                bar.update(len(batch))
                batch = []
        if batch:
            on_batch(batch)
            bar.update(len(batch))
