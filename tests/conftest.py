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
