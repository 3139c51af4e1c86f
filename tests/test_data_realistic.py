"""Realistic sequences: exact truth (positions, visibility, layers), moving objects, blur, camera, round trips."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import torch

from kornia_selc.data import (
    EVAL_PHOTOS,
    REALISTIC_PRESETS,
    TRAIN_PHOTOS,
    ForegroundObjects,
    HandheldMotion,
    RealisticSequence,
    RealisticSequences,
    SequenceDegradation,
    TrajectoryStrength,
    round_trip_clip,
)
from kornia_selc.errors import DTypeError, ShapeError, ValueRangeError

SIZE = (120, 160)
STILL = HandheldMotion(
    pan=TrajectoryStrength(0.0, 0.0, 0.0, 0.0, 0.0, (30.0, 90.0)),
    shake=TrajectoryStrength(0.0, 0.0, 0.0, 0.0, 0.0, (3.0, 9.0)),
)


def _grid(step: int = 3, margin: int = 6) -> torch.Tensor:
    ys, xs = np.mgrid[margin : SIZE[0] - margin : step, margin : SIZE[1] - margin : step]
    return torch.tensor(np.stack([xs.ravel(), ys.ravel()], 1), dtype=torch.float64)


def _sample(image: np.ndarray, points: np.ndarray) -> np.ndarray:
    maps = points.astype(np.float32).reshape(-1, 81, 2)  # rows of one 9x9 window (OpenCV: < 32767 rows)
    return cv2.remap(image, maps, None, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT_101).ravel()


def _window_ncc(seq: RealisticSequence, centres: torch.Tensor, t: int, shift: float = 0.0) -> tuple[np.ndarray, ...]:
    """NCC between 9x9 windows of clean frame 0 and the same scene points in clean frame ``t`` (their truth),
    for windows whose 81 points lie on one layer and are visible in both frames; and the windows' layers."""
    offsets = np.stack(np.meshgrid(np.arange(-4.0, 5.0), np.arange(-4.0, 5.0)), -1).reshape(-1, 2)
    window = (centres.numpy()[:, None, :] + offsets[None]).reshape(-1, 2)
    truth = seq.truth(torch.from_numpy(window))
    n = centres.shape[0]
    layer = truth.layer.numpy().reshape(n, 81)
    visible = (truth.visible[0] & truth.visible[t]).numpy().reshape(n, 81)
    keep = visible.all(axis=1) & (layer == layer[:, :1]).all(axis=1)
    a = _sample(seq.render_numpy(0, clean=True), window).reshape(n, 81)[keep]
    b = _sample(seq.render_numpy(t, clean=True), truth.positions[t].numpy() + shift).reshape(n, 81)[keep]
    a, b = a - a.mean(axis=1, keepdims=True), b - b.mean(axis=1, keepdims=True)
    ncc = (a * b).sum(axis=1) / np.sqrt((a * a).sum(axis=1) * (b * b).sum(axis=1) + 1e-12)
    return ncc, layer[keep, 0]


def test_truth_follows_the_content_of_background_and_objects() -> None:
    seq = RealisticSequence("gravel", num_frames=12, image_size=SIZE, seed=4)
    assert seq.num_objects >= 2
    centres = _grid(step=4)
    for t in (5, 11):
        ncc, layer = _window_ncc(seq, _grid(step=2), t)
        assert np.median(ncc[layer == 0]) > 0.98
        assert (layer > 0).sum() > 10 and np.median(ncc[layer > 0]) > 0.98
        wrong, _ = _window_ncc(seq, centres, t, shift=3.0)
        assert np.median(wrong) < 0.5
    truth = seq.truth(centres)
    hidden = (truth.visible[0] & truth.occluded[11]).numpy()
    assert hidden.sum() > 20  # objects hide background points
    behind = seq.render_numpy(11, clean=True)
    seen = cv2.remap(behind, truth.positions[11].numpy()[hidden].astype(np.float32)[None], None, cv2.INTER_LINEAR)
    expected = cv2.remap(seq.render_numpy(0, clean=True), centres.numpy()[hidden].astype(np.float32)[None], None, 1)
    assert np.median(np.abs(seen - expected)) > 0.05  # ... and what is seen there is not the background


def test_objects_move_on_their_own_paths() -> None:
    seq = RealisticSequence("coins", num_frames=20, image_size=SIZE, seed=2, motion=STILL)
    truth = seq.truth(_grid())
    background = truth.layer == 0
    moved = (truth.positions[-1] - truth.positions[0]).norm(dim=-1)
    assert float(moved[background].max()) < 1e-6  # a still camera: the background does not move
    assert (truth.layer > 0).any() and float(moved[truth.layer > 0].min()) > 1.0  # the objects do
    # frame-0 points of frame t: truth from another frame agrees with the truth from frame 0
    later = seq.truth(truth.positions[7][truth.visible[7]], frame=7)
    assert torch.allclose(later.positions[0], truth.positions[0][truth.visible[7]], atol=1e-6)


