"""SELCTracker: accuracy against exact ground truth, track management, inputs and errors."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import skimage.data
import torch
from _handmade import FilterBankDescriptor, RedOnly, count_describe_calls

from kornia_selc import (
    DenseMaps,
    DeviceError,
    DTypeError,
    SELCDescriptor,
    ShapeError,
    ValueRangeError,
    default_weights_path,
)
from kornia_selc.config import merge_config
from kornia_selc.data import SyntheticSequence
from kornia_selc.tracker import (
    FrameMatches,
    SELCTracker,
    TrackerConfig,
    TrackerOutput,
    TrackStatus,
    default_min_distance,
    default_window_size,
)

TRACKED, NEW, LOST = int(TrackStatus.TRACKED), int(TrackStatus.NEW), int(TrackStatus.LOST)


@pytest.fixture(scope="module")
def sequence() -> SyntheticSequence:
    # 30 frames, 240x320, moderate camera motion over a real photo, mild blur / noise / JPEG / exposure drift.
    return SyntheticSequence("astronaut", num_frames=30, seed=0, motion="moderate", degrade="mild")


_CAMERA = skimage.data.camera()


def view(dx: int = 0, dy: int = 0) -> np.ndarray:
    """A 240x320 window of the camera photo whose content is moved by (dx, dy) pixels (no wrap-around)."""
    return np.ascontiguousarray(_CAMERA[100 - dy : 340 - dy, 100 - dx : 420 - dx])


@pytest.fixture(scope="module")
def camera() -> np.ndarray:
    return view()


def _truth(seq: SyntheticSequence, birth_frame: int, birth_xy: np.ndarray, frame: int) -> np.ndarray:
    h = seq.homographies.numpy()
    m = h[frame] @ np.linalg.inv(h[birth_frame])
    q = m @ np.array([birth_xy[0], birth_xy[1], 1.0])
    return q[:2] / q[2]


def _run(tracker: SELCTracker, seq: SyntheticSequence) -> tuple[list[TrackerOutput], np.ndarray]:
    """Track the whole sequence; returns the outputs and the error of every TRACKED row against the truth."""
    outputs, births, errors = [], {}, []
    for t in range(seq.num_frames):
        out = tracker.update(seq.frames[t])
        outputs.append(out)
        for i, p, s in zip(out.ids.tolist(), out.positions.numpy(), out.status.numpy()):
            if s == NEW:
                births[i] = (t, p.astype(np.float64))
            elif s == TRACKED:
                errors.append(float(np.linalg.norm(_truth(seq, *births[i], t) - p)))
    return outputs, np.asarray(errors)


def test_tracks_synthetic_sequence_within_one_pixel(sequence: SyntheticSequence) -> None:
    tracker = SELCTracker(FilterBankDescriptor(), max_points=50, acceptance={"geometric_check": "homography"})
    outputs, errors = _run(tracker, sequence)
    first, last = outputs[0], outputs[-1]
    _, visible = sequence.ground_truth(first.positions)
    visible_at_end = int(visible[-1].sum())
    survivors = [i for i, s in zip(last.ids.tolist(), last.status.tolist()) if s == TRACKED and i < len(first)]
    # Most of the frame-0 points that stay in view are followed through all 30 frames ...
    assert len(survivors) >= 0.7 * visible_at_end
    # ... and at least 95 % of the frame-0 survivors lie within 1 px of the truth at frame 29.
    gt, _ = sequence.ground_truth(first.positions)
    rows = {i: k for k, i in enumerate(last.ids.tolist())}
    final = np.array([float((last.positions[rows[i]] - gt[-1, i]).norm()) for i in survivors])
    assert (final <= 1.0).mean() >= 0.95
    # Every TRACKED row of every frame (including tracks born later): 95 % within 1 px, mean below 0.5 px.
    assert errors.size > 1000
    assert (errors <= 1.0).mean() >= 0.95
    assert errors.mean() < 0.5


def test_anchor_correction_limits_drift(sequence: SyntheticSequence) -> None:
    def run(**settings: object) -> np.ndarray:
        return _run(SELCTracker(FilterBankDescriptor(), "network", max_points=30, **settings), sequence)[1]

    # descriptor positions only: the anchor correction removes the frame-to-frame drift
    off = {"window": None}
    with_anchor = run(acceptance={"anchor": "correct"}, photometric=off)
    without = run(acceptance={"anchor": "off"}, photometric=off)
    assert with_anchor.mean() < 0.5
    assert with_anchor.mean() < 0.75 * without.mean()
    # the photometric step to each track's first window is drift-free too, and more precise
    photometric = run(acceptance={"anchor": "off"})
    assert photometric.mean() < 0.75 * without.mean() and np.median(photometric) < np.median(with_anchor)


def test_reuses_dense_maps_one_patch_per_track_in_one_call(camera: np.ndarray) -> None:
    tracker = SELCTracker(FilterBankDescriptor(), "network", max_points=50)  # the descriptor for every track
    calls = count_describe_calls(tracker)
    tracker.update(camera)
    assert tracker.stats["new"] == 50 and tracker.stats["described"] == 0 and calls == []  # described when needed
    tracker.update(view(1))
    # the new tracks' birth patches (their anchors and sources) and their fine patches: one call
    assert tracker.stats["described"] == 100 and calls == [100]
    out = tracker.update(view(2))
    # steady state: no coarse retry, no new corner, so one fine patch per track goes through the descriptor
    assert tracker.stats["coarse"] == 0 and tracker.stats["new"] == 0
    assert tracker.stats["described"] == tracker.stats["tracked"] == int(out.tracked.sum()) == 50
    assert calls == [100, 50]


def test_lost_tracks_are_reported_once_and_never_as_tracked(camera: np.ndarray) -> None:
    tracker = SELCTracker(FilterBankDescriptor(), max_points=60, max_missing=0)  # a failed track ends at once
    tracker.update(camera)
    prev = tracker.update(view(1))
    occluded = view(2).copy()
    occluded[:, 150:] = 128  # the right half is covered by a flat board
    out = tracker.update(occluded)
    before = dict(zip(prev.ids.tolist(), prev.positions.numpy()))
    covered = {i for i, p in before.items() if p[0] > 150 + 16}
    status = dict(zip(out.ids.tolist(), out.status.tolist()))
    assert covered and all(status[i] == LOST for i in covered)
    # the lost rows keep the last reliable position (previous frame)
    for i, p, s in zip(out.ids.tolist(), out.positions.numpy(), out.status.tolist()):
        if s == LOST:
            np.testing.assert_allclose(p, before[i])
    # the scene is replaced by another photo: no track of the old scene is reported as tracked
    coffee = cv2.cvtColor(skimage.data.coffee(), cv2.COLOR_RGB2GRAY)[50:290, 100:420]
    old_ids = set(out.ids[out.alive].tolist())
    later = [tracker.update(coffee), tracker.update(np.roll(coffee, 1, axis=1))]
    assert not any(i in old_ids and s == TRACKED for i, s in zip(later[0].ids.tolist(), later[0].status.tolist()))
    # a lost id never comes back
    lost_ids = set(out.ids[out.lost].tolist()) | set(later[0].ids[later[0].lost].tolist())
    for o in later[1:]:
        assert not lost_ids & set(o.ids[o.alive].tolist())


def test_redetection_keeps_the_count_at_max_points(sequence: SyntheticSequence) -> None:
    tracker = SELCTracker(FilterBankDescriptor(), max_points=60, min_distance=12.0)
    seen: set[int] = set()
    for t in range(12):
        out = tracker.update(sequence.frames[t])
        # the live tracks are the reported ones and those missing in this frame
        assert int(out.alive.sum()) + tracker.stats["missing"] == tracker.num_tracks == 60
        new_ids = set(out.ids[out.new].tolist())
        assert not new_ids & seen  # ids are never reused
        seen |= set(out.ids.tolist())
        live = out.positions[out.alive]
        d = torch.cdist(live, live) + torch.eye(live.shape[0]) * 1e9
        new_rows = out.new[out.alive]
        if bool(new_rows.any()):  # new corners keep the minimum distance to every other live track
            assert float(d[new_rows].min()) >= 12.0 - 0.75  # tracks are rounded to whole pixels for the test
    ages = out.age[out.alive]
    assert int(ages.max()) == 11 and int(ages.min()) >= 0


def test_pyramid_follows_large_motion(camera: np.ndarray) -> None:
    shift = 20  # beyond the fine patch's reach (P/2 - 4 = 12 px)
    moved = view(shift)
    # the descriptor for every track (LK's own pyramid would follow this motion)
    fine_only = SELCTracker(FilterBankDescriptor(), "network", max_points=40, levels=1, motion_model="none")
    first = fine_only.update(camera)
    out = fine_only.update(moved)
    start = dict(zip(first.ids.tolist(), first.positions.numpy()))
    right = [
        np.linalg.norm(p - start[i] - [shift, 0]) < 1
        for i, p, s in zip(out.ids.tolist(), out.positions.numpy(), out.status.tolist())
        if s == TRACKED
    ]
    assert sum(right) <= 2  # the fine level alone cannot follow
    # the scene is a plane: the homography check removes the few look-alike matches of the hand-made
    # descriptor
    tracker = SELCTracker(
        FilterBankDescriptor(),
        "network",
        max_points=40,
        motion_model="none",
        acceptance={"geometric_check": "homography", "jump_margin": 30.0},
    )
    assert tracker.update(camera).positions.shape == first.positions.shape
    out = tracker.update(moved)
    assert tracker.stats["coarse"] >= 30
    # points whose true position is still in view (the others left the image on the right)
    err = [
        np.linalg.norm(p - start[i] - [shift, 0])
        for i, p, s in zip(out.ids.tolist(), out.positions.numpy(), out.status.tolist())
        if s == TRACKED and start[i][0] + shift < 320 - 4
    ]
    assert len(err) >= 28 and max(err) < 0.5


@pytest.mark.parametrize("coarse", ["always", "auto"])
def test_coarse_modes_agree(camera: np.ndarray, coarse: str) -> None:
    tracker = SELCTracker(
        FilterBankDescriptor(),
        "network",
        max_points=30,
        coarse=coarse,
        motion_model="none",
        acceptance={"jump_margin": 12.0},
    )
    first = tracker.update(camera)
    out = tracker.update(view(9, -4))
    start = dict(zip(first.ids.tolist(), first.positions.numpy()))
    err = [
        np.linalg.norm(p - start[i] - [9, -4])
        for i, p, s in zip(out.ids.tolist(), out.positions.numpy(), out.status.tolist())
        if s == TRACKED
    ]
    assert len(err) >= 24 and np.median(err) < 0.3
    if coarse == "always":
        assert tracker.stats["coarse"] == tracker.stats["tracked"] + tracker.stats["lost"]


def test_predicted_positions_centre_the_search(camera: np.ndarray) -> None:
    shift = 25
    tracker = SELCTracker(FilterBankDescriptor(), max_points=30, levels=1)
    first = tracker.update(camera)
    predicted = tracker.positions + torch.tensor([shift + 1.5, -1.0])  # e.g. from an IMU, 1.8 px off
    out = tracker.update(view(shift), predicted=predicted.numpy())
    start = dict(zip(first.ids.tolist(), first.positions.numpy()))
    err = [
        np.linalg.norm(p - start[i] - [shift, 0])
        for i, p, s in zip(out.ids.tolist(), out.positions.numpy(), out.status.tolist())
        if s == TRACKED
    ]
    assert len(err) >= 24 and max(err) < 0.5
    with pytest.raises(ShapeError, match="predicted"):
        tracker.update(camera, predicted=torch.zeros(3, 2))


def test_constant_velocity_prediction(camera: np.ndarray) -> None:
    # 18 px per frame: beyond the fine level's reach, so the first step needs the coarse level; then the
    # constant-velocity prediction centres the fine patches and the coarse level is no longer needed.
    # max_missing=0: a missing track would be searched through the coarse level again
    # (the descriptor for every track: LK's pyramid would follow the motion without the coarse level)
    kw = {"max_points": 30, "redetect": False, "acceptance": {"jump_margin": 20.0}, "max_missing": 0}
    tracker = SELCTracker(FilterBankDescriptor(), "network", **kw)
    still = SELCTracker(FilterBankDescriptor(), "network", motion_model="none", **kw)
    coarse, coarse_still = [], []
    for t in range(4):
        out = tracker.update(view(18 * t))
        out_still = still.update(view(18 * t))
        coarse.append(tracker.stats["coarse"])
        coarse_still.append(still.stats["coarse"])
    assert coarse[1] >= 24 and max(coarse[2:]) <= 3
    assert min(coarse_still[1:]) >= 20
    assert int(out.tracked.sum()) >= 20 and int(out_still.tracked.sum()) >= 20


def test_output_types_and_reset(camera: np.ndarray) -> None:
    tracker = SELCTracker(SELCDescriptor(), max_points=25)  # random weights: shapes and bookkeeping only
    out = tracker.update(camera)
    assert isinstance(out, TrackerOutput) and out.frame_index == 0 and len(out) == 25
    assert out.ids.dtype == torch.int64 and out.status.dtype == torch.uint8 and out.age.dtype == torch.int64
    assert out.positions.shape == (25, 2) and out.positions.dtype == torch.float32
    assert torch.equal(out.ids, torch.arange(25)) and bool(out.new.all())
    assert torch.equal(out.confidence, torch.ones(25))
    out = tracker.update(view(0, 1))
    assert set(out.status.tolist()) <= {TRACKED, NEW, LOST}
    assert int(out.alive.sum()) == tracker.num_tracks and torch.equal(out.ids[out.alive], tracker.ids)
    arrays = out.numpy()
    assert sorted(arrays) == ["age", "confidence", "ids", "positions", "reason", "status"]
    assert out.reason.dtype == torch.uint8 and bool((out.reason[out.alive] == 0).all())
    tracker.reset()
    assert tracker.frame_index == -1 and tracker.num_tracks == 0
    again = tracker.update(camera)
    assert torch.equal(again.ids, torch.arange(25))


@pytest.mark.parametrize(
    "frame",
    [
        lambda img: img,  # numpy uint8 HxW
        lambda img: img.astype(np.float32) / 255.0,  # numpy float HxW
        lambda img: np.stack([img] * 3, axis=-1),  # numpy uint8 HxWx3
        lambda img: torch.from_numpy(img).float()[None] / 255.0,  # tensor (C,H,W)
        lambda img: torch.from_numpy(np.stack([img] * 3)).float()[None] / 255.0,  # tensor (1,3,H,W)
    ],
)
def test_frame_kinds_give_the_same_tracks(camera: np.ndarray, frame) -> None:
    reference = SELCTracker(FilterBankDescriptor(), max_points=20)
    reference.update(camera)
    ref = reference.update(view(2))
    tracker = SELCTracker(FilterBankDescriptor(), max_points=20)
    tracker.update(frame(camera))
    out = tracker.update(frame(view(2)))
    assert torch.equal(out.ids, ref.ids) and torch.equal(out.status, ref.status)
    torch.testing.assert_close(out.positions, ref.positions, atol=0.02, rtol=0)


@pytest.mark.parametrize("order", ["bgr", "rgb"])
def test_colour_order_of_numpy_frames(order: str) -> None:
    # the texture is only in red, and the descriptor sees only red: the channel order decides everything (the
    # descriptor for every track: the Lucas-Kanade pass follows the gray frame whatever the order)
    frames = []
    for dx in (0, 2, 4):
        bgr = np.zeros((240, 320, 3), np.uint8)
        bgr[..., 2], bgr[..., 0] = view(dx), 90  # OpenCV's BGR layout: red last, blue flat
        frames.append(bgr)
    tracker = SELCTracker(RedOnly(), "network", max_points=40, color_order=order, photometric={"window": None})
    outs = [tracker.update(f) for f in frames]
    start = dict(zip(outs[0].ids.tolist(), outs[0].positions.numpy()))
    good = [
        np.linalg.norm(p - start[i] - [4, 0]) < 0.5
        for i, p, s in zip(outs[-1].ids.tolist(), outs[-1].positions.numpy(), outs[-1].tracked.tolist())
        if s and i in start
    ]
    if order == "bgr":  # the right order
        assert sum(good) >= 0.8 * len(start)
    else:
        assert sum(good) <= 0.2 * len(start)


def test_blank_and_tiny_frames() -> None:
    tracker = SELCTracker(FilterBankDescriptor(), max_points=10)
    out = tracker.update(np.full((60, 80), 100, np.uint8))
    assert len(out) == 0 and out.positions.shape == (0, 2)
    out = tracker.update(np.full((60, 80), 100, np.uint8))
    assert len(out) == 0
    tiny = SELCTracker(FilterBankDescriptor(), max_points=5)
    small = np.ascontiguousarray(skimage.data.camera()[200:220, 200:224])  # smaller than a patch
    tiny.update(small)
    out = tiny.update(small)
    assert out.positions.shape[1] == 2 and set(out.status.tolist()) <= {TRACKED, NEW, LOST}


def test_defaults_from_resolution() -> None:
    assert default_window_size(480, 640) == 64
    assert default_window_size(1080, 1920) == 128
    assert default_window_size(1440, 2560) == 192
    assert default_window_size(100, 100, patch_size=16) == 32
    assert default_min_distance(480, 640) == 20.0 and default_min_distance(1080, 1920) == 45.0
    tracker = SELCTracker(FilterBankDescriptor(), max_points=5)
    tracker.update(np.zeros((1080, 1920), np.uint8))
    assert tracker.pyramid is not None and [lv.scale for lv in tracker.pyramid.levels] == [4.0, 1.0]


def test_input_errors(camera: np.ndarray) -> None:
    tracker = SELCTracker(FilterBankDescriptor(), max_points=5)
    with pytest.raises(ShapeError, match="frame"):
        tracker.update(torch.rand(2, 1, 32, 32))
    with pytest.raises(ShapeError, match="frame"):
        tracker.update(np.zeros((4, 5, 2), np.uint8))
    with pytest.raises(DTypeError, match="frame"):
        tracker.update(np.zeros((40, 50), np.int32))
    with pytest.raises(DTypeError, match="frame"):
        tracker.update(torch.zeros(1, 40, 50, dtype=torch.uint8))
    with pytest.raises(DTypeError, match="frame"):
        tracker.update([[0.0]])  # type: ignore[arg-type]
    tracker.update(camera)
    with pytest.raises(ShapeError, match="reset"):
        tracker.update(camera[:100])
    with pytest.raises(ValueRangeError, match="coarse"):
        SELCTracker(FilterBankDescriptor(), coarse="sometimes")
    with pytest.raises(ValueRangeError, match="anchor"):
        SELCTracker(FilterBankDescriptor(), acceptance={"anchor": "maybe"})
    with pytest.raises(ValueRangeError, match="window_size"):
        SELCTracker(FilterBankDescriptor(), patch_size=32, window_size=16)
    with pytest.raises(ValueRangeError, match="min_confidence"):
        SELCTracker(FilterBankDescriptor(), min_confidence=2.0)
    with pytest.raises(DTypeError, match="max_points"):
        SELCTracker(FilterBankDescriptor(), max_points=2.5)  # type: ignore[arg-type]
    with pytest.raises(DTypeError, match="descriptor"):
        SELCTracker(lambda x: x)  # type: ignore[arg-type]
    with pytest.raises(ValueRangeError, match="temperature"):
        SELCTracker(FilterBankDescriptor(), temperature=float("nan"))
    with pytest.raises(ValueRangeError, match="anchor_threshold"):
        SELCTracker(FilterBankDescriptor(), acceptance={"anchor_threshold": float("nan")})
    with pytest.raises(ValueRangeError, match="max_missing"):
        SELCTracker(FilterBankDescriptor(), max_missing=-1)
    with pytest.raises(ValueRangeError, match="unknown TrackerConfig setting.*'pyramid'"):
        SELCTracker(FilterBankDescriptor(), pyramid=False)
    with pytest.raises(ValueRangeError, match="frame must hold values in \\[0, 1\\]"):
        tracker.update(camera.astype(np.float32))  # OpenCV's 0..255 float convention


def test_update_runs_with_its_torch_threads_and_restores_the_count(camera: np.ndarray) -> None:
    seen: list[int] = []

    def record(matches: FrameMatches) -> torch.Tensor:  # an acceptance part that only looks
        seen.append(torch.get_num_threads())
        return torch.zeros_like(matches.ok)

    before = torch.get_num_threads()
    try:
        torch.set_num_threads(2)
        for threads, want in ((1, 1), (None, 2)):
            tracker = SELCTracker(FilterBankDescriptor(), max_points=10, checks=[record], torch_threads=threads)
            tracker.update(camera)
            tracker.update(view(1))
            assert seen[-1] == want and torch.get_num_threads() == 2
        with pytest.raises(ValueRangeError, match="torch_threads"):
            TrackerConfig(torch_threads=0)
    finally:
        torch.set_num_threads(before)


def test_device_mismatch(camera: np.ndarray) -> None:
    tracker = SELCTracker(FilterBankDescriptor(), max_points=5)
    with pytest.raises(DeviceError, match="frame"):
        tracker.update(torch.rand(1, 1, 64, 64, device="meta"))


def test_config_presets_and_sixteen_pixel_fine_patches(camera: np.ndarray) -> None:
    # one argument: 16 px fine under 32 px coarse (the descriptor for every track, so every patch is counted)
    cfg = TrackerConfig(patch_size=(16, 32), max_points=20).replace(lk_pass={"enabled": False})
    tracker = SELCTracker(FilterBankDescriptor(), cfg)
    tracker.update(camera)
    out = tracker.update(view(2, 1))
    assert tracker.pyramid is not None
    assert [lv.patch_size for lv in tracker.pyramid.levels] == [32, 16]
    # the first frame's corners (anchors and sources), the fine patches, and two patches per coarse retry
    born = int(tracker.stats["tracked"] + tracker.stats["missing"])
    assert tracker.stats["described"] == born + int(out.tracked.sum()) + 2 * tracker.stats["coarse"]
    assert SELCTracker(FilterBankDescriptor(), "fast").config.patch_size == (16, 32)
    assert SELCTracker(FilterBankDescriptor(), "paper").config.coarse == "always"
    # the Lucas-Kanade pass with the anchor refresh by default ("hybrid" is its earlier name); "network": the
    # descriptor for every track; "lk-first": the pass without the refresh
    default, network = TrackerConfig(), merge_config(TrackerConfig, "network")
    assert default.lk_pass.enabled and default.lk_pass.refresh == 4
    assert merge_config(TrackerConfig, "hybrid") == default
    assert not network.lk_pass.enabled and network.replace(lk_pass=default.lk_pass) == default
    first = merge_config(TrackerConfig, "lk-first").lk_pass
    assert first.enabled and first.refresh == 0
    assert SELCTracker(FilterBankDescriptor(), cfg, max_points=7).config.max_points == 7


def test_backends_give_the_same_tracks(camera: np.ndarray) -> None:
    torch.manual_seed(0)
    net = SELCDescriptor()
    trackers = [SELCTracker(net, max_points=20, backend=b, min_confidence=0.3) for b in ("eager", "onnxruntime")]
    for shift in range(3):
        a, b = (t.update(view(shift)) for t in trackers)
        assert torch.equal(a.ids, b.ids) and torch.equal(a.status, b.status)
        torch.testing.assert_close(a.positions, b.positions, atol=1e-3, rtol=0)


class _Dense(torch.nn.Module):
    """The reference path: the materialised dense maps of a SELCDescriptor (a plain module output)."""

    in_channels = 1

    def __init__(self, net: SELCDescriptor) -> None:
        super().__init__()
        self.net = net

    def forward(self, patches: torch.Tensor) -> torch.Tensor:
        return self.net(patches)


@pytest.mark.skipif(not default_weights_path().is_file(), reason="no shipped weights")
def test_fast_path_and_reference_path_give_the_same_tracks(sequence: SyntheticSequence) -> None:
    net = SELCDescriptor.from_pretrained()
    fast = SELCTracker(net, "network", max_points=60)  # the descriptor for every track
    reference = SELCTracker(_Dense(net), "network", max_points=60)
    outs_fast, err_fast = _run(fast, sequence)
    outs_ref, err_ref = _run(reference, sequence)
    assert isinstance(reference._table.maps, DenseMaps) and not isinstance(fast._table.maps, DenseMaps)
    for a, b in zip(outs_fast, outs_ref):
        assert torch.equal(a.ids, b.ids) and torch.equal(a.status, b.status)
        torch.testing.assert_close(a.positions, b.positions, atol=1e-3, rtol=0)
    assert (err_fast <= 1.0).mean() >= 0.95


@pytest.mark.skipif(not default_weights_path().is_file(), reason="no shipped weights")
def test_shipped_weights_on_a_held_out_photo() -> None:
    # gravel is an evaluation photo (never seen in training), low-quality degradations, 30 frames
    seq = SyntheticSequence("gravel", num_frames=30, seed=1, motion="moderate", degrade="low_quality")
    _, errors = _run(SELCTracker(max_points=60), seq)
    assert errors.size > 1200
    assert (errors <= 1.0).mean() >= 0.95 and errors.mean() < 0.5
