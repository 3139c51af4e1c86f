"""Test configuration: the test helpers' folder on the path, one torch thread, a device fixture."""

import sys
from pathlib import Path

import pytest
import torch

sys.path.insert(0, str(Path(__file__).parent))
# The tests' tensors are small: one thread is faster, and immune to contention on a busy machine.
torch.set_num_threads(1)

#: Devices the device-following tests run on: the CPU, and a GPU when one is present.
DEVICES = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])


@pytest.fixture(params=DEVICES)
def device(request: pytest.FixtureRequest) -> torch.device:
    """Each available device in turn."""
    return torch.device(request.param)
