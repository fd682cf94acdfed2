import json

import numpy as np
import pytest

import clegg
from clegg import systems
from clegg.sweeps import apply_setting, sweep


@pytest.fixture
def loop():
    return clegg.Loop(systems.mass_plant(), systems.mass_controller(), 10e3,
                      clegg.Sensor(clegg.Quantizer(range=5000e-6, bits=9)))


def test_sweep_table_matches_direct_computation(loop):
    f = np.array([2.0, 10.0, 150.0])
    res = sweep(loop, {"k": [0, 2.5], "bits": [9, 10]}, f, 1e-3, progress=False)
    assert len(res) == 2 * 2 * 3
    fc = loop.margins().fc_hz
    direct = clegg.pseudo_sensitivity(
        loop.with_(time_regularization=clegg.TimeRegularization.from_crossover(fc, 2.5),
                   sensor=clegg.Sensor(clegg.Quantizer(range=5000e-6, bits=10))), f, 1e-3)
    got = res.select(k=2.5, bits=10)
    np.testing.assert_array_equal(got.column("s_meas_db"), direct.s_meas_db)
    assert got.rows[0]["rho"] == pytest.approx(1 / (2 * 2.5 * fc))
    assert got.rows[0]["floor_db"] == pytest.approx(20 * np.log10(5000e-6 / 2**10 / 1e-3))


def test_sweep_resumes_without_recomputing(loop, tmp_path, monkeypatch):
    f = np.array([5.0, 50.0])
    grid = {"q": [0.0, 1e-5, 2e-5]}
    first = sweep(loop, grid, f, 1e-3, out=tmp_path, progress=False, block=1)
    files = sorted(tmp_path.glob("chunk_*.json"))
    assert len(files) == 3
    files[1].unlink()  # as if interrupted before the second setting finished
    calls = []
    import clegg.sweeps as sw
    real = sw.run_chunks
    monkeypatch.setattr(sw, "run_chunks", lambda chunks, jobs=None: calls.append(len(chunks)) or real(chunks, jobs))
    again = sweep(loop, grid, f, 1e-3, out=tmp_path, progress=False, block=1)
    assert calls == [1]
    assert again.rows == first.rows
    with pytest.raises(ValueError, match="different sweep"):
        sweep(loop, {"q": [0.0]}, f, 1e-3, out=tmp_path, progress=False)


def test_sweep_processes_equal_in_process(loop):
    f = np.array([3.0, 30.0])
    grid = {"noise_seed": [1, 2], "noise_level": [1e-6]}
    a = sweep(loop, grid, f, 1e-3, progress=False)
    b = sweep(loop, grid, f, 1e-3, progress=False, jobs=2)
    assert a.rows == b.rows


def test_plant_gain_and_gamma_settings(loop):
    g = apply_setting(loop, "plant_gain", 1.3)
    assert g.plant(1j)[()] == pytest.approx(1.3 * loop.plant(1j)[()])
    assert apply_setting(loop, "gamma", 0.2).controller.reset.A_rho[0, 0] == 0.2


@pytest.mark.parametrize("grid, arg", [({"K": [1]}, "grid key"), ({"k": []}, "grid"), ([], "grid"),
                                       ({"k": [-1]}, "k")])
def test_bad_grids(loop, grid, arg):
    with pytest.raises((ValueError, TypeError), match=arg):
        sweep(loop, grid, [10.0], 1e-3, progress=False)
