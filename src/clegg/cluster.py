"""A Dask cluster as an executor for sweeps and Monte Carlo runs (optional extra ``clegg[dask]``).

``sweep`` and ``monte_carlo`` take any ``concurrent.futures.Executor``; this module only connects
to a running scheduler, checks that its workers run the same clegg, and warms them: each worker
compiles (or loads from numba's cache) the kernel for the loop's orders once, before the first
chunk arrives, so that no chunk pays for it and the chunks' timings are comparable. Workers that
join later compile on their first chunk.
"""
from __future__ import annotations

import contextlib

from . import __version__

#: Seconds to wait for the scheduler when connecting.
CONNECT_TIMEOUT_S = 20


class ClusterError(ValueError):
    """The cluster cannot be used (Dask missing, scheduler unreachable, workers of another clegg)."""


def _require_dask():
    try:
        from dask.distributed import Client
    except ImportError:
        raise ClusterError("a Dask scheduler needs the optional extra: pip install 'clegg[dask]'") from None
    return Client


def _worker_version():
    import clegg
    return clegg.__version__


def warm_kernel(loop):
    """Compile (or load) the S_sigma kernel for ``loop``'s orders in this process: one short point."""
    import numba

    from .simulation.sinusoid import SigmaPoint, s_sigma_points
    from .simulation.steady import SteadyState
    numba.set_num_threads(1)
    quick = SteadyState(n_tau=0.0, min_transient_periods=0, min_periods=2, window=1, min_periods_stochastic=2,
                        max_periods=4)
    s_sigma_points([SigmaPoint(loop, loop.fs / 8, 1.0)], steady=quick, threads=1)
    return True


def warm_workers(client, loop):
    """Run ``warm_kernel(loop)`` once on every worker of ``client``; returns the number of workers."""
    return len(client.run(warm_kernel, loop))


@contextlib.contextmanager
def dask_executor(address, loop=None, timeout=None):
    """Connect to the Dask scheduler at ``address`` and yield an executor for ``executor=``.

    The workers must run the same clegg version as this process (checked); with ``loop`` they are
    warmed for its orders (``warm_workers``). The client is closed on exit; the cluster keeps running.
    ``timeout`` defaults to ``CONNECT_TIMEOUT_S``.

    Raises
    ------
    ClusterError
        Dask is not installed, the scheduler does not answer within ``timeout`` s, it has no
        workers, or its workers run another clegg.
    """
    Client = _require_dask()
    timeout = CONNECT_TIMEOUT_S if timeout is None else timeout
    try:
        client = Client(address, timeout=timeout)
    except (OSError, TimeoutError, ValueError) as exc:
        raise ClusterError(f"--scheduler {address!r}: cannot connect ({str(exc).splitlines()[0] or type(exc).__name__})") \
            from None
    try:
        versions = set(client.run(_worker_version).values())
        if not versions:
            raise ClusterError(f"--scheduler {address!r}: the cluster has no workers")
        if versions != {__version__}:
            raise ClusterError(f"--scheduler {address!r}: workers run clegg {', '.join(sorted(versions))}, this "
                               f"process {__version__}; install the same clegg on every worker")
        if loop is not None:
            warm_workers(client, loop)
        yield client.get_executor()
    finally:
        client.close()
