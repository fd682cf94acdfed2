import control
import numpy as np
import pytest

import clegg
from clegg import systems
from clegg.design import cglp_unity_gain_wr_alpha


def test_reproduces_the_papers_stage_table():
    d = clegg.design_cglp_pid(systems.stage_plant(), 150.0, gamma=0.0, a=np.sqrt(1679 / 529.2), wr=812.1, wf=9420.0)
    p = d.params
    # Table II: K = 16.41, wr_alpha = 697.6 rad/s (2 %: the table is rounded and its wc is 942.5)
    assert p["K"] == pytest.approx(16.41, rel=0.02)
    assert p["wr_alpha"] == pytest.approx(697.6, rel=0.02)
    assert p["wi"] == pytest.approx(94.25, rel=1e-3)
    assert p["wd"] == pytest.approx(529.2, rel=1e-3) and p["wt"] == pytest.approx(1679, rel=1e-3)
    assert d.fc_hz == pytest.approx(150.0, rel=1e-9)
    assert d.pm_deg == pytest.approx(40.0, abs=0.5)


@pytest.mark.parametrize("plant", [control.tf([1.0], [1.0, 0.0, 0.0]),                 # pure mass
                                   control.tf([3.038e4], [1.0, 0.7413, 243.3]),        # mass-spring-damper, resonance
                                   control.tf([5.0], [2.0, 0.4, 800.0])])               # resonance at 3.2 Hz
@pytest.mark.parametrize("fc, pm, gamma, share", [(50.0, 40.0, 0.0, 0.5), (150.0, 45.0, 0.3, 0.3),
                                                  (20.0, 35.0, -0.2, 0.8)])
def test_design_is_self_consistent(plant, fc, pm, gamma, share):
    d = clegg.design_cglp_pid(plant, fc, pm, gamma, cglp_share=share)
    # an independent evaluation of the designed loop: crossover within 0.5 %, PM within 0.5 deg
    m = clegg.loop_margins(d.controller, plant)
    assert m.fc_hz == pytest.approx(fc, rel=0.005)
    assert m.pm_deg == pytest.approx(pm, abs=0.5)
    # the CgLp keeps unit gain at wc, and the lead split is as requested
    assert abs(clegg.sidf(d.controller.reset, 2 * np.pi * fc)[0]) == pytest.approx(1.0, rel=1e-9)
    total = d.phase_split_deg["D"] + d.phase_split_deg["CgLp"]
    assert d.phase_split_deg["CgLp"] == pytest.approx(share * total, abs=1e-6)


def test_one_of_a_or_wr_fixed_solves_the_other():
    P = systems.stage_plant()
    d1 = clegg.design_cglp_pid(P, 150.0, 40.0, 0.0, wr=812.1)
    d2 = clegg.design_cglp_pid(P, 150.0, 40.0, 0.0, a=1.7812)
    for d in (d1, d2):
        assert d.pm_deg == pytest.approx(40.0, abs=0.01)


def test_unity_gain_rule():
    wra = cglp_unity_gain_wr_alpha(942.5, 812.1, 9420.0, 0.0)
    assert abs(clegg.sidf(clegg.cglp(wra, 812.1, 9420.0, 0.0), 942.5)[0]) == pytest.approx(1.0, rel=1e-12)


@pytest.mark.parametrize("kw, arg", [
    (dict(fc_hz=-1.0, pm_deg=40.0), "fc_hz"),
    (dict(fc_hz=100.0, pm_deg=200.0), "pm_deg"),
    (dict(fc_hz=100.0), "pm_deg is required"),
    (dict(fc_hz=100.0, pm_deg=40.0, gamma=1.0), "gamma"),
    (dict(fc_hz=100.0, pm_deg=40.0, cglp_share=1.5), "cglp_share"),
    (dict(fc_hz=100.0, pm_deg=40.0, a=2.0, wr=100.0), "at most one"),
    (dict(fc_hz=100.0, pm_deg=89.0, cglp_share=1.0), "at most"),
])
def test_bad_design_requests(kw, arg):
    with pytest.raises(ValueError, match=arg):
        clegg.design_cglp_pid(systems.stage_plant(), **kw)
