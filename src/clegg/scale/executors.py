"""Executors for independent chunks of work: in this process (the kernel's threads), in
worker processes, or on any ``concurrent.futures.Executor`` (e.g. a Dask cluster's
``Client(...).get_executor()``).

An executor takes the chunks still to do and calls ``finish(chunk, result)`` in the caller's
process as each one completes, so that the caller can store it at once (an interrupted run
loses only the chunks in flight).

Worker processes are tied to the caller: they never hold its standard streams (a caller
reading our stdout/stderr through pipes sees them close when we exit, whatever kills us), they
die with it (SIGKILL included), they ignore Ctrl-C (the caller decides), and an interruption
of the caller (``KeyboardInterrupt``, or SIGTERM turned into one by the command line) kills
them at once instead of waiting for the chunks in flight.
"""
from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
import sys
import threading
from concurrent.futures import FIRST_COMPLETED, Executor, ProcessPoolExecutor, as_completed, wait
from concurrent.futures.process import BrokenProcessPool

from .. import _validate as V

#: How often a worker checks that its parent is alive where the OS cannot tell it (s).
PARENT_POLL_S = 0.25
#: How worker processes are started: spawn, not fork (the kernel's OpenMP runtime may already run in
#: this process). A spawned worker imports the caller's main script again.
START_METHOD = "spawn"


class WorkerError(RuntimeError):
    """A worker process died before returning its work (the script lacks its ``__main__`` guard,
    or the operating system killed the worker)."""


def run_in_process(run, chunks, finish, *, block=8, threads=None):
    """Run ``run(part, threads=threads)`` on consecutive parts of ``block`` chunks.

    ``run`` returns one result per chunk of its part (one kernel call for the whole part).
    """
    for s in range(0, len(chunks), block):
        part = chunks[s:s + block]
        for c, res in zip(part, run(part, threads=threads)):
            finish(c, res)


@contextlib.contextmanager
def _streams_to_devnull():
    """Point fds 0, 1 and 2 at /dev/null while processes are started, so that they (workers and
    multiprocessing's resource tracker) inherit /dev/null instead of the caller's pipes."""
    for s in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            s.flush()
    saved = []
    null = os.open(os.devnull, os.O_RDWR)
    try:
        for fd in (0, 1, 2):
            try:
                saved.append((fd, os.dup(fd)))
            except OSError:  # a closed standard stream: nothing to protect
                continue
            os.dup2(null, fd)
        yield
    finally:
        for fd, copy in saved:
            os.dup2(copy, fd)
            os.close(copy)
        os.close(null)


def _die_with(parent_pid):
    """In a worker: exit as soon as ``parent_pid`` is gone."""
    if sys.platform.startswith("linux"):
        with contextlib.suppress(Exception):
            import ctypes
            PR_SET_PDEATHSIG = 1
            ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
    if os.getppid() != parent_pid:  # the parent died before we got here
        os._exit(1)

    def watch():
        while True:
            threading.Event().wait(PARENT_POLL_S)
            if os.getppid() != parent_pid:
                os._exit(1)
    threading.Thread(target=watch, daemon=True, name="clegg-parent-watch").start()


def _worker_init(parent_pid):
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _die_with(parent_pid)


def _kill_workers(ex):
    for p in list(getattr(ex, "_processes", {}).values()):
        with contextlib.suppress(Exception):
            p.kill()


def run_in_processes(work, chunks, finish, *, workers):
    """Run ``work(chunk)`` (a picklable module-level function) in ``workers`` processes."""
    ctx = multiprocessing.get_context(START_METHOD)
    with _streams_to_devnull():
        ex = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_worker_init,
                                 initargs=(os.getpid(),))
        try:
            futs = {ex.submit(work, c): c for c in chunks}
        except BaseException:
            _kill_workers(ex)
            ex.shutdown(wait=False, cancel_futures=True)
            raise
    try:
        for fu in as_completed(futs):
            finish(futs[fu], fu.result())
    except BrokenProcessPool as exc:
        _kill_workers(ex)
        ex.shutdown(wait=True, cancel_futures=True)
        raise WorkerError(f"workers={workers}: a worker process died before returning its chunk ({exc}). The workers "
                          f"are started with the {START_METHOD!r} method, which imports the main script again in "
                          "each of them: a script that calls clegg with workers=N at its top level must put that "
                          "code under `if __name__ == \"__main__\":`. Other causes: the operating system killed a "
                          "worker (out of memory)") from None
    except BaseException:
        _kill_workers(ex)  # an interrupted run stops now, not after the chunks in flight
        ex.shutdown(wait=True, cancel_futures=True)
        raise
    ex.shutdown(wait=True)


