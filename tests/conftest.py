import matplotlib

matplotlib.use("Agg")

import pytest

from clegg import systems

# The paper's two loops. Their numbers live once, in clegg.systems.


@pytest.fixture
def stage_plant():
    """The paper's precision stage."""
    return systems.stage_plant()


@pytest.fixture
def stage_controller():
    return systems.stage_controller()


@pytest.fixture
def mass_plant():
    return systems.mass_plant()


@pytest.fixture
def mass_controller():
    return systems.mass_controller()
