import os

import numpy as np
import pytest

os.environ.setdefault("TOMOCOMPARE_PROGRESS", "0")
os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("PYVISTA_OFF_SCREEN", "true")


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
