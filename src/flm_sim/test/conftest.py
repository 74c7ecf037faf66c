import sys
from pathlib import Path

import pytest

from flm_sim.physics.config import preset

# beam_fe, the outside reference model, sits beside the tests (not a package of flm_sim)
sys.path.insert(0, str(Path(__file__).parent))


@pytest.fixture
def nominal():
    return preset("nominal")
