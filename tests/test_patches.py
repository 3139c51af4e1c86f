import pytest
import torch
import torch.nn.functional as F

from kornia_selc import (
    DTypeError,
    PatchExtractor,
    ShapeError,
    ValueRangeError,
    antialias_downsample,
    extract_patches,
    image_to_patch,
    patch_to_image,
)
from kornia_selc.patches import (
    _AREA_RESIZE_PIXELS,
    _box_factor,
    _box_mean,
    _pixel_to_grid,
    level_coordinates,
    patch_texture,
)
from kornia_selc.pyramid import SearchLevel


def _ramp_image(h: int = 40, w: int = 50) -> torch.Tensor:
    ys, xs = torch.meshgrid(torch.arange(h, dtype=torch.float64), torch.arange(w, dtype=torch.float64), indexing="ij")
    return (xs + 100.0 * ys)[None, None]


def test_integer_keypoint_reads_pixels_exactly() -> None:
    img = torch.rand(1, 1, 30, 40)
    patches = extract_patches(img, torch.tensor([[[20.0, 15.0]]]), patch_size=8)
    # patch pixel u maps to image pixel center + (u - P//2): rows 11..18, cols 16..23
    torch.testing.assert_close(patches[0, 0, 0], img[0, 0, 11:19, 16:24])


def test_subpixel_keypoint_is_bilinear() -> None:
    img = _ramp_image()
    kp = torch.tensor([[[20.25, 10.5]]], dtype=torch.float64)
    patches = extract_patches(img, kp, patch_size=5)
    # a linear image is reproduced exactly by bilinear sampling
    centre = patches[0, 0, 0, 2, 2]
    torch.testing.assert_close(centre, torch.tensor(20.25 + 100 * 10.5, dtype=torch.float64))


def test_offsets_move_the_keypoint_inside_the_patch() -> None:
    img = _ramp_image()
    kp = torch.tensor([[[25.0, 20.0]]], dtype=torch.float64)
    off = torch.tensor([[[3.0, -2.0]]], dtype=torch.float64)
    patches = extract_patches(img, kp, patch_size=9, offsets=off)
    pos = image_to_patch(kp, kp + off, 9)
    torch.testing.assert_close(pos, torch.tensor([[[1.0, 6.0]]], dtype=torch.float64))
    u, v = int(pos[0, 0, 0]), int(pos[0, 0, 1])
    torch.testing.assert_close(patches[0, 0, 0, v, u], img[0, 0, 20, 25])


def test_coordinate_maps_are_inverse() -> None:
    pts = torch.rand(3, 7, 2) * 64
    centers = torch.rand(3, 7, 2) * 100
    for scale in (1.0, 2.5, 4.0):
        back = image_to_patch(patch_to_image(pts, centers, 32, scale), centers, 32, scale)
        torch.testing.assert_close(back, pts)


def test_scaled_patch_covers_window() -> None:
    img = _ramp_image(200, 200)
    kp = torch.tensor([[[100.0, 100.0]]], dtype=torch.float64)
    patches = extract_patches(img, kp, patch_size=16, scale=4.0)  # 64 px window, box-filtered by 4
    corner_img = patch_to_image(torch.zeros(1, 1, 2, dtype=torch.float64), kp, 16, 4.0)
    # on a linear image the box filter does not change values at the mapped positions
    expected = corner_img[0, 0, 0] + 100 * corner_img[0, 0, 1]
    torch.testing.assert_close(patches[0, 0, 0, 0, 0], expected)
    torch.testing.assert_close(patches[0, 0, 0, 8, 8], torch.tensor(100.0 + 100 * 100.0, dtype=torch.float64))


def test_antialias_removes_high_frequencies() -> None:
    checker = (torch.arange(128)[None, :] + torch.arange(128)[:, None]) % 2
    img = checker.float()[None, None]
    kp = torch.tensor([[[64.0, 64.0]]])
    aliased = extract_patches(img, kp, 16, scale=4.0, antialias=False)
    smooth = extract_patches(img, kp, 16, scale=4.0)
    # point sampling every 4th pixel of a period-2 pattern sees one colour only: the mean is wrong
    assert abs(float(aliased.mean()) - 0.5) > 0.4
    torch.testing.assert_close(smooth, torch.full_like(smooth, 0.5))
    level, k = antialias_downsample(img, 4.0)
    assert k == 4 and level.shape[-2:] == (32, 32)


def test_gradients_reach_image_and_keypoints() -> None:
    img = torch.rand(1, 1, 12, 14, dtype=torch.float64, requires_grad=True)
    kp = torch.tensor([[[5.3, 6.7], [2.2, 3.9]]], dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda i, k: extract_patches(i, k, 4), (img, kp), fast_mode=True)


