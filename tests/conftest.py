import os

import numpy as np
import pytest
import torch

# The machine has 2 cores; keep tests from fighting over them.
torch.set_num_threads(int(os.environ.get("DF_TEST_THREADS", "1")))


@pytest.fixture
def rng():
    return np.random.default_rng(0)
