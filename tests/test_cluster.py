"""Dask scheduler addresses and the checks run before any work reaches a cluster."""
import pytest
from bad_input_cases import NOWHERE, after_bad_addresses, dask_call, refuses, stage

import clegg

# ---------------------------------------------------------------- bad inputs
BAD_INPUTS = [
    ("dask address empty", dask_call(""), TypeError, "address must be a scheduler address"),
    ("dask address None", dask_call(None), TypeError, "address must be a scheduler address"),
    ("dask address a number", dask_call(8786), TypeError, "address must be a scheduler address"),
    ("dask unreachable", dask_call(NOWHERE, timeout=1), clegg.ClusterError, "tcp://127.0.0.1:1.*cannot connect"),
    ("dask malformed address", dask_call("not a url::", timeout=1), clegg.ClusterError, "not a url::"),
    ("dask unknown protocol", dask_call("foo://127.0.0.1:1", timeout=1), clegg.ClusterError, "foo://"),
    ("dask missing port", dask_call("tcp://host", timeout=1), clegg.ClusterError, "missing port"),
    ("dask unreachable after malformed ones", lambda: after_bad_addresses(), clegg.ClusterError,
     "tcp://127.0.0.1:1.*cannot connect"),
    ("dask timeout = 0", dask_call(NOWHERE, timeout=0), ValueError, "timeout must be > 0"),
    ("dask timeout 'x'", dask_call(NOWHERE, timeout="x"), TypeError, "timeout must be a real number"),
    ("dask loop not a Loop", dask_call(NOWHERE, loop="stage", timeout=1), TypeError, "loop must be a clegg.Loop"),
    ("warm_workers not a client", lambda: clegg.warm_workers("client", stage()), TypeError,
     "client must be a dask.distributed.Client"),
    ("warm_workers loop not a Loop", lambda: clegg.warm_workers(None, "stage"), TypeError,
     "loop must be a clegg.Loop"),
]


@pytest.mark.parametrize("call, exc, match", [c[1:] for c in BAD_INPUTS], ids=[c[0] for c in BAD_INPUTS])
def test_bad_input_case(call, exc, match):
    refuses(call, exc, match)


class _ClientOfWorkersWithoutClegg:
    """A stand-in for ``dask.distributed.Client`` whose workers fail to unpickle clegg's probe."""

    closed = False

    def __init__(self, address, timeout=None):
        pass

    def run(self, fn, *args):
        raise ModuleNotFoundError("No module named 'clegg'")

    def close(self):
        type(self).closed = True


def test_dask_workers_without_clegg_give_one_cluster_error_line(monkeypatch):
    import clegg.scale.cluster
    monkeypatch.setattr(clegg.scale.cluster, "_require_dask", lambda: _ClientOfWorkersWithoutClegg)
    monkeypatch.setattr(clegg.scale.cluster, "_check_address", lambda address: None)
    with pytest.raises(clegg.ClusterError) as info:
        with clegg.dask_executor("tcp://10.0.0.1:8786", timeout=1):
            pass
    msg = str(info.value)
    assert "\n" not in msg and info.value.__cause__ is None and info.value.__suppress_context__, msg
    assert msg.startswith("--scheduler 'tcp://10.0.0.1:8786': the workers cannot import clegg "
                          "(ModuleNotFoundError: No module named 'clegg'); install clegg "), msg
    assert _ClientOfWorkersWithoutClegg.closed  # the client is closed all the same
