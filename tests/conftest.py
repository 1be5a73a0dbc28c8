import copy
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

BASE_SCENE = {
    "format": "filmplan.scene/1",
    "name": "tiny",
    "seed": 0,
    "map": {"cell_size": 1.0, "rows": ["........", "...@@...", "........", "........"]},
    "drones": {"starts": [[0.5, 0.5], [7.5, 0.5]]},
    "actors": [{"id": "a1", "waypoints": [[0, 3.5, 3.5], [6, 6.5, 3.5]]}],
    "time": {"duration": 6.0},
}


@pytest.fixture
def scene_dict():
    """A small valid scene document, fresh for each test."""
    return copy.deepcopy(BASE_SCENE)
