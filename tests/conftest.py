import logging
import os
import time
import warnings

import matplotlib

matplotlib.use("Agg")

import pytest

from clegg import systems

# The paper's two loops. Their numbers live once, in clegg.systems.


@pytest.fixture
def stage_plant():
    """The paper's precision stage."""
    return systems.stage_plant()


@pytest.fixture
def stage_controller():
    return systems.stage_controller()


@pytest.fixture
def mass_plant():
    return systems.mass_plant()


@pytest.fixture
def mass_controller():
    return systems.mass_controller()


# One Dask cluster for the session: two worker processes of one thread each (the optional extra
# clegg[dask]; the tests that use it are skipped without it).
@pytest.fixture(scope="session")
def dask_cluster():
    """A ``dask.distributed.LocalCluster`` of 2 worker processes, 1 thread each, no dashboard."""
    distributed = pytest.importorskip("dask.distributed")
    with warnings.catch_warnings():  # Dask's start-up notices, not the tests' warnings
        warnings.simplefilter("ignore")
        cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                           dashboard_address=None, silence_logs=50)
    try:
        yield cluster
    finally:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            cluster.close()


@pytest.fixture(scope="session")
def dask_client(dask_cluster):
    """A ``dask.distributed.Client`` of ``dask_cluster``."""
    distributed = pytest.importorskip("dask.distributed")
    with distributed.Client(dask_cluster) as client:
        yield client


# ----------------------------------------------------------------------------- kernel compiles
# Every kernel compile announced by clegg.simulation.compile_notice, charged to the test that ran
# it (those under 1 s are test stand-ins); the terminal summary lists them (where a cold run's
# time goes). CLEGG_COMPILE_LOG=path
# also appends them to that file as "seconds<TAB>test<TAB>what" lines.

class _CompileLog(logging.Handler):
    def __init__(self):
        super().__init__(logging.INFO)
        self.test = "(collection)"
        self.events = []

    def emit(self, record):
        msg = record.getMessage()
        if msg.startswith("compiled ") and float(msg.rsplit(" in ", 1)[1].split()[0]) >= 1.0:
            self.events.append((float(msg.rsplit(" in ", 1)[1].split()[0]), self.test, msg.split(" in ")[0]))


_compile_log = _CompileLog()


def pytest_sessionstart(session):
    logger = logging.getLogger("clegg.simulation")
    logger.addHandler(_compile_log)
    if logger.level == logging.NOTSET or logger.level > logging.INFO:
        logger.setLevel(logging.INFO)
    _compile_log.t0 = time.monotonic()


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    _compile_log.test = item.nodeid
    yield


def pytest_terminal_summary(terminalreporter):
    ev = _compile_log.events
    if not ev:
        return
    total = sum(e[0] for e in ev)
    terminalreporter.write_sep("-", f"kernel compiles: {len(ev)}, {total:.0f} s")
    for s, test, what in sorted(ev, reverse=True):
        terminalreporter.write_line(f"{s:7.1f} s  {test}  {what.removeprefix('compiled ')}")
    path = os.environ.get("CLEGG_COMPILE_LOG")
    if path:
        with open(path, "a", encoding="utf-8") as f:
            f.writelines(f"{s:.1f}\t{test}\t{what}\n" for s, test, what in ev)
