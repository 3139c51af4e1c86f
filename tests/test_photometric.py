"""The final photometric step: Lucas-Kanade precision from a descriptor's start, and only where trustworthy."""

import cv2
import numpy as np
import pytest
import skimage.data
import torch

from kornia_selc import ShapeError, calc_optical_flow, default_weights_path
from kornia_selc.photometric import photometric_refine, sample_windows
from kornia_selc.tracker import SELCTracker

_GRAY = cv2.cvtColor(skimage.data.astronaut(), cv2.COLOR_RGB2GRAY)


def _shifted(dx: float, dy: float) -> np.ndarray:
    h, w = _GRAY.shape
    m = np.float32([[1, 0, dx], [0, 1, dy]])
    return cv2.warpAffine(_GRAY, m, (w, h), flags=cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT)


def _corners(n: int = 150) -> np.ndarray:
    kps = sorted(cv2.FastFeatureDetector.create(20, True).detect(_GRAY, None), key=lambda k: -k.response)
    h, w = _GRAY.shape
    return np.array([k.pt for k in kps if 30 < k.pt[0] < w - 30 and 30 < k.pt[1] < h - 30][:n], np.float32)


def _t(image: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(image).float()[None, None] / 255


@pytest.mark.parametrize("gain,offset", [(1.0, 0.0), (0.5, 0.2)])
def test_refines_a_rough_start_onto_the_truth(gain: float, offset: float) -> None:
    pts = torch.from_numpy(_corners())[None]
    shift = torch.tensor([1.3, -0.6])
    target = _t(_shifted(1.3, -0.6)) * gain + offset  # the photometric step is blind to gain and offset
    start = pts + shift + torch.tensor([0.35, -0.25])  # a descriptor-like error
    out = photometric_refine(target, start, sample_windows(_t(_GRAY), pts, 13))
    err = (out["points"][0] - pts[0] - shift).norm(dim=-1)
    assert float(out["accepted"].float().mean()) > 0.9
    assert float(err[out["accepted"][0]].median()) < 0.05
    assert bool((out["ncc"][out["accepted"]] >= 0.8).all())


def test_keeps_the_start_where_it_cannot_be_trusted() -> None:
    pts = torch.from_numpy(_corners(20))[None]
    template = sample_windows(_t(_GRAY), pts, 13)
    flat = torch.full_like(_t(_GRAY), 0.4)
    out = photometric_refine(flat, pts + 0.3, template)
    assert not bool(out["accepted"].any()) and torch.equal(out["points"], pts + 0.3)
    noise = torch.rand_like(_t(_GRAY))
    out = photometric_refine(noise, pts + 0.3, template)
    assert float(out["accepted"].float().mean()) < 0.2  # the correlation with noise stays low
    far = photometric_refine(_t(_shifted(3.0, 0.0)), pts, template, max_shift=1.0)  # 3 px is too far
    assert float(far["accepted"].float().mean()) < 0.2


def test_shapes_and_errors() -> None:
    img = _t(_GRAY)
    empty = photometric_refine(img, torch.zeros(1, 0, 2), torch.zeros(1, 0, 13, 13))
    assert empty["points"].shape == (1, 0, 2) and empty["accepted"].shape == (1, 0)
    windows = sample_windows(img, torch.tensor([[[100.0, 100.0], [50.5, 60.25]]]), 7)
    assert windows.shape == (1, 2, 7, 7)
    with pytest.raises(ShapeError, match="template"):
        photometric_refine(img, torch.zeros(1, 2, 2), torch.zeros(1, 3, 7, 7))
    with pytest.raises(ShapeError, match="points"):
        photometric_refine(img, torch.zeros(2, 3), windows)


@pytest.mark.skipif(not default_weights_path().is_file(), reason="no shipped weights")
def test_drop_in_and_tracker_sub_pixel_precision_on_a_pure_shift() -> None:
    pts = _corners().reshape(-1, 1, 2)
    truth = pts[:, 0] + [1.3, -0.6]
    moved = _shifted(1.3, -0.6)
    p1, st, _ = calc_optical_flow(_GRAY, moved, pts, None)
    ok = st[:, 0] == 1
    assert ok.mean() > 0.9 and np.median(np.linalg.norm(p1[ok, 0] - truth[ok], axis=1)) < 0.1
    coarse, _, _ = calc_optical_flow(_GRAY, moved, pts, None, photometric={"window": None})
    assert np.median(np.linalg.norm(coarse[ok, 0] - truth[ok], axis=1)) > np.median(
        np.linalg.norm(p1[ok, 0] - truth[ok], axis=1)
    )
    tracker = SELCTracker(max_points=150)
    first = tracker.update(_GRAY)
    out = tracker.update(moved)
    start = dict(zip(first.ids.tolist(), first.positions.numpy()))
    err = [
        np.linalg.norm(p - start[i] - [1.3, -0.6])
        for i, p, s in zip(out.ids.tolist(), out.positions.numpy(), out.tracked.tolist())
        if s
    ]
    assert len(err) > 100 and np.median(err) < 0.1


@pytest.mark.skipif(not default_weights_path().is_file(), reason="no shipped weights")
def test_fast_preset_lets_the_photometric_step_undo_the_small_patch_bias() -> None:
    from kornia_selc.config import MatchConfig, PhotometricConfig, merge_config

    assert merge_config(MatchConfig, "fast").photometric.max_shift == 3.0
    with pytest.raises(ValueError, match="photometric.max_shift"):
        MatchConfig(photometric=PhotometricConfig(max_shift=float("nan")))
    pts = _corners().reshape(-1, 1, 2)
    truth = pts[:, 0] + [3.3, -2.1]  # most of a 16 px patch's reach: its peak is pulled towards the centre
    moved = _shifted(3.3, -2.1)
    errors = {}
    for shift in (1.0, 3.0):
        p1, st, _ = calc_optical_flow(
            _GRAY, moved, pts, None, maxLevel=0, config="fast", photometric={"max_shift": shift}
        )
        ok = st[:, 0] == 1
        assert ok.mean() > 0.7
        errors[shift] = float(np.mean(np.linalg.norm(p1[ok, 0] - truth[ok], axis=1) > 1.0))
    assert errors[3.0] < 0.1 < errors[1.0]


def test_sample_windows_equal_grid_sample_at_each_pixel() -> None:
    torch.manual_seed(0)
    image = torch.rand(2, 1, 30, 41)
    points = torch.tensor([[[3.3, 4.7], [-2.0, 29.5]], [[40.0, 0.0], [20.25, 15.5]]])
    size = 5
    r = torch.arange(size, dtype=torch.float32) - (size - 1) / 2.0
    ys, xs = torch.meshgrid(r, r, indexing="ij")
    x = points[..., 0, None, None] + xs  # (B,N,S,S)
    y = points[..., 1, None, None] + ys
    grid = torch.stack([(2 * x + 1) / 41 - 1, (2 * y + 1) / 30 - 1], dim=-1).reshape(2, 2 * size, size, 2)
    expected = torch.nn.functional.grid_sample(image, grid, padding_mode="border", align_corners=False)
    torch.testing.assert_close(sample_windows(image, points, size), expected.reshape(2, 2, size, size))


def test_sample_windows_gradients_and_points_far_off_or_not_finite() -> None:
    g = torch.Generator().manual_seed(3)
    image = torch.rand(1, 1, 9, 11, generator=g, dtype=torch.float64, requires_grad=True)
    points = torch.tensor([[[4.3, 3.6], [0.2, 7.9]]], dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda i, p: sample_windows(i, p, 3), (image, points))
    flat = torch.rand(1, 1, 12, 12, generator=g)
    far = sample_windows(flat, torch.tensor([[[1e30, -1e30], [float("nan"), 3.0]]]), 3)
    torch.testing.assert_close(far[0, 0], flat[0, 0, 0, -1].expand(3, 3))  # the corner pixel it clamps to
    assert bool(far[0, 1].isnan().all())  # a NaN point: a NaN window, no index out of the image


@pytest.mark.parametrize("size", [1, 3, 5, 13, 15])
def test_odd_windows_are_the_patches_of_extract_patches(size: int) -> None:
    from kornia_selc import extract_patches

    g = torch.Generator().manual_seed(size)
    image = torch.rand(2, 1, 33, 47, generator=g)
    points = torch.rand(2, 6, 2, generator=g) * torch.tensor([55.0, 40.0]) - 4.0  # some outside the image
    # the bilinear values themselves (float64), which float32 windows reach to 1e-6 (grid_sample's float32
    # coordinates do not: up to 1.7e-6 off here)
    expected = extract_patches(image.double(), points.double(), size)[:, :, 0]
    torch.testing.assert_close(sample_windows(image.double(), points.double(), size), expected, rtol=0, atol=1e-12)
    torch.testing.assert_close(sample_windows(image, points, size).double(), expected, rtol=0, atol=1e-6)


@pytest.mark.parametrize("size", [2, 4, 8])
def test_even_windows_are_centred_between_pixels(size: int) -> None:
    from kornia_selc import extract_patches

    g = torch.Generator().manual_seed(size)
    image = torch.rand(1, 1, 30, 30, generator=g)
    points = torch.rand(1, 5, 2, generator=g) * 20 + 5
    windows = sample_windows(image.double(), points.double(), size)
    expected = extract_patches(image.double(), points.double() + 0.5, size)[:, :, 0]
    torch.testing.assert_close(windows, expected, rtol=0, atol=1e-12)
    # on a linear image the mean of a centred window is the value at its centre
    ramp = torch.arange(30.0).expand(1, 1, 30, 30) * 0.01
    centred = sample_windows(ramp, points, size).mean(dim=(-2, -1))
    torch.testing.assert_close(centred, points[..., 0] * 0.01, rtol=0, atol=1e-6)
