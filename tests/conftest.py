"""Test configuration: the test helpers' folder on the path, one torch thread, a device fixture, a temporary
cache folder."""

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


@pytest.fixture(autouse=True, scope="session")
def _temporary_cache(tmp_path_factory: pytest.TempPathFactory):
    """The ONNX exports of the tests (and of the commands they start) go to a temporary folder, not the user's."""
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("KORNIA_SELC_CACHE", str(tmp_path_factory.mktemp("kornia_selc_cache")))
        yield