def test_module_matches_function() -> None:
    img = torch.rand(2, 3, 50, 60)
    kp = torch.rand(2, 4, 2) * 50
    mod = PatchExtractor(patch_size=16, window_size=32)
    torch.testing.assert_close(mod(img, kp), extract_patches(img, kp, 16, scale=2.0))
    assert mod.scale == 2.0


def test_empty_border_outside_and_tiny() -> None:
    img = torch.rand(2, 1, 10, 10)
    assert extract_patches(img, torch.zeros(2, 0, 2), 8).shape == (2, 0, 1, 8, 8)
    far = torch.tensor([[[-100.0, -100.0]], [[500.0, 3.0]]])
    assert torch.count_nonzero(extract_patches(img, far, 8, padding_mode="zeros")) == 0
    replicated = extract_patches(img, far, 8)
    torch.testing.assert_close(replicated[0, 0, 0], img[0, 0, 0, 0].expand(8, 8))
    tiny = extract_patches(torch.rand(1, 1, 3, 2), torch.tensor([[[1.0, 1.0]]]), 16)
    assert tiny.shape == (1, 1, 1, 16, 16)
    assert torch.isfinite(tiny).all()
    one = extract_patches(torch.ones(1, 1, 1, 1), torch.tensor([[[0.0, 0.0]]]), 3)
    assert one[0, 0, 0, 1, 1] == 1.0


def test_dtype_and_device_follow_input(device: torch.device) -> None:
    img = torch.rand(1, 1, 20, 20, dtype=torch.float64, device=device)
    out = extract_patches(img, torch.rand(1, 3, 2, dtype=torch.float64, device=device) * 19, 8)
    assert out.dtype == torch.float64 and out.device == img.device


def test_bad_inputs_raise_typed_errors() -> None:
    img = torch.rand(1, 1, 20, 20)
    with pytest.raises(ShapeError, match="image"):
        extract_patches(torch.rand(1, 20, 20), torch.rand(1, 3, 2), 8)
    with pytest.raises(ShapeError, match="keypoints"):
        extract_patches(img, torch.rand(1, 3, 3), 8)
    with pytest.raises(ShapeError, match="batch"):
        extract_patches(img, torch.rand(2, 3, 2), 8)
    with pytest.raises(DTypeError, match="image"):
        extract_patches(torch.zeros(1, 1, 20, 20, dtype=torch.uint8), torch.rand(1, 3, 2), 8)
    with pytest.raises(DTypeError, match="keypoints"):
        extract_patches(img, [[1.0, 2.0]], 8)  # type: ignore[arg-type]
    with pytest.raises(ValueRangeError, match="patch_size"):
        extract_patches(img, torch.rand(1, 3, 2), 0)
    with pytest.raises(ValueRangeError, match="padding_mode"):
        extract_patches(img, torch.rand(1, 3, 2), 8, padding_mode="reflect")
    with pytest.raises(ShapeError, match="offsets"):
        extract_patches(img, torch.rand(1, 3, 2), 8, offsets=torch.rand(1, 2, 2))
    with pytest.raises(ShapeError, match="window_size"):
        PatchExtractor(patch_size=32, window_size=16)


def test_border_padding_repeats_the_edge_and_zeros_pad_with_zero() -> None:
    img = torch.arange(1.0, 101.0).view(1, 1, 10, 10) / 100.0
    corner = torch.tensor([[[0.0, 0.0]]])
    border = extract_patches(img, corner, 8)[0, 0, 0]
    zeros = extract_patches(img, corner, 8, padding_mode="zeros")[0, 0, 0]
    # the patch centre (4, 4) is the image corner; the rows and columns before it are outside the image
    torch.testing.assert_close(border[:4, :4], torch.full((4, 4), float(img[0, 0, 0, 0])))
    torch.testing.assert_close(border[4, 4:], img[0, 0, 0, :4])
    assert float(zeros[:4].abs().sum()) == 0.0 and torch.equal(zeros[4:, 4:], border[4:, 4:])
    assert PatchExtractor(8, padding_mode="zeros")(img, corner).abs().sum() < border.abs().sum()


def test_half_precision_wide_images_keep_their_pixels() -> None:
    img = torch.rand(1, 1, 8, 4000)
    kps = torch.tensor([[[3990.0, 4.0], [2001.0, 3.0]]])
    full = extract_patches(img, kps, 8)
    half = extract_patches(img.half(), kps.half(), 8)
    assert half.dtype == torch.float16 and bool(torch.isfinite(half).all())
    torch.testing.assert_close(half.float(), full, atol=2e-3, rtol=0)  # float16 rounding of the values only


