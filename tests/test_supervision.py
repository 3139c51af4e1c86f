import cv2
import numpy as np
import pytest
import skimage.color
import skimage.data
import torch

from kornia_selc import DTypeError, ShapeError, ValueRangeError, extract_patches, image_to_patch
from kornia_selc.supervision import (
    BidirectionalLK,
    bidirectional_lk,
    bidirectional_lk_u8,
    concat_samples,
    detect_fast,
    lk_match_targets,
    make_pair_samples,
    make_sequence_samples,
    track_sequence,
)


def _warp(img: np.ndarray, h: np.ndarray) -> np.ndarray:
    return cv2.warpPerspective(img, h, img.shape[1::-1], flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)


def _apply(h: np.ndarray, pts: np.ndarray) -> np.ndarray:
    ph = np.c_[pts, np.ones(len(pts))] @ h.T
    return ph[:, :2] / ph[:, 2:]


# ------------------------------------------------------------------------------------------------ FAST
def test_fast_is_reexported_from_the_detection_module(camera: np.ndarray) -> None:
    import kornia_selc.detection as detection
    import kornia_selc.supervision as supervision

    assert supervision.detect_fast is detection.detect_fast
    assert supervision.FastDetector is detection.FastDetector
    assert {"detect_fast", "FastDetector", "lk_match_targets"} <= set(supervision.__all__)
    torch.testing.assert_close(detect_fast(camera, 20)[0], detection.detect_fast(camera, 20)[0])


# ------------------------------------------------------------------------------------------------ LK
@pytest.mark.parametrize(
    "h",
    [
        np.array([[1.0, 0.0, 2.3], [0.0, 1.0, -1.6], [0.0, 0.0, 1.0]]),
        np.array([[1.02, 0.03, -4.0], [-0.02, 0.99, 3.0], [2e-5, -1e-5, 1.0]]),
    ],
    ids=["shift", "homography"],
)
def test_lk_kept_points_are_within_threshold_of_truth(camera: np.ndarray, h: np.ndarray) -> None:
    img1 = _warp(camera, h)
    kps, _ = detect_fast(camera, 300, 8.0)
    p1, valid, fb = bidirectional_lk(camera, img1, kps)
    truth = _apply(h, kps.numpy())
    err = np.linalg.norm(p1.numpy() - truth, axis=1)
    kept = valid.numpy()
    assert kept.sum() >= 150
    assert bool((fb[valid] <= 0.5).all())
    # the forward-backward threshold (0.5 px) bounds the error of nearly every kept point
    assert np.mean(err[kept] <= 0.5) >= 0.97
    assert np.median(err[kept]) < 0.15
    # the optional NCC test keeps nearly all of these correct tracks
    _, valid_ncc, _ = bidirectional_lk(camera, img1, kps, min_ncc=0.8)
    assert int((valid_ncc & ~valid).sum()) == 0 and int(valid_ncc.sum()) >= 0.9 * int(valid.sum())


def test_lk_rejects_textureless_and_changing_regions(camera: np.ndarray) -> None:
    h = np.array([[1.0, 0.0, 1.5], [0.0, 1.0, 1.0], [0.0, 0.0, 1.0]])
    img0 = camera.copy()
    img1 = _warp(camera, h)
    rng = np.random.default_rng(0)
    ys, xs = slice(60, 300), slice(140, 380)
    img0[ys, xs], img1[ys, xs] = 0.5, 0.5  # flat
    noise0, noise1 = img0.copy(), img1.copy()
    noise0[ys, xs] = cv2.GaussianBlur(rng.random((240, 240)).astype(np.float32), (0, 0), 1.0)
    noise1[ys, xs] = cv2.GaussianBlur(rng.random((240, 240)).astype(np.float32), (0, 0), 1.0)  # changed
    cells = np.stack(np.meshgrid(np.arange(200, 321, 15), np.arange(120, 241, 15)), -1).reshape(-1, 2)
    grid = torch.from_numpy(cells.astype(np.float32))
    _, valid_flat, fb_flat = bidirectional_lk(img0, img1, grid)
    _, valid_noise, _ = bidirectional_lk(noise0, noise1, grid)
    _, valid_noise_ncc, _ = bidirectional_lk(noise0, noise1, grid, min_ncc=0.8)
    # flat: LK itself fails (no gradient), so nothing is kept
    assert int(valid_flat.sum()) == 0 and bool(torch.isinf(fb_flat).all())
    # content that changes between the frames: the forward-backward check alone drops most points (LK can
    # converge to the same wrong local minimum both ways, so not all: 21% are kept here); the optional NCC
    # test of the two windows drops the rest
    assert float(valid_noise.float().mean()) <= 0.3
    assert int(valid_noise_ncc.sum()) == 0
    # the same grid on the untouched photo is mostly kept, so the rejection comes from the region
    kps, _ = detect_fast(camera, 200, 8.0)
    outside = ~((kps[:, 0] >= 140) & (kps[:, 0] < 380) & (kps[:, 1] >= 60) & (kps[:, 1] < 300))
    _, valid_rest, _ = bidirectional_lk(noise0, noise1, kps[outside])
    assert float(valid_rest.float().mean()) > 0.6


