"""The README's examples run as written."""
import re
from pathlib import Path

import matplotlib

matplotlib.use("Agg")


def test_readme_examples_run():
    text = (Path(__file__).parent.parent / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert len(blocks) >= 5
    ns = {}
    for b in blocks:
        exec(compile(b, "README.md", "exec"), ns)


def test_readme_laptop_and_cluster_commands_give_the_same_tables(tmp_path, monkeypatch):
    """The two `clegg run` commands of "Monte Carlo studies, on a laptop or a cluster", as written,
    on examples/stage_robust.toml cut to 3 samples at 2 frequencies (the full study takes about an
    hour here), the second on a LocalCluster standing in for tcp://scheduler:8786."""
    import shlex

    import pytest

    from clegg.cli import main
    distributed = pytest.importorskip("dask.distributed")
    root = Path(__file__).parent.parent
    text = (root / "README.md").read_text()
    block = next(b for b in re.findall(r"```sh\n(.*?)```", text, re.S) if "--scheduler" in b)
    cmds = [shlex.split(line.split("#")[0]) for line in block.strip().splitlines()]
    assert [c[:3] for c in cmds] == [["clegg", "run", "examples/stage_robust.toml"]] * 2
    study = (root / "examples" / "stage_robust.toml").read_text()
    assert "n = 10000" in study and "freqs_hz = [1.0, 1000.0, 30]" in study
    (tmp_path / "examples").mkdir()
    (tmp_path / "examples" / "stage_robust.toml").write_text(
        study.replace("n = 10000", "n = 3\nchunk = 1").replace("freqs_hz = [1.0, 1000.0, 30]", "freqs_hz = [20.0, 300.0, 2]"))
    monkeypatch.chdir(tmp_path)
    assert main(cmds[0][1:] + ["--quiet"]) == 0
    (tmp_path / "results" / "stage_robust").rename(tmp_path / "results" / "local")  # nothing to reuse
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=None, silence_logs=50) as lc:
        args = [lc.scheduler_address if a == "tcp://scheduler:8786" else a for a in cmds[1][1:]]
        assert main(args + ["--quiet"]) == 0
    for name in ("monte_carlo.csv", "monte_carlo_samples.csv", "s_sigma.csv"):
        assert (tmp_path / "results" / "stage_robust" / name).read_text() == \
            (tmp_path / "results" / "local" / name).read_text(), name
    assert len(list((tmp_path / "results" / "stage_robust" / "monte_carlo" / "k_0").glob("chunk_*.json"))) == 3
