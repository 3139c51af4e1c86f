"""SELCRefiner / refine_matches: LoFTR-style dicts in and out, sub-pixel accuracy, LAF frames, gradients, errors."""

from __future__ import annotations

import kornia.feature as KF
import numpy as np
import pytest
import skimage.data
import torch
import torch.nn.functional as F
from _handmade import FilterBankDescriptor

from kornia_selc import (
    DeviceError,
    DTypeError,
    SELCDescriptor,
    SELCRefiner,
    ShapeError,
    ValueRangeError,
    refine_matches,
)
from kornia_selc.data import warp_points
from kornia_selc.data.homographies import compose_homography, warp_image
from kornia_selc.detection import detect_fast
from kornia_selc.refiner import affine_patches, laf_frames


def _camera() -> torch.Tensor:
    return torch.from_numpy(skimage.data.camera()).float()[None, None] / 255  # (1,1,512,512)


def _shifted_pair(dx: int, dy: int, top: int = 40, size: tuple[int, int] = (96, 112)) -> tuple[torch.Tensor, ...]:
    """Two 4x area-downsampled crops of the camera photo, the second moved by ``(dx, dy) / 4`` pixels (exact)."""
    photo = _camera()
    h, w = 4 * size[0], 4 * size[1]
    image0 = F.avg_pool2d(photo[..., top : top + h, top : top + w], 4)
    image1 = F.avg_pool2d(photo[..., top - dy : top - dy + h, top - dx : top - dx + w], 4)
    assert image0.shape == image1.shape == (1, 1, *size)
    return image0, image1, torch.tensor([dx / 4.0, dy / 4.0])


def _corners(image: torch.Tensor, count: int, border: float) -> torch.Tensor:
    kps, _ = detect_fast(image[0], count, 4.0, 20, nms=True)
    h, w = image.shape[-2:]
    inside = (kps[:, 0] > border) & (kps[:, 0] < w - 1 - border) & (kps[:, 1] > border) & (kps[:, 1] < h - 1 - border)
    return kps[inside]