def test_lk_border_batch_init_and_module(camera: np.ndarray) -> None:
    shift = np.array([[1.0, 0.0, 6.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    img1 = _warp(camera, shift)
    pts = torch.tensor([[509.0, 200.0], [-3.0, 10.0], [250.0, 250.0], [float("nan"), 5.0]])
    p1, valid, fb = bidirectional_lk(camera, img1, pts)
    assert valid.tolist() == [False, False, True, False]  # leaves the image / starts outside / ok / NaN
    assert bool(torch.isinf(fb[1])) and bool(torch.isinf(fb[3]))
    # batch form and initial guesses give the same answer on the good point
    t0 = torch.from_numpy(camera)[None, None].expand(2, 1, -1, -1)
    t1 = torch.from_numpy(img1)[None, None].expand(2, 1, -1, -1)
    good = pts[2:3].expand(2, 1, 2).contiguous()
    pb, vb, _ = bidirectional_lk(t0, t1, good, points1_init=good + 5.0)
    assert pb.shape == (2, 1, 2) and bool(vb.all())
    torch.testing.assert_close(pb[0, 0], torch.tensor([256.0, 250.0]), atol=0.1, rtol=0)
    lk = BidirectionalLK(win_size=15, levels=2, fb_threshold=1.0)
    torch.testing.assert_close(lk(camera, img1, pts)[0], bidirectional_lk(camera, img1, pts, None, 15, 2, 1.0)[0])
    empty = bidirectional_lk(camera, img1, torch.zeros(0, 2, dtype=torch.float64))
    assert empty[0].shape == (0, 2) and empty[0].dtype == torch.float64 and empty[1].dtype == torch.bool
    with pytest.raises(ShapeError):
        bidirectional_lk(camera, img1, torch.zeros(3, 3))
    with pytest.raises(ShapeError):
        bidirectional_lk(t0, camera, good)
    with pytest.raises(ShapeError):
        bidirectional_lk(camera, img1, pts, points1_init=pts[:2])
    with pytest.raises(DTypeError):
        bidirectional_lk(camera, img1, torch.zeros(3, 2, dtype=torch.long))
    with pytest.raises(ValueRangeError):
        bidirectional_lk(camera, img1, pts, fb_threshold=0.0)
    with pytest.raises(ValueRangeError):
        BidirectionalLK(min_ncc=1.5)
    with pytest.raises(ValueRangeError):
        BidirectionalLK(win_size=2)


# ----------------------------------------------------------------------------------- matcher targets
def _shifted_pair() -> tuple[np.ndarray, np.ndarray]:
    """Two crops of the camera photo: content at (x, y) in the first is at (x + 3, y + 2) in the second."""
    cam = skimage.data.camera()
    return cam[10:330, 10:410].copy(), cam[8:328, 7:407].copy()


def test_lk_match_targets_on_a_known_shift() -> None:
    img0, img1 = _shifted_pair()
    kps0, _ = detect_fast(img0, 150, 10.0)
    kps1, _ = detect_fast(img1, 150, 10.0)
    perm = torch.randperm(len(kps1), generator=torch.Generator().manual_seed(0))
    kps1 = kps1[perm]
    shift = torch.tensor([3.0, 2.0])
    truth = (torch.cdist(kps0 + shift, kps1) < 1.5).float()  # the same corner, shifted (a pixel off at the border)
    has = truth.any(1)
    out = lk_match_targets(img0, img1, kps0[None], kps1[None])
    m0, m1 = out["matches0"][0], out["matches1"][0]
    assert m0.dtype == torch.long and m0.shape == (len(kps0),) and m1.shape == (len(kps1),)
    matched = m0 >= 0
    assert int(matched.sum()) >= 0.9 * int(has.sum()) and int(has.sum()) >= 100
    # every match is the true corner, the two index lists agree, and the assignment holds the same pairs
    assert bool((truth[matched].argmax(1) == m0[matched]).all())
    error = (kps1[m0[matched]] - kps0[matched] - shift).norm(dim=1)
    assert float(error.max()) <= 1.0 and float((error == 0).float().mean()) > 0.95
    assert bool((m1[m0[matched]] == torch.nonzero(matched)[:, 0]).all())
    assert int((m1 >= 0).sum()) == int(matched.sum()) == int(out["assignment"][0].sum())
    # the LK positions are the truth, and valid where a match was found
    assert bool(out["valid0"][0][matched].all())
    lk_error = (out["keypoints0_to_1"][0][matched] - kps0[matched] - shift).norm(dim=1)
    assert float(lk_error.median()) < 0.01 and float(lk_error.max()) < 0.5
    # a corner of image0 whose counterpart is not among keypoints1 is unmatched (-1): removed counterparts
    gone = m0[matched][:10]
    keep = torch.ones(len(kps1), dtype=torch.bool)
    keep[gone] = False
    fewer = lk_match_targets(img0, img1, kps0[None], kps1[keep][None])["matches0"][0]
    lost = torch.nonzero(matched)[:10, 0]
    assert fewer[lost].tolist() == [-1] * 10


def test_lk_match_targets_ambiguous_failed_and_padded_are_unknown() -> None:
    img0, img1 = _shifted_pair()
    img0[200:300, 20:120] = 128  # flat in both images: LK has no gradient there
    img1[202:302, 23:123] = 128
    shift = torch.tensor([3.0, 2.0])
    kps0 = torch.tensor([[200.0, 63.0], [300.0, 150.0], [250.0, 100.0], [70.0, 250.0], [float("nan"), 5.0]])
    kps1 = torch.stack(
        [
            kps0[0] + shift,  # a clean match
            kps0[1] + shift,  # two candidates within 3 px: ambiguous
            kps0[1] + shift + torch.tensor([1.5, 0.0]),
            kps0[2] + shift + torch.tensor([4.5, 0.0]),  # between the thresholds: unknown
            torch.tensor([380.0, 300.0]),
        ]
    )
    out = lk_match_targets(torch.from_numpy(img0)[None, None] / 255.0, torch.from_numpy(img1)[None, None] / 255.0,
                           kps0[None], kps1[None])  # fmt: skip
    assert out["matches0"][0].tolist() == [0, -2, -2, -2, -2]
    assert out["valid0"][0].tolist() == [True, True, True, False, False]  # flat, NaN
    assert out["matches1"][0, :4].tolist() == [0, -2, -2, -2]
    # with a wider match threshold the 4.5 px candidate becomes a match
    wide = lk_match_targets(img0, img1, kps0[None], kps1[None], match_threshold=5.0, unmatched_threshold=8.0)
    assert int(wide["matches0"][0, 2]) == 3
    # no keypoints in image1: every tracked keypoint0 is unmatched, the others unknown
    none = lk_match_targets(img0, img1, kps0[None], torch.zeros(1, 0, 2))
    assert none["matches0"][0].tolist() == [-1, -1, -1, -2, -2] and none["matches1"].shape == (1, 0)
    empty = lk_match_targets(img0, img1, torch.zeros(1, 0, 2), kps1[None])
    assert empty["matches0"].shape == (1, 0) and empty["assignment"].shape == (1, 0, 5)


def test_lk_match_targets_batch_and_errors() -> None:
    img0, img1 = _shifted_pair()
    kps0, _ = detect_fast(img0, 40, 10.0)
    kps1, _ = detect_fast(img1, 40, 10.0)
    one = lk_match_targets(img0, img1, kps0[None], kps1[None], lk=BidirectionalLK(win_size=15))
    t0 = torch.from_numpy(img0)[None, None].double().expand(2, 1, -1, -1) / 255.0
    t1 = torch.from_numpy(img1)[None, None].double().expand(2, 1, -1, -1) / 255.0
    two = lk_match_targets(t0, t1, kps0[None].double().expand(2, -1, -1), kps1[None].double().expand(2, -1, -1),
                           lk=BidirectionalLK(win_size=15))  # fmt: skip
    assert two["matches0"].shape == (2, 40) and two["keypoints0_to_1"].dtype == torch.float64
    assert torch.equal(two["matches0"][0], one["matches0"][0]) and torch.equal(two["matches1"][1], one["matches1"][0])
    with pytest.raises(ShapeError):
        lk_match_targets(img0, img1, kps0, kps1[None])  # (M,2): the batch dimension is missing
    with pytest.raises(ShapeError):
        lk_match_targets(t0, t1[:1], kps0[None], kps1[None])
    with pytest.raises(ShapeError):
        lk_match_targets(t0, t1, kps0[None], kps1[None])  # two images, one keypoint set
    with pytest.raises(DTypeError):
        lk_match_targets(img0, img1, kps0[None].long(), kps1[None])
    with pytest.raises(DTypeError):
        lk_match_targets(img0, img1, kps0[None], kps1[None], lk="lk")  # type: ignore[arg-type]
    with pytest.raises(ValueRangeError):
        lk_match_targets(img0, img1, kps0[None], kps1[None], match_threshold=0.0)
    with pytest.raises(ValueRangeError):
        lk_match_targets(img0, img1, kps0[None], kps1[None], match_threshold=4.0, unmatched_threshold=2.0)
    with pytest.raises(ValueRangeError):
        lk_match_targets(img0, img1, kps0[None], kps1[None], unmatched_threshold=float("nan"))


# --------------------------------------------------------------------------------------------- tracks
def test_track_sequence_keeps_tracks_seen_three_frames(camera: np.ndarray) -> None:
    t_count = 6
    shifts = [(1.3 * t, -0.7 * t) for t in range(t_count)]
    frames = [_warp(camera, np.array([[1, 0, dx], [0, 1, dy], [0, 0, 1.0]])) for dx, dy in shifts]
    rng = np.random.default_rng(1)
    for t in range(2, t_count):  # an occluder appears in frame 2 and keeps changing
        frames[t][300:460, 300:460] = rng.random((160, 160)).astype(np.float32)
    tracks = track_sequence([torch.from_numpy(f)[None] for f in frames], max_points=150, min_distance=8.0)
    pos, valid, ids = tracks["positions"], tracks["valid"], tracks["ids"]
    n = ids.shape[0]
    assert pos.shape == (t_count, n, 2) and valid.shape == (t_count, n) and n >= 60
    assert bool((valid.sum(0) >= 3).all())
    assert bool(torch.isnan(pos[~valid]).all()) and bool(torch.isfinite(pos[valid]).all())
    truth = pos[0][None] + torch.tensor(shifts, dtype=torch.float32)[:, None]
    err = (pos - truth).norm(dim=-1)[valid]
    assert float((err < 1.0).float().mean()) > 0.95
    # tracks that start inside the occluded square are seen in 2 frames only: none is kept
    start = pos[0]
    inside = (start[:, 0] > 305) & (start[:, 0] < 455) & (start[:, 1] > 305) & (start[:, 1] < 455)
    assert int(inside.sum()) == 0
    everything = track_sequence(frames, max_points=150, min_distance=8.0, min_length=1)
    first = everything["positions"][0]
    assert int(((first[:, 0] > 305) & (first[:, 0] < 455) & (first[:, 1] > 305) & (first[:, 1] < 455)).sum()) > 0
    assert everything["ids"].shape[0] > n and bool((torch.diff(ids) > 0).all())


def test_track_sequence_redetect_and_forms(camera: np.ndarray) -> None:
    frames = torch.from_numpy(np.stack([np.roll(camera, 3 * t, axis=1) for t in range(5)]))[:, None]
    tracks = track_sequence(frames, max_points=80, min_distance=10.0, redetect=True)
    ids = tracks["ids"]
    assert ids.unique().numel() == ids.numel()
    assert tracks["positions"].dtype == frames.dtype
    # with redetection, tracks starting after frame 0 exist, and the live count per frame stays <= 80
    starts = tracks["valid"].float().argmax(dim=0)
    assert int((starts > 0).sum()) > 0
    assert int(tracks["valid"].sum(1).max()) <= 80
    empty = track_sequence([])
    assert empty["positions"].shape == (0, 0, 2)
    with pytest.raises(ShapeError):
        track_sequence(torch.rand(4, 32, 32))
    with pytest.raises(ShapeError):
        track_sequence([camera, camera[:100]])
    with pytest.raises(DTypeError):
        track_sequence("frames")  # type: ignore[arg-type]


# -------------------------------------------------------------------------------------------- samples
def _ramp(h: int = 120, w: int = 160) -> torch.Tensor:
    ys, xs = torch.meshgrid(torch.arange(h, dtype=torch.float64), torch.arange(w, dtype=torch.float64), indexing="ij")
    return torch.stack([xs / w, ys / h])  # bilinear sampling of a linear image is exact: values = positions


def test_pair_samples_place_the_point_where_the_centers_say() -> None:
    img = _ramp()
    pts_a = torch.tensor([[40.0, 50.0], [100.5, 60.25], [80.0, 70.0]], dtype=torch.float64)
    pts_b = pts_a + torch.tensor([3.25, -1.5], dtype=torch.float64)
    gen = torch.Generator().manual_seed(3)
    s = make_pair_samples(
        img, img, pts_a, pts_b, patch_size=32, num_offsets=3, max_offset=7.0, margin=4.0, generator=gen
    )
    assert s["patches_a"].shape == (3, 3, 2, 32, 32) and s["centers_b"].shape == (3, 3, 2)
    assert s["patches_a"].dtype == torch.float64
    torch.testing.assert_close(s["points_b"], pts_b)
    for key, pts in (("a", pts_a), ("b", pts_b)):
        inner = image_to_patch(pts[:, None], s[f"centers_{key}"], 32)
        assert float((inner - 16).abs().max()) <= 7.0 + 1e-9
        assert float((s[f"centers_{key}"] - pts[:, None]).abs().amin(dim=(0, 1)).max()) > 0  # offsets vary
        # patch pixel (16, 16) reads the image at the patch centre
        patches = s[f"patches_{key}"]
        torch.testing.assert_close(patches[:, :, 0, 16, 16], s[f"centers_{key}"][..., 0] / 160, atol=1e-9, rtol=0)
        torch.testing.assert_close(patches[:, :, 1, 16, 16], s[f"centers_{key}"][..., 1] / 120, atol=1e-9, rtol=0)
    again = make_pair_samples(img, img, pts_a, pts_b, 32, 3, 7.0, 4.0, torch.Generator().manual_seed(3))
    torch.testing.assert_close(again["centers_a"], s["centers_a"])
    # the bound keeps the point `margin` pixels inside the patch even with a large max_offset
    wide = make_pair_samples(img, img, pts_a, pts_b, 16, 50, max_offset=100.0, margin=3.0)
    assert float((image_to_patch(pts_a[:, None], wide["centers_a"], 16) - 8).abs().max()) <= 5.0
    both = concat_samples([s, again])
    assert both["patches_b"].shape == (6, 3, 2, 32, 32) and both["points_a"].shape == (6, 2)


def test_pair_samples_errors_and_empty() -> None:
    img = torch.rand(1, 64, 64)
    empty = make_pair_samples(img, img, torch.zeros(0, 2), torch.zeros(0, 2), patch_size=16)
    assert empty["patches_a"].shape == (0, 2, 1, 16, 16)
    with pytest.raises(ShapeError):
        make_pair_samples(img, img, torch.zeros(3, 2), torch.zeros(2, 2))
    with pytest.raises(ShapeError):
        make_pair_samples(img, torch.rand(3, 64, 64), torch.zeros(3, 2), torch.zeros(3, 2))
    with pytest.raises(ShapeError):
        make_pair_samples(torch.rand(2, 1, 64, 64), img, torch.zeros(3, 2), torch.zeros(3, 2))
    with pytest.raises(ValueRangeError):
        make_pair_samples(img, img, torch.zeros(3, 2), torch.zeros(3, 2), patch_size=16, margin=9.0)
    with pytest.raises(ValueRangeError):
        make_pair_samples(img, img, torch.zeros(3, 2), torch.zeros(3, 2), num_offsets=0)
    with pytest.raises(ShapeError):
        concat_samples([{"a": torch.zeros(1)}, {"b": torch.zeros(1)}])
    with pytest.raises(ValueRangeError):
        concat_samples([])


def test_sequence_samples_windows_and_patches() -> None:
    frames = torch.stack([_ramp() + 0.01 * t for t in range(6)])
    n = 4
    positions = torch.tensor([[30.0, 40.0], [60.0, 50.0], [90.0, 70.0], [120.0, 80.0]], dtype=torch.float64)
    positions = positions[None] + torch.arange(6, dtype=torch.float64)[:, None, None]  # moves 1 px per frame
    valid = torch.ones(6, n, dtype=torch.bool)
    valid[3, 0] = False  # track 0: frames 0-2 and 4-5 -> only the window 0..2
    valid[1:, 1] = False  # track 1: one frame -> dropped
    valid[:4, 2] = False  # track 2: frames 4-5 -> dropped for M=3
    s = make_sequence_samples(
        frames,
        positions,
        valid,
        num_frames=3,
        patch_size=16,
        max_offset=2.0,
        generator=torch.Generator().manual_seed(0),
    )
    assert s["track"].tolist() == [0, 3]
    assert s["patches"].shape == (2, 3, 2, 16, 16)
    assert s["frames"][0].tolist() == [0, 1, 2]
    f3 = s["frames"][1]
    assert bool((torch.diff(f3) == 1).all()) and 0 <= int(f3[0]) <= 3
    torch.testing.assert_close(s["points"][1], positions[f3, 3])
    # patch centre pixel reads frame f at the centre
    c = s["centers"]
    torch.testing.assert_close(s["patches"][:, :, 0, 8, 8], c[..., 0] / 160 + 0.01 * s["frames"], atol=1e-9, rtol=0)
    assert float((c - s["points"]).abs().max()) <= 2.0
    starts = {
        int(
            make_sequence_samples(frames, positions, valid, 3, 16, generator=torch.Generator().manual_seed(i))[
                "frames"
            ][1, 0]
        )
        for i in range(12)
    }
    assert len(starts) > 1  # the window of a long track is drawn at random
    short = make_sequence_samples(frames[:2], positions[:2], valid[:2], num_frames=3, patch_size=16)
    assert short["patches"].shape == (0, 3, 2, 16, 16)
    with pytest.raises(ShapeError):
        make_sequence_samples(frames, positions[:5], valid, 3, 16)
    with pytest.raises(DTypeError):
        make_sequence_samples(frames, positions, valid.float(), 3, 16)
    with pytest.raises(ValueRangeError):
        make_sequence_samples(frames, positions, valid, 1, 16)


def test_pipeline_on_real_pair_gives_consistent_samples(camera: np.ndarray) -> None:
    h = np.array([[1.0, 0.01, 3.0], [-0.01, 1.0, 2.0], [0.0, 0.0, 1.0]])
    img1 = _warp(camera, h)
    kps, _ = detect_fast(camera, 100, 10.0)
    p1, valid, _ = bidirectional_lk(camera, img1, kps)
    s = make_pair_samples(
        torch.from_numpy(camera)[None],
        torch.from_numpy(img1)[None],
        kps[valid],
        p1[valid],
        patch_size=32,
        max_offset=6.0,
        generator=torch.Generator().manual_seed(0),
    )
    # around the point, patch A and patch B show the same content: cut a 9x9 window at the point's position
    # inside each patch (extract_patches on the patches themselves) and correlate them
    pa = image_to_patch(s["points_a"][:, None], s["centers_a"], 32)[:, :1]
    pb = image_to_patch(s["points_b"][:, None], s["centers_b"], 32)[:, :1]
    wa = extract_patches(s["patches_a"][:, 0], pa, 9)[:, 0].flatten(1)
    wb = extract_patches(s["patches_b"][:, 0], pb, 9)[:, 0].flatten(1)
    corr = torch.nn.functional.cosine_similarity(wa - wa.mean(1, keepdim=True), wb - wb.mean(1, keepdim=True))
    assert int(valid.sum()) >= 50
    assert float(corr.median()) > 0.95


def test_lk_match_targets_in_half_precision() -> None:
    img0, img1 = _shifted_pair()
    kps0, _ = detect_fast(img0, 50, 10.0)
    kps1, _ = detect_fast(img1, 50, 10.0)
    ref = lk_match_targets(img0, img1, kps0[None], kps1[None])
    half = lk_match_targets(img0, img1, kps0[None].half(), kps1[None].half())
    assert half["keypoints0_to_1"].dtype == torch.float16
    assert (half["matches0"] == ref["matches0"]).float().mean() > 0.95


def test_bidirectional_lk_refuses_two_image_sizes() -> None:
    with pytest.raises(ShapeError, match="one size"):
        bidirectional_lk(torch.rand(1, 1, 64, 64), torch.rand(1, 1, 48, 80), torch.rand(1, 5, 2) * 40)


def test_bidirectional_lk_u8_gives_the_checked_functions_values() -> None:
    img0 = skimage.data.camera()[:256, :320]
    img1 = np.ascontiguousarray(np.roll(img0, (2, 3), axis=(0, 1)))
    corners = cv2.goodFeaturesToTrack(img0[20:-20, 20:-20], 12, 0.05, 10).reshape(-1, 2) + 20.0
    pts = np.float32([*corners.tolist(), [-5.0, 10.0]])
    init = pts + np.float32([3.0, 2.0])
    for guess in (None, init):
        ref = bidirectional_lk(img0, img1, torch.from_numpy(pts), None if guess is None else torch.from_numpy(guess))
        fast = bidirectional_lk_u8(img0, img1, pts, guess)
        for a, b in zip(ref, fast):
            np.testing.assert_array_equal(a.numpy(), b)
    assert bool(fast[1][:-1].all()) and not bool(fast[1][-1])  # the point outside the image is not tracked
    np.testing.assert_allclose(fast[0][:-1] - pts[:-1], np.tile([3.0, 2.0], (len(corners), 1)), atol=0.05)


def test_bidirectional_lk_u8_checks_its_settings_every_time() -> None:
    img = np.zeros((32, 32), np.uint8)
    pts = np.zeros((1, 2), np.float32)
    bidirectional_lk_u8(img, img, pts, win_size=21)
    for bad in ({"win_size": 1}, {"win_size": 21.0}, {"levels": True}, {"fb_threshold": -1.0}, {"min_ncc": 2.0}):
        with pytest.raises((ValueRangeError, DTypeError)):  # the settings of a valid call do not vouch for these
            bidirectional_lk_u8(img, img, pts, **bad)


def test_bidirectional_lk_u8_names_a_wrong_input() -> None:
    img = np.zeros((32, 32), np.uint8)
    pts = np.zeros((3, 2), np.float32)
    cases = [
        ((img.astype(np.float32), img, pts), DTypeError, "gray0"),
        ((img, img[None], pts), DTypeError, "gray1"),
        ((img, img[:16], pts), ShapeError, "one size"),
        ((img, img, pts.astype(np.float64)), DTypeError, "points0"),
        ((img, img, pts[:, :1]), ShapeError, "points0"),
        ((img, img, pts, pts[:2]), ShapeError, "points1_init"),
    ]
    for args, error, match in cases:
        with pytest.raises(error, match=match):
            bidirectional_lk_u8(*args)
    with pytest.raises(DTypeError, match="memo"):
        bidirectional_lk_u8(img, img, pts, memo="last")
    with pytest.raises((ValueRangeError, DTypeError), match="win_size"):
        bidirectional_lk_u8(img, img, pts, win_size=np.array([21]))  # unhashable: checked all the same