def test_objects_enter_and_leave_the_frame() -> None:
    kinds_seen = set()
    h, w = SIZE
    for seed in range(6):
        seq = RealisticSequence("chelsea", num_frames=40, image_size=SIZE, seed=seed, motion=STILL)
        # each object's centre in the first and the last frame (its truth from the object's own sprite)
        moves = seq.object_transforms(np.array([0.0, 39.0]))
        for kind, move, obj in zip(seq.object_kinds, moves, seq._objects):
            kinds_seen.add(kind)
            centre = move @ np.array([obj.half, obj.half, 1.0])
            inside = [bool(0 <= x <= w - 1 and 0 <= y <= h - 1) for x, y, _ in centre]
            if kind == "enter":
                assert not inside[0]
            if kind == "leave":
                assert inside[0] and not inside[1]
    assert {"enter", "leave"} <= kinds_seen


def test_camera_pans_turn_around_and_shake() -> None:
    turned = 0
    for seed in range(6):
        seq = RealisticSequence(EVAL_PHOTOS[seed], num_frames=40, image_size=SIZE, seed=seed)
        centre = np.array([(SIZE[1] - 1) / 2, (SIZE[0] - 1) / 2, 1.0])
        p = seq.views(np.arange(40.0)) @ centre
        velocity = np.diff(p[:, :2] / p[:, 2:], axis=0)
        turned += int((np.sign(velocity[1:]) != np.sign(velocity[:-1])).any())
        assert np.abs(velocity).max() > 0.5
    assert turned == 6


def test_motion_blur_follows_each_layer() -> None:
    blur = SequenceDegradation(shutter=(1.0, 1.0))
    leaving = ForegroundObjects(count=(2, 2), size=(0.3, 0.3), speed=(0.02, 0.02), kinds=(0.0, 1.0, 0.0, 0.0))
    seq = RealisticSequence(
        "coins", num_frames=20, image_size=SIZE, seed=1, motion=STILL, degrade=blur, objects=leaving
    )
    sharp, blurred = seq.render_numpy(5, clean=True), seq.render_numpy(5)
    truth = seq.truth(_grid(step=2), frame=5)
    on_object = (truth.layer > 0).numpy()
    far = np.ones(SIZE, bool)
    for x, y in _grid(step=2).numpy()[on_object].astype(int):
        far[max(0, y - 12) : y + 13, max(0, x - 12) : x + 13] = False
    difference = np.abs(blurred - sharp)
    assert difference[far].max() < 1e-5  # the still background is sharp
    assert difference[~far].mean() > 0.005  # the moving objects are blurred
    # ... centred on their position at mid-exposure: far closer to the sharp frame 5 than to frames 4 and 6
    before, after = seq.render_numpy(4, clean=True), seq.render_numpy(6, clean=True)
    region = np.abs(after - before) > 0.02
    here = np.abs(blurred - sharp)[region].mean()
    assert here < 0.5 * min(np.abs(blurred - before)[region].mean(), np.abs(blurred - after)[region].mean())


def test_presets_share_geometry_and_differ_in_camera() -> None:
    clean = RealisticSequence("gravel", num_frames=6, image_size=SIZE, seed=7, degrade="clean")
    low = RealisticSequence("gravel", num_frames=6, image_size=SIZE, seed=7, degrade="low_quality")
    points = _grid(step=10)
    assert torch.equal(clean.truth(points).positions, low.truth(points).positions)
    assert low.camera.brightness is not None and low.camera.jpeg_quality is not None
    c, q = clean.frames, low.frames
    assert float(q.mean()) < 0.8 * float(c.mean())  # darkened
    sharp = torch.from_numpy(clean.render_numpy(3, clean=True))
    assert float((c[3, 0] - sharp).abs().mean()) < float((q[3, 0] / q[3].mean() * sharp.mean() - sharp).abs().mean())
    assert clean.camera.light_stops is not None and 0.1 <= clean.camera.light_stops <= 0.3
    assert set(REALISTIC_PRESETS) >= {"clean", "low_quality"}


def test_noise_is_fresh_every_frame_and_every_visit() -> None:
    seq = RealisticSequence("coins", num_frames=4, image_size=SIZE, seed=1, degrade="clean")
    first, again, repeat = seq.render_numpy(2), seq.render_numpy(2, visit=1), seq.render_numpy(2)
    assert np.array_equal(first, repeat)  # deterministic
    diff = first - again
    assert 0.001 < diff.std() < 0.02  # fresh noise of a good camera (with JPEG)
    assert abs(float(diff.mean())) < 0.002  # ... and nothing else changed


