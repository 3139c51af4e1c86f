"""The evaluation's baselines run with the settings the tables say: LK's forward-backward threshold, and
the ORB / SIFT keypoint sizes."""

import cv2
import numpy as np
import skimage.data
import torch

from kornia_selc.eval.methods import FastConfig, LKMethod, OpenCVDescriptorMethod, build_methods

_GRAY = cv2.cvtColor(skimage.data.astronaut(), cv2.COLOR_RGB2GRAY)[:256, :320]


def _pair(noise: float = 6.0) -> tuple[torch.Tensor, torch.Tensor]:
    rng = np.random.default_rng(0)
    m = np.float32([[1, 0, 1.4], [0, 1, -0.7]])
    moved = cv2.warpAffine(_GRAY, m, (320, 256), flags=cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT)
    noisy = np.clip(moved + rng.normal(0, noise, moved.shape), 0, 255).astype(np.uint8)
    return (torch.from_numpy(a).float()[None, None] / 255 for a in (_GRAY, noisy))  # type: ignore[return-value]


def test_lk_forward_backward_threshold_is_applied() -> None:
    image0, image1 = _pair()
    kps = FastConfig(max_points=200).detect(image0[0])[None]
    counts = [int(LKMethod(fb_threshold=t)(image0, image1, kps)["valid"].sum()) for t in (0.02, 0.1, 1.0)]
    assert counts[0] < counts[1] < counts[2]
    methods, _ = build_methods(["lk"], lk_fb_threshold=0.1)
    assert methods["lk"].fb_threshold == 0.1
    assert int(methods["lk"](image0, image1, kps)["valid"].sum()) == counts[1]
    assert LKMethod().fb_threshold == 1.0


def test_sift_keypoint_size_is_applied() -> None:
    image0, image1 = _pair(noise=2.0)
    fast = FastConfig(max_points=200)
    kps = fast.detect(image0[0])[None]
    assert OpenCVDescriptorMethod("sift").keypoint_size == 12.0 and OpenCVDescriptorMethod("orb").keypoint_size == 31.0
    default = OpenCVDescriptorMethod("sift", fast)(image0, image1, kps)
    small = OpenCVDescriptorMethod("sift", fast, keypoint_size=4.0)(image0, image1, kps)
    # the described region's size changes the descriptors, so the mutual nearest neighbours change
    assert int(default["valid"].sum()) != int(small["valid"].sum())
    # (OpenCV's ORB describes its fixed 31-pixel patch whatever the keypoint size, so there is nothing to check)
