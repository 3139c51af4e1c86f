"""Synthetic data: exact ground truth, determinism, degradations, homographies, photos."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import torch
from torch.utils.data import DataLoader

from kornia_selc.data import (
    EVAL_PHOTOS,
    PHOTO_NAMES,
    SEQUENCE_DEGRADATIONS,
    SPLITS,
    TRAIN_PHOTOS,
    DatasetNotFoundError,
    HomographyStrength,
    SequenceDegradation,
    SyntheticPairs,
    SyntheticSequence,
    SyntheticSequences,
    load_photo,
    warp_points,
)
from kornia_selc.data.effects import (
    adjust_brightness,
    adjust_gamma,
    defocus_blur,
    defocus_kernel,
    degradation_preset,
    exposure_drift,
    gaussian_noise,
    jpeg_compress,
    low_light,
    motion_blur,
    motion_blur_kernel,
    poisson_noise,
    sensor_noise,
    uneven_shading,
    vignetting,
)
from kornia_selc.data.homographies import (
    chain_homographies,
    compose_homography,
    homography_overlap,
    random_homography,
    random_trajectory,
    relative_homographies,
    warp_image,
)
from kornia_selc.data.views import render_view
from kornia_selc.errors import DTypeError, ShapeError, ValueRangeError

SIZE = (120, 160)


def overlap_mad(image0: np.ndarray, image1: np.ndarray, homography: np.ndarray) -> float:
    """Mean abs difference between image1 and image0 warped by the homography, on their overlap."""
    h, w = image1.shape[:2]
    warped = warp_image(image0, homography, (h, w))
    mask = warp_image(np.ones(image0.shape[:2], np.float32), homography, (h, w), interpolation="nearest")
    mask = cv2.erode(mask, np.ones((5, 5), np.uint8)) > 0.5
    assert mask.mean() > 0.2  # enough overlap to mean something
    return float(np.abs(warped - image1)[mask].mean())


def blob_photo(size: int = 400, step: int = 20, sigma: float = 2.5) -> tuple[np.ndarray, np.ndarray]:
    """A photo of Gaussian blobs on a grid, and the blob centres (x, y)."""
    centres = np.array([(x, y) for y in range(step, size - step + 1, step) for x in range(step, size - step + 1, step)])
    ys, xs = np.mgrid[0:size, 0:size].astype(np.float64)
    image = np.zeros((size, size))
    for x, y in centres:
        image += np.exp(-((xs - x) ** 2 + (ys - y) ** 2) / (2 * sigma**2))
    return np.clip(image, 0, 1).astype(np.float32), centres.astype(np.float64)


def centroid(image: np.ndarray, x: float, y: float, r: int = 4) -> np.ndarray:
    xi, yi = int(round(x)), int(round(y))
    patch = image[yi - r : yi + r + 1, xi - r : xi + r + 1].astype(np.float64)
    patch = np.clip(patch - patch.min(), 0, None)
    gy, gx = np.mgrid[-r : r + 1, -r : r + 1]
    return np.array([xi + (patch * gx).sum() / patch.sum(), yi + (patch * gy).sum() / patch.sum()])


# ----------------------------------------------------------------------------------------------- pairs


@pytest.mark.parametrize("split", SPLITS)
@pytest.mark.parametrize("photos", ["train", "eval"])
def test_pairs_ground_truth_matches_warp(split: str, photos: str) -> None:
    pairs = SyntheticPairs(split, photos=photos, num_pairs=6, image_size=SIZE, degrade=False, seed=3)
    for i in range(len(pairs)):
        s = pairs.sample(i)
        H = s["homography"]
        mad = overlap_mad(s["clean0"], s["clean1"], H)
        assert mad < 0.02
        if split != "illumination":
            # one pixel off is clearly worse: the test can tell a wrong homography
            shifted = np.array([[1.0, 0, 1.0], [0, 1, 1.0], [0, 0, 1]]) @ H
            assert overlap_mad(s["clean0"], s["clean1"], shifted) > 1.5 * mad


def test_pairs_subpixel_geometry_on_blobs() -> None:
    photo, _ = blob_photo()
    pairs = SyntheticPairs(
        "viewpoint",
        photos=[photo],
        num_pairs=4,
        image_size=(200, 200),
        degrade=False,
        strength="moderate",
        seed=1,
        margin=0.8,
    )
    errors = []
    for i in range(len(pairs)):
        s = pairs.sample(i)
        img0, img1 = s["clean0"], s["clean1"]
        peaks = (img0 == cv2.dilate(img0, np.ones((7, 7), np.uint8))) & (img0 > 0.5)
        ys, xs = np.nonzero(peaks[10:-10, 10:-10])
        p0 = np.stack([centroid(img0, x + 10, y + 10) for x, y in zip(xs, ys)])
        p1 = warp_points(torch.from_numpy(p0), torch.from_numpy(s["homography"])).numpy()
        inside = (p1 > 10).all(1) & (p1[:, 0] < 190) & (p1[:, 1] < 190)
        assert inside.sum() >= 10
        found = np.stack([centroid(img1, x, y) for x, y in p1[inside]])
        errors.append(np.linalg.norm(found - p1[inside], axis=1))
    errors = np.concatenate(errors)
    assert np.median(errors) < 0.15  # 0.09 measured; a half-pixel convention error gives ~0.5
    assert np.percentile(errors, 90) < 0.25


def test_render_view_antialiased_zoom_out_keeps_pixel_centres() -> None:
    photo, centres = blob_photo(size=400, step=40, sigma=4.0)
    zoom = np.array([[2.0, 0, 0.5], [0, 2.0, 0.5], [0, 0, 1]])  # view pixel x -> base 2x + 0.5
    view = render_view(photo, zoom, (200, 200))
    # exactly OpenCV's area downsampling, whose pixel centres follow the same mapping
    assert np.allclose(view, cv2.resize(photo, (200, 200), interpolation=cv2.INTER_AREA), atol=1e-5)
    for x, y in centres[:20]:
        expected = np.array([(x - 0.5) / 2.0, (y - 0.5) / 2.0])
        assert np.linalg.norm(centroid(view, *expected, r=3) - expected) < 0.08
    # one-pixel stripes alias when point-sampled
    stripes = np.tile((np.arange(400) % 2).astype(np.float32), (400, 1))
    shrink = compose_homography((150, 150), rotation=10.0, scale=2.6)  # view -> base: zoom out 2.6 times
    assert render_view(stripes, shrink, (150, 150))[10:-10, 10:-10].std() < 0.1
    aliased = cv2.warpPerspective(stripes, shrink, (150, 150), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP)
    assert aliased[10:-10, 10:-10].std() > 0.2


def test_pairs_items_format_and_range() -> None:
    pairs = SyntheticPairs("low_quality", num_pairs=3, image_size=SIZE, seed=0)
    item = pairs[1]
    assert set(item) == {"image0", "image1", "homography", "split", "name"}
    for key in ("image0", "image1"):
        assert item[key].shape == (1, *SIZE)
        assert item[key].dtype == torch.float32
        assert 0.0 <= float(item[key].min()) and float(item[key].max()) <= 1.0
    assert item["homography"].shape == (3, 3) and item["homography"].dtype == torch.float64
    assert item["split"] == "low_quality"
    assert item["name"] == f"{TRAIN_PHOTOS[1]}_000001"
    rgb = SyntheticPairs("viewpoint", photos="eval", num_pairs=2, image_size=(64, 96), color=True)[0]
    assert rgb["image0"].shape == (3, 64, 96)
    assert pairs[-1]["name"] == pairs[2]["name"]
    with pytest.raises(IndexError):
        pairs[3]


def test_pairs_determinism_and_workers() -> None:
    a = SyntheticPairs("low_quality", num_pairs=4, image_size=SIZE, seed=7)
    b = SyntheticPairs("low_quality", num_pairs=4, image_size=SIZE, seed=7)
    c = SyntheticPairs("low_quality", num_pairs=4, image_size=SIZE, seed=8)
    for i in (0, 3):
        assert torch.equal(a[i]["image1"], b[i]["image1"])
        assert torch.equal(a[i]["homography"], b[i]["homography"])
    assert torch.equal(a[2]["image0"], a[2]["image0"])  # same on every call
    assert not torch.equal(a[0]["image1"], c[0]["image1"])
    loader = DataLoader(a, batch_size=1, num_workers=2, shuffle=False)
    for i, batch in enumerate(loader):
        assert torch.equal(batch["image1"][0], a[i]["image1"])
        assert torch.equal(batch["homography"][0], a[i]["homography"])


def test_pairs_degradation_keeps_geometry() -> None:
    clean = SyntheticPairs("low_quality", num_pairs=3, image_size=SIZE, degrade=False, seed=2)
    dirty = SyntheticPairs("low_quality", num_pairs=3, image_size=SIZE, degrade=True, seed=2)
    for i in range(3):
        assert torch.equal(clean[i]["homography"], dirty[i]["homography"])
        assert (clean[i]["image1"] - dirty[i]["image1"]).abs().mean() > 0.005


def test_illumination_split_identity_and_light_change() -> None:
    pairs = SyntheticPairs("illumination", num_pairs=8, image_size=SIZE, seed=0)
    diffs = []
    for i in range(len(pairs)):
        item = pairs[i]
        assert torch.equal(item["homography"], torch.eye(3, dtype=torch.float64))
        diffs.append(float((item["image0"] - item["image1"]).abs().mean()))
    assert np.mean(diffs) > 0.05


def test_viewpoint_split_overlap_and_strength() -> None:
    pairs = SyntheticPairs("viewpoint", num_pairs=12, image_size=SIZE, degrade=False, seed=0)
    hs = [pairs.sample(i)["homography"] for i in range(len(pairs))]
    assert min(homography_overlap(H, SIZE) for H in hs) >= 0.4
    assert max(np.abs(H - np.eye(3)).max() for H in hs) > 5.0  # not all trivial


def test_pairs_from_user_folder(tmp_path) -> None:
    for name in ("wall", "floor"):
        cv2.imwrite(
            str(tmp_path / f"{name}.png"),
            (load_photo("brick" if name == "wall" else "grass") * 255).astype(np.uint8),
        )
    (tmp_path / "broken.png").write_bytes(b"\x89PNG\r\n\x1a\n garbage")
    with pytest.warns(UserWarning, match="broken.png"):
        pairs = SyntheticPairs("viewpoint", photos=tmp_path, num_pairs=2, image_size=SIZE)
    assert pairs.photo_names == ["floor", "wall"]
    assert pairs[1]["name"] == "wall_000001"
    with pytest.raises(DatasetNotFoundError, match="missing"):
        SyntheticPairs(photos=tmp_path / "missing")


def test_pairs_argument_errors() -> None:
    with pytest.raises(ValueRangeError, match="split"):
        SyntheticPairs("night")
    with pytest.raises(ValueRangeError, match="num_pairs"):
        SyntheticPairs(num_pairs=0)
    with pytest.raises(DTypeError, match="image_size"):
        SyntheticPairs(image_size=240)
    with pytest.raises(ValueRangeError, match="seed"):
        SyntheticPairs(seed=-1)
    with pytest.raises(ValueRangeError, match="strength"):
        SyntheticPairs(strength="huge")
    with pytest.raises(DTypeError, match="degrade"):
        SyntheticPairs(degrade="yes")  # type: ignore[arg-type]


# ----------------------------------------------------------------------------------------------- sequences


def test_sequence_ground_truth_equals_chained_steps() -> None:
    seq = SyntheticSequence("astronaut", num_frames=80, image_size=SIZE, seed=4, motion="fast", degrade=False)
    H = seq.homographies
    assert torch.equal(H[0], torch.eye(3, dtype=torch.float64))
    points0 = torch.tensor([[10.0, 10.0], [80.0, 60.0], [150.5, 110.25], [-20.0, 40.0]], dtype=torch.float64)
    positions, visible = seq.ground_truth(points0)
    assert positions.shape == (80, 4, 2) and visible.shape == (80, 4) and visible.dtype == torch.bool
    chained = [points0]
    for t in range(1, 80):
        chained.append(warp_points(chained[-1], seq.relative_homographies[t]))
    assert torch.allclose(positions, torch.stack(chained), atol=1e-6)
    assert torch.allclose(torch.from_numpy(chain_homographies(seq.relative_homographies.numpy())), H, atol=1e-9)
    steps = (positions[1:] - positions[:-1]).norm(dim=-1)
    assert float(steps.max()) < 15.0  # small frame-to-frame motion
    accel = (positions[2:] - 2 * positions[1:-1] + positions[:-2]).norm(dim=-1)
    assert float(accel.max()) < 0.2 * float(steps.max()) + 0.5  # velocity continuity


def test_sequence_visibility_mask_for_points_leaving() -> None:
    seq = SyntheticSequence("grass", num_frames=120, image_size=SIZE, seed=1, motion="fast", degrade=False)
    ys, xs = torch.meshgrid(torch.arange(0.0, 120.0, 6.0), torch.arange(0.0, 160.0, 6.0), indexing="ij")
    points0 = torch.stack([xs, ys], -1).reshape(-1, 2)
    positions, visible = seq.ground_truth(points0)
    h, w = SIZE
    inside = (positions[..., 0] >= 0) & (positions[..., 0] <= w - 1) & (positions[..., 1] >= 0)
    inside &= positions[..., 1] <= h - 1
    assert torch.equal(visible, inside)
    assert bool(visible[0].all())
    assert 0.05 < float(1 - visible.float().mean()) < 0.9  # some points do leave the image
    left = ~visible[1:] & visible[:-1]
    assert int(left.sum()) > 0
    _, vis_border = seq.ground_truth(points0, border=8.0)
    assert int(vis_border.sum()) < int(visible.sum())
    outside, vis_out = seq.ground_truth(torch.tensor([[-5.0, 3.0]]))
    assert not bool(vis_out[0, 0])
    empty, vis_empty = seq.ground_truth(torch.zeros(0, 2))
    assert empty.shape == (120, 0, 2) and vis_empty.shape == (120, 0)
    with pytest.raises(ShapeError, match="points0"):
        seq.ground_truth(torch.zeros(3, 3))


def test_sequence_clean_frames_follow_homographies() -> None:
    seq = SyntheticSequence("coffee", num_frames=40, image_size=SIZE, seed=2, degrade=False)
    frame0 = seq.render_numpy(0)
    for t in (5, 20, 39):
        H = seq.homographies[t].numpy()
        mad = overlap_mad(frame0, seq.render_numpy(t), H)
        assert mad < 0.02
        assert overlap_mad(frame0, seq.render_numpy(t), np.array([[1.0, 0, 1.5], [0, 1, 0], [0, 0, 1]]) @ H) > mad


def test_sequence_motion_blur_is_centred_on_ground_truth() -> None:
    blur = SequenceDegradation(shutter=(1.0, 1.0))
    seq = SyntheticSequence("camera", num_frames=30, image_size=SIZE, seed=3, motion="fast", degrade=blur)
    sharp_energy, blur_energy = [], []
    for t in (10, 20):
        blurred, sharp = seq.render_numpy(t), seq.render_numpy(t, clean=True)
        sharp_energy.append(np.abs(np.diff(sharp, axis=1)).mean())
        blur_energy.append(np.abs(np.diff(blurred, axis=1)).mean())
        # the blurred frame is closest to the sharp view at mid-exposure, not to the neighbouring frames
        here = np.abs(blurred - sharp).mean()
        assert here < np.abs(blurred - seq.render_numpy(t - 1, clean=True)).mean()
        assert here < np.abs(blurred - seq.render_numpy(t + 1, clean=True)).mean()
    assert np.mean(blur_energy) < 0.95 * np.mean(sharp_energy)


def test_sequence_degradations_vary_over_time_and_are_deterministic() -> None:
    seq = SyntheticSequence("rocket", num_frames=40, image_size=SIZE, seed=5, degrade="low_quality")
    frames = seq.frames
    assert frames.shape == (40, 1, *SIZE) and frames.dtype == torch.float32
    assert torch.equal(seq.render(10, 14), frames[10:14])
    again = SyntheticSequence("rocket", num_frames=40, image_size=SIZE, seed=5, degrade="low_quality")
    assert torch.equal(again.frame(33), frames[33])
    gains = seq.camera.gains
    assert gains[0] == 1.0 and np.ptp(gains) > 0.01  # exposure drifts
    noise_a = frames[3] - torch.from_numpy(seq.render_numpy(3, clean=True))[None]
    noise_b = frames[4] - torch.from_numpy(seq.render_numpy(4, clean=True))[None]
    assert float((noise_a - noise_b).abs().mean()) > 0.005  # fresh noise per frame
    rgb = SyntheticSequence("astronaut", num_frames=3, image_size=(32, 48), color=True, degrade=False)
    assert rgb.frames.shape == (3, 3, 32, 48)


def _degraded_and_clean(
    degradation: SequenceDegradation, t: int = 7
) -> tuple[SyntheticSequence, np.ndarray, np.ndarray]:
    seq = SyntheticSequence("coins", num_frames=12, image_size=SIZE, seed=2, degrade=degradation)
    return seq, seq.render_numpy(t), seq.render_numpy(t, clean=True)


@pytest.mark.parametrize(
    ("field", "expected"),
    [
        ("vignetting", lambda clean: vignetting(clean, 0.4)),
        ("defocus", lambda clean: defocus_blur(clean, 1.5)),
        ("jpeg_quality", lambda clean: jpeg_compress(clean, 30.0)),
    ],
)
def test_sequence_degradation_is_applied_with_its_parameters(field: str, expected) -> None:  # type: ignore[no-untyped-def]
    value = {"vignetting": 0.4, "defocus": 1.5, "jpeg_quality": 30.0}[field]
    seq, frame, clean = _degraded_and_clean(SequenceDegradation(**{field: (value, value)}))
    assert getattr(seq.camera, field) == value
    assert np.array_equal(frame, expected(clean))
    assert np.abs(frame - clean).mean() > 1e-3  # not the identity


def test_sequence_noise_exposure_and_shutter_follow_their_parameters() -> None:
    _, frame, clean = _degraded_and_clean(SequenceDegradation(noise_sigma=(0.02, 0.02)))
    assert np.std(frame - clean) == pytest.approx(0.02, rel=0.1)
    _, frame, clean = _degraded_and_clean(SequenceDegradation(photons=(200.0, 200.0)))
    mid = (clean > 0.2) & (clean < 0.8)
    assert np.mean((frame - clean)[mid] ** 2) == pytest.approx(np.mean(clean[mid]) / 200.0, rel=0.15)
    seq, frame, clean = _degraded_and_clean(SequenceDegradation(exposure_stops=(0.8, 0.8)))
    gains = seq.camera.gains
    assert gains.min() >= 2**-0.8 - 1e-9 and gains.max() <= 2**0.8 + 1e-9 and np.ptp(gains) > 0.1
    unsaturated = (clean > 0.05) & (clean * gains[7] < 0.95)
    assert np.allclose(frame[unsaturated] / clean[unsaturated], gains[7], rtol=1e-4)
    _, frame, clean = _degraded_and_clean(SequenceDegradation(low_light=(0.2, 0.2), restore=(0.0, 0.0)))
    assert np.allclose(frame, clean * 0.2, atol=1e-6)
    _, sharp, clean = _degraded_and_clean(SequenceDegradation())
    assert np.array_equal(sharp, clean)
    seq = SyntheticSequence("coins", num_frames=12, image_size=SIZE, seed=2, motion="fast")
    blurred = SyntheticSequence(
        "coins", num_frames=12, image_size=SIZE, seed=2, motion="fast", degrade=SequenceDegradation(shutter=(1.0, 1.0))
    )
    assert blurred.camera.shutter == 1.0
    assert np.abs(blurred.render_numpy(7) - seq.render_numpy(7, clean=True)).mean() > 0.005


@pytest.mark.parametrize("preset", ["mild", "low_quality"])
def test_sequence_presets_draw_within_their_ranges(preset: str) -> None:
    ranges = SEQUENCE_DEGRADATIONS[preset]
    for seed in range(4):
        camera = SyntheticSequence("coins", num_frames=4, image_size=(32, 48), seed=seed, degrade=preset).camera
        for field in ("shutter", "vignetting", "defocus", "noise_sigma"):
            lo, hi = getattr(ranges, field)
            assert lo <= getattr(camera, field) <= hi
        assert ranges.jpeg_quality[0] <= camera.jpeg_quality <= ranges.jpeg_quality[1]
        if ranges.photons is None:
            assert camera.photons is None
        else:
            assert ranges.photons[0] <= camera.photons <= ranges.photons[1]


def test_sequences_dataset_clips() -> None:
    data = SyntheticSequences(
        num_sequences=2,
        num_frames=12,
        clip_length=4,
        clip_stride=3,
        image_size=(48, 64),
        seed=9,
        degrade="mild",
    )
    assert data.clips_per_sequence == 3 and len(data) == 6
    item = data[4]
    assert item["sequence"] == 1 and item["start"] == 3
    seq = data.sequence(1)
    assert torch.equal(item["frames"], seq.frames[3:7])
    expected = seq.homographies[3:7] @ torch.linalg.inv(seq.homographies[3])
    assert torch.allclose(item["homographies"], expected / expected[:, 2:3, 2:3], atol=1e-9)
    assert torch.allclose(item["homographies"][0], torch.eye(3, dtype=torch.float64), atol=1e-12)
    assert item["name"] == f"{TRAIN_PHOTOS[1]}_00001"
    whole = SyntheticSequences(num_sequences=2, num_frames=5, image_size=(48, 64), seed=9)
    assert len(whole) == 2 and whole[0]["frames"].shape == (5, 1, 48, 64)
    assert torch.equal(whole[1]["frames"], whole[1]["frames"])
    with pytest.raises(ValueRangeError, match="clip_length"):
        SyntheticSequences(num_frames=5, clip_length=6)
    with pytest.raises(ValueRangeError, match="motion"):
        SyntheticSequences(motion="teleport")


# ----------------------------------------------------------------------------------------------- degradations


def test_photometric_functions() -> None:
    image = np.linspace(0, 1, 64, dtype=np.float32).reshape(8, 8)
    assert np.allclose(adjust_gamma(image, 2.0), image**2, atol=1e-6)
    assert np.allclose(adjust_brightness(image, 0.5, 0.1), image * 0.5 + 0.1, atol=1e-6)
    assert float(adjust_brightness(image, 3.0).max()) == 1.0  # saturates
    flat = np.ones((9, 11), np.float32)
    v = vignetting(flat, 0.4)
    assert v[4, 5] == pytest.approx(1.0) and v[0, 0] == pytest.approx(0.6, abs=1e-5)
    shaded = uneven_shading(np.full((30, 40), 0.25, np.float32), np.random.default_rng(0), strength=1.0)
    assert 0.125 - 1e-6 <= shaded.min() and shaded.max() <= 0.5 + 1e-6 and np.ptp(shaded) > 0.1
    dark = low_light(np.full((100, 100), 0.5, np.float32), np.random.default_rng(0), 0.05, 1000.0, 2.0, 0.0)
    assert dark.mean() == pytest.approx(0.025, abs=0.002)
    gains = exposure_drift(np.random.default_rng(1), 200, stops=1.0)
    assert gains[0] == 1.0 and gains.min() >= 0.5 - 1e-9 and gains.max() <= 2.0 + 1e-9
    assert np.abs(np.diff(np.log2(gains))).max() < 0.2


def test_blur_kernels_are_centred_and_normalised() -> None:
    for length, angle in ((5.0, 0.0), (7.3, 33.0), (0.0, 10.0)):
        k = motion_blur_kernel(length, angle)
        assert k.sum() == pytest.approx(1.0, abs=1e-6)
        ys, xs = np.mgrid[0 : k.shape[0], 0 : k.shape[1]] - k.shape[0] // 2
        assert (k * xs).sum() == pytest.approx(0.0, abs=1e-6) and (k * ys).sum() == pytest.approx(0.0, abs=1e-6)
        extent = np.sqrt(((k * (xs**2 + ys**2)).sum()) * 12)  # a uniform segment: var = L^2 / 12
        assert extent == pytest.approx(length, abs=0.6)
    d = defocus_kernel(3.0)
    assert d.sum() == pytest.approx(1.0, abs=1e-6) and d.shape == (7, 7) and d[3, 3] == d.max()
    image = np.zeros((21, 21), np.float32)
    image[10, 10] = 1.0
    streak = motion_blur(image, 8.0, 90.0)
    assert streak[:, 10].sum() > 0.99 and streak[10, 10] < 0.2
    assert defocus_blur(image, 0.2)[10, 10] == 1.0  # no blur under half a pixel


def test_noise_and_jpeg() -> None:
    flat = np.full((200, 200), 0.5, np.float32)
    assert gaussian_noise(flat, np.random.default_rng(0), 0.05).std() == pytest.approx(0.05, rel=0.05)
    assert poisson_noise(flat, np.random.default_rng(0), 50.0).std() == pytest.approx(0.1, rel=0.05)
    # below 30 expected photons: the exact Poisson branch
    small = poisson_noise(np.full((200, 200), 0.1, np.float32), np.random.default_rng(0), 50.0)
    assert small.std() == pytest.approx(np.sqrt(5) / 50, rel=0.05) and small.mean() == pytest.approx(0.1, rel=0.05)
    both = sensor_noise(flat, np.random.default_rng(0), 100.0, 0.05)
    assert both.std() == pytest.approx(np.sqrt(0.5 / 100 + 0.05**2), rel=0.05)
    a = gaussian_noise(flat, np.random.default_rng(3), 0.1)
    assert np.array_equal(a, gaussian_noise(flat, np.random.default_rng(3), 0.1))
    photo = load_photo("astronaut", color=True)[:96, :96]
    errors = [np.abs(jpeg_compress(photo, q) - photo).mean() for q in (10, 50, 95)]
    assert errors[0] > errors[1] > errors[2]
    assert jpeg_compress(photo, 50).shape == photo.shape


def test_presets_and_errors() -> None:
    photo = load_photo("camera")[200:296, 150:278]
    rng = np.random.default_rng(0)
    assert np.array_equal(degradation_preset("none")(photo, rng), photo)
    out = degradation_preset("low_quality")(photo, np.random.default_rng(5))
    assert out.dtype == np.float32 and out.shape == photo.shape
    changes = [
        np.abs(degradation_preset("low_quality")(photo, np.random.default_rng(k)) - photo).mean() for k in range(6)
    ]
    assert np.mean(changes) > 0.03
    again = degradation_preset("low_quality")(photo, np.random.default_rng(5))
    assert np.array_equal(out, again)
    with pytest.raises(ValueRangeError, match="name"):
        degradation_preset("vintage")
    with pytest.raises(DTypeError, match="float32 or float64"):
        adjust_gamma(np.zeros((4, 4), np.uint8), 2.0)
    with pytest.raises(ValueRangeError, match="gamma"):
        adjust_gamma(photo, 0.0)
    with pytest.raises(ShapeError, match="image"):
        motion_blur(np.zeros((2, 2, 2, 2), np.float32), 3.0, 0.0)
    with pytest.raises(DTypeError, match="rng"):
        gaussian_noise(photo, 0, 0.1)  # type: ignore[arg-type]
    with pytest.raises(ValueRangeError, match="quality"):
        jpeg_compress(photo, 0)


# ----------------------------------------------------------------------------------------------- homographies


def test_random_homography_bounds_and_overlap() -> None:
    rng = np.random.default_rng(0)
    for name, overlap in (("mild", 0.8), ("moderate", 0.5), ("strong", 0.4)):
        for _ in range(30):
            H = random_homography(rng, SIZE, name, min_overlap=overlap)
            assert H[2, 2] == pytest.approx(1.0)
            assert homography_overlap(H, SIZE) >= overlap
    a = random_homography(np.random.default_rng(4), SIZE, "strong")
    assert np.array_equal(a, random_homography(np.random.default_rng(4), SIZE, "strong"))
    none = random_homography(np.random.default_rng(0), SIZE, HomographyStrength().scaled(0.0))
    assert np.allclose(none, np.eye(3))
    with pytest.raises(ValueRangeError, match="strength"):
        random_homography(rng, SIZE, "wild")


def test_compose_homography_parts() -> None:
    c = np.array([79.5, 59.5, 1.0])
    assert np.allclose(compose_homography(SIZE, rotation=37.0, scale=1.7) @ c, c)  # about the centre
    shift = compose_homography(SIZE, translation=(5.0, -3.0))
    assert np.allclose(shift, [[1, 0, 5], [0, 1, -3], [0, 0, 1]])
    batch = compose_homography(SIZE, rotation=np.array([0.0, 90.0]), translation=np.zeros((2, 2)))
    assert batch.shape == (2, 3, 3) and np.allclose(batch[0], np.eye(3))


def test_warp_points_matches_warp_image() -> None:
    H = compose_homography((60, 80), rotation=12.0, scale=1.1, translation=(3.0, -2.0), perspective=(0.05, 0.0))
    image = np.zeros((60, 80), np.float32)
    image[20, 30] = 1.0
    warped = warp_image(image, H, interpolation="linear")
    ys, xs = np.mgrid[0:60, 0:80]
    mass = warped.sum()
    found = np.array([(warped * xs).sum() / mass, (warped * ys).sum() / mass])
    expected = warp_points(torch.tensor([[30.0, 20.0]]), torch.from_numpy(H))[0].numpy()
    assert np.linalg.norm(found - expected) < 0.1


def test_warp_points_shapes_dtypes_errors() -> None:
    H = torch.from_numpy(random_trajectory(np.random.default_rng(0), 5, SIZE))
    pts = torch.rand(7, 2) * 100
    out = warp_points(pts, H)
    assert out.shape == (5, 7, 2) and out.dtype == torch.float32
    assert torch.allclose(out[0], pts)
    assert warp_points(pts.double()[None].expand(5, 7, 2), H).dtype == torch.float64
    assert warp_points(torch.zeros(0, 2), H).shape == (5, 0, 2)
    step = relative_homographies(H.numpy())
    assert np.allclose(step[0], np.eye(3))
    with pytest.raises(ShapeError, match="points"):
        warp_points(torch.zeros(3, 3), H)
    with pytest.raises(ShapeError, match="homography"):
        warp_points(pts, torch.eye(2))
    with pytest.raises(DTypeError, match="points"):
        warp_points(torch.zeros(3, 2, dtype=torch.long), H)


# ----------------------------------------------------------------------------------------------- photos


def test_photo_lists() -> None:
    assert not set(TRAIN_PHOTOS) & set(EVAL_PHOTOS)
    assert set(TRAIN_PHOTOS) | set(EVAL_PHOTOS) <= set(PHOTO_NAMES)
    assert len(TRAIN_PHOTOS) >= 8 and len(EVAL_PHOTOS) >= 5
    for name in TRAIN_PHOTOS + EVAL_PHOTOS:
        gray = load_photo(name)
        assert gray.ndim == 2 and gray.dtype == np.float32 and min(gray.shape) >= 256
        assert 0.0 <= gray.min() and gray.max() <= 1.0 and gray.std() > 0.05
    assert load_photo("camera", color=True).shape == (512, 512, 3)
    left, right = load_photo("motorcycle_left"), load_photo("motorcycle_right")
    assert left.shape == right.shape and not np.array_equal(left, right)
    with pytest.raises(ValueRangeError, match="name"):
        load_photo("lena")
