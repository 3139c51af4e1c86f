import cv2
import numpy as np
import pytest
import skimage.data
import torch

from kornia_selc import DTypeError, ShapeError, ValueRangeError
from kornia_selc.detection import (
    FastDetector,
    _blocker_mask,
    _free_of,
    detect_fast,
    detect_shi_tomasi,
    gray_batch,
    points_to_numpy,
    result_device_dtype,
)
from kornia_selc.frames import gray_u8
from kornia_selc.tracker import Redetector


def _greedy_reference(gray: np.ndarray, max_points: int, min_distance: float, existing: np.ndarray) -> np.ndarray:
    """Plain greedy keep-away over OpenCV's FAST corners, strongest first (rounded pixels, squared distances)."""
    kps = cv2.FastFeatureDetector.create(threshold=20, nonmaxSuppression=True).detect(gray)
    pts = np.array([k.pt for k in kps], np.float32)[np.argsort([-k.response for k in kps], kind="stable")]
    kept: list[np.ndarray] = [np.rint(e) for e in existing]
    out = []
    for p in pts:
        if all(((np.rint(p) - q) ** 2).sum() >= min_distance**2 for q in kept):
            out.append(p)
            kept.append(np.rint(p))
            if len(out) == max_points:
                break
    return np.array(out, np.float32).reshape(-1, 2)


def test_fast_matches_opencv_strongest_first_and_spread(camera: np.ndarray) -> None:
    u8 = skimage.data.camera()
    kps, resp = detect_fast(camera, max_points=200, min_distance=12.0, threshold=20)
    assert kps.shape == (200, 2) and resp.shape == (200,) and kps.dtype == torch.float32
    assert bool((resp[:-1] >= resp[1:]).all())
    ref = cv2.FastFeatureDetector.create(threshold=20, nonmaxSuppression=True).detect(u8)
    ref_pts = {(round(k.pt[0]), round(k.pt[1])): k.response for k in ref}
    for (x, y), r in zip(kps.tolist(), resp.tolist()):
        assert ref_pts[(round(x), round(y))] == r  # every returned corner is an OpenCV corner with its response
    dist = torch.cdist(kps, kps) + torch.eye(len(kps)) * 1e9
    assert float(dist.min()) >= 12.0
    # the strongest corner is always kept
    assert float(resp[0]) == max(ref_pts.values())


def test_fast_input_forms_agree(camera: np.ndarray, astronaut_rgb: np.ndarray) -> None:
    u8 = skimage.data.camera()
    a, _ = detect_fast(u8, 100)
    b, _ = detect_fast(camera, 100)
    c, _ = detect_fast(torch.from_numpy(camera)[None], 100)
    d, rd = detect_fast(torch.from_numpy(camera)[None, None].double(), 100)
    torch.testing.assert_close(a, b)
    torch.testing.assert_close(a, c)
    assert d.shape == (1, 100, 2) and d.dtype == torch.float64 and rd.dtype == torch.float64
    torch.testing.assert_close(d[0].float(), a)
    # RGB tensor (kornia order) and RGB numpy give the same gray
    rgb = torch.from_numpy(astronaut_rgb).permute(2, 0, 1).float() / 255.0
    e, _ = detect_fast(rgb, 100)
    f, _ = detect_fast(astronaut_rgb, 100)
    assert e.shape == f.shape == (100, 2)
    assert float((e != f).any(-1).float().mean()) <= 0.02  # gray levels may differ by 1 after rounding


def test_fast_batch_padding_existing_and_empty(camera: np.ndarray) -> None:
    flat = np.full_like(camera, 0.5)
    batch = torch.from_numpy(np.stack([camera, flat]))[:, None]
    kps, resp = detect_fast(batch, max_points=50)
    assert kps.shape == (2, 50, 2)
    assert bool((resp[0] > 0).all()) and bool((resp[1] == 0).all()) and bool((kps[1] == 0).all())
    none, r = detect_fast(flat)
    assert none.shape == (0, 2) and r.shape == (0,)
    # existing points keep new corners away
    first, _ = detect_fast(camera, 50, min_distance=10.0)
    more, _ = detect_fast(camera, 50, min_distance=10.0, existing=first)
    assert float(torch.cdist(more, first).min()) >= 10.0
    # existing in batch form
    more_b, _ = detect_fast(batch[:1], 50, min_distance=10.0, existing=first[None])
    torch.testing.assert_close(more_b[0], more)


