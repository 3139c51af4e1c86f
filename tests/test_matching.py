import cv2
import numpy as np
import pytest
import skimage.color
import skimage.data
import torch
from _handmade import FilterBankDescriptor

from kornia_selc import (
    DTypeError,
    LocalMatcher,
    SELCDescriptor,
    ShapeError,
    ValueRangeError,
    find_peaks,
    local_match,
    match_dense,
    sample_descriptors,
    similarity_map,
)


@pytest.fixture(scope="module")
def astronaut() -> np.ndarray:
    img = skimage.color.rgb2gray(skimage.data.astronaut()).astype(np.float32)
    return cv2.GaussianBlur(img, (0, 0), 1.0)


def _shift(img: np.ndarray, dx: float, dy: float) -> np.ndarray:
    m = np.float32([[1, 0, dx], [0, 1, dy]])
    return cv2.warpAffine(img, m, img.shape[::-1], flags=cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT)


def _corners(img: np.ndarray, margin: int = 40) -> torch.Tensor:
    pts = cv2.goodFeaturesToTrack((img * 255).astype(np.uint8), 100, 0.01, 10)[:, 0]
    h, w = img.shape
    keep = (pts[:, 0] > margin) & (pts[:, 0] < w - margin) & (pts[:, 1] > margin) & (pts[:, 1] < h - margin)
    return torch.from_numpy(pts[keep])[None]


