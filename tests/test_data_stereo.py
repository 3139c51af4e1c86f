"""The real stereo pair: the disparity convention checked against the images, the truth of any left point."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import torch

from kornia_selc.data import stereo_motorcycle
from kornia_selc.errors import DTypeError, ShapeError


@pytest.fixture(scope="module")
def pair():  # type: ignore[no-untyped-def]
    return stereo_motorcycle()


def _match_along_row(left: np.ndarray, right: np.ndarray, x: int, y: int, r: int = 7) -> tuple[float, float]:
    """Best NCC match of the left window at (x, y) along the same row of the right image (sub-pixel)."""
    template = left[y - r : y + r + 1, x - r : x + r + 1]
    lo = max(0, x - 80)
    strip = right[y - r : y + r + 1, lo : x + r + 1]
    scores = cv2.matchTemplate(strip, template, cv2.TM_CCOEFF_NORMED)[0]
    k = int(np.argmax(scores))
    offset = 0.0
    if 0 < k < scores.size - 1:
        a, b, c = scores[k - 1 : k + 2]
        offset = 0.5 * (a - c) / (a - 2 * b + c)
    return lo + r + k + offset, float(scores[k])


def test_disparity_convention_against_the_images(pair) -> None:  # type: ignore[no-untyped-def]
    left = (pair.image0[0].numpy() * 255).astype(np.uint8)
    right = (pair.image1[0].numpy() * 255).astype(np.uint8)
    corners = cv2.goodFeaturesToTrack(left, 120, 0.01, 12).reshape(-1, 2).round().astype(int)
    errors, other = [], []
    disparity = pair.disparity.numpy()
    for x, y in corners:
        if not (90 <= x < left.shape[1] - 8 and 8 <= y < left.shape[0] - 8):
            continue
        found, score = _match_along_row(left, right, int(x), int(y))
        truth, ok = pair.true_points(torch.tensor([[float(x), float(y)]]))
        if score < 0.9 or not bool(ok[0]):
            continue
        errors.append(found - float(truth[0, 0]))  # x_right = x_left - d(x_left, y)
        d_right = disparity[y, int(round(found))]
        if np.isfinite(d_right):
            other.append(found - (x - d_right))  # the other reading: d indexed by the right pixel
    errors, other = np.abs(errors), np.abs(other)
    assert len(errors) > 30
    assert np.median(errors) < 0.3 and (errors < 1).mean() > 0.9
    assert np.median(other) > 2 * np.median(errors)


def test_true_points_rows_validity_and_shapes(pair) -> None:  # type: ignore[no-untyped-def]
    assert pair.image0.shape == (1, 500, 741) and pair.image1.shape == (1, 500, 741)
    assert pair.disparity.shape == (500, 741) and pair.valid.dtype == torch.bool
    assert torch.isnan(pair.disparity[~pair.valid]).all() and bool((pair.disparity[pair.valid] > 0).all())
    ys, xs = torch.meshgrid(torch.arange(0.0, 500.0, 7.3), torch.arange(0.0, 741.0, 9.1), indexing="ij")
    points = torch.stack([xs.flatten(), ys.flatten()], dim=1)
    points1, ok = pair.true_points(points)
    assert points1.shape == points.shape and ok.shape == (points.shape[0],)
    assert torch.equal(points1[:, 1], points[:, 1])  # rectified: same row
    d = points[:, 0] - points1[:, 0]
    assert bool((d[ok] >= 7).all() and (d[ok] <= 61).all())
    assert 0.6 < float(ok.float().mean()) < 0.95
    batched, ok_b = pair.true_points(points[None].double())
    assert batched.shape == (1, *points.shape) and batched.dtype == torch.float64 and torch.equal(ok_b[0], ok)
    outside, ok_out = pair.true_points(torch.tensor([[-1.0, 10.0], [800.0, 10.0], [3.5, 300.0]]))
    assert not bool(ok_out[:2].any())
    assert not bool(ok_out[2]) and float(outside[2, 0]) < 0  # its match falls outside the right image
    assert pair.occluded.any() and not bool((pair.occluded & ~pair.valid).any())
    with pytest.raises(ShapeError):
        pair.true_points(torch.zeros(3))
    with pytest.raises(DTypeError):
        pair.true_points(torch.zeros(2, 2, dtype=torch.long))


def test_color_pair() -> None:
    pair = stereo_motorcycle(color=True)
    assert pair.image0.shape == (3, 500, 741) and pair.image0.dtype == torch.float32