@pytest.mark.parametrize("mode", ["border", "zeros"])
def test_whole_pixel_patches_equal_bilinear_sampling(mode: str) -> None:
    img = torch.rand(2, 3, 20, 24)
    kps = torch.tensor([[[0.0, 0.0], [23.0, 19.0], [10.0, 7.0]], [[-5.0, 3.0], [30.0, 25.0], [12.0, 12.0]]])
    copied = extract_patches(img, kps, 8, padding_mode=mode)  # whole-pixel centres: copied
    sampled = extract_patches(img, kps.clone().requires_grad_(), 8, padding_mode=mode)  # differentiable: sampled
    torch.testing.assert_close(copied, sampled.detach(), atol=1e-6, rtol=0)


@pytest.mark.parametrize("scale", [0.0, -1.0, float("nan"), float("inf")])
def test_patch_mapping_refuses_a_bad_scale(scale: float) -> None:
    pts = torch.zeros(1, 2, 2)
    for fn in (patch_to_image, image_to_patch):
        with pytest.raises(ValueRangeError, match="scale"):
            fn(pts, pts, 32, scale)
    with pytest.raises(DTypeError, match="points"):
        patch_to_image([[0.0, 0.0]], pts, 32)  # type: ignore[arg-type]


def test_antialias_downsample_checks_its_input() -> None:
    with pytest.raises(DTypeError, match="floating"):
        antialias_downsample(torch.zeros(1, 1, 8, 8, dtype=torch.uint8), 2.0)
    with pytest.raises(ValueRangeError, match="scale"):
        antialias_downsample(torch.zeros(1, 1, 8, 8), float("nan"))


def test_huge_patch_size_is_refused_before_allocating() -> None:
    with pytest.raises(ValueRangeError, match="patch_size"):
        extract_patches(torch.rand(1, 1, 32, 32), torch.rand(1, 2, 2) * 30, 10**9)


@pytest.mark.parametrize("integer", [True, False])
def test_many_points_are_cut_in_chunks_with_the_same_result(monkeypatch: pytest.MonkeyPatch, integer: bool) -> None:
    import kornia_selc.patches as patches

    image = torch.rand(1, 1, 40, 50)
    kps = torch.rand(1, 37, 2) * 40
    kps = kps.round() if integer else kps
    whole = extract_patches(image, kps, 8, scale=1.0 if integer else 2.5)
    calls = []
    original = patches._gather_patches if integer else patches._resample
    monkeypatch.setattr(patches, "_CHUNK_PIXELS", 8 * 8 * 5)  # five patches at once
    monkeypatch.setattr(
        patches, "_gather_patches" if integer else "_resample", lambda *a: calls.append(1) or original(*a)
    )
    chunked = extract_patches(image, kps, 8, scale=1.0 if integer else 2.5)
    assert len(calls) == 8 and torch.equal(whole, chunked)


def test_pyramid_checks_its_arguments() -> None:
    from kornia_selc import PyramidConfig, build_pyramid

    with pytest.raises(DTypeError, match="PyramidConfig"):
        build_pyramid((120, 160), None)  # type: ignore[arg-type]
    with pytest.raises(ValueRangeError, match="height"):
        build_pyramid((0, 160), PyramidConfig())
    with pytest.raises(ShapeError, match="image_size"):
        build_pyramid(120, PyramidConfig())  # type: ignore[arg-type]


@pytest.mark.parametrize("size", [1, 2, 5, 40])
def test_pixel_to_grid_puts_pixel_centres_where_grid_sample_reads_them(size: int) -> None:
    i = torch.arange(size, dtype=torch.float64)
    xy = torch.stack([i, torch.zeros_like(i)], dim=-1)
    grid = _pixel_to_grid(xy, height=1, width=size)
    torch.testing.assert_close(grid[:, 0], (2 * i + 1) / size - 1)
    torch.testing.assert_close(grid[:, 1], torch.zeros_like(i))  # the one row's centre
    # the outer edges of the first and last pixel are -1 and 1; the middle of two rows is 0
    edges = _pixel_to_grid(torch.tensor([[-0.5, -0.5], [size - 0.5, 0.5]], dtype=torch.float64), 2, size)
    torch.testing.assert_close(edges, torch.tensor([[-1.0, -1.0], [1.0, 0.0]], dtype=torch.float64))
    # sampling at a pixel centre reads that pixel, in x and in y
    image = torch.rand(1, 1, 3, size, dtype=torch.float64)
    x, y = torch.meshgrid(i, torch.arange(3.0, dtype=torch.float64), indexing="xy")
    at = _pixel_to_grid(torch.stack([x, y], dim=-1)[None], 3, size)
    read = torch.nn.functional.grid_sample(image, at, mode="bilinear", align_corners=False)
    torch.testing.assert_close(read, image)