def test_round_trip_clip_of_a_sequence() -> None:
    seq = RealisticSequence("chelsea", num_frames=8, image_size=SIZE, seed=3, degrade="low_quality")
    clip = seq.round_trip(length=5)
    assert clip.times.tolist() == [0, 1, 2, 3, 4, 5, 4, 3, 2, 1, 0]
    assert clip.visits.tolist() == [0] * 6 + [1] * 5
    assert clip.frames.shape == (11, 1, *SIZE) and clip.length == 5
    assert torch.equal(clip.frames[2], seq.frame(2))
    assert not torch.equal(clip.frames[-1], clip.frames[0])
    assert abs(float(clip.frames[-1].mean() - clip.frames[0].mean())) < 0.01
    with pytest.raises(ValueRangeError):
        seq.round_trip(length=8)


def test_round_trip_clip_of_any_frames() -> None:
    frames = torch.stack(
        [torch.from_numpy(RealisticSequence("coins", 3, SIZE).render_numpy(t))[None] for t in range(3)]
    )
    clean = round_trip_clip(frames, camera="clean", seed=0)
    low = round_trip_clip([f for f in frames], length=2, camera="low_quality", seed=0, name="x")
    assert clean.times.tolist() == [0, 1, 2, 1, 0] and low.name == "x"
    assert float((clean.frames[0] - frames[0]).abs().max()) < 0.05
    assert not torch.equal(clean.frames[0], clean.frames[-1])
    assert float(low.frames.mean()) < 0.7 * float(clean.frames.mean())
    numpy_frames = [np.full((8, 8), 128, np.uint8)] * 3
    assert round_trip_clip(numpy_frames).frames.shape == (5, 1, 8, 8)
    with pytest.raises(ValueRangeError):
        round_trip_clip(frames, length=3)
    with pytest.raises(ValueRangeError):
        round_trip_clip(frames[:0])
    with pytest.raises(ShapeError):
        round_trip_clip([frames[0], frames[1, :, :10]])
    with pytest.raises(DTypeError):
        round_trip_clip(["frame"])


def test_evaluation_photos_never_show_training_photos() -> None:
    for k, photo in enumerate(EVAL_PHOTOS):
        seq = RealisticSequence(photo, num_frames=2, image_size=SIZE, seed=k)
        assert seq.object_sources and set(seq.object_sources) <= set(EVAL_PHOTOS) - {photo}
    seq = RealisticSequence(TRAIN_PHOTOS[0], num_frames=2, image_size=SIZE, seed=0)
    assert set(seq.object_sources) <= set(TRAIN_PHOTOS) - {TRAIN_PHOTOS[0]}
    train = RealisticSequences(num_sequences=3, num_frames=2, image_size=SIZE)
    for k in range(3):
        assert set(train.sequence(k).object_sources) <= set(TRAIN_PHOTOS)


def test_dataset_clips_and_determinism() -> None:
    data = RealisticSequences(num_sequences=2, num_frames=6, clip_length=3, image_size=SIZE, seed=5, photos="eval")
    assert len(data) == 4
    item = data[3]
    assert item["frames"].shape == (3, 1, *SIZE) and item["start"] == 3 and item["sequence"] == 1
    assert torch.equal(data[3]["frames"], item["frames"])
    assert torch.equal(item["frames"], data.sequence(1).render(3, 6))


def test_truth_of_points_and_argument_errors() -> None:
    seq = RealisticSequence("coins", num_frames=3, image_size=SIZE, seed=0, objects=ForegroundObjects(count=(0, 0)))
    empty = seq.truth(torch.zeros(0, 2))
    assert empty.positions.shape == (3, 0, 2) and empty.layer.shape == (0,)
    outside = seq.truth(torch.tensor([[-50.0, 10.0]], dtype=torch.float32))
    assert not outside.visible.any() and outside.positions.dtype == torch.float32
    with pytest.raises(ShapeError):
        seq.truth(torch.zeros(3))
    with pytest.raises(DTypeError):
        seq.truth(torch.zeros(2, 2, dtype=torch.long))
    with pytest.raises(IndexError):
        seq.truth(torch.zeros(1, 2), frame=3)
    with pytest.raises(ValueRangeError):
        RealisticSequence("coins", degrade="bogus")
    with pytest.raises(ValueRangeError):
        RealisticSequence("coins", objects=ForegroundObjects(count=(3, 1)))
    with pytest.raises(DTypeError):
        RealisticSequence("coins", motion="fast")  # type: ignore[arg-type]