def _noise(shape: tuple[int, ...], amplitude: float, seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return (torch.rand(shape, generator=g) - 0.5) * 2.0 * amplitude


def _dict(kp0: torch.Tensor, kp1: torch.Tensor, **more: torch.Tensor) -> dict[str, torch.Tensor]:
    return {"keypoints0": kp0, "keypoints1": kp1, "batch_indexes": torch.zeros(len(kp0), dtype=torch.long), **more}


# ------------------------------------------------------------------------------------------- the dict
def test_keeps_every_key_and_shape_of_a_loftr_dict() -> None:
    image0, image1, _ = _shifted_pair(6, 2)
    images0, images1 = torch.cat([image0, image1]), torch.cat([image1, image0])
    kp0 = torch.tensor([[30.0, 40.0], [50.0, 30.0], [70.0, 60.0], [40.0, 50.0], [60.0, 45.0]])
    matches = {
        "keypoints0": kp0,
        "keypoints1": kp0 + 1.0,
        "confidence": torch.linspace(0.2, 1.0, 5),
        "batch_indexes": torch.tensor([0, 1, 0, 1, 1]),
    }
    out = refine_matches(matches, images0, images1, SELCDescriptor())
    assert set(out) == set(matches) | {"refinement_confidence", "refined"}
    for key in ("keypoints0", "confidence", "batch_indexes"):
        assert torch.equal(out[key], matches[key])
    assert out["keypoints1"].shape == (5, 2) and out["keypoints1"].dtype == torch.float32
    assert out["refinement_confidence"].shape == (5,)
    assert out["refined"].shape == (5,) and out["refined"].dtype == torch.bool
    same = ~out["refined"]
    assert torch.equal(out["keypoints1"][same], matches["keypoints1"][same])


def test_keeps_the_keys_of_kornia_local_feature_matcher() -> None:
    image0, image1, shift = _shifted_pair(6, -3, size=(112, 112))
    matcher = KF.LocalFeatureMatcher(KF.SIFTFeature(80), KF.DescriptorMatcher("snn", 0.9)).eval()
    with torch.inference_mode():
        matches = matcher({"image0": image0, "image1": image1})
    assert len(matches["keypoints0"]) > 10
    out = SELCRefiner(FilterBankDescriptor(), backend="eager")(matches, image0, image1)
    assert set(out) == set(matches) | {"refinement_confidence", "refined"}
    for key, value in matches.items():
        assert out[key].shape == value.shape and out[key].dtype == value.dtype, key
    assert torch.equal(out["lafs0"], matches["lafs0"])
    assert torch.equal(out["lafs1"][..., :2], matches["lafs1"][..., :2])  # shapes kept, centres moved
    assert torch.equal(KF.get_laf_center(out["lafs1"])[0], out["keypoints1"])
    error_before = (matches["keypoints1"] - matches["keypoints0"] - shift).norm(dim=-1)
    error_after = (out["keypoints1"] - out["keypoints0"] - shift).norm(dim=-1)
    good = error_before < 3.0  # the correct matches: refined onto the truth
    assert out["refined"][good].float().mean() > 0.8
    assert error_after[good].median() < 0.5 * error_before[good].median()


# ------------------------------------------------------------------------------------------- accuracy
def test_moves_a_subpixel_offset_onto_the_truth() -> None:
    image0, image1, shift = _shifted_pair(9, -6)  # (2.25, -1.5) px, exact (area-downsampled photo)
    kp0 = _corners(image0, 40, 16.0)
    truth = kp0 + shift
    start = truth + _noise(tuple(kp0.shape), 1.0)
    out = refine_matches(_dict(kp0, start), image0, image1, FilterBankDescriptor())
    before = (start - truth).norm(dim=-1)
    after = (out["keypoints1"] - truth).norm(dim=-1)
    assert len(kp0) >= 20
    assert before.median() > 0.6
    assert out["refined"].float().mean() >= 0.9
    assert after[out["refined"]].median() < 0.2  # measured 0.10 px


def _rotated_pair(degrees: float) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """128x128 crops of the camera photo and of the photo rotated about its centre, with the crop homography."""
    photo = skimage.data.camera().astype(np.float32) / 255
    rotation = compose_homography((512, 512), rotation=degrees)
    top = 192
    crop = np.array([[1.0, 0, top], [0, 1.0, top], [0, 0, 1.0]])
    image0 = torch.from_numpy(photo[top : top + 128, top : top + 128].copy())[None, None]
    warped = warp_image(photo, rotation)
    image1 = torch.from_numpy(warped[top : top + 128, top : top + 128].copy())[None, None]
    return image0, image1, torch.from_numpy(np.linalg.inv(crop) @ rotation @ crop)


def test_laf_aware_patches_beat_axis_aligned_ones_on_a_rotated_pair() -> None:
    image0, image1, homography = _rotated_pair(30.0)
    kp0 = _corners(image0, 80, 16.0)
    kp0 = kp0[(kp0 - 63.5).norm(dim=-1) < 40]  # stays inside image1
    truth = warp_points(kp0, homography).float()
    start = truth + _noise(tuple(kp0.shape), 1.0)
    n = len(kp0)
    linear = homography[:2, :2].float()  # a matcher's LAFs: their shapes differ by the local rotation
    lafs0 = KF.laf_from_center_scale_ori(kp0[None], torch.full((1, n, 1, 1), 8.0))
    lafs1 = torch.cat([(8.0 * linear).expand(1, n, 2, 2), start[None, :, :, None]], dim=-1)
    matches = _dict(kp0, start, lafs0=lafs0, lafs1=lafs1)
    desc = FilterBankDescriptor()
    aware = refine_matches(matches, image0, image1, desc)
    upright = refine_matches(matches, image0, image1, desc, use_lafs=False)
    err_aware = (aware["keypoints1"] - truth).norm(dim=-1)
    err_upright = (upright["keypoints1"] - truth).norm(dim=-1)
    assert n >= 15
    assert aware["refined"].float().mean() > 0.9
    assert (err_aware <= 0.5).float().mean() > 0.9  # measured 1.0
    assert (err_upright <= 0.5).float().mean() < 0.6  # measured 0.33
    assert err_aware.median() < 0.5 * err_upright.median()


def test_affine_patches_follow_the_frame() -> None:
    image = torch.rand(1, 1, 40, 40)
    centre = torch.tensor([[20.0, 18.0]])
    quarter = torch.tensor([[[0.0, -1.0], [1.0, 0.0]]])  # patch x axis -> image +y, patch y axis -> image -x
    patch = affine_patches(image, centre, quarter, 8)[0, 0]
    # patch pixel (u, v) reads image (20 - (v - 4), 18 + (u - 4))
    for u, v in ((0, 0), (3, 5), (7, 2)):
        assert torch.allclose(patch[v, u], image[0, 0, 18 + (u - 4), 20 - (v - 4)], atol=1e-5)


# ------------------------------------------------------------------------------------------ gradients
def test_gradcheck_keypoints1_float64() -> None:
    ys, xs = torch.meshgrid(torch.arange(24.0), torch.arange(24.0), indexing="ij")
    blobs = torch.exp(-((xs - 9.0) ** 2 + (ys - 11.0) ** 2) / 6.0) + 0.7 * torch.exp(
        -((xs - 14) ** 2 + (ys - 8) ** 2) / 4
    )
    image = (0.1 + 0.8 * blobs / blobs.max()).double()[None, None]
    image1 = torch.roll(image, 1, dims=-1)
    desc = FilterBankDescriptor().double()
    kp0 = torch.tensor([[11.0, 10.0]], dtype=torch.float64)

    def refined(kp1: torch.Tensor) -> torch.Tensor:
        out = refine_matches(
            _dict(kp0, kp1), image, image1, desc, patch_size=8, margin=1, mutual_check=False, min_confidence=-1.0
        )
        return out["keypoints1"]

    kp1 = torch.tensor([[12.3, 10.2]], dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(refined, (kp1,), eps=1e-6, atol=1e-4, fast_mode=True)


def test_gradients_reach_the_descriptor_and_the_keypoints() -> None:
    image0, image1, shift = _shifted_pair(5, 3, size=(64, 64))
    net = SELCDescriptor().train()
    kp0 = torch.tensor([[30.0, 28.0], [36.0, 40.0]], requires_grad=True)
    kp1 = (kp0.detach() + shift + 0.3).requires_grad_(True)
    out = refine_matches(_dict(kp0, kp1), image0, image1, net, patch_size=16, min_confidence=-1.0, mutual_check=False)
    out["keypoints1"].sum().backward()
    assert kp0.grad is not None and bool(kp0.grad.abs().sum() > 0)
    assert kp1.grad is not None and bool(kp1.grad.abs().sum() > 0)
    assert all(p.grad is not None for p in net.parameters())
    assert sum(float(p.grad.abs().sum()) for p in net.parameters()) > 0


def test_inference_backend_agrees_with_the_differentiable_path() -> None:
    image0, image1, shift = _shifted_pair(6, 2)
    kp0 = _corners(image0, 20, 16.0)
    matches = _dict(kp0, kp0 + shift + 0.4)
    net = SELCDescriptor().eval()
    eager = SELCRefiner(net, backend="eager", min_confidence=0.0)(matches, image0, image1)
    train = SELCRefiner(net, min_confidence=0.0)(matches, image0, image1)
    assert eager["keypoints1"].is_inference() and not eager["keypoints1"].requires_grad
    assert train["keypoints1"].requires_grad
    assert torch.equal(eager["refined"], train["refined"])
    assert torch.allclose(eager["keypoints1"], train["keypoints1"].detach(), atol=1e-4)


def test_float64_in_float64_out() -> None:
    image0, image1, shift = _shifted_pair(6, 2)
    kp0 = _corners(image0, 10, 16.0).double()
    out = refine_matches(_dict(kp0, kp0 + shift.double()), image0.double(), image1.double(), SELCDescriptor().double())
    assert out["keypoints1"].dtype == torch.float64 and out["refinement_confidence"].dtype == torch.float64


def test_each_match_is_refined_in_its_own_image_pair() -> None:
    a0, a1, shift_a = _shifted_pair(8, 4)
    b0, b1, shift_b = _shifted_pair(-6, 5)
    kp = _corners(a0, 30, 16.0)[:12]
    batch = torch.arange(len(kp)) % 2
    shift = torch.where(batch[:, None] == 0, shift_a, shift_b)
    matches = {"keypoints0": kp, "keypoints1": kp + shift + 0.6, "batch_indexes": batch}
    out = refine_matches(matches, torch.cat([a0, b0]), torch.cat([a1, b1]), FilterBankDescriptor())
    error = (out["keypoints1"] - kp - shift).norm(dim=-1)
    assert out["refined"].float().mean() > 0.8
    assert error[out["refined"]].max() < 0.4


# ----------------------------------------------------------------------------------- edges and errors
def test_no_matches() -> None:
    image = torch.rand(1, 1, 32, 32)
    empty = _dict(torch.zeros(0, 2), torch.zeros(0, 2), lafs0=torch.zeros(1, 0, 2, 3), lafs1=torch.zeros(1, 0, 2, 3))
    out = refine_matches(empty, image, image, SELCDescriptor())
    assert out["keypoints1"].shape == (0, 2) and out["lafs1"].shape == (1, 0, 2, 3)
    assert out["refined"].shape == (0,) and out["refinement_confidence"].shape == (0,)


def test_matches_at_and_beyond_the_border() -> None:
    image0, image1, shift = _shifted_pair(4, 4, size=(64, 64))
    kp0 = torch.tensor([[0.0, 0.0], [63.0, 20.0], [10.0, 63.0], [-3.0, 30.0], [30.0, 70.0], [32.0, 32.0]])
    kp1 = kp0 + shift
    kp1[4] = torch.tensor([30.0, 90.0])  # far outside image1
    out = refine_matches(_dict(kp0, kp1), image0, image1, FilterBankDescriptor())
    assert bool(torch.isfinite(out["keypoints1"]).all())
    assert not out["refined"][3] and not out["refined"][4]  # keypoints0 or the match outside: unchanged
    assert torch.equal(out["keypoints1"][3:5], kp1[3:5])
    refined = out["keypoints1"][out["refined"]]
    assert bool(((refined >= 0) & (refined <= 63)).all())


def _bad(**changes: object) -> dict[str, object]:
    kp = torch.tensor([[20.0, 20.0], [30.0, 25.0]])
    base: dict[str, object] = {
        "keypoints0": kp,
        "keypoints1": kp + 1,
        "batch_indexes": torch.zeros(2, dtype=torch.long),
    }
    for key, value in changes.items():
        if value is None:
            base.pop(key)
        else:
            base[key] = value
    return base


LAFS = KF.laf_from_center_scale_ori(torch.tensor([[[20.0, 20.0], [30.0, 25.0]]]), torch.full((1, 2, 1, 1), 4.0))


@pytest.mark.parametrize(
    ("matches", "error", "names"),
    [
        (_bad(batch_indexes=None), ShapeError, "batch_indexes"),
        (_bad(keypoints1=torch.zeros(3, 2)), ShapeError, "keypoints1"),
        (_bad(keypoints0=torch.zeros(1, 2, 2)), ShapeError, "keypoints0"),
        (_bad(confidence=torch.ones(3)), ShapeError, "confidence"),
        (_bad(lafs0=LAFS), ShapeError, "lafs1"),
        (_bad(lafs0=LAFS[0], lafs1=LAFS), ShapeError, "lafs0"),
        (_bad(batch_indexes=torch.zeros(2)), DTypeError, "batch_indexes"),
        (_bad(keypoints1=torch.ones(2, 2, dtype=torch.long)), DTypeError, "keypoints1"),
        (_bad(keypoints1=[[1.0, 2.0], [3.0, 4.0]]), DTypeError, "keypoints1"),
        (_bad(batch_indexes=torch.tensor([0, 1])), ValueRangeError, "batch_indexes"),
        (_bad(keypoints1=torch.tensor([[1.0, float("nan")], [3.0, 4.0]])), ValueRangeError, "keypoints1"),
        (_bad(lafs0=LAFS * torch.tensor([0.0, 0.0, 1.0]), lafs1=LAFS), ValueRangeError, "lafs0"),
        (_bad(keypoints1=torch.zeros(2, 2, device="meta")), DeviceError, "keypoints1"),
        ([1, 2], DTypeError, "matches"),
    ],
)
def test_bad_matches_get_typed_errors_naming_the_key(matches: object, error: type, names: str) -> None:
    image = torch.rand(1, 1, 48, 48)
    with pytest.raises(error, match=names):
        refine_matches(matches, image, image, SELCDescriptor())  # type: ignore[arg-type]


def test_bad_images_and_settings() -> None:
    image = torch.rand(1, 1, 48, 48)
    with pytest.raises(ShapeError, match="must agree in B"):
        refine_matches(_bad(), image, torch.rand(2, 1, 48, 48), SELCDescriptor())
    with pytest.raises(ValueRangeError, match="image1"):
        refine_matches(_bad(), image, image * 255, SELCDescriptor())
    with pytest.raises(ShapeError, match="image0"):
        refine_matches(_bad(), image[0], image, SELCDescriptor())
    with pytest.raises(ValueRangeError, match="widow_size"):
        SELCRefiner(SELCDescriptor(), widow_size=3)
    with pytest.raises(DTypeError, match="use_lafs"):
        SELCRefiner(SELCDescriptor(), use_lafs="yes")  # type: ignore[arg-type]


def test_laf_frames_is_the_relative_affine() -> None:
    xy = torch.zeros(1, 2, 2)
    lafs0 = KF.laf_from_center_scale_ori(xy, torch.tensor([2.0, 5.0]).view(1, 2, 1, 1), torch.tensor([[[10.0], [0.0]]]))
    lafs0[0, 1, :, :2] = torch.tensor([[4.0, 1.0], [0.0, 2.0]])  # an elliptic (affine) frame
    lafs1 = KF.laf_from_center_scale_ori(
        xy, torch.tensor([6.0, 5.0]).view(1, 2, 1, 1), torch.tensor([[[40.0], [-90.0]]])
    )
    frames = laf_frames(lafs0, lafs1)
    assert torch.allclose(frames @ lafs0[0, :, :, :2], lafs1[0, :, :, :2], atol=1e-5)  # T A0 = A1
    assert torch.allclose(torch.linalg.det(frames), torch.tensor([9.0, 25.0 / 8.0]), atol=1e-4)


def test_untrusted_refinements_leave_the_match_unchanged() -> None:
    image0, image1, shift = _shifted_pair(9, -6)
    kp0 = _corners(image0, 40, 16.0)
    start = kp0 + shift + _noise(tuple(kp0.shape), 1.0)
    matches = _dict(kp0, start)
    desc = FilterBankDescriptor()
    assert refine_matches(matches, image0, image1, desc)["refined"].float().mean() > 0.9
    for settings in ({"min_confidence": 0.999}, {"mutual_threshold": 1e-3}):
        out = refine_matches(matches, image0, image1, desc, **settings)
        assert out["refined"].float().mean() < 0.3, settings
        assert torch.equal(out["keypoints1"][~out["refined"]], start[~out["refined"]])
    # the true position beyond the reach of the 32 px patch (12 px from its centre)
    far = refine_matches(_dict(kp0, kp0 + shift + torch.tensor([15.0, 0.0])), image0, image1, desc)
    near_truth = (far["keypoints1"] - kp0 - shift).norm(dim=-1) < 1.0
    assert far["refined"].float().mean() < 0.3 and not bool(near_truth.any())


def test_the_docs_page_runs(tmp_path, monkeypatch) -> None:
    from test_docs import code_blocks

    blocks = code_blocks("refine_matches", "python")[:3]  # the refiner's own; the pretrained peers' follow
    assert len(blocks) == 3
    monkeypatch.chdir(tmp_path)
    namespace: dict = {"__name__": "docs_refine_matches"}
    for line, code in blocks:
        exec(compile(code, f"docs/refine_matches.rst:{line}", "exec"), namespace)
    assert namespace["refined"]["refined"].any()
    assert torch.isfinite(namespace["loss"]) and all(p.grad is not None for p in namespace["net"].parameters())
    assert set(namespace["out"]) == {"keypoints0", "keypoints1", "valid", "refined"}


@pytest.mark.parametrize("with_lafs", [False, True])
def test_a_coarse_level_reaches_matches_further_off(with_lafs: bool) -> None:
    image0, image1, shift = _shifted_pair(9, -6)
    kp0 = _corners(image0, 40, 16.0)
    truth = kp0 + shift
    start = truth + torch.tensor([14.0, -3.0])  # beyond the 12 px reach of the 32 px fine level
    n = len(kp0)
    more = {}
    if with_lafs:  # upright LAFs of one scale: the identity frame, through the affine sampler
        more = {
            "lafs0": KF.laf_from_center_scale_ori(kp0[None], torch.full((1, n, 1, 1), 6.0)),
            "lafs1": KF.laf_from_center_scale_ori(start[None], torch.full((1, n, 1, 1), 6.0)),
        }
    desc = FilterBankDescriptor()
    fine = refine_matches(_dict(kp0, start, **more), image0, image1, desc)
    coarse = refine_matches(_dict(kp0, start, **more), image0, image1, desc, levels=2, window_size=96)
    error = (coarse["keypoints1"] - truth).norm(dim=-1)
    assert fine["refined"].float().mean() < 0.3
    assert coarse["refined"].float().mean() > 0.8
    assert error[coarse["refined"]].median() < 0.25


def test_half_precision_lafs() -> None:
    xy = torch.tensor([[[20.0, 30.0], [40.0, 25.0]]])
    lafs = KF.laf_from_center_scale_ori(xy, torch.full((1, 2, 1, 1), 4.0)).half()
    frames = laf_frames(lafs, lafs)
    assert frames.dtype == torch.float16 and torch.allclose(frames.float(), torch.eye(2).expand(2, 2, 2))
    image = torch.rand(1, 1, 64, 64).half()
    matches = {
        "keypoints0": xy[0].half(),
        "keypoints1": xy[0].half(),
        "batch_indexes": torch.zeros(2, dtype=torch.long),
        "lafs0": lafs,
        "lafs1": lafs,
    }
    out = refine_matches(matches, image, image, SELCDescriptor().eval().half())
    assert out["keypoints1"].shape == (2, 2) and bool(torch.isfinite(out["keypoints1"].float()).all())


def test_every_constructor_makes_the_default_descriptor_and_backend_alike() -> None:
    from kornia_selc import LocalMatcher
    from kornia_selc.backends import ModuleDescriptor, _resolve_descriptor
    from kornia_selc.interop import SELCMatcher
    from kornia_selc.tracker import SELCTracker

    packaged = SELCDescriptor.from_pretrained().state_dict()
    default, run = _resolve_descriptor(None)
    assert all(torch.equal(v, packaged[k]) for k, v in default.state_dict().items())
    assert run.descriptor_dim == default.descriptor_dim and not isinstance(run, ModuleDescriptor)
    random, eager = _resolve_descriptor(None, pretrained=False, backend="eager")
    assert any(not torch.equal(v, packaged[k]) for k, v in random.state_dict().items())
    assert isinstance(eager, ModuleDescriptor)
    mine = SELCDescriptor()
    assert _resolve_descriptor(mine, pretrained="unread")[0] is mine  # the flag is read only for the default
    with pytest.raises(DTypeError, match="pretrained"):
        _resolve_descriptor(None, pretrained="yes")
    for make in (LocalMatcher, SELCRefiner, SELCMatcher):
        with pytest.raises(DTypeError, match="pretrained"):
            make(pretrained="yes")
        built = make(pretrained=False, backend="eager")
        assert isinstance(built.descriptor, SELCDescriptor) and isinstance(built._run, ModuleDescriptor)
        assert make(descriptor=mine).descriptor is mine
    tracker = SELCTracker(backend="eager")
    assert isinstance(tracker._desc, ModuleDescriptor)
    assert all(torch.equal(v, packaged[k]) for k, v in tracker.descriptor.state_dict().items())