def test_box_factor_is_the_whole_scale_and_serves_patches_and_levels() -> None:
    assert [_box_factor(s) for s in (0.5, 1.0, 1.99, 2.0, 2.9999999, 3.5, 4.0)] == [1, 1, 1, 2, 3, 3, 4]
    image = torch.rand(1, 1, 64, 64)
    for scale in (2.0, 3.5, 4.0):
        filtered, k = antialias_downsample(image, scale)
        assert k == _box_factor(scale) and filtered.shape[-1] == 64 // k
        cache: dict = {}
        SearchLevel(16, scale).extract(image, torch.full((1, 3, 2), 30.0), cache)
        assert list(cache) == [("box", _box_factor(scale))]


@pytest.mark.parametrize("padding_mode", ["border", "zeros"])
def test_few_coarse_patches_of_a_large_image_come_from_their_own_filtered_crops(padding_mode: str) -> None:
    """A few patches of a large frame are cut from crops box-filtered on their own, not from the whole filtered
    frame; they are the same patches, also at and beyond the frame's edges."""
    torch.manual_seed(0)
    h, w = 720, 1296
    image = torch.rand(2, 1, h, w)
    centres = torch.stack([torch.rand(2, 4) * (w + 120) - 60, torch.rand(2, 4) * (h + 120) - 60], dim=-1)
    centres[0, :2] = torch.tensor([[0.0, 0.0], [w - 1.0, h - 1.0]])
    for scale in (2.0, 3.0, 4.0):
        level = SearchLevel(32, scale, padding_mode=padding_mode)
        cache: dict = {}
        got = level.extract(image, centres, cache)
        assert cache == {}  # the whole frame was not filtered
        filtered, k = antialias_downsample(image, scale)
        want = extract_patches(
            filtered, level_coordinates(centres, k), 32, scale=scale / k, antialias=False, padding_mode=padding_mode
        )
        torch.testing.assert_close(got, want, atol=1e-4, rtol=0)
        many = torch.rand(2, 200, 2) * torch.tensor([w, h])
        level.extract(image, many, cache)  # many patches: the whole frame, kept for the next calls
        assert list(cache) == [("box", k)]


@pytest.mark.parametrize("k", [2, 3, 4])
def test_box_mean_of_a_frame_is_the_mean_of_each_block(k: int) -> None:
    """A frame's block means (OpenCV's area resize) are ``F.avg_pool2d``'s to float32 rounding, with the last rows
    and columns that fill no block left out, for batches, channels and a channels-last layout; a batch of small
    crops, a float64 image and one that takes a gradient get ``F.avg_pool2d`` itself (and the gradient flows)."""
    torch.manual_seed(0)
    frame = torch.rand(2, 3, 301, 259)  # 301 x 259 = 77,959 pixels: a frame; neither side a multiple of k
    assert 301 * 259 >= _AREA_RESIZE_PIXELS
    want = F.avg_pool2d(frame, k, k)
    for image in (frame, frame.contiguous(memory_format=torch.channels_last)):
        got = _box_mean(image, k)
        assert got.shape == (2, 3, 301 // k, 259 // k)
        torch.testing.assert_close(got, want, atol=1e-6, rtol=0)
    with torch.inference_mode():
        torch.testing.assert_close(_box_mean(frame, k), want, atol=1e-6, rtol=0)
    crops = torch.rand(12, 1, 74, 74)
    assert torch.equal(_box_mean(crops, k), F.avg_pool2d(crops, k, k))
    wide = frame.double()
    assert torch.equal(_box_mean(wide, k), F.avg_pool2d(wide, k, k))
    leaf = frame[:1, :1].clone().requires_grad_(True)
    _box_mean(leaf, k).sum().backward()
    assert leaf.grad is not None and float(leaf.grad[0, 0, 0, 0]) == pytest.approx(1.0 / k**2)


def test_patch_texture_is_the_standard_deviation_of_each_patch() -> None:
    torch.manual_seed(0)
    for shape in [(125, 1, 32, 32), (3, 4, 3, 16, 16), (1, 1, 32, 32)]:
        patches = torch.rand(shape) * torch.rand(shape[:-3] + (1, 1, 1))  # a different contrast per patch
        want = patches.flatten(-3).std(dim=-1)
        torch.testing.assert_close(patch_texture(patches), want, atol=1e-6, rtol=1e-5)
    assert float(patch_texture(torch.full((1, 1, 8, 8), 0.7))[0]) == pytest.approx(0.0, abs=1e-7)
    assert patch_texture(torch.zeros(0, 1, 32, 32)).shape == (0,)
    half = patch_texture(torch.rand(4, 1, 8, 8).half())
    assert half.dtype == torch.float16
    patches = torch.rand(3, 1, 5, 5, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(patch_texture, (patches,))
