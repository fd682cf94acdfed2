"""Executors for independent chunks of work: in this process (the kernel's threads) or in
worker processes.

An executor takes the chunks still to do and calls ``finish(chunk, result)`` in the caller's
process as each one completes, so that the caller can store it at once (an interrupted run
loses only the chunks in flight).
"""
from __future__ import annotations

import multiprocessing
from concurrent.futures import ProcessPoolExecutor, as_completed


def run_in_process(run, chunks, finish, *, block=8, jobs=None):
    """Run ``run(part, jobs=jobs)`` on consecutive parts of ``block`` chunks.

    ``run`` returns one result per chunk of its part (one kernel call for the whole part).
    """
    for s in range(0, len(chunks), block):
        part = chunks[s:s + block]
        for c, res in zip(part, run(part, jobs=jobs)):
            finish(c, res)


def run_in_processes(work, chunks, finish, *, workers):
    """Run ``work(chunk)`` (a picklable module-level function) in ``workers`` processes."""
    # spawn, not fork: the kernel's OpenMP runtime may already run in this process
    with ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn")) as ex:
        futs = {ex.submit(work, c): c for c in chunks}
        for fu in as_completed(futs):
            finish(futs[fu], fu.result())
