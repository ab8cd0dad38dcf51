"""Run independent jobs, such as benchmark scenes, serially, on local processes or on Dask.

:func:`run_map` applies one function to each item. It has three backends, and each returns
the same list in the order of the items:

- ``jobs=1`` (the default): a plain loop in this process.
- ``jobs=N``: ``N`` worker processes on this machine.
- ``dask=ADDRESS``: the workers of a Dask cluster (``distributed``), for sweeps too big for
  one machine.

The results match the serial run exactly when ``fn`` depends only on its item (every
seed comes from the item, and nothing comes from global state). ``fn`` and the items are
pickled, so ``fn`` has to be a top-level function in a module that the workers can import.

Local workers are *spawned*: each one is a fresh interpreter. A forked worker would
inherit the parent's threads (OpenBLAS's pool, rich's refresh thread, a Dask client's
event loop) and any locks those threads held, and it can deadlock (matplotlib's font
cache, for example) or crash (macOS frameworks). ``forkserver`` is also safe, but it only
exists on POSIX, and its server, which the parent starts once, keeps whatever modules it
preloaded. Spawn works on every OS. Its cost is paid once per worker: the worker imports
nlosloc again, about 1.3 s. Each worker uses one BLAS/OpenMP thread, so ``N`` workers use
about ``N`` cores.
"""

from __future__ import annotations

import multiprocessing
import numbers
import os
import signal
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor, as_completed

from nlosloc.errors import NlosError


class ClusterError(NlosError, RuntimeError):
    """A Dask scheduler could not be reached, or its address is malformed."""


class JobError(RuntimeError):
    """One job raised. ``index`` and ``item`` name it, and ``__cause__`` is its exception."""

    def __init__(self, index: int, item, exc: BaseException):
        super().__init__(f"job {index} ({_short_repr(item)}) failed: {exc}")
        self.index = index
        self.item = item


def run_map(
    fn: Callable,
    items: Iterable,
    *,
    jobs: int = 1,
    dask=None,
    progress: Callable[[int, int], object] | None = None,
    connect_timeout: float = 10.0,
) -> list:
    """Apply ``fn`` to every item. The results come back in the order of ``items``.

    Parameters
    ----------
    fn : callable
        ``fn(item) -> result``. For ``jobs > 1`` or ``dask``, it must be a top-level
        function that the workers can import, and its items and results must pickle.
    items : iterable
        The jobs' inputs. They are read into a list first.
    jobs : int, default 1
        How many local worker processes to use. 1 runs the loop in this process.
    dask : str, distributed.Client or distributed cluster, optional
        Run on a Dask cluster instead. This is a scheduler address such as
        ``"tcp://scheduler-host:8786"``, a connected ``Client`` (left open), or a cluster
        object such as ``LocalCluster`` (a client is opened on it, then closed). The
        cluster's workers set their own thread counts. The Nanny sets one BLAS thread
        per worker by default. Cannot be combined with ``jobs > 1``.
    progress : callable, optional
        Called as ``progress(done, total)`` in this process after each job completes.
    connect_timeout : float, default 10.0
        Seconds to wait for a Dask scheduler to answer.

    Returns
    -------
    list
        ``[fn(item) for item in items]``.

    Raises
    ------
    ValueError
        ``jobs`` is not an integer >= 1, or both ``jobs > 1`` and ``dask`` were given.
    ClusterError
        ``dask`` is an address that is malformed or does not answer within
        ``connect_timeout``.
    JobError
        A job raised. The exception is chained, and the remaining jobs are cancelled.
    ImportError
        ``dask`` was given but ``distributed`` is not installed.
    """
    jobs = _check_jobs(jobs)
    if dask is not None and jobs != 1:
        raise ValueError(f"give either jobs (got {jobs}) or dask, not both")
    if progress is not None and not callable(progress):
        raise TypeError(f"progress must be callable or None, got {type(progress).__name__}")
    items = list(items)
    if not items:
        return []
    if dask is not None:
        return _run_dask(fn, items, dask, progress, connect_timeout)
    if jobs > 1:
        return _run_processes(fn, items, jobs, progress)
    results = []
    for i, item in enumerate(items):
        try:
            results.append(fn(item))
        except Exception as exc:
            raise JobError(i, item, exc) from exc
        if progress is not None:
            progress(i + 1, len(items))
    return results


