import matplotlib

matplotlib.use("Agg")

import control
import pytest

import clegg


@pytest.fixture
def stage_plant():
    """The paper's precision stage (SPEC section 10)."""
    return control.tf([3.038e4], [1.0, 0.7413, 243.3])


@pytest.fixture
def stage_controller():
    return clegg.cglp_pid(16.41, 94.25, 529.2, 1679.0, 697.6, 812.1, 9420.0, 0.0)


@pytest.fixture
def mass_plant():
    return control.tf([1.0], [1.0, 0.0, 0.0])


@pytest.fixture
def mass_controller():
    return clegg.cglp_pid(6.0954e5, 94.0, 530.0, 1.68e3, 160.0, 172.0, 9.42e3, 0.5)