def test_fast_module_and_errors(camera: np.ndarray) -> None:
    det = FastDetector(max_points=30, min_distance=5.0, threshold=25)
    kps, resp = det(camera)
    ref, ref_resp = detect_fast(camera, 30, 5.0, 25)
    torch.testing.assert_close(kps, ref)
    torch.testing.assert_close(resp, ref_resp)
    with pytest.raises(ShapeError):
        detect_fast(torch.rand(2, 3, 4, 5, 6))
    with pytest.raises(ShapeError):
        detect_fast(torch.rand(1, 2, 32, 32))  # two channels
    with pytest.raises(DTypeError):
        detect_fast(torch.zeros(1, 32, 32, dtype=torch.uint8))
    with pytest.raises(DTypeError):
        detect_fast(np.zeros((32, 32), np.int32))
    with pytest.raises(DTypeError):
        detect_fast([[0.0]])  # type: ignore[arg-type]
    with pytest.raises(ValueRangeError):
        detect_fast(camera, max_points=0)
    with pytest.raises(ValueRangeError):
        FastDetector(min_distance=-1.0)


def _squares() -> np.ndarray:
    """Bright 6x6 squares on a 30 px grid: many corner pairs exactly 30, 60, 90 ... px apart."""
    gray = np.full((256, 256), 40, np.uint8)
    for y in range(20, 240, 30):
        for x in range(20, 240, 30):
            gray[y : y + 6, x : x + 6] = 150 + (x + 3 * y) % 100  # responses differ from square to square
    return cv2.GaussianBlur(gray, (0, 0), 1.0)  # FAST's NMS needs graded responses


@pytest.mark.parametrize(
    ("image", "min_distance"),
    [(i, d) for i in ("camera", "squares") for d in (7.5, 30.0, 40.0, 90.0, 200.0)]
    + [("small", d) for d in (7.5, 30.0, 40.0)],
)
def test_fast_keep_away_matches_a_plain_greedy_reference(min_distance: float, image: str) -> None:
    # up to 64 px the stencil runs, beyond it the pairwise test: both must be the plain greedy rule, also
    # for corners exactly min_distance apart (kept: the test is "closer than"); on the small image the
    # existing points are tested by a blocker mask, elsewhere by a k-d tree
    if image == "small":
        gray = skimage.data.camera()[::4, ::4].copy()
    else:
        gray = skimage.data.camera()[::2, ::2].copy() if image == "camera" else _squares()
    existing = np.array([[100.0, 80.0], [-400.0, 30.0], [200.4, 199.6], [np.nan, 1.0], [-3.0, 50.0]], np.float32)
    if min_distance > 100:  # the existing points would keep every corner away
        existing = existing[1:2]
    kps, _ = detect_fast(gray, max_points=60, min_distance=min_distance, existing=existing)
    ref = _greedy_reference(gray, 60, min_distance, existing[np.isfinite(existing).all(1)])
    assert len(ref) >= 2
    np.testing.assert_array_equal(kps.numpy(), ref)


def test_keep_away_blocker_mask_and_k_d_tree_agree() -> None:
    # the existing points' test by a dilated mask (small images) and by a k-d tree (large ones) is one exact
    # test, also for points exactly min_distance away and for blockers outside the image that reach into it
    rng = np.random.default_rng(0)
    for _ in range(100):
        h, w = (int(v) for v in rng.integers(8, 120, 2))
        md = float(rng.choice([1.0, 1.5, 2.0, 3.7, 5.0, 8.0, 12.0]))
        k = int(rng.integers(1, 40))
        blockers = np.stack([rng.integers(-15, w + 15, k), rng.integers(-15, h + 15, k)], 1)
        points = np.stack([rng.integers(0, w, 200), rng.integers(0, h, 200)], 1)
        assert _blocker_mask(blockers, (h, w), md) is not None
        np.testing.assert_array_equal(_free_of(points, blockers, md, (h, w)), _free_of(points, blockers, md))
    # too large a dilation is left to the tree
    assert _blocker_mask(np.zeros((1, 2), np.int64), (2000, 2000), 40.0) is None


def test_fast_huge_min_distance_keeps_the_strongest_corner_only(camera: np.ndarray) -> None:
    # was "MemoryError: Unable to allocate 29.1 TiB" (a stencil of the distance's size)
    strongest, resp = detect_fast(camera, max_points=500, min_distance=0.0)
    kps, r = detect_fast(camera, max_points=500, min_distance=1e6)
    assert kps.shape == (1, 2)
    torch.testing.assert_close(kps[0], strongest[0])
    assert float(r[0]) == float(resp.max())
    # a point far outside the image still keeps everything away at that distance
    none, _ = detect_fast(camera, max_points=500, min_distance=1e6, existing=torch.tensor([[-5e4, -5e4]]))
    assert none.shape == (0, 2)
    batch, _ = detect_fast(torch.from_numpy(camera)[None, None].expand(2, 1, -1, -1), min_distance=1e9)
    assert batch.shape == (2, 1, 2)
    with pytest.raises(ValueRangeError):
        detect_fast(camera, min_distance=float("inf"))
    with pytest.raises(ValueRangeError):
        detect_fast(camera, min_distance=float("nan"))


