import pytest

from flm_sim.config import preset


@pytest.fixture
def nominal():
    return preset("nominal")
