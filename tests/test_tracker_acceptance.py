"""Why tracks end: each loss reason from a constructed case; black, noise and cut frames; the acceptance parts."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import skimage.data
import torch
from _handmade import FilterBankDescriptor, frame_matches

from kornia_selc import SELCDescriptor, default_weights_path
from kornia_selc.backends import make_backend
from kornia_selc.pyramid import SearchLevel
from kornia_selc.tracker import AcceptanceConfig, LossReason, SELCTracker, TrackerConfig, TrackerOutput
from kornia_selc.tracker.acceptance import AnchorCheck, JumpCheck, LocalMotionCheck

_CAMERA = skimage.data.camera()
_COFFEE = cv2.cvtColor(skimage.data.coffee(), cv2.COLOR_RGB2GRAY)[50:290, 100:420]


def view(dx: int = 0, dy: int = 0) -> np.ndarray:
    """A 240x320 window of the camera photo whose content is moved by (dx, dy) pixels."""
    return np.ascontiguousarray(_CAMERA[100 - dy : 340 - dy, 100 - dx : 420 - dx])


def _follow(tracker: SELCTracker, frames: list[np.ndarray]) -> list[TrackerOutput]:
    return [tracker.update(f) for f in frames]


def _reasons(out: TrackerOutput) -> dict[str, int]:
    return out.reason_counts()


def _old_tracked(before: TrackerOutput, after: TrackerOutput) -> int:
    old = set(before.ids[before.alive].tolist())
    return sum(1 for i, s in zip(after.ids.tolist(), after.tracked.tolist()) if s and i in old)


def test_black_frame_ends_every_track_as_textureless() -> None:
    tracker = SELCTracker(FilterBankDescriptor(), max_points=40, max_missing=0)
    first, _ = _follow(tracker, [view(), view(1)])
    out = tracker.update(np.zeros_like(view()))
    assert int(out.tracked.sum()) == 0 and int(out.new.sum()) == 0
    assert _reasons(out) == {"TEXTURELESS": int(out.lost.sum())} and int(out.lost.sum()) >= 35


def test_missing_tracks_come_back_after_a_black_frame_or_end_after_max_missing() -> None:
    tracker = SELCTracker(FilterBankDescriptor(), max_points=40)  # max_missing=2
    before = _follow(tracker, [view(), view(1)])[-1]
    black = tracker.update(np.zeros_like(view()))
    # not one track is seen in the black frame (each is a MISSING row), none ends, none is born
    assert int(black.alive.sum()) == 0 and int(black.lost.sum()) == 0 and len(black) == tracker.num_tracks == 40
    assert tracker.stats["missing"] == int(black.missing.sum()) >= 35
    back = tracker.update(view(3))  # the scene returns, moved on by 2 px
    start = dict(zip(before.ids.tolist(), before.positions.numpy()))
    err = [
        np.linalg.norm(p - start[i] - [2, 0])
        for i, p, s in zip(back.ids.tolist(), back.positions.numpy(), back.tracked.tolist())
        if s and i in start
    ]
    assert len(err) >= 30 and max(err) < 0.5  # the same ids, at the right place
    # three black frames in a row: the tracks end in the third, with the reason of their last failure
    outs = _follow(tracker, [np.zeros_like(view())] * 3)
    assert [int(o.alive.sum()) for o in outs[:2]] == [0, 0] and int(outs[2].tracked.sum()) == 0
    assert _reasons(outs[2]) == {"TEXTURELESS": int(outs[2].lost.sum())} and int(outs[2].lost.sum()) >= 30
    assert tracker.num_tracks == 0


def test_scene_cut_ends_the_old_tracks_for_their_own_reasons() -> None:
    tracker = SELCTracker(FilterBankDescriptor(), max_points=60, max_missing=0)
    before = _follow(tracker, [view(), view(1)])[-1]
    out = tracker.update(_COFFEE)
    reasons = _reasons(out)
    assert _old_tracked(before, out) == 0
    assert reasons.get("LOW_CONFIDENCE", 0) >= 10 and reasons.get("MUTUAL_CHECK", 0) >= 5
    permissive = SELCTracker(FilterBankDescriptor(), max_points=60, min_confidence=-1.0, max_missing=0)
    _follow(permissive, [view(), view(1)])
    assert _reasons(permissive.update(_COFFEE)).get("MUTUAL_CHECK", 0) >= 20


def test_pure_noise_frame_keeps_no_track() -> None:
    rng = np.random.default_rng(0)
    noise = rng.integers(0, 256, view().shape, dtype=np.uint8)
    for descriptor in (FilterBankDescriptor(), SELCDescriptor()):
        tracker = SELCTracker(descriptor, max_points=80, redetect=False)
        before = _follow(tracker, [view(), view(1)])[-1]
        out = tracker.update(noise)
        assert _old_tracked(before, out) == 0


@pytest.mark.skipif(not default_weights_path().is_file(), reason="no shipped weights")
def test_shipped_weights_keep_no_track_on_black_noise_or_cut_frames() -> None:
    rng = np.random.default_rng(1)
    for bad in (np.zeros_like(view()), rng.integers(0, 256, view().shape, dtype=np.uint8), _COFFEE):
        tracker = SELCTracker(max_points=150)
        before = _follow(tracker, [view(), view(2, 1), view(4, 2)])[-1]
        out = tracker.update(bad)
        assert _old_tracked(before, out) == 0


def test_out_of_reach_and_jump() -> None:
    fine = SELCTracker(
        FilterBankDescriptor(), max_points=40, levels=1, min_confidence=-1.0, mutual_threshold=50.0, max_missing=0
    )
    out = _follow(fine, [view(), view(20)])[-1]  # 20 px: beyond the fine level's 12 px
    assert _reasons(out).get("OUT_OF_REACH", 0) >= 0.5 * int(out.lost.sum()) > 0
    # the whole frame moves 20 px: no track jumps (the expected motion is the frame's)
    out = _follow(SELCTracker(FilterBankDescriptor(), max_points=40, motion_model="none"), [view(), view(20)])[-1]
    assert int(out.tracked.sum()) >= 25
    # a still frame, then half of it moves 20 px: those tracks jump (3 * 0 + 8 px allowed)
    part = view().copy()
    part[:, 220:] = view(20)[:, 220:]  # a third of the frame
    jumps = SELCTracker(FilterBankDescriptor(), max_points=60, motion_model="none", max_missing=0)
    out = _follow(jumps, [view(), view(), part])[-1]
    moved = out.positions[:, 0] > 220 + 20
    assert _reasons(out).get("JUMP", 0) >= 10 and not bool((out.tracked & moved).any())


def test_border() -> None:
    tracker = SELCTracker(FilterBankDescriptor(), max_points=60, redetect=False)
    outs = _follow(tracker, [view(12 * t) for t in range(6)])
    start = outs[0].positions
    near_edge = int((start[:, 0] > 320 - 60).sum())  # these leave the image within 5 frames
    counts = sum(_reasons(o).get("BORDER", 0) for o in outs[1:])
    assert near_edge >= 4 and counts >= near_edge - 2
    assert not any(bool((o.tracked & (o.positions[:, 0] > 319)).any()) for o in outs)  # never reported outside


def test_velocity_reversal_keeps_the_tracks() -> None:
    tracker = SELCTracker(FilterBankDescriptor(), max_points=40, redetect=False)
    xs = [0, 7, 14, 21, 14, 7, 0]  # 7 px per frame, then back
    outs = _follow(tracker, [view(x) for x in xs])
    start = dict(zip(outs[0].ids.tolist(), outs[0].positions.numpy()))
    last = outs[-1]
    alive = [i for i, s in zip(last.ids.tolist(), last.tracked.tolist()) if s]
    assert len(alive) >= 0.85 * len(start)
    rows = dict(zip(last.ids.tolist(), last.positions.numpy()))
    assert max(np.linalg.norm(rows[i] - start[i]) for i in alive) < 0.5




def test_local_motion_keeps_independent_motion_and_rejects_outliers() -> None:
    ys, xs = torch.meshgrid(torch.arange(20.0, 220.0, 20.0), torch.arange(20.0, 300.0, 20.0), indexing="ij")
    prev = torch.stack([xs.flatten(), ys.flatten()], dim=1)
    motion = torch.tensor([3.0, 0.0]).expand_as(prev).clone()
    box = (prev[:, 0] > 200) & (prev[:, 1] > 120)  # an object moving on its own
    motion[box] = torch.tensor([-6.0, 4.0])
    outlier = 40
    motion[outlier] = torch.tensor([3.0, 9.0])
    check = LocalMotionCheck(threshold=1.5)
    rejected = check(frame_matches(prev, prev + motion))
    assert rejected.nonzero().flatten().tolist() == [outlier]
    assert bool(box.any()) and not bool(rejected[box].any())
    # a neighbourhood where almost every match failed gives no support to the rest
    ok = torch.zeros(prev.shape[0], dtype=torch.bool)
    ok[[5, 77]] = True
    assert check(frame_matches(prev, prev + motion, ok=ok))[[5, 77]].all()


def test_jump_bound_follows_the_expected_motion() -> None:
    prev = torch.zeros(7, 2)
    positions = torch.zeros(7, 2)
    positions[:3, 0] = torch.tensor([9.0, 30.0, 40.0])
    velocity = torch.zeros(7, 2)
    velocity[1:3, 0] = 10.0  # allowed: 8, 38, 38 px; the frame's median displacement is 0
    rejected = JumpCheck(3.0, 8.0)(frame_matches(prev, positions, velocity=velocity))
    assert rejected.tolist() == [True, False, True, False, False, False, False]
    positions[3:, 0] = 12.0  # the frame moves 12 px: 3 * 12 + 8 = 44 px allowed
    assert not bool(JumpCheck(3.0, 8.0)(frame_matches(prev, positions, velocity=velocity)).any())


def test_anchor_check_rejects_drift_and_corrects_small_errors() -> None:
    image = torch.from_numpy(view()).float()[None, None] / 255
    level = SearchLevel(32)
    net = make_backend(FilterBankDescriptor(), "eager")
    centres = torch.tensor([[120.0, 100.0], [200.0, 150.0]])
    maps = net.describe(level.extract(image, centres[None])[0])
    anchor = maps.sample(torch.full((2, 2), 16.0))  # the descriptors at the patch centres
    positions = centres + torch.tensor([[0.8, 0.0], [6.0, 0.0]])  # 0.8 px off, 6 px off
    m = frame_matches(centres, positions, maps=maps, centres=centres, anchor=anchor, level=level)
    rejected = AnchorCheck(TrackerConfig(acceptance=AcceptanceConfig(anchor_threshold=2.0)), correct=True)(m)
    assert rejected.tolist() == [False, True]
    torch.testing.assert_close(m.positions[0], centres[0], atol=0.05, rtol=0)
    assert bool((m.scores["anchor_similarity"] > 0.9).all())


def test_anchor_check_uses_the_peaks_the_matching_found_with_its_settings(monkeypatch: pytest.MonkeyPatch) -> None:
    image = torch.from_numpy(view()).float()[None, None] / 255
    level = SearchLevel(32)
    net = make_backend(FilterBankDescriptor(), "eager")
    centres = torch.tensor([[120.0, 100.0], [200.0, 150.0]])
    maps = net.describe(level.extract(image, centres[None])[0])
    anchor = maps.sample(torch.full((2, 2), 16.0))
    positions = centres + torch.tensor([[0.8, 0.0], [6.0, 0.0]])
    cfg = TrackerConfig(acceptance=AcceptanceConfig(anchor_threshold=2.0))
    check = AnchorCheck(cfg, correct=True)
    peaks = check.peaks(maps, anchor, centres, level)

    def fields() -> dict[str, object]:
        return dict(maps=maps, centres=centres, anchor=anchor, level=level)

    fresh = frame_matches(centres, positions.clone(), **fields())
    expected = check(fresh)
    searches: list[int] = []
    locate = AnchorCheck.locate

    def counted(self: AnchorCheck, *args: object) -> object:
        searches.append(1)
        return locate(self, *args)  # type: ignore[arg-type]

    monkeypatch.setattr(AnchorCheck, "locate", counted)
    given = frame_matches(centres, positions.clone(), anchor_peaks=peaks, **fields())
    assert torch.equal(check(given), expected) and torch.equal(given.positions, fresh.positions)
    assert not searches  # the same settings: no second search
    # peaks found with other settings (another temperature moves the sub-pixel peak) are searched again
    other = AnchorCheck(TrackerConfig(temperature=0.5), correct=True).peaks(maps, anchor, centres, level)
    searches.clear()
    again = frame_matches(centres, positions.clone(), anchor_peaks=other, **fields())
    assert torch.equal(check(again), expected) and torch.equal(again.positions, fresh.positions)
    assert searches == [1]


def test_tracker_searches_the_anchors_once_per_frame(monkeypatch: pytest.MonkeyPatch) -> None:
    import kornia_selc.tracker.acceptance as acceptance

    searches: list[int] = []
    run_locate = acceptance.run_locate

    def counted(*args: object, **kwargs: object) -> object:
        searches.append(1)
        return run_locate(*args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(acceptance, "run_locate", counted)
    tracker = SELCTracker(SELCDescriptor.from_pretrained(), "network", max_points=60, backend="eager")
    frames = [view(2 * i, i) for i in range(4)]
    tracker.update(frames[0])
    for frame in frames[1:]:
        searches.clear()
        tracker.update(frame)
        # every track is matched by the network (preset network): one search for the re-acquisition and the check
        assert searches == [1]


def test_every_reason_has_a_name() -> None:
    assert [r.name for r in LossReason][1:] == [
        "TEXTURELESS",
        "LOW_CONFIDENCE",
        "MUTUAL_CHECK",
        "OUT_OF_REACH",
        "JUMP",
        "ANCHOR_DRIFT",
        "GEOMETRY",
        "BORDER",
    ]


def test_diagnostics_and_stats() -> None:
    tracker = SELCTracker(FilterBankDescriptor(), max_points=30, diagnostics=True, max_missing=0)
    out = _follow(tracker, [view(), view(1), np.zeros_like(view())])[1]
    d = out.diagnostics
    assert d is not None and {"confidence", "mutual_error", "texture", "jump", "anchor_similarity"} <= set(d)
    assert all(v.shape == (len(out),) for v in d.values())
    assert bool(torch.isfinite(d["confidence"][out.tracked]).all()) and bool(
        torch.isnan(d["confidence"][out.new]).all()
    )
    assert tracker.stats["lost_reasons"] == {"TEXTURELESS": tracker.stats["lost"]}
