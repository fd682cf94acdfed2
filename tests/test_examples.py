"""examples/own_plant.py runs end to end and writes its files (--quick: about 12 s with warm kernels)."""
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_own_plant_example_runs_and_writes_its_files(tmp_path):
    env = {**os.environ, "MPLBACKEND": "Agg",
           "PYTHONPATH": os.pathsep.join([str(ROOT / "src"), os.environ.get("PYTHONPATH", "")])}
    run = subprocess.run([sys.executable, str(ROOT / "examples" / "own_plant.py"), "--quick"], cwd=tmp_path,
                         env=env, capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    out = tmp_path / "results" / "own_plant"
    for name in ("step.png", "s_sigma.png", "tune_tr.png", "monte_carlo.png", "c/stage_ctrl.h", "c/stage_ctrl.c"):
        assert (out / name).stat().st_size > 0, name
    assert "design: fc = 40.0 Hz, PM = 40.0 deg" in run.stdout
    assert "Monte Carlo: 4 samples" in run.stdout
    assert ("compiled:" in run.stdout) or ("no C compiler" in run.stdout)
