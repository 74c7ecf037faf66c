import pytest

from flm_sim.physics.config import preset


@pytest.fixture
def nominal():
    return preset("nominal")