def _check_jobs(jobs) -> int:
    """``jobs`` as an int >= 1, or ValueError."""
    if isinstance(jobs, bool) or not isinstance(jobs, numbers.Integral) or jobs < 1:
        raise ValueError(f"jobs must be an integer >= 1, got {jobs!r}")
    return int(jobs)


def _short_repr(item, width: int = 80) -> str:
    """``repr(item)`` on one line, cut to ``width`` characters."""
    r = " ".join(repr(item).split())
    return r if len(r) <= width else r[: width - 3] + "..."


def _run_processes(fn, items: list, jobs: int, progress) -> list:
    """Run the jobs on ``jobs`` spawned local processes (see the module docstring)."""
    pool = ProcessPoolExecutor(
        max_workers=min(jobs, len(items)),
        mp_context=multiprocessing.get_context("spawn"),
        initializer=_init_worker,
        initargs=(1,),
    )
    try:
        index = {pool.submit(fn, item): i for i, item in enumerate(items)}
        results = [None] * len(items)
        for done, fut in enumerate(as_completed(index), start=1):
            i = index[fut]
            exc = fut.exception()
            if exc is not None:
                raise JobError(i, items[i], exc) from exc
            results[i] = fut.result()
            if progress is not None:
                progress(done, len(items))
    except BaseException:
        # Do not wait for the other running jobs: stop them (a worker ignores Ctrl-C, see
        # _init_worker, and the interpreter's exit would wait for it). Drop the jobs that
        # have not started. The executor has no public way to stop a running job.
        for proc in list((getattr(pool, "_processes", None) or {}).values()):
            proc.terminate()
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown(wait=True)
    return results


def _init_worker(threads: int) -> None:
    """Limit a fresh worker to ``threads`` BLAS/OpenMP threads; let it ignore Ctrl-C.

    Ctrl-C reaches every process of the terminal's group; a worker that took it would
    report a KeyboardInterrupt as its job's result and go on to the next job. The
    parent stops the workers instead (:func:`_run_processes`).

    The environment variables cover libraries that load later. A library loads its
    thread pool once and reads them then. threadpoolctl covers the libraries that are
    already loaded. Spawn imports the parent's ``__main__`` before this initializer
    runs, and the ``nlosloc`` console script imports numpy that way.
    """
    for var in (
        "OMP_NUM_THREADS",
        "OPENBLAS_NUM_THREADS",
        "MKL_NUM_THREADS",
        "BLIS_NUM_THREADS",
        "VECLIB_MAXIMUM_THREADS",
        "NUMEXPR_NUM_THREADS",
    ):
        os.environ[var] = str(threads)
    import threadpoolctl

    threadpoolctl.threadpool_limits(limits=threads)
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _import_distributed():
    """The ``distributed`` module, or an ImportError that says how to install it."""
    try:
        import distributed
    except ImportError as exc:
        raise ImportError(
            "running on a Dask cluster needs the 'distributed' package: "
            "pip install 'distributed>=2024'"
        ) from exc
    return distributed


def _open_client(distributed, dask, timeout: float):
    """A client for ``dask``, and whether this module opened it (and so must close it)."""
    if isinstance(dask, distributed.Client):
        return dask, False
    if isinstance(dask, distributed.deploy.Cluster):
        return distributed.Client(dask, set_as_default=False), True
    if not isinstance(dask, str):
        raise TypeError(
            "dask must be a scheduler address, a distributed.Client or a cluster, "
            f"got {type(dask).__name__}"
        )
    try:
        return distributed.Client(dask, timeout=timeout, set_as_default=False), True
    except ValueError as exc:
        raise ClusterError(f"{dask!r} is not a Dask scheduler address: {exc}") from None
    except OSError as exc:  # TimeoutError is an OSError
        raise ClusterError(
            f"no Dask scheduler answered at {dask!r} within {timeout:g} s: {exc}"
        ) from None


def _run_dask(fn, items: list, dask, progress, timeout: float) -> list:
    """Run the jobs on a Dask cluster's workers."""
    distributed = _import_distributed()
    client, owned = _open_client(distributed, dask, timeout)
    try:
        futures = client.map(fn, items, pure=False)
        index = {fut.key: i for i, fut in enumerate(futures)}
        completed = distributed.as_completed(futures, loop=client.loop)
        for done, fut in enumerate(completed, start=1):
            if fut.status == "error":
                i = index[fut.key]
                exc = fut.exception()
                client.cancel(futures)
                raise JobError(i, items[i], exc) from exc
            if progress is not None:
                progress(done, len(items))
        return client.gather(futures)
    finally:
        if owned:
            client.close()
