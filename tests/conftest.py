import os

import numpy as np
import pytest
import torch

# The machine has 2 cores; keep tests from fighting over them.
torch.set_num_threads(int(os.environ.get("DF_TEST_THREADS", "1")))


@pytest.fixture
def rng():
    return np.random.default_rng(0)


def pytest_terminal_summary(terminalreporter):
    # What the studio's engine thread gets on this machine (real-time or normal scheduling):
    # the browser tests' timing depends on it, so a CI log says which it was (also under -q).
    import threading

    from core.engine import thread_priority

    got: list[str] = []
    t = threading.Thread(target=lambda: got.append(thread_priority()), name="probe-priority")
    t.start()
    t.join()
    terminalreporter.write_line(f"engine thread scheduling here: {got[0] if got else 'unknown'}")
