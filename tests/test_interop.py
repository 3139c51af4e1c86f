"""SELCMatcher: kornia LoFTR-style output (keys, shapes, dtypes), batching, LAFs, RANSAC downstream."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import skimage.data
import torch
from _handmade import FilterBankDescriptor
from kornia.feature import LoFTR, get_laf_center, get_laf_scale
from kornia.geometry.ransac import RANSAC

from kornia_selc import SELCDescriptor, ShapeError, default_weights_path
from kornia_selc.interop import SELCMatcher

#: The output of kornia.feature.LoFTR.forward, per its documentation: key -> shape (NC = number of matches).
LOFTR_OUTPUT = {
    "keypoints0": ("NC", 2),
    "keypoints1": ("NC", 2),
    "confidence": ("NC",),
    "batch_indexes": ("NC",),
}


def _image(array: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(array).float()[None, None] / 255.0


def _warp(array: np.ndarray, h: np.ndarray) -> np.ndarray:
    return cv2.warpPerspective(array, h, (array.shape[1], array.shape[0]), flags=cv2.INTER_LINEAR)


@pytest.fixture(scope="module")
def pair() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    img = np.ascontiguousarray(skimage.data.camera()[80:320, 80:400])
    h = np.array([[1.0, 0.02, 6.0], [-0.015, 1.0, -4.0], [2e-5, 1e-5, 1.0]])
    return img, _warp(img, h), h


def test_loftr_itself_returns_these_keys() -> None:
    # a randomly initialised kornia LoFTR (nothing downloaded): the keys, ranks and dtypes SELCMatcher copies
    loftr = LoFTR(pretrained=None).eval()
    with torch.inference_mode():
        out = loftr({"image0": torch.rand(1, 1, 64, 96), "image1": torch.rand(1, 1, 64, 96)})
    assert set(LOFTR_OUTPUT) <= set(out)
    for key, shape in LOFTR_OUTPUT.items():
        assert out[key].dim() == len(shape)
    assert out["batch_indexes"].dtype == torch.int64 and out["keypoints0"].dtype == torch.float32


def test_output_keys_and_shapes_match_loftr(pair) -> None:
    img0, img1, _ = pair
    out = SELCMatcher(FilterBankDescriptor(), max_keypoints=60)(
        {"image0": _image(img0), "image1": _image(img1)}
    )
    m = out["keypoints0"].shape[0]
    assert m > 30
    for key, shape in LOFTR_OUTPUT.items():
        assert out[key].shape == tuple(m if s == "NC" else s for s in shape)
    assert out["batch_indexes"].dtype == torch.int64 and bool((out["batch_indexes"] == 0).all())
    assert out["keypoints0"].dtype == out["keypoints1"].dtype == out["confidence"].dtype == torch.float32
    assert out["lafs0"].shape == out["lafs1"].shape == (1, m, 2, 3)
    torch.testing.assert_close(get_laf_center(out["lafs0"])[0], out["keypoints0"])
    torch.testing.assert_close(get_laf_center(out["lafs1"])[0], out["keypoints1"])
    torch.testing.assert_close(get_laf_scale(out["lafs0"]), torch.full((1, m, 1, 1), 16.0), atol=1e-3, rtol=0)


def test_matches_follow_the_homography_and_ransac_recovers_it(pair) -> None:
    img0, img1, h = pair
    out = SELCMatcher(FilterBankDescriptor(), max_keypoints=100)(
        {"image0": _image(img0), "image1": _image(img1)}
    )
    k0, k1 = out["keypoints0"].double().numpy(), out["keypoints1"].double().numpy()
    proj = np.c_[k0, np.ones(len(k0))] @ h.T
    err = np.linalg.norm(proj[:, :2] / proj[:, 2:] - k1, axis=1)
    assert (err < 1.0).mean() >= 0.9
    model, inliers = RANSAC("homography", inl_th=1.0, seed=0)(out["keypoints0"], out["keypoints1"])
    assert int(inliers.sum()) >= 0.8 * len(k0)
    model = model.double().numpy()
    model /= model[2, 2]
    corners = np.array([[0.0, 0.0, 1.0], [319.0, 0.0, 1.0], [0.0, 239.0, 1.0], [319.0, 239.0, 1.0]])
    a, b = corners @ model.T, corners @ h.T
    assert np.abs(a[:, :2] / a[:, 2:] - b[:, :2] / b[:, 2:]).max() < 1.0


def test_batch_and_given_keypoints(pair) -> None:
    img0, img1, h = pair
    image0 = torch.cat([_image(img0), _image(img1)])
    image1 = torch.cat([_image(img1), _image(img1)])
    kps = torch.tensor([[[100.0, 80.0], [200.0, 150.0], [150.0, 120.0]]]).repeat(2, 1, 1)
    out = SELCMatcher(FilterBankDescriptor())({"image0": image0, "image1": image1, "keypoints0": kps})
    assert set(out["batch_indexes"].tolist()) == {0, 1}
    for b in (0, 1):  # returned keypoints0 are a subset of the given ones
        given = {tuple(p) for p in kps[b].tolist()}
        assert {tuple(p) for p in out["keypoints0"][out["batch_indexes"] == b].tolist()} <= given
    same = out["batch_indexes"] == 1  # image1 against itself: identity, up to the sub-pixel estimator's bias
    assert int(same.sum()) == 3
    torch.testing.assert_close(out["keypoints1"][same], out["keypoints0"][same], atol=0.5, rtol=0)
    # (N,2) keypoints are accepted for a single pair
    single = SELCMatcher(FilterBankDescriptor())(
        {"image0": image0[:1], "image1": image1[:1], "keypoints0": kps[0]}
    )
    assert single["keypoints0"].shape[1] == 2


def test_empty_and_rgb() -> None:
    blank = torch.full((1, 1, 64, 64), 0.5)
    out = SELCMatcher(FilterBankDescriptor())({"image0": blank, "image1": blank})
    assert out["keypoints0"].shape == (0, 2) and out["confidence"].shape == (0,)
    assert out["lafs0"].shape == (1, 0, 2, 3) and out["batch_indexes"].dtype == torch.int64
    rgb = torch.from_numpy(skimage.data.astronaut()[100:228, 100:260]).permute(2, 0, 1).float()[None] / 255
    out = SELCMatcher(SELCDescriptor(in_channels=3), max_keypoints=20)({"image0": rgb, "image1": rgb})
    assert out["keypoints1"].shape == out["keypoints0"].shape


def test_errors(pair) -> None:
    img0, img1, _ = pair
    matcher = SELCMatcher(FilterBankDescriptor())
    with pytest.raises(ShapeError, match="image1"):
        matcher({"image0": _image(img0)})
    with pytest.raises(ShapeError, match="B and C"):
        matcher({"image0": _image(img0), "image1": torch.cat([_image(img1)] * 2)})
    with pytest.raises(ShapeError, match="keypoints0"):
        matcher({"image0": _image(img0), "image1": _image(img1), "keypoints0": torch.zeros(1, 3, 3)})


@pytest.mark.skipif(not default_weights_path().is_file(), reason="no shipped weights")
def test_shipped_weights_and_ransac(pair) -> None:
    img0, img1, h = pair
    out = SELCMatcher(max_keypoints=200)({"image0": _image(img0), "image1": _image(img1)})
    assert out["keypoints0"].shape[0] >= 40
    model, inliers = RANSAC("homography", inl_th=1.0, seed=0)(out["keypoints0"], out["keypoints1"])
    assert int(inliers.sum()) >= 0.8 * out["keypoints0"].shape[0]
    model = model.double().numpy()
    model /= model[2, 2]
    corners = np.array([[0.0, 0.0, 1.0], [319.0, 0.0, 1.0], [0.0, 239.0, 1.0], [319.0, 239.0, 1.0]])
    a, b = corners @ model.T, corners @ h.T
    assert np.abs(a[:, :2] / a[:, 2:] - b[:, :2] / b[:, 2:]).max() < 1.0
