"""Worker processes of ``clegg run --workers 2`` are tied to their parent: a parent killed with
SIGKILL leaves no worker (nor multiprocessing's resource tracker) holding the caller's pipes, and
SIGINT/SIGTERM stop the whole run at once, leaving the folder resumable. Real processes, real
signals."""
import json
import os
import signal
import subprocess
import sys
import time
import warnings

import pytest
from study_texts import study

from clegg.scale.store import ResultStoreWarning

STUDY = study("mass", tr_k="[%s]" % ", ".join(f"{0.5 + 0.01 * i:.2f}" for i in range(300)))


def _default_sigint():
    # a process started in the background of a shell inherits SIGINT ignored: Ctrl-C comes from a terminal
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _start(tmp_path):
    study = tmp_path / "many_k.toml"
    study.write_text(STUDY)
    out = tmp_path / "out"
    p = subprocess.Popen([sys.executable, "-m", "clegg.cli", "run", str(study), "--out", str(out), "--workers", "2",
                          "--quiet"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True,
                         preexec_fn=_default_sigint)
    deadline = time.monotonic() + 300
    while not list((out / "sweep").glob("chunk_*.json")):  # the workers are computing
        assert p.poll() is None and time.monotonic() < deadline, p.communicate()
        time.sleep(0.1)
    return p, study, out


def _group_alive(pgid):
    try:
        os.killpg(pgid, 0)
        return True
    except ProcessLookupError:
        return False


def _wait_group_gone(pgid, seconds=10):
    deadline = time.monotonic() + seconds
    while _group_alive(pgid) and time.monotonic() < deadline:
        time.sleep(0.05)
    return not _group_alive(pgid)


@pytest.mark.slow
def test_sigkill_of_the_parent_releases_the_pipes_and_kills_the_workers(tmp_path):
    p, _, _ = _start(tmp_path)
    p.kill()
    t0 = time.monotonic()
    p.communicate(timeout=30)  # blocks while anyone still holds the pipes
    released = time.monotonic() - t0
    assert _wait_group_gone(p.pid), "a worker outlived its parent"
    assert released < 5, released


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_sigterm_and_sigint_stop_the_run_and_leave_it_resumable(tmp_path, sig, monkeypatch):
    p, study, out = _start(tmp_path)
    t0 = time.monotonic()
    if sig == signal.SIGINT:
        os.killpg(p.pid, sig)  # Ctrl-C reaches the whole process group
    else:
        p.send_signal(sig)
    _, err = p.communicate(timeout=60)
    stopped = time.monotonic() - t0
    assert _wait_group_gone(p.pid)
    assert p.returncode == 1 and err.decode().strip().splitlines()[-1].startswith("clegg: interrupted"), err
    assert stopped < 5, stopped  # about a second on an idle machine; the bound allows for a loaded one
    done = sorted((out / "sweep").glob("chunk_*.json"))
    assert done
    for f in done:
        json.loads(f.read_text())
    # resuming sees the same sweep and no damaged file; stop it at its first kernel call
    import clegg.scale.sweeps as sw

    class Stop(Exception):
        pass

    def first_call(chunks, threads=None):
        raise Stop(len(chunks))
    monkeypatch.setattr(sw, "run_chunks", first_call)
    from clegg.studyfile.study_file import run_study
    with warnings.catch_warnings():
        warnings.simplefilter("error", ResultStoreWarning)
        with pytest.raises(Stop):
            run_study(study, out, resume=True, quiet=True)
