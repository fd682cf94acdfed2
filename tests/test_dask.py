"""Sweeps and Monte Carlo on the session's Dask LocalCluster (conftest ``dask_cluster``; the optional
extra clegg[dask], installed by `make test`): the same table as the local run, a worker killed
mid-run loses and doubles nothing, and a run resumes from its folder."""
import os
import signal
import threading
from concurrent.futures import Executor

import numpy as np
import pytest

import clegg
from clegg import systems

pytest.importorskip("dask.distributed")


@pytest.fixture(scope="module")
def stage():
    return clegg.Loop(systems.stage_plant(), systems.stage_controller(), 10e3, clegg.Sensor(clegg.Quantizer(q=80e-9)))


UNC = clegg.Uncertainty(gain=clegg.Distribution.uniform(0.8, 1.2), noise_level=clegg.Distribution.uniform(0, 2e-8))
F = np.array([2.0, 30.0, 300.0])


def test_warm_workers_and_version_check(dask_client, stage):
    from clegg.scale.cluster import warm_workers
    client = dask_client
    assert warm_workers(client, stage) == 2


def test_sweep_and_monte_carlo_on_dask_equal_the_local_run(dask_client, stage, tmp_path):
    client = dask_client
    ex = client.get_executor()
    grid = {"k": [0, 2.5], "q": [40e-9, 80e-9]}
    local = clegg.sweep(stage, grid, F, 30e-6, progress=False)
    remote = clegg.sweep(stage, grid, F, 30e-6, progress=False, executor=ex, out=tmp_path / "sweep")
    assert remote.rows == local.rows
    a = clegg.monte_carlo(stage, UNC, F, 30e-6, n=6, chunk=2, progress=False)
    b = clegg.monte_carlo(stage, UNC, F, 30e-6, n=6, chunk=2, progress=False, executor=ex, out=tmp_path / "mc")
    assert b.samples.rows() == a.samples.rows()
    np.testing.assert_array_equal(b.s_meas_pct_db, a.s_meas_pct_db)


class KillAWorker(Executor):
    """Delegates to a Dask executor; when the first chunk comes back, SIGKILLs a worker process
    that has chunks of its own (the nanny restarts it, the scheduler reassigns its chunks)."""

    def __init__(self, client):
        self.client = client
        self.inner = client.get_executor()
        self.lock = threading.Lock()
        self.killed = None
        self.submitted = 0
        self.futures = []
        self.done_at_kill = None
        self.pids = client.run(os.getpid)

    def _kill(self, _):
        # done callbacks run on the client's event loop: ask the scheduler from another thread
        with self.lock:
            if self.killed is not None:
                return
            self.killed = 0
        threading.Thread(target=self._kill_busy_worker).start()

    def _kill_busy_worker(self):
        busy = [w for w, tasks in self.client.processing().items() if tasks and w in self.pids] or list(self.pids)
        self.killed = self.pids[busy[0]]
        os.kill(self.killed, signal.SIGKILL)
        self.done_at_kill = sum(f.done() for f in self.futures)

    def submit(self, fn, *args, **kwargs):
        self.submitted += 1
        fu = self.inner.submit(fn, *args, **kwargs)
        self.futures.append(fu)
        fu.add_done_callback(self._kill)
        return fu


def test_a_worker_killed_mid_run_loses_and_doubles_nothing_and_the_run_resumes(dask_client, stage, tmp_path,
                                                                              monkeypatch):
    client = dask_client
    out = tmp_path / "mc"
    local = clegg.monte_carlo(stage, UNC, F, 30e-6, n=12, chunk=1, progress=False)
    finished = []
    import clegg.scale.store as st
    real_save = st.ChunkStore.save
    monkeypatch.setattr(st.ChunkStore, "save", lambda self, i, rows: finished.append(i) or real_save(self, i, rows))
    killer = KillAWorker(client)
    got = clegg.monte_carlo(stage, UNC, F, 30e-6, n=12, chunk=1, progress=False, executor=killer, out=out)
    assert killer.killed in killer.pids.values() and killer.done_at_kill < 12  # it struck mid-run
    assert sorted(finished) == list(range(12))       # each chunk stored exactly once
    assert got.samples.rows() == local.samples.rows()  # nothing lost, nothing doubled, same numbers
    client.wait_for_workers(2, timeout=60)
    assert set(client.run(os.getpid).values()) != set(killer.pids.values())  # a worker was replaced
    # resume on the cluster: only the chunks missing from the folder are sent
    for i in (3, 7):
        (out / f"chunk_{i:05d}.json").unlink()
    counting = KillAWorker(client)
    counting.killed = 0  # this one kills nobody
    again = clegg.monte_carlo(stage, UNC, F, 30e-6, n=12, chunk=1, progress=False, executor=counting, out=out)
    assert counting.submitted == 2
    assert again.samples.rows() == local.samples.rows()


def test_tutorial_dask_example_runs_as_a_script(tmp_path, stage):
    """The tutorial's LocalCluster example (a script: it needs the __main__ guard) runs as written."""
    import re
    import subprocess
    import sys
    from pathlib import Path
    text = (Path(__file__).parent.parent / "docs" / "tutorial.md").read_text()
    block = next(b for b in re.findall(r"```python\n(.*?)```", text, re.S) if "LocalCluster" in b)
    import doctest
    (tmp_path / "example.py").write_text(doctest.script_from_examples(block))   # the >>> session as a script
    p = subprocess.run([sys.executable, "example.py"], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    assert len(list((tmp_path / "results" / "mc_stage").glob("chunk_*.json"))) == 1
    local = clegg.monte_carlo(stage, clegg.Uncertainty(gain=clegg.Distribution.uniform(0.8, 1.2)),
                              np.logspace(1, 2.7, 3), 30e-6, n=4, progress=False)
    assert p.stdout.strip().splitlines()[-1] == str(local.percentile_db(50).round(1))
