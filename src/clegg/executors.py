"""Executors for independent chunks of work: in this process (the kernel's threads) or in
worker processes.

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
from concurrent.futures import ProcessPoolExecutor, as_completed

#: How often a worker checks that its parent is alive where the OS cannot tell it (s).
PARENT_POLL_S = 0.25


def run_in_process(run, chunks, finish, *, block=8, jobs=None):
    """Run ``run(part, jobs=jobs)`` on consecutive parts of ``block`` chunks.

    ``run`` returns one result per chunk of its part (one kernel call for the whole part).
    """
    for s in range(0, len(chunks), block):
        part = chunks[s:s + block]
        for c, res in zip(part, run(part, jobs=jobs)):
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
    # spawn, not fork: the kernel's OpenMP runtime may already run in this process
    ctx = multiprocessing.get_context("spawn")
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
    except BaseException:
        _kill_workers(ex)  # an interrupted run stops now, not after the chunks in flight
        ex.shutdown(wait=True, cancel_futures=True)
        raise
    ex.shutdown(wait=True)