def test_fast_uses_the_one_gray_formula(astronaut_rgb: np.ndarray) -> None:
    # numpy RGB, numpy BGR with color_order="bgr", an RGB tensor and its 8-bit gray copy give one answer
    gray = gray_u8(astronaut_rgb)[0]
    ref, ref_resp = detect_fast(gray, 150)
    rgb_t = torch.from_numpy(astronaut_rgb).permute(2, 0, 1).float() / 255.0
    for image, order in ((astronaut_rgb, "rgb"), (astronaut_rgb[..., ::-1].copy(), "bgr"), (rgb_t, "rgb")):
        kps, resp = detect_fast(image, 150, color_order=order)
        torch.testing.assert_close(kps, ref)
        torch.testing.assert_close(resp, ref_resp)
    swapped, _ = detect_fast(astronaut_rgb[..., ::-1].copy(), 150)  # BGR read as RGB: another gray image
    assert not torch.equal(swapped, ref)
    with pytest.raises(ValueRangeError):
        detect_fast(astronaut_rgb.astype(np.float32))  # a float image in 0..255
    with pytest.raises(ValueRangeError):
        detect_fast(astronaut_rgb, color_order="rgba")


def test_helpers() -> None:
    gray, batched = gray_batch(torch.rand(3, 1, 5, 6))
    assert gray.shape == (3, 5, 6) and gray.dtype == np.uint8 and batched
    gray, batched = gray_batch(np.zeros((5, 6), np.uint8))
    assert gray.shape == (1, 5, 6) and not batched
    arrays = points_to_numpy(np.zeros((4, 2), np.float64), "points", 1, batched=False)
    assert len(arrays) == 1 and arrays[0].dtype == np.float32
    with pytest.raises(ShapeError):
        points_to_numpy(torch.zeros(2, 4, 2), "points", 3, batched=True)
    with pytest.raises(DTypeError):
        points_to_numpy(np.zeros((4, 2), np.int64), "points", 1, batched=False)
    assert result_device_dtype(np.zeros(2), torch.zeros(1, dtype=torch.long)) == (torch.device("cpu"), torch.float32)


def test_fast_features_are_lightglue_input(camera: np.ndarray) -> None:
    import kornia.feature as KF

    from kornia_selc.detection import FastFeatures

    image = torch.from_numpy(camera)[None, None]
    feats = FastFeatures(FastDetector(max_points=40, min_distance=12.0), scale=6.0)(image)
    kps, _ = detect_fast(camera, 40, 12.0)
    torch.testing.assert_close(feats["keypoints"][0], kps)
    assert feats["descriptors"].shape == (1, 40, 128) and feats["image_size"].tolist() == [[512.0, 512.0]]
    torch.testing.assert_close(feats["scales"], torch.full((1, 40), 6.0))
    # the descriptors are kornia's SIFT of the corner's 12 px region, resampled to 32 px
    lafs = KF.laf_from_center_scale_ori(kps[None], torch.full((1, 40, 1, 1), 6.0), torch.zeros(1, 40, 1))
    ref = KF.get_laf_descriptors(image, lafs, KF.SIFTDescriptor(32), patch_size=32)
    torch.testing.assert_close(feats["descriptors"], ref)
    # the same corner in a shifted copy gets nearly the same descriptor, other corners do not
    shifted = FastFeatures(FastDetector(max_points=40, min_distance=12.0), scale=6.0)(image.roll((3, 5), (2, 3)))
    dist = torch.cdist(feats["descriptors"][0], shifted["descriptors"][0])
    same = torch.cdist(feats["keypoints"][0] + torch.tensor([5.0, 3.0]), shifted["keypoints"][0]) < 0.5
    assert int(same.sum()) >= 30 and bool((dist.argmin(1)[same.any(1)] == same.float().argmax(1)[same.any(1)]).all())
    flat = FastFeatures()(torch.full((1, 64, 64), 0.5))
    assert flat["keypoints"].shape == (1, 0, 2) and flat["descriptors"].shape == (1, 0, 128)
    with pytest.raises(ShapeError):
        FastFeatures()(torch.rand(2, 1, 64, 64))
    with pytest.raises(ValueRangeError):
        FastFeatures(scale=0.0)


