"""Test configuration: the test helpers' folder on the path, one torch thread, the device, test image and
untrained weights fixtures, a temporary cache folder."""

import sys
from pathlib import Path

import numpy as np
import pytest
import skimage.data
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


@pytest.fixture(scope="module")
def camera() -> np.ndarray:
    """The skimage camera photograph, gray float32 in [0, 1] (512 x 512); one copy per test module."""
    return skimage.data.camera().astype(np.float32) / 255.0


@pytest.fixture(scope="module")
def astronaut_rgb() -> np.ndarray:
    """The skimage astronaut photograph, RGB uint8 (512 x 512 x 3); one copy per test module."""
    return skimage.data.astronaut()


@pytest.fixture(scope="module")
def weights(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A weights file of an untrained :class:`~kornia_selc.SELCDescriptor`: for the commands' plumbing, not
    for matching quality."""
    from kornia_selc import SELCDescriptor

    path = tmp_path_factory.mktemp("weights") / "selc.pt"
    SELCDescriptor().eval().save(path)
    return path


@pytest.fixture(autouse=True, scope="session")
def _temporary_cache(tmp_path_factory: pytest.TempPathFactory):
    """The ONNX exports of the tests (and of the commands they start) go to a temporary folder, not the user's."""
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("KORNIA_SELC_CACHE", str(tmp_path_factory.mktemp("kornia_selc_cache")))
        yield
