"""Result folders survive kills and damage: every file is written whole or not at all, and a
damaged chunk or manifest is named in a warning and recomputed from what is valid."""
import json
import subprocess
import sys
import textwrap

import pytest
from study_texts import study

import clegg
from clegg import systems
from clegg.cli import main
from clegg.scale.store import ResultStoreWarning
from clegg.scale.sweeps import sweep

GRID = {"q": [0.0, 1e-5, 2e-5]}
FREQS = [5.0, 50.0]

# A child process that dies (like a SIGKILL: no cleanup, no flush of Python state) in the middle
# of its n-th atomic file write: the temporary file holds half of its bytes, the target is untouched.
KILLER = textwrap.dedent("""
    import os, sys
    import clegg.fileio as fio
    n_kill, count, real = int(sys.argv[1]), [0], fio._commit
    def dying(tmp, path):
        count[0] += 1
        if count[0] == n_kill:
            size = os.path.getsize(tmp)
            with open(tmp, "r+b") as fh:
                fh.truncate(size // 2)
            os._exit(9)
        real(tmp, path)
    fio._commit = dying
""")

SWEEP_CHILD = KILLER + textwrap.dedent("""
    import clegg
    from clegg import systems
    loop = clegg.Loop(systems.mass_plant(), systems.mass_controller(), 10e3)
    clegg.sweep(loop, {"q": [0.0, 1e-5, 2e-5]}, [5.0, 50.0], 1e-3, out=sys.argv[2], progress=False, block=1)
""")


@pytest.fixture(scope="module")
def loop():
    return clegg.Loop(systems.mass_plant(), systems.mass_controller(), 10e3)


@pytest.fixture(scope="module")
def clean(loop):
    return sweep(loop, GRID, FREQS, 1e-3, progress=False, block=1).rows


def _child(code, *args):
    return subprocess.run([sys.executable, "-c", code, *map(str, args)], capture_output=True, text=True, timeout=300)


@pytest.mark.parametrize("n_kill", [1, 2, 3, 4])  # the manifest, then one chunk per setting
def test_kill_during_each_sweep_write_then_resume(tmp_path, loop, clean, n_kill):
    out = tmp_path / "sweep"
    assert _child(SWEEP_CHILD, n_kill, out).returncode == 9
    for p in out.glob("*.json"):
        json.loads(p.read_text())  # every file there is whole
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("error", ResultStoreWarning)  # nothing was damaged: nothing to warn about
        again = sweep(loop, GRID, FREQS, 1e-3, out=out, progress=False, block=1)
    assert again.rows == clean
    assert not list(out.glob(".*.tmp"))


def _damage_truncate(p):
    p.write_bytes(p.read_bytes()[: p.stat().st_size // 2])


def _damage_drop_rows(p):
    d = json.loads(p.read_text())
    d["rows"] = d["rows"][:1]  # a chunk holding 1 of its 2 rows, still valid JSON
    p.write_text(json.dumps(d))


def _damage_value(p):
    d = json.loads(p.read_text())
    d["rows"][0]["s_meas_db"] += 1.0  # checksum no longer matches
    p.write_text(json.dumps(d))


def _damage_empty(p):
    p.write_bytes(b"")


@pytest.mark.parametrize("target, damage, why", [
    ("chunk_00001.json", _damage_truncate, "Expecting"),
    ("chunk_00001.json", _damage_drop_rows, "holds 1 of its 2 rows"),
    ("chunk_00002.json", _damage_value, "checksum"),
    ("sweep.json", _damage_empty, "Expecting value"),
    ("sweep.json", _damage_truncate, "sweep.json"),
])
def test_damaged_file_is_named_and_rebuilt(tmp_path, loop, clean, target, damage, why):
    out = tmp_path / "sweep"
    sweep(loop, GRID, FREQS, 1e-3, out=out, progress=False, block=1)
    damage(out / target)
    with pytest.warns(ResultStoreWarning, match=why) as rec:
        again = sweep(loop, GRID, FREQS, 1e-3, out=out, progress=False, block=1)
    assert any(target in str(w.message) for w in rec)
    assert again.rows == clean
    json.loads((out / "sweep.json").read_text())
    if target != "sweep.json":  # the damaged chunk was recomputed and written again
        assert json.loads((out / target).read_text())["n_rows"] == len(FREQS)


RUN_CHILD = KILLER + textwrap.dedent("""
    from clegg.cli import main
    sys.exit(main(sys.argv[2:]))
""")

TINY = study(freqs="[20.0, 200.0, 2]")
RUN_FILES = ["sweep/sweep.json", "sweep/chunk_00000.json", "s_sigma.png", "s_sigma.svg", "s_sigma.csv",
             "settings.json", "summary.json"]


# the sweep's own files are covered above (each write); here a figure, the table and the summary
@pytest.mark.slow
@pytest.mark.parametrize("n_kill", [3, 5, 7])
def test_kill_during_each_write_of_clegg_run(tmp_path, n_kill):
    study = tmp_path / "tiny.toml"
    study.write_text(TINY)
    out = tmp_path / "out"
    r = _child(RUN_CHILD, n_kill, "run", study, "--out", out, "--quiet")
    assert r.returncode == 9, r.stderr
    present = {str(p.relative_to(out)) for p in out.rglob("*") if p.is_file() and not p.name.startswith(".")}
    assert present == set(RUN_FILES[:n_kill - 1])  # written in this order; the n-th never appeared
    for name in present:
        data = (out / name).read_bytes()
        if name.endswith(".json"):
            json.loads(data)
        elif name.endswith(".png"):
            assert data.startswith(b"\x89PNG") and data.endswith(b"IEND\xaeB`\x82")
        elif name.endswith(".svg"):
            assert data.rstrip().endswith(b"</svg>")
    assert main(["run", str(study), "--out", str(out), "--quiet", "--resume"]) == 0
    assert {str(p.relative_to(out)) for p in out.rglob("*") if p.is_file()} == set(RUN_FILES)


@pytest.mark.parametrize("make, needle", [
    (lambda tmp: (tmp / "f.txt").write_text("x") and tmp / "f.txt", "is a file, not a folder"),
    (lambda tmp: (tmp / "f.txt").write_text("x") and tmp / "f.txt" / "sub", "f.txt' is a file"),
])
def test_sweep_out_unusable(tmp_path, loop, make, needle):
    with pytest.raises(ValueError, match=needle):
        sweep(loop, GRID, FREQS, 1e-3, out=make(tmp_path), progress=False)