def _t(img: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(img)[None, None]


@pytest.mark.parametrize("dx,dy", [(3.0, -2.0), (-5.0, 4.0)])
def test_integer_shift_recovered(astronaut: np.ndarray, dx: float, dy: float) -> None:
    kps = _corners(astronaut)
    out = local_match(
        _t(astronaut), _t(_shift(astronaut, dx, dy)), kps, FilterBankDescriptor(7, 2, 1.5), temperature=0.005
    )
    err = (out["keypoints1"][0] - kps[0] - torch.tensor([dx, dy])).norm(dim=-1)
    assert kps.shape[1] >= 50
    assert float(err.median()) < 0.05
    assert float((err < 0.1).float().mean()) > 0.9
    assert float(out["valid"].float().mean()) > 0.95


@pytest.mark.parametrize("dx,dy", [(0.5, 0.25), (1.3, -2.7), (-0.7, 0.4)])
def test_subpixel_shift_recovered(astronaut: np.ndarray, dx: float, dy: float) -> None:
    kps = _corners(astronaut)
    out = local_match(
        _t(astronaut),
        _t(_shift(astronaut, dx, dy)),
        kps,
        FilterBankDescriptor(7, 2, 1.5),
        subpixel="quadratic",
        iterations=3,
    )
    err = (out["keypoints1"][0] - kps[0] - torch.tensor([dx, dy])).norm(dim=-1)
    assert float(err.median()) < 0.1
    assert float(torch.quantile(err, 0.9)) < 0.25


def test_soft_argmax_subpixel(astronaut: np.ndarray) -> None:
    kps = _corners(astronaut)
    out = local_match(
        _t(astronaut),
        _t(_shift(astronaut, 1.3, -2.7)),
        kps,
        FilterBankDescriptor(7, 2, 1.5),
        temperature=0.02,
        iterations=2,
    )
    err = (out["keypoints1"][0] - kps[0] - torch.tensor([1.3, -2.7])).norm(dim=-1)
    assert float(err.median()) < 0.12


@pytest.mark.parametrize("name", ["astronaut", "gravel"])
def test_border_keypoints(name: str) -> None:
    photo = getattr(skimage.data, name)()
    photo = skimage.color.rgb2gray(photo) if photo.ndim == 3 else photo / 255.0
    img = cv2.GaussianBlur(photo.astype(np.float32), (0, 0), 1.0)
    h, w = img.shape
    pts = cv2.goodFeaturesToTrack((img * 255).astype(np.uint8), 2000, 0.01, 3)[:, 0]
    dist = np.minimum.reduce([pts[:, 0], pts[:, 1], w - 1 - pts[:, 0], h - 1 - pts[:, 1]])
    kps = torch.from_numpy(pts[(dist >= 3) & (dist < 8)])[None]  # 3 to 8 px from the border
    out = local_match(_t(img), _t(_shift(img, 1.0, -2.0)), kps, FilterBankDescriptor(7, 2, 1.5), temperature=0.005)
    err = (out["keypoints1"][0] - kps[0] - torch.tensor([1.0, -2.0])).norm(dim=-1)
    assert kps.shape[1] >= 30
    assert float(err.median()) < 0.1
    assert float((err < 0.5).float().mean()) > 0.85


def test_pyramid_recovers_large_motion(astronaut: np.ndarray) -> None:
    kps = _corners(astronaut, margin=80)
    moved = _t(_shift(astronaut, 22.0, -18.0))
    net = FilterBankDescriptor(7, 2, 1.5)
    single = local_match(_t(astronaut), moved, kps, net, patch_size=32, levels=1, temperature=0.005)
    pyramid = local_match(_t(astronaut), moved, kps, net, patch_size=32, window_size=128, temperature=0.005)
    err_single = (single["keypoints1"][0] - kps[0] - torch.tensor([22.0, -18.0])).norm(dim=-1)
    err_pyr = (pyramid["keypoints1"][0] - kps[0] - torch.tensor([22.0, -18.0])).norm(dim=-1)
    assert float((err_pyr < 0.5).float().mean()) > 0.8
    assert float((err_single < 0.5).float().mean()) < 0.2


class _Counting:
    """A descriptor that counts the patches it describes."""

    def __init__(self, net: torch.nn.Module) -> None:
        from kornia_selc.backends import as_descriptor

        self.inner = as_descriptor(net)
        self.in_channels, self.descriptor_dim = self.inner.in_channels, self.inner.descriptor_dim
        self.device, self.dtype = self.inner.device, self.inner.dtype
        self.patches = 0

    def describe(self, patches: torch.Tensor):  # type: ignore[no-untyped-def]
        self.patches += int(patches.shape[0])
        return self.inner.describe(patches)


def test_coarse_auto_runs_the_coarse_levels_only_where_the_fine_match_fails(astronaut: np.ndarray) -> None:
    kps = _corners(astronaut, margin=80)
    n = kps.shape[1]
    net = FilterBankDescriptor(7, 2, 1.5)
    small = _t(_shift(astronaut, 2.0, -1.0))  # within the fine level's reach
    large = _t(_shift(astronaut, 22.0, -18.0))  # beyond it
    image = _t(astronaut)
    cfg = {"patch_size": 32, "window_size": 128, "temperature": 0.005}
    for moved, shift, fine_only in ((small, (2.0, -1.0), True), (large, (22.0, -18.0), False)):
        counts = {}
        outs = {}
        for mode in ("always", "auto"):
            desc = _Counting(net)
            outs[mode] = local_match(image, moved, kps, desc, coarse=mode, **cfg)
            counts[mode] = desc.patches
            err = (outs[mode]["keypoints1"][0] - kps[0] - torch.tensor(shift)).norm(dim=-1)
            assert float((err < 0.5).float().mean()) > 0.8, (mode, shift)
        assert counts["always"] == 4 * n  # two levels, source and target patches
        if fine_only:  # every fine match passes: one level's patches only, the same matches
            assert counts["auto"] == 2 * n
            torch.testing.assert_close(outs["auto"]["keypoints1"], outs["always"]["keypoints1"], atol=0.05, rtol=0)
        else:  # the failures run both levels again, from the fine source maps of the first pass
            fine = local_match(image, moved, kps, net, coarse=mode, **{**cfg, "levels": 1})
            failed = int((fine["reason"] != 0).sum())
            assert 0 < failed
            # 2 patches per point for the fine pass, then per failure the coarse level's source and target and
            # the fine target: its fine source is not described again
            assert counts["auto"] == 2 * n + 3 * failed
    # a batch whose rows fail differently: each row is re-run on its own failures
    both = local_match(
        torch.cat([image, image]), torch.cat([small, large]), kps.expand(2, -1, -1), net, coarse="auto", **cfg
    )
    for row, shift in ((0, (2.0, -1.0)), (1, (22.0, -18.0))):
        err = (both["keypoints1"][row] - kps[0] - torch.tensor(shift)).norm(dim=-1)
        assert float((err < 0.5).float().mean()) > 0.8


def test_initial_guess_is_search_centre(astronaut: np.ndarray) -> None:
    kps = _corners(astronaut, margin=80)
    shift = torch.tensor([40.0, 30.0])
    out = local_match(
        _t(astronaut),
        _t(_shift(astronaut, 40.0, 30.0)),
        kps,
        FilterBankDescriptor(7, 2, 1.5),
        keypoints1_init=kps + shift + 2.0,
        temperature=0.005,
    )
    err = (out["keypoints1"][0] - kps[0] - shift).norm(dim=-1)
    assert float((err < 0.5).float().mean()) > 0.9


def test_mutual_check_rejects_wrong_matches(astronaut: np.ndarray) -> None:
    kps = _corners(astronaut)
    noise = torch.from_numpy(np.random.default_rng(0).random(astronaut.shape, dtype=np.float32))
    out = local_match(
        _t(astronaut),
        noise[None, None],
        kps,
        FilterBankDescriptor(7, 2, 1.5),
        temperature=0.005,
        mutual_threshold=0.5,
    )
    same = local_match(
        _t(astronaut),
        _t(astronaut),
        kps,
        FilterBankDescriptor(7, 2, 1.5),
        temperature=0.005,
        mutual_threshold=0.5,
    )
    assert float(out["valid"].float().mean()) < 0.3
    assert float(same["valid"].float().mean()) > 0.95
    assert float(out["confidence"].mean()) < float(same["confidence"].mean())


def test_outside_empty_and_tiny_images() -> None:
    net = SELCDescriptor().eval()
    img = torch.rand(2, 1, 40, 50)
    out = local_match(img, img, torch.zeros(2, 0, 2), net)
    assert out["keypoints1"].shape == (2, 0, 2) and out["valid"].shape == (2, 0)
    kps = torch.tensor([[[-10.0, 5.0], [20.0, 20.0]], [[10.0, 100.0], [25.0, 30.0]]])
    out = local_match(img, img, kps, net)
    assert not bool(out["valid"][0, 0]) and not bool(out["valid"][1, 0])
    assert torch.isfinite(out["keypoints1"]).all()
    tiny = torch.rand(1, 1, 6, 5)
    out = local_match(tiny, tiny, torch.tensor([[[2.0, 3.0]]]), net)
    assert out["keypoints1"].shape == (1, 1, 2) and torch.isfinite(out["keypoints1"]).all()


def test_rgb_input_is_converted_for_gray_descriptor() -> None:
    net = SELCDescriptor().eval()
    img = torch.rand(1, 3, 40, 40)
    out = local_match(img, img, torch.tensor([[[20.0, 20.0]]]), net)
    assert out["keypoints1"].shape == (1, 1, 2)


def test_gradients_flow_to_descriptor_and_images() -> None:
    net = SELCDescriptor(channels=(2, 2, 2, 2), descriptor_dim=8).double().eval()
    img0 = torch.rand(1, 1, 20, 20, dtype=torch.float64, requires_grad=True)
    img1 = torch.rand(1, 1, 20, 20, dtype=torch.float64, requires_grad=True)
    kps = torch.tensor([[[9.3, 10.6], [5.0, 7.2]]], dtype=torch.float64)

    def f(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
        return local_match(a, b, kps, net, patch_size=8, levels=1, temperature=0.5, mutual_check=False)["keypoints1"]

    assert torch.autograd.gradcheck(f, (img0, img1), fast_mode=True, atol=1e-5)
    out = local_match(img0.float().detach(), img1.float().detach(), kps.float(), net.float().train(), patch_size=16)
    out["keypoints1"].sum().backward()
    grads = [p.grad for p in net.parameters() if p.grad is not None]
    assert grads and all(torch.isfinite(g).all() for g in grads)
    assert sum(float(g.abs().sum()) for g in grads) > 0


def test_building_blocks() -> None:
    dense = torch.nn.functional.normalize(torch.randn(3, 8, 9, 9), dim=1)
    pts = torch.tensor([[2.0, 3.0], [4.0, 4.0], [8.0, 0.0]])
    desc = sample_descriptors(dense, pts)
    torch.testing.assert_close(desc[1], dense[1, :, 4, 4])
    sim = similarity_map(dense, desc)
    xy, peak, second = find_peaks(sim, nms_radius=1)
    torch.testing.assert_close(xy, pts.long())
    torch.testing.assert_close(peak, torch.ones(3))
    assert bool((second < peak).all())
    res = match_dense(dense, dense, pts, temperature=1e-3)
    torch.testing.assert_close(res["points1"], pts, atol=1e-3, rtol=0)
    torch.testing.assert_close(res["points0_back"], pts, atol=1e-3, rtol=0)
    assert bool((res["margin"] > 0).all())


def test_module_matches_function() -> None:
    net = SELCDescriptor().eval()
    img0, img1 = torch.rand(1, 1, 64, 64), torch.rand(1, 1, 64, 64)
    kps = torch.rand(1, 6, 2) * 63
    mod = LocalMatcher(net, patch_size=16, window_size=32, temperature=0.05)
    a = mod(img0, img1, kps)
    b = local_match(img0, img1, kps, net, patch_size=16, window_size=32, temperature=0.05)
    for key in a:
        torch.testing.assert_close(a[key], b[key])


def test_bad_inputs() -> None:
    net = SELCDescriptor().eval()
    img = torch.rand(1, 1, 32, 32)
    kps = torch.rand(1, 3, 2) * 30
    with pytest.raises(ShapeError, match="image1"):
        local_match(img, torch.rand(2, 1, 32, 32), kps, net)
    with pytest.raises(ShapeError, match="keypoints0"):
        local_match(img, img, torch.rand(3, 2), net)
    with pytest.raises(ShapeError, match="keypoints1_init"):
        local_match(img, img, kps, net, keypoints1_init=torch.rand(1, 4, 2))
    with pytest.raises(ValueRangeError, match="window_size"):
        local_match(img, img, kps, net, window_size=16)
    with pytest.raises(ValueRangeError, match="subpixel"):
        LocalMatcher(net, subpixel="cubic")
    with pytest.raises(ValueRangeError, match="patch_size"):
        local_match(img, img, kps, net, patch_size=4)
    with pytest.raises(ShapeError, match="descriptors"):
        similarity_map(torch.rand(2, 4, 5, 5), torch.rand(2, 3))
    with pytest.raises(ShapeError, match="points"):
        sample_descriptors(torch.rand(2, 4, 5, 5), torch.rand(3, 2))


@pytest.mark.parametrize("dtype", [torch.float16, torch.bfloat16, torch.float64])
def test_other_image_dtypes_are_matched_and_kept(dtype: torch.dtype) -> None:
    img = torch.rand(1, 1, 64, 64).to(dtype)
    out = local_match(img, img, torch.tensor([[[20.0, 30.0]]], dtype=dtype), SELCDescriptor())
    assert out["keypoints1"].dtype == out["confidence"].dtype == dtype
    assert bool(torch.isfinite(out["keypoints1"].float()).all())


def test_non_finite_images_and_empty_maps_are_typed_errors() -> None:
    nan = torch.full((1, 1, 64, 64), float("nan"))
    with pytest.raises(ValueRangeError, match="image0 must be finite"):
        LocalMatcher(SELCDescriptor().eval())(nan, torch.rand(1, 1, 64, 64), torch.tensor([[[20.0, 30.0]]]))
    with pytest.raises(ShapeError, match="non-empty"):
        find_peaks(torch.zeros(2, 0, 0))
    with pytest.raises(DTypeError, match="does not map"):
        LocalMatcher(torch.nn.Linear(2, 2))


def test_flat_patches_are_not_accepted(astronaut: np.ndarray) -> None:
    img = astronaut.copy()
    img[:, :200] = 0.5 + 0.002 * np.random.default_rng(0).standard_normal((img.shape[0], 200))  # flat sky
    kps = torch.tensor([[[100.0, 200.0], [100.0, 300.0], [300.0, 250.0]]])
    out = local_match(_t(img), _t(_shift(img, 3.0, 0.0)), kps, FilterBankDescriptor(7, 2, 1.5))
    assert out["valid"][0].tolist() == [False, False, True]
    out = local_match(_t(img), _t(_shift(img, 3.0, 0.0)), kps, FilterBankDescriptor(7, 2, 1.5), min_texture=0.0)
    assert bool(out["valid"][0, 0])  # what the texture check refuses: a guess the other checks let through


@pytest.mark.parametrize("dtype", [torch.float16, torch.bfloat16])
def test_half_precision_agrees_with_float32(astronaut: np.ndarray, dtype: torch.dtype) -> None:
    kps = _corners(astronaut)[:, :30]
    net = SELCDescriptor.from_pretrained()  # random weights give ties between peaks that rounding decides
    image0, image1 = _t(astronaut), _t(_shift(astronaut, 2.0, 1.0))
    ref = local_match(image0, image1, kps, net)
    out = local_match(image0.to(dtype), image1.to(dtype), kps, net.to(dtype))
    assert out["keypoints1"].dtype == torch.float32  # the keypoints' dtype
    both = ref["valid"][0] & out["valid"][0]
    diff = (out["keypoints1"] - ref["keypoints1"]).norm(dim=-1)[0][both]
    assert both.sum() >= 10 and float(diff.max()) < 0.05


def test_local_match_refuses_a_0_255_float_image() -> None:
    image = torch.rand(1, 1, 64, 64)
    keypoints = torch.tensor([[[32.0, 32.0]]])
    matcher = LocalMatcher(SELCDescriptor(), window_size=None, levels=1)
    with pytest.raises(ValueRangeError, match=r"image1 must hold values in \[0, 1\]"):
        matcher(image, 255.0 * image, keypoints)


def test_inside_image_bounds_every_axis_and_refuses_points_that_are_not_finite() -> None:
    from kornia_selc.matching import inside_image

    inf, nan = float("inf"), float("nan")
    points = torch.tensor(
        [[1.5, 1.5], [7.5, 5.5], [7.6, 3.0], [3.0, 5.6], [1.4, 3.0], [3.0, 1.4], [nan, 3.0], [3.0, inf], [-inf, 3.0]]
    )
    expected = [True, True, False, False, False, False, False, False, False]
    assert inside_image(points, 8, 10, 1.5).tolist() == expected  # x within [1.5, 7.5], y within [1.5, 5.5]
    assert inside_image(points.double(), 8, 10, 1.5).tolist() == expected
    assert inside_image(points.half(), 8, 10, 1.5).tolist() == expected
    integer = torch.tensor([[7, 5], [9, 5], [1, 1]])
    assert inside_image(integer, 8, 10, 1.5).tolist() == [True, False, False]
    assert inside_image(integer, 8, 10, 1.0).tolist() == [True, False, True]
    assert inside_image(points.view(3, 3, 2), 8, 10, 1.5).tolist() == [expected[:3], expected[3:6], expected[6:]]
    assert inside_image(torch.zeros(0, 2), 8, 10).shape == (0,)
