"""The notice before a kernel compile: detection of a specialisation that numba has neither in
this process nor in its disk cache, and where the line goes."""
from __future__ import annotations

import importlib.util
import logging
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import clegg
from clegg import progress, systems
from clegg.simulation import batch, compile_notice, scalar

MODULE = textwrap.dedent("""
    from numba import njit

    @njit(cache=True)
    def plus_one(x):
        return x + 1
""")


def load(path):
    spec = importlib.util.spec_from_file_location("notice_probe", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture
def probe(tmp_path, monkeypatch):
    """A cached numba function in a module of its own, with its own (empty) disk cache."""
    path = tmp_path / "notice_probe.py"
    path.write_text(MODULE, encoding="utf-8")
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "cache"))
    return path


def test_a_new_signature_compiles_then_is_known_in_process_and_on_disk(probe, tmp_path):
    from numba.core import config
    old = config.CACHE_DIR
    config.CACHE_DIR = str(tmp_path / "cache")
    try:
        mod = load(probe)
        assert compile_notice.will_compile(mod.plus_one, (1.0,))
        assert mod.plus_one(1.0) == 2.0
        assert not compile_notice.will_compile(mod.plus_one, (1.0,))   # in this process
        assert compile_notice.will_compile(mod.plus_one, (np.ones(2),))  # another signature
    finally:
        config.CACHE_DIR = old
    # a fresh interpreter finds the float signature in the disk cache, not the array one
    code = textwrap.dedent(f"""
        import importlib.util, numpy as np
        from clegg.simulation.compile_notice import will_compile
        spec = importlib.util.spec_from_file_location("notice_probe", {str(probe)!r})
        mod = importlib.util.module_from_spec(spec); spec.loader.exec_module(mod)
        print(will_compile(mod.plus_one, (1.0,)), will_compile(mod.plus_one, (np.ones(2),)))
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env={**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}, timeout=300)
    assert out.stdout.split() == ["False", "True"]


def test_the_kernel_of_a_loop_that_ran_is_not_announced():
    loop = clegg.Loop(systems.mass_plant(), systems.mass_controller(), 10e3)
    t = np.arange(200) / loop.fs
    old = clegg.simulation.kernel_policy("fast")    # the unrolled kernel, whatever is cached
    try:
        clegg.simulate(loop, t, 1e-6)
    finally:
        clegg.simulation.kernel_policy(old)
    pk = batch.Packed([batch.loop_arrays(loop)], thresh=[1.0], r_rows=[0], d_rows=[-1], record_steps=t.size)
    zp, zc = pk.likes()
    args = (pk.P, pk.IP, pk.S, pk.IS, pk.stats, pk.trace, pk.trace_reset, pk.r_tab, pk.d_tab,
            np.array([0]), np.array([t.size]), 1, zp, zc)
    assert not compile_notice.will_compile(scalar.run_batch, args)
    # a controller order never compiled in this process and absent from the disk cache would be
    assert compile_notice.will_compile(scalar.run_batch, args[:-1] + ((0.0,) * 23,))


def test_the_notice_is_logged_and_printed_when_progress_is_on(probe, tmp_path, caplog, capsys, monkeypatch):
    mod = load(probe)
    monkeypatch.setattr(compile_notice, "_checked", set())
    old = progress.notices_on_stderr(False)
    try:
        with caplog.at_level(logging.INFO, logger="clegg.simulation"):
            with compile_notice.notice("scalar", mod.plus_one, (1.0,), 6, 5):
                mod.plus_one(1.0)
            with compile_notice.notice("scalar", mod.plus_one, (2,), 6, 4, progress=True):
                mod.plus_one(2)
            with compile_notice.notice("scalar", mod.plus_one, (2,), 6, 4, progress=True):  # once only
                mod.plus_one(2)
    finally:
        progress.notices_on_stderr(old)
    infos = [r.getMessage() for r in caplog.records]
    assert infos[0] == ("compiling the simulation kernel for a 6-state plant and a 5-state controller, once "
                        f"(~{compile_notice.estimate_s(6, 5):.0f} s)")
    assert infos[1].startswith("compiled the simulation kernel for a 6-state plant and a 5-state controller in ")
    assert len(infos) == 4
    err = capsys.readouterr().err.splitlines()
    assert err == [f"clegg: {compile_notice.message(6, 4)}"]   # the first was logged only


def test_the_cli_turns_the_stderr_notice_on_unless_quiet(monkeypatch):
    from clegg import cli
    seen = []
    monkeypatch.setattr(cli, "_cmd_run", lambda args: seen.append(progress.notices_on_stderr()) or 0)
    before = progress.notices_on_stderr()
    study = str(Path(__file__).parents[1] / "examples" / "mass.toml")   # read before the command runs
    assert cli.main(["run", study]) == 0
    assert cli.main(["run", study, "--quiet"]) == 0
    assert seen == [True, False]
    assert progress.notices_on_stderr() is before


def test_each_lane_variant_says_what_it_is_compiled_for():
    # the lane kernel compiles once per (orders, noise, tables): two notices for the same orders differ
    variants = ((0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (0, 0, 1))
    texts = [compile_notice.message(2, 4, "lanes", variant=v) for v in variants]
    assert len(set(texts)) == len(variants)
    assert "4-state controller without sensor noise, once" in texts[0]
    assert "with sensor noise, once" in texts[1] and "with sensor noise and reference tables" in texts[2]
    assert "with reset laws other than the zero crossing" in texts[4]
    assert compile_notice.message(2, 4, "scalar", variant=(1, 0, 0)) == compile_notice.message(2, 4)


@pytest.mark.parametrize("lanes", [False, True])
def test_the_notice_names_the_loops_orders(lanes, caplog, monkeypatch):
    # the announced orders come from the call itself, whatever shape markers its arguments end with
    loop = clegg.Loop(systems.mass_plant(), systems.mass_controller(), 10e3,
                      reset_law=clegg.ResetBand(1e-6))              # the lane kernel's law variant too
    pk = batch.Packed([batch.loop_arrays(loop)] * 4, amp=[1e-3] * 4, fT=[0.01] * 4, capacity=1)
    act = np.arange(4)
    call = (batch._lane_call(pk, act, np.full(4, 8), 1, 1) if lanes
            else batch._scalar_call(pk, act, np.full(4, 8), 1, False))
    call.run = lambda: 0                                               # announce, do not run
    monkeypatch.setattr(compile_notice, "_checked", set())
    monkeypatch.setattr(batch.paths, "is_ready", lambda *args: False)   # as on a machine without the kernel
    monkeypatch.setattr(batch.paths, "mark_ready", lambda key: None)
    with caplog.at_level(logging.INFO, logger="clegg.simulation"):
        batch._run(call)
    said = [r.getMessage() for r in caplog.records if r.getMessage().startswith("compiling")]
    assert said and "for a 2-state plant and a 4-state controller" in said[0], said
    assert ("with reset laws other than the zero crossing" in said[0]) == lanes