#: Chunks in flight per ``run_in_executor`` call when the executor does not say how many workers it
#: has: enough to keep a cluster of a few dozen workers busy, few enough that an interrupted run
#: wastes little and the scheduler's queue stays short.
IN_FLIGHT = 64


def parallelism(func, threads=None, workers=None, executor=None):
    """Validated ``(threads, workers, executor)`` of a run of independent chunks.

    ``threads``: kernel threads of a run in this process (default: all cores); ``workers``: that
    many worker processes (one kernel thread each; ``None``: this process, 1: this process with one
    kernel thread unless ``threads`` says otherwise); ``executor``: any
    ``concurrent.futures.Executor`` runs the chunks (one kernel thread each). One of the three
    ways only.
    """
    threads, workers = V.threads(threads), V.workers(workers)
    if executor is not None:
        if not isinstance(executor, Executor):
            raise TypeError(f"executor must be a concurrent.futures.Executor (e.g. dask.distributed.Client(...)"
                            f".get_executor()), got {type(executor).__name__}")
        if workers is not None or threads is not None:
            given = f"workers={workers!r}" if workers is not None else f"threads={threads!r}"
            raise ValueError(f"{func}: give executor or {given.split('=')[0]}, not both (got {given} and an "
                             "executor, whose tasks run one kernel thread each)")
    if threads is not None and workers is not None and workers > 1:
        raise ValueError(f"{func}: threads={threads} is for a run in this process; with workers={workers} each "
                         "worker process runs one kernel thread: give one of the two")
    return threads, workers, executor


def run_in_executor(work, chunks, finish, executor, *, in_flight=IN_FLIGHT):
    """Run ``work(chunk)`` on ``executor``, at most ``in_flight`` chunks at a time.

    Results come back to this process and ``finish(chunk, result)`` is called here, once per chunk,
    as each completes (the executor's workers never write). A failed chunk raises here after the
    chunks still queued are cancelled; the executor is the caller's and is not shut down. A
    distributed executor that loses a worker reruns its chunks itself (Dask does), and each chunk's
    result is still taken once: from the future that completed.
    """
    it = iter(chunks)
    pending = {}

    def submit_more():
        while len(pending) < in_flight:
            c = next(it, None)
            if c is None:
                return
            pending[executor.submit(work, c)] = c

    try:
        submit_more()
        while pending:
            done, _ = wait(list(pending), return_when=FIRST_COMPLETED)
            for fu in done:
                c = pending.pop(fu)
                finish(c, fu.result())
            submit_more()
    except BaseException:
        for fu in pending:
            fu.cancel()
        raise


def run_stored(todo, done, *, local, remote, store=None, bar=None, threads=None, workers=None, executor=None,
               block=8):
    """Run the chunks ``todo`` and collect their results in ``done`` (``{chunk.index: result}``).

    ``executor`` given: ``remote(chunk)`` on it; ``workers > 1``: ``remote`` in worker processes;
    otherwise ``local(part, threads=threads)`` in this process on parts of ``block`` chunks, with one
    kernel thread when ``workers`` was given (``workers=1``, or one chunk to do), as in a worker. Each result
    is stored at once (``store.save(index, result)``, by this process only) and counted on the
    progress ``bar`` (``len(result)``), which is closed at the end.
    """
    def finish(chunk, result):
        done[chunk.index] = result
        if store is not None:
            store.save(chunk.index, result)
        if bar is not None:
            bar.update(len(result))

    try:
        if executor is not None:
            run_in_executor(remote, todo, finish, executor)
        elif workers is not None and workers > 1 and len(todo) > 1:
            run_in_processes(remote, todo, finish, workers=workers)
        else:
            if workers is not None and threads is None:  # workers=N means N processes of one thread each
                threads = 1
            run_in_process(local, todo, finish, block=block, threads=threads)
    finally:
        if bar is not None:
            bar.close()
    return done