def test_adaptive_fast_threshold_keeps_the_strong_corners_first_and_fills_the_count() -> None:
    flat = skimage.data.camera() // 8 + 100  # low contrast: FAST 20 finds 3 corners
    strong, strong_resp = detect_fast(flat, 300, 8.0, threshold=20)
    adaptive, resp = detect_fast(flat, 300, 8.0, threshold=20, min_threshold=3)
    floor, _ = detect_fast(flat, 300, 8.0, threshold=3)
    assert strong.shape[0] == 3 and adaptive.shape[0] == 300
    # the corners of the higher threshold come first, unchanged; the rest are those of the floor
    assert torch.equal(adaptive[:3], strong) and bool((resp[:3] >= 20).all()) and bool((resp[3:] < 20).all())
    assert torch.equal(adaptive, floor)
    # enough corners at the threshold: the floor is never used
    image = skimage.data.camera()
    assert torch.equal(detect_fast(image, 50, 8.0, min_threshold=3)[0], detect_fast(image, 50, 8.0)[0])
    with pytest.raises(ValueRangeError, match="min_threshold"):
        detect_fast(image, 50, 8.0, min_threshold=0)


def test_shi_tomasi_matches_opencv_good_features_to_track() -> None:
    gray = skimage.data.camera()[100:300, 100:350]
    ours, resp = detect_shi_tomasi(gray, 100000, 0.0, quality=0.01)
    theirs = cv2.goodFeaturesToTrack(gray, 0, 0.01, 0).reshape(-1, 2)
    h, w = gray.shape
    inner = (theirs[:, 0] >= 3) & (theirs[:, 0] < w - 3) & (theirs[:, 1] >= 3) & (theirs[:, 1] < h - 3)
    assert {tuple(p) for p in ours.tolist()} == {tuple(p) for p in theirs[inner].tolist()} and len(ours) > 400
    assert bool((resp[:-1] >= resp[1:]).all()) and bool((resp > 0).all())
    # spread and kept away from existing points as FAST corners are; regions as a whole-image search finds
    spread, _ = detect_shi_tomasi(gray, 60, 12.0, existing=np.array([[125.0, 100.0]]))
    d = torch.cdist(spread, spread) + torch.eye(len(spread)) * 1e9
    assert len(spread) == 60 and float(d.min()) >= 12.0
    assert float((spread - torch.tensor([125.0, 100.0])).norm(dim=1).min()) >= 12.0
    box = [(20, 120, 30, 200)]
    inside, _ = detect_shi_tomasi(gray, 500, 0.0, regions=box)
    every, _ = detect_shi_tomasi(gray, 100000, 0.0)
    x, y = every[:, 0], every[:, 1]
    expected = every[(y >= 20) & (y < 120) & (x >= 30) & (x < 200)]
    assert {tuple(p) for p in inside.tolist()} == {tuple(p) for p in expected.tolist()[:500]}
    # batches, flat images and checks
    kps, r = detect_shi_tomasi(torch.stack([torch.from_numpy(gray).float()[None] / 255, torch.zeros(1, 200, 250)]), 20)
    assert kps.shape == (2, 20, 2) and int((r[1] > 0).sum()) == 0
    for bad, match in [(0.0, "quality"), (1.5, "quality"), (float("nan"), "quality")]:
        with pytest.raises(ValueRangeError, match=match):
            detect_shi_tomasi(gray, 10, quality=bad)


def test_redetector_detectors_reach_the_count_on_a_low_contrast_frame() -> None:
    from kornia_selc.frames import Frame
    from kornia_selc.tracker import TrackerConfig

    frame = Frame.from_input(skimage.data.camera() // 8 + 100, 1, None, torch.float32)
    counts = {
        name: int(Redetector.from_config(TrackerConfig(min_distance=8.0, **kw))(frame, None, 300).shape[0])
        for name, kw in {
            "fast 20": {"min_fast_threshold": 20},
            "adaptive": {"min_fast_threshold": 3},
            "shi-tomasi": {"detector": "shi-tomasi"},
        }.items()
    }
    assert counts == {"fast 20": 3, "adaptive": 300, "shi-tomasi": 300}
    with pytest.raises(ValueRangeError, match="detector"):
        TrackerConfig(detector="harris")
    with pytest.raises(ValueRangeError, match="min_fast_threshold"):
        TrackerConfig(min_fast_threshold=30)  # above fast_threshold
    with pytest.raises(DTypeError, match="threshold"):
        Redetector(None, 4)  # type: ignore[arg-type]
