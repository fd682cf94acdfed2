import dataclasses
import pickle
import re

import control
import numpy as np
import pytest
from bad_input_cases import refuses

import clegg
from clegg import systems
from clegg.lti import LinearBlock, abcd, as_ss

BLOCKS = [2.5, control.tf([1 / 5, 1.0], [1 / 50, 1.0]), ([3.0, 1.0], [1.0, 4.0, 5.0]),
          (np.array([[-2.0]]), np.array([[1.0]]), np.array([[3.0]]), np.array([[0.5]])),
          control.ss(control.tf([1.0, 2.0], [1.0, 3.0, 7.0]))]


@pytest.mark.parametrize("block", BLOCKS, ids=range(len(BLOCKS)))
def test_linear_block_stores_the_same_matrices_as_python_control(block):
    # the stored arrays are exactly python-control's realisation: bit for bit
    lb = LinearBlock.of(block, "pre")
    for got, ref in zip(lb.abcd(), abcd(as_ss(block, "pre"))):
        assert np.array_equal(got, ref)
        assert not got.flags.writeable
    assert isinstance(lb.ss(), control.StateSpace)
    w = np.logspace(-1, 3, 7)
    np.testing.assert_allclose(lb.freqresp(w), as_ss(block, "pre")(1j * w), rtol=1e-13)


def test_controller_is_frozen_with_read_only_blocks():
    C = systems.stage_controller()
    with pytest.raises(dataclasses.FrozenInstanceError):
        C.post = control.tf([1.0], [1.0])
    with pytest.raises(ValueError, match="read-only"):
        C.post_block.A[0, 0] = 1.0
    # users still get python-control objects
    assert isinstance(C.post, control.StateSpace) and isinstance(C.pre, control.StateSpace)
    pid = clegg.pid(16.41, 94.25, 529.2, 1679.0)
    w = np.logspace(0, 4, 9)
    np.testing.assert_allclose(C.post(1j * w), pid(1j * w), rtol=1e-12)
    assert C.pre.nstates == 0 and C.parallel.nstates == 0 and C.post.nstates == 2


@pytest.mark.parametrize("make", [systems.mass_controller, systems.stage_controller,
                                  lambda: clegg.ResetController(clegg.gsore(80.0, 0.6, -0.3),
                                                                pre=control.tf([1 / 5, 1.0], [1 / 50, 1.0]),
                                                                parallel=control.tf([0.5, 2.0], [1 / 100, 1.0]),
                                                                post=control.tf([3.0], [1 / 500, 1.0]))])
def test_pickle_round_trip_is_exact(make):
    assert "__getstate__" not in vars(clegg.ResetController)
    C = make()
    D = pickle.loads(pickle.dumps(C))
    r1, r2 = C.realization(), D.realization()
    for k in ("A", "B", "C", "D", "A_rho", "Ct", "Dt"):
        assert np.array_equal(getattr(r1, k), getattr(r2, k))
    assert D.name == C.name and D.params == C.params
    assert not D.post_block.A.flags.writeable and not D.pre_block.D.flags.writeable
    w = np.logspace(0, 3, 5)
    assert np.array_equal(clegg.sidf(C, w), clegg.sidf(D, w))


def test_scaled_and_with_gamma_keep_behaviour():
    C = systems.mass_controller()
    S = C.scaled(1.5)
    # as python-control's 1.5 * post (input matrices scaled), bit for bit
    for got, ref in zip(S.post_block.abcd(), abcd(1.5 * C.post)):
        assert np.array_equal(got, ref)
    w = np.logspace(1, 3, 5)
    np.testing.assert_allclose(clegg.sidf(S, w), 1.5 * clegg.sidf(C, w), rtol=1e-13)
    G = C.with_gamma(0.2)
    assert G.reset.params["gamma"] == 0.2 and G.post_block is C.post_block
    assert C.reset.params["gamma"] == 0.5


# Fields given to ResetController (or its with_) that are refused, naming the field.
BAD_FIELD_ROWS = [
    ("params a number", dict(params=3), "params must be a dict of the factory's parameters, got 3 (int)"),
    ("name a number", dict(name=3), "name must be a string, got 3 (int)"),
]


@pytest.mark.parametrize("change, match", [r[1:] for r in BAD_FIELD_ROWS], ids=[r[0] for r in BAD_FIELD_ROWS])
def test_with_refuses_a_bad_field(change, match):
    with pytest.raises(TypeError, match=re.escape(match)):
        systems.stage_controller().with_(**change)


def test_with_reset_records_the_new_elements_parameters():
    # the CgLp-PID's params hold its CgLp's (wr_alpha, wr, wf, gamma): a new CgLp replaces them, the
    # PID's stay; the oracle is the element's own record and its jump map
    C = systems.stage_controller()
    new = clegg.cglp(600.0, 700.0, 9000.0, 0.7)
    got = C.with_(reset=new)
    assert got.params == {**{k: C.params[k] for k in ("K", "wi", "wd", "wt", "order")}, **new.params}
    assert got.params["gamma"] == got.reset.A_rho[0, 0] == 0.7
    assert C.with_(reset=new, params={"x": 1.0}).params == {"x": 1.0}   # params given: taken as given


# ---------------------------------------------------------------- bad inputs
BAD_INPUTS = [
    ("controller pre (num, den) complex", lambda: clegg.ResetController(clegg.clegg_integrator(),
                                                                        pre=([1.0 + 1j], [1.0, 1.0])),
     TypeError, "pre numerator .*complex"),
]


@pytest.mark.parametrize("call, exc, match", [c[1:] for c in BAD_INPUTS], ids=[c[0] for c in BAD_INPUTS])
def test_bad_input_case(call, exc, match):
    refuses(call, exc, match)
