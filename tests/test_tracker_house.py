"""Behaviours of the tracker's pieces that a plausible slip would break: each test names the slip it catches."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import skimage.data
import torch
from _handmade import FilterBankDescriptor, count_describe_calls, frame_matches

from kornia_selc import LossReason, SELCTracker, ShapeError, local_match
from kornia_selc import matching as matching_module
from kornia_selc.config import MatchConfig
from kornia_selc.maps import DenseMaps
from kornia_selc.matching import find_peaks, match_descriptors, match_maps
from kornia_selc.tracker.acceptance import JumpCheck, LocalMotionCheck
from kornia_selc.tracker.table import COLUMNS, TrackTable
from kornia_selc.verdict import match_verdict

IMAGE = skimage.data.camera()[100:340, 100:420]


def _view(dx: float = 0.0, dy: float = 0.0) -> np.ndarray:
    m = np.float32([[1, 0, dx], [0, 1, dy]])
    return cv2.warpAffine(
        IMAGE, m, (IMAGE.shape[1], IMAGE.shape[0]), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT
    )


# ------------------------------------------------------------------------------------------- the verdict
def test_verdict_names_the_first_failing_check_and_fails_nan() -> None:
    cfg = MatchConfig()
    n = 6
    conf = torch.tensor([0.99, 0.99, 0.1, 0.99, 0.99, float("nan")])
    texture = torch.tensor([0.2, 0.0, 0.2, 0.2, 0.2, 0.2])
    mutual = torch.tensor([0.1, 0.1, 0.1, cfg.mutual_threshold + 0.5, 0.1, 0.1])
    trusted = torch.tensor([True, True, True, True, False, True])
    inside = torch.ones(n, dtype=torch.bool)
    codes = match_verdict(cfg, conf, trusted, inside, texture=texture, mutual_error=mutual).tolist()
    assert [LossReason(c).name for c in codes] == [
        "NONE",
        "TEXTURELESS",
        "LOW_CONFIDENCE",
        "MUTUAL_CHECK",
        "OUT_OF_REACH",
        "LOW_CONFIDENCE",
    ]
    inconsistent = match_verdict(cfg, conf[:1], trusted[:1], inside[:1], consistent=torch.tensor([False]))
    assert int(inconsistent[0]) == int(LossReason.MUTUAL_CHECK)
    outside = match_verdict(cfg, conf[:1], trusted[:1], torch.tensor([False]))
    assert int(outside[0]) == int(LossReason.BORDER)


def test_local_match_applies_the_mutual_check_whatever_min_confidence() -> None:
    """Unrelated images: forward matches land anywhere, and a back-match rarely returns; with the confidence
    and texture checks off only the mutual check can refuse them."""
    g = torch.Generator().manual_seed(0)
    image0, image1 = torch.rand(1, 1, 96, 96, generator=g), torch.rand(1, 1, 96, 96, generator=g)
    kps = torch.rand(1, 60, 2, generator=g) * 50 + 23
    out = local_match(image0, image1, kps, FilterBankDescriptor(), min_confidence=-1.0, min_texture=0.0, levels=1)
    far = out["mutual_error"] > MatchConfig().mutual_threshold
    assert int(far.sum()) > 10
    assert not bool(out["valid"][far].any())
    assert (out["reason"][far] == int(LossReason.MUTUAL_CHECK)).all()
    assert torch.equal(out["valid"], out["reason"] == 0)


def test_local_match_checks_back_on_every_coarse_level(monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[tuple[int, bool]] = []
    real = matching_module.match_level

    def spy(level, *args, **kwargs):  # type: ignore[no-untyped-def]
        calls.append((int(level.scale), bool(args[6])))
        return real(level, *args, **kwargs)

    monkeypatch.setattr(matching_module, "match_level", spy)
    image = torch.rand(1, 1, 160, 160, generator=torch.Generator().manual_seed(1))
    local_match(image, image, torch.tensor([[[80.0, 80.0]]]), FilterBankDescriptor(), coarse="always", levels=3)
    coarse = [mutual for scale, mutual in calls if scale > 1]
    assert coarse and all(coarse)
    calls.clear()
    local_match(
        image,
        image,
        torch.tensor([[[80.0, 80.0]]]),
        FilterBankDescriptor(),
        coarse="always",
        levels=3,
        mutual_check=False,
    )
    assert not any(mutual for _, mutual in calls)


# ------------------------------------------------------------------------------------------- peaks
def test_find_peaks_suppresses_exactly_the_nms_radius() -> None:
    sim = torch.zeros(2, 11, 11)
    sim[:, 5, 5] = 1.0
    sim[0, 5, 7] = 0.5  # 2 cells away: inside radius 2
    sim[1, 5, 8] = 0.5  # 3 cells away: outside radius 2
    _, peak, second = find_peaks(sim, nms_radius=2)
    assert peak.tolist() == [1.0, 1.0]
    assert second.tolist() == [0.0, 0.5]


def test_match_maps_and_the_anchor_share_one_peak_locator() -> None:
    dense = torch.nn.functional.normalize(torch.randn(4, 8, 15, 15, generator=torch.Generator().manual_seed(2)), dim=1)
    maps = DenseMaps(dense)
    points = torch.tensor([[3.0, 4.0], [7.0, 7.0], [10.0, 2.0], [6.0, 11.0]])
    cfg = MatchConfig(temperature=0.05)
    a = match_maps(maps, points, maps, cfg, mutual=False)
    b = match_descriptors(maps.sample(points), maps, cfg)
    for key in ("points1", "confidence", "margin"):
        assert torch.equal(a[key], b[key])
    assert (b["points1"] - points).abs().max() < 0.5


# ------------------------------------------------------------------------------------------- acceptance
def test_jump_bound_scales_with_the_frames_missed() -> None:
    """A track missing for two frames may have moved three frames' worth of its velocity."""
    prev = torch.tensor([[100.0, 100.0], [150.0, 100.0], [100.0, 150.0], [150.0, 150.0], [200.0, 100.0]])
    velocity = torch.zeros(5, 2)
    velocity[0] = torch.tensor([4.0, 0.0])  # the others stand still: the frame's median motion is 0
    moved = prev.clone()
    moved[0] = prev[0] + torch.tensor([12.5, 0.0])  # 3 frames x 4 px, within 1 * 12 + 1
    check = JumpCheck(factor=1.0, margin=1.0)
    for gap, rejected in ((3.0, False), (1.0, True)):
        gaps = torch.ones(5)
        gaps[0] = gap
        out = check(frame_matches(prev, moved, gap=gaps, velocity=velocity, predicted=prev.clone()))
        assert bool(out[0]) == rejected and not bool(out[1:].any())


@pytest.mark.parametrize("min_agree", [1, 2, 3])
def test_local_motion_needs_exactly_min_agree_agreeing_neighbours(min_agree: int) -> None:
    prev = torch.tensor([[100.0, 100.0], [110.0, 100.0], [100.0, 110.0], [90.0, 100.0], [100.0, 90.0]])
    for agreeing in (min_agree - 1, min_agree):
        motion = torch.tensor([[2.0, 0.0]]).repeat(5, 1)
        motion[1 + agreeing :] = torch.tensor([-8.0, 6.0])  # the other neighbours move elsewhere
        check = LocalMotionCheck(
            threshold=1.0, neighbours=4, min_neighbours=min(3, 4), min_agree=min_agree, adaptive=0.0
        )
        ok = torch.ones(5, dtype=torch.bool)
        rejected = check(frame_matches(prev, prev + motion, ok=ok))
        assert bool(rejected[0]) == (agreeing < min_agree), (min_agree, agreeing)


# ------------------------------------------------------------------------------------------- the tracker
def test_velocity_after_a_missing_frame_is_per_frame() -> None:
    """A track found again after one missing frame moved two frames' worth: its velocity is half of that."""
    tracker = SELCTracker(
        FilterBankDescriptor(), max_points=40, redetect=False, acceptance={"geometric_check": None, "anchor": "off"}
    )
    tracker.update(_view(0.0))
    tracker.update(_view(2.0))
    black = np.zeros_like(IMAGE)
    out = tracker.update(black)
    assert bool((out.status == 3).any())  # MISSING
    out = tracker.update(_view(6.0))
    back = out.tracked
    assert int(back.sum()) > 10
    table = tracker._table  # noqa: SLF001 - the state under test
    seen = table.live & (table.missing == 0)
    assert torch.allclose(table.velocity[seen][:, 0].median(), torch.tensor(2.0), atol=0.3)


def test_reacquisition_searches_half_way_between_last_position_and_prediction(monkeypatch: pytest.MonkeyPatch) -> None:
    tracker = SELCTracker(FilterBankDescriptor(), "network", max_points=30, redetect=False)
    seen: list[tuple[torch.Tensor, torch.Tensor]] = []
    real = tracker._coarse  # noqa: SLF001

    def spy(frame, origin, centres, gap):  # type: ignore[no-untyped-def]
        seen.append((origin.clone(), centres.clone()))
        return real(frame, origin, centres, gap)

    def failing(fine):  # type: ignore[no-untyped-def]  # every fine match fails: all are re-acquired
        return torch.full_like(fine.confidence, int(LossReason.LOW_CONFIDENCE), dtype=torch.uint8)

    tracker.update(_view(0.0))
    tracker.update(_view(0.0))
    monkeypatch.setattr(tracker, "_coarse", spy)
    monkeypatch.setattr(tracker, "_verdict", failing)
    with torch.inference_mode():
        tracker._table.velocity[:] = torch.tensor([6.0, -2.0])  # noqa: SLF001 - a known prediction
    last = tracker.positions.clone()
    tracker.update(_view(0.0))
    origin, centres = seen[0]
    assert torch.allclose(origin, last)
    assert torch.allclose(centres, last + torch.tensor([3.0, -1.0]))


def test_table_columns_follow_the_tracker_and_count_their_bytes() -> None:
    tracker = SELCTracker(FilterBankDescriptor(), "network", max_points=60, diagnostics=True)  # every track described
    tracker.update(_view(0.0))
    out = tracker.update(_view(1.0))
    table = tracker._table  # noqa: SLF001
    for name in COLUMNS:
        assert getattr(table, name).shape[0] == table.slots
    assert set(table.scores) >= {"confidence", "mutual_error", "jump"}
    assert torch.equal(out.confidence[: len(table)], table.confidence[table.live])
    assert table.maps is not None and table.anchor is not None
    maps_bytes = sum(t.numel() * t.element_size() for t in table.maps.tensors())
    assert table.nbytes() > maps_bytes + table.anchor.numel() * table.anchor.element_size()


def test_table_grows_and_compacts_every_column_alike() -> None:
    table = TrackTable(torch.device("cpu"), torch.float32, anchor_dim=4)
    n = 150
    maps = DenseMaps(torch.nn.functional.normalize(torch.rand(n, 4, 8, 8), dim=1))
    positions = torch.rand(n, 2) * 100
    patches = torch.rand(n, 1, 8, 8)
    slots = table.add(torch.arange(n), positions, torch.zeros(n, 2), patches, capacity=500)
    assert slots.tolist() == list(range(n)) and table.slots > n
    assert table.maps is None and not bool(table.described[slots].any() | table.anchored[slots].any())
    table.set_anchor(slots[1::2], torch.rand(n // 2, 4))
    with pytest.raises(ShapeError, match="dimension 5"):
        table.set_anchor(slots[:1], torch.rand(1, 5))
    table.set_source(slots[::2], maps.select(slice(0, n, 2)), positions[::2])
    assert table.maps is not None and table.maps.num == table.slots
    table.confidence[slots] = torch.arange(n, dtype=torch.float32)
    table.set_scores(slots, {"jump": torch.arange(n, dtype=torch.float32)})
    keep = torch.arange(n) % 3 == 0
    table.release(slots[~keep])
    kept = table.compact_if_sparse()
    assert kept is not None and table.slots == int(keep.sum())
    assert torch.equal(table.ids, torch.arange(n)[keep])
    assert torch.equal(table.confidence, torch.arange(n, dtype=torch.float32)[keep])
    assert torch.equal(table.scores["jump"], table.confidence)
    assert torch.equal(table.described, torch.arange(n)[keep] % 2 == 0)
    assert torch.equal(table.anchored, torch.arange(n)[keep] % 2 == 1)
    assert torch.equal(torch.isnan(table.anchor).all(1), ~table.anchored)
    assert torch.equal(table.positions, positions[keep])
    assert table.birth is not None and torch.equal(table.birth, patches[keep])
    again = table.add(torch.tensor([900]), torch.zeros(1, 2), torch.zeros(1, 2), patches[:1], 500)
    assert float(table.confidence[again]) == 1.0 and not bool(table.described[again] | table.anchored[again])
    assert bool(torch.isnan(table.scores["jump"][again]))
    assert bool(torch.isnan(table.anchor[again]).all())


def test_empty_table() -> None:
    table = TrackTable(torch.device("cpu"), torch.float32)
    assert len(table) == 0 and table.nbytes() == 0 and table.compact_if_sparse() is None


# ------------------------------------------------------------------------------------------- the LK pass
def _hybrid(**kwargs: object) -> SELCTracker:
    return SELCTracker(FilterBankDescriptor(), "lk-first", max_points=80, redetect=False, **kwargs)


def test_lk_pass_follows_easy_tracks_without_the_descriptor() -> None:
    tracker = _hybrid()
    first = tracker.update(_view(0.0))
    out = tracker.update(_view(1.5, 0.5))
    tracked = out.tracked
    assert tracker.stats["lk"] >= 0.9 * int(tracked.sum()) > 50
    assert tracker.stats["described"] == 0  # no new corners, and LK followed every track it kept
    truth = first.positions[: tracked.shape[0]][tracked] + torch.tensor([1.5, 0.5])
    assert (out.positions[tracked] - truth).norm(dim=-1).median() < 0.1
    conf = out.confidence[tracked]
    assert bool(((conf > 0.75) & (conf <= 1.0)).all())  # 1 / (1 + forward-backward error <= 0.25 px)
    assert not bool(tracker._table.described[tracker._table.live].any())  # noqa: SLF001


def test_lk_pass_hands_unsure_tracks_to_the_descriptor_with_a_fresh_source_patch() -> None:
    """Frame 1 is easy (LK keeps the tracks, so their maps are stale); frame 2 is noisy: the tracks LK is unsure
    of go through the descriptor, which needs a source patch cut in frame 1 around their frame-1 position.
    (Frame 2 is blurred and its contrast halved: LK's forward-backward check fails on most tracks.)"""
    tracker = _hybrid(min_confidence=0.5, acceptance={"geometric_check": None})
    first = tracker.update(_view(0.0))
    tracker.update(_view(2.0, 0.0))
    hard = cv2.GaussianBlur(_view(4.0, 1.0), (0, 0), 2.0)
    out = tracker.update((hard * 0.5 + 60).astype(np.uint8))
    stats = tracker.stats
    tracked = out.tracked
    network = int(tracked.sum()) - stats["lk"]
    assert network > 10 and stats["described"] >= 2 * network
    truth = first.positions[: tracked.shape[0]][tracked] + torch.tensor([4.0, 1.0])
    err = (out.positions[tracked] - truth).norm(dim=-1)
    assert float(err.median()) < 0.6 and float((err < 2.0).float().mean()) > 0.9


def test_new_tracks_are_described_when_the_network_first_needs_them_with_their_birth_anchor() -> None:
    """The corners of frame 0 are not described while LK follows them (frame 1); on frame 2 the unsure ones go
    to the network, which describes their birth patches then, in that frame's one descriptor call: their anchors
    are the descriptors of frame 0 at their first positions, not of a later frame."""
    tracker = _hybrid(min_confidence=0.5, acceptance={"geometric_check": None})
    calls = count_describe_calls(tracker)
    first = tracker.update(_view(0.0))
    table = tracker._table  # noqa: SLF001
    assert calls == [] and tracker.stats["described"] == 0  # frame 0: corners only
    tracker.update(_view(2.0, 0.0))
    followed = tracker.stats["lk"]
    assert followed > 50 and int(table.anchored[table.live].sum()) <= len(table) - followed
    before = len(calls)
    hard = cv2.GaussianBlur(_view(4.0, 1.0), (0, 0), 2.0)
    tracker.update((hard * 0.5 + 60).astype(np.uint8))
    anchored = (table.anchored & table.live).nonzero().squeeze(1)
    assert anchored.numel() > 10 + len(table) - followed and sum(calls[before:]) == tracker.stats["described"]
    assert bool(torch.isnan(table.anchor[table.live & ~table.anchored]).all())
    level = tracker.pyramid.fine  # type: ignore[union-attr]
    image0 = torch.from_numpy(_view(0.0)).float()[None, None] / 255.0
    slots = table.ids[anchored]  # ids are the slots' first-frame order
    patches = level.extract(image0, first.positions[slots][None])[0]
    expected = tracker._desc.describe(patches).sample(torch.full((len(slots), 2), level.centre))  # noqa: SLF001
    assert torch.allclose(table.anchor[anchored], expected, atol=1e-5)


def test_lk_pass_is_on_by_default_and_the_network_preset_describes_every_track() -> None:
    tracker = SELCTracker(FilterBankDescriptor(), max_points=40, redetect=False)
    tracker.update(_view(0.0))
    tracker.update(_view(1.0))
    # LK follows the easy tracks; the refresh describes about a quarter of them (and their first frame's patch)
    assert tracker.stats["lk"] >= 0.9 * tracker.stats["tracked"] > 20
    assert tracker.stats["described"] < 0.8 * tracker.stats["tracked"]
    network = SELCTracker(FilterBankDescriptor(), "network", max_points=40, redetect=False)
    network.update(_view(0.0))
    network.update(_view(1.0))
    assert network.stats["lk"] == 0 and network.stats["described"] >= network.stats["tracked"] > 20


def test_lk_pass_tracks_that_go_missing_come_back_from_the_frame_they_were_seen_in() -> None:
    """Frame 1: LK follows every track (no maps of frame 1). Frame 2 is black: every track goes missing and keeps
    a patch of frame 1 as its source. Frame 3: the tracks come back at the right place (no anchor, which would
    hide a wrong source position by pulling the track back onto its first descriptor)."""
    tracker = _hybrid(acceptance={"anchor": "off"})
    first = tracker.update(_view(0.0))
    tracker.update(_view(2.0, 0.0))
    assert tracker.stats["lk"] > 50
    missing = tracker.update(np.zeros_like(IMAGE))
    assert int((missing.status == 3).sum()) > 50
    out = tracker.update(_view(6.0, 0.0))
    back = out.tracked
    assert int(back.sum()) > 0.8 * int(first.new.sum())
    truth = first.positions[: back.shape[0]][back] + torch.tensor([6.0, 0.0])
    assert float((out.positions[back] - truth).norm(dim=-1).median()) < 0.5


def test_lk_pass_refresh_through_the_anchor_describes_a_quarter_of_the_tracks_per_frame() -> None:
    tracker = SELCTracker(
        FilterBankDescriptor(), "hybrid", max_points=80, redetect=False, lk_pass={"refresh_by": "anchor"}
    )
    assert tracker.config.lk_pass.refresh == 4
    first = tracker.update(_view(0.0))
    described = []
    for k in range(1, 9):
        tracker.update(_view(0.5 * k))
        stats = tracker.stats
        assert stats["tracked"] > 50 and stats["lk"] >= stats["tracked"] - 2
        described.append(stats["described"] - 3 * (stats["tracked"] - stats["lk"]))  # less the unsure ones' patches
    n = int(first.new.sum())
    # staggered by id: a quarter of the tracks per frame, one patch each (its anchor is looked for around LK's
    # result); in the first round also the birth patch each, which gives the anchor
    assert all(0.4 * n <= d <= 0.6 * n for d in described[:4]), (n, described)
    assert all(0.2 * n <= d <= 0.3 * n for d in described[4:]), (n, described)


def test_lk_pass_refresh_by_photometric_step_is_the_default_and_checked() -> None:
    from kornia_selc import LKPassConfig, ValueRangeError

    assert LKPassConfig().refresh_by == "photometric"
    with pytest.raises(ValueRangeError, match="lk_pass.refresh_by"):
        LKPassConfig(refresh_by="network")


def test_lk_pass_refresh_by_the_photometric_step_describes_no_track_it_pulls_back() -> None:
    """The default refresh takes the photometric step: the tracks LK follows surely are not described."""
    tracker = SELCTracker(FilterBankDescriptor(), max_points=80, redetect=False)
    tracker.update(_view(0.0))
    for k in range(1, 9):
        tracker.update(_view(0.5 * k))
        stats = tracker.stats
        assert stats["tracked"] > 50 and stats["lk"] >= stats["tracked"] - 2
        assert stats["described"] <= 3 * (stats["tracked"] - stats["lk"]), stats  # the unsure ones' patches only


def _drifted(drift: float, refresh: int = 1, frames: int = 1, **kwargs: object) -> tuple[torch.Tensor, SELCTracker]:
    """Every track is pushed ``drift`` px off after frame 1; the errors of the tracked ones ``frames`` frames
    later (``lk-first`` with ``lk_pass.refresh=refresh``; ``lk_pass`` settings in ``kwargs["lk_pass"]``)."""
    lk_pass = {"refresh": refresh, **kwargs.pop("lk_pass", {})}  # type: ignore[dict-item]
    tracker = SELCTracker(FilterBankDescriptor(), "lk-first", max_points=60, redetect=False, lk_pass=lk_pass, **kwargs)
    first = tracker.update(_view(0.0))
    tracker.update(_view(1.0))
    with torch.inference_mode():
        tracker._table.positions += torch.tensor([drift, 0.0])  # noqa: SLF001 - a drift of known size
    for k in range(frames):
        out = tracker.update(_view(2.0 + k))
    tracked = out.tracked
    assert int(tracked.sum()) > 30
    truth = first.positions[: tracked.shape[0]][tracked] + torch.tensor([1.0 + frames, 0.0])
    return (out.positions[tracked] - truth).norm(dim=-1), tracker


def _refresh_errors(refresh: int, **kwargs: object) -> torch.Tensor:
    """A drift of 1.5 px, refreshed through the anchor (``lk_pass.refresh_by="anchor"``): the errors in frame 2."""
    return _drifted(1.5, refresh, lk_pass={"refresh_by": "anchor"}, **kwargs)[0]


def test_photometric_refresh_pulls_a_small_drift_back_without_the_descriptor() -> None:
    err, tracker = _drifted(0.6)
    assert float(err.quantile(0.9)) < 0.02, err
    assert tracker.stats["described"] <= 3 * (tracker.stats["tracked"] - tracker.stats["lk"]), tracker.stats
    kept, _ = _drifted(0.6, refresh=0)  # without the refresh LK keeps the drift
    assert float(kept.median()) > 0.5, kept


def test_refused_photometric_refresh_goes_through_the_anchor_at_the_next_frame() -> None:
    """A drift of 1.5 px is beyond the photometric step's ``max_shift`` (1 px): the step is refused, the tracks
    keep LK's position and are marked; at the next frame they are described and move onto their anchors."""
    err, tracker = _drifted(1.5)
    assert float(err.median()) > 1.2, err
    table = tracker._table  # noqa: SLF001
    marked = int((table.refresh_due & table.live).sum())
    assert marked > 30, marked
    err, tracker = _drifted(1.5, frames=2)
    assert float(err.quantile(0.9)) < 0.01, err
    assert tracker.stats["described"] >= marked - 5 and not bool(tracker._table.refresh_due.any())  # noqa: SLF001


@pytest.mark.parametrize("refresh", [0, 1])
def test_lk_pass_refresh_moves_a_drifted_track_back_onto_its_anchor(refresh: int) -> None:
    """LK follows the wrong point; the refresh finds the anchor and moves back."""
    err = float(_refresh_errors(refresh).median())
    assert (err < 0.4) if refresh else (err > 1.2), err


def test_refreshed_tracks_take_the_photometric_step_to_their_first_window() -> None:
    """A refreshed track moves onto its anchor's peak, then the photometric step refines it against its first
    frame's window: finer than the peak alone."""
    refined, peak_only = _refresh_errors(1), _refresh_errors(1, photometric={"window": None})
    assert float(refined.quantile(0.9)) < 0.01, refined
    assert float(peak_only.median()) > 0.02, peak_only


def test_default_tracker_keeps_its_tracks_through_a_light_step_that_breaks_lk() -> None:
    """The exposure halves between two frames: LK's forward-backward check refuses most steps (or LK follows the
    wrong point), the pass hands those tracks to the descriptor, which standardises each patch, so the tracker
    keeps them where the LK front end loses them."""
    from kornia_selc import SELCDescriptor, default_weights_path
    from kornia_selc.eval.lk_frontend import LKTracker
    from kornia_selc.tracker import TrackerOutput

    if not default_weights_path().is_file():
        pytest.skip("no shipped weights")
    frames = [_view(0.0), _view(2.0), np.rint(_view(4.0) * 0.5).astype(np.uint8)]
    tracker = SELCTracker(SELCDescriptor.from_pretrained(), max_points=60, redetect=False)
    first = tracker.update(frames[0])
    lk = LKTracker(max_points=60, points=first.positions[first.new], redetect=False)
    lk.update(frames[0])
    for frame in frames[1:]:
        out, lk_out = tracker.update(frame), lk.update(frame)

    start = dict(zip(first.ids.tolist(), first.positions.tolist()))  # both trackers number the points alike

    def right(o: TrackerOutput) -> int:
        kept = o.tracked
        truth = torch.tensor([start[i] for i in o.ids[kept].tolist()]) + torch.tensor([4.0, 0.0])
        return int(((o.positions[kept] - truth).norm(dim=-1) < 1.0).sum())

    n = len(start)
    assert tracker.stats["lk"] < 0.5 * n  # LK is unsure of most steps into the darker frame
    assert right(out) >= 0.9 * n
    assert right(lk_out) <= 0.3 * n


def test_lk_pass_settings_are_checked() -> None:
    from kornia_selc import LKPassConfig, ValueRangeError

    with pytest.raises(ValueRangeError, match="lk_pass.fb"):
        SELCTracker(FilterBankDescriptor(), lk_pass={"enabled": True, "fb": -1.0})
    with pytest.raises(ValueRangeError, match="lk_pass.refresh"):
        LKPassConfig(refresh=-2)
    with pytest.raises(ValueRangeError, match="lk_pass.window"):
        LKPassConfig(window=1)


def test_lk_pass_from_the_command_line() -> None:
    import argparse

    from kornia_selc.config import add_config_arguments, config_from_args
    from kornia_selc.tracker import LKPassConfig, TrackerConfig

    parser = argparse.ArgumentParser()
    add_config_arguments(parser, TrackerConfig)
    cfg = config_from_args(TrackerConfig, parser.parse_args(["--preset", "lk-first", "--lk-pass.refresh", "3"]))
    assert cfg.lk_pass.enabled and cfg.lk_pass.refresh == 3 and cfg.lk_pass.fb == 0.25
    cfg = config_from_args(TrackerConfig, parser.parse_args(["--lk-pass.refresh", "0", "--lk-pass.min-ncc", "0.9"]))
    assert cfg.lk_pass.enabled and cfg.lk_pass.min_ncc == 0.9 and cfg.lk_pass.refresh == 0
    assert config_from_args(TrackerConfig, parser.parse_args([])).lk_pass == LKPassConfig(enabled=True, refresh=4)
    assert not config_from_args(TrackerConfig, parser.parse_args(["--preset", "network"])).lk_pass.enabled
    assert not config_from_args(TrackerConfig, parser.parse_args(["--lk-pass.enabled", "false"])).lk_pass.enabled


def test_a_missing_track_is_searched_with_its_last_view() -> None:
    # frame 1 hides the scene (every track goes missing); frame 2 shows it again, 18 px further than the fine
    # level reaches: the coarse level finds a track from its patch of frame 0, where it was last seen, not
    # from the flat frame that did not show it
    tracker = SELCTracker(FilterBankDescriptor(), "network", max_points=40, redetect=False)
    first = tracker.update(_view(0.0))
    tracker.update(np.full_like(IMAGE, 128))
    assert int(tracker.stats["missing"]) == int(first.new.sum())
    assert len(tracker._seen) == 2  # noqa: SLF001 - frame 0 is kept while a track was last seen in it
    with torch.inference_mode():
        tracker._table.velocity[:] = 0.0  # noqa: SLF001 - no motion to predict: the coarse level must find it
    out = tracker.update(_view(18.0, 0.0))
    found = out.tracked
    assert int(found.sum()) >= 0.6 * int(first.new.sum())
    truth = dict(zip(first.ids.tolist(), (first.positions + torch.tensor([18.0, 0.0])).unbind(0)))
    error = torch.stack([(p - truth[int(i)]).norm() for i, p in zip(out.ids[found], out.positions[found])])
    assert float(error.median()) < 1.0
    tracker.update(_view(18.0, 0.0))
    assert len(tracker._seen) == 1 + int(tracker._table.missing[tracker._table.live].max())  # noqa: SLF001


def test_coarse_sources_from_several_frames_stay_with_their_tracks() -> None:
    # one coarse pass over tracks last seen in two different frames matches each from its own frame, as it
    # would alone: the sources of both frames go into one descriptor call in the rows' order
    tracker = SELCTracker(FilterBankDescriptor(), "network", max_points=20, redetect=False)
    origin = tracker.update(_view(0.0)).positions
    with torch.inference_mode():
        older, previous, current = (tracker._frame(_view(dx)) for dx in (0.0, 5.0, 10.0))  # noqa: SLF001
        tracker._seen = [older, previous]  # noqa: SLF001 - a track missing for one frame was seen in ``older``
        gap = torch.arange(origin.shape[0]) % 2
        centres = origin + 7.0
        mixed = tracker._coarse(current, origin, centres, gap)  # noqa: SLF001
        for g, shift in ((0, 5.0), (1, 10.0)):  # the content moved by 5 px since ``previous``, 10 since ``older``
            rows = (gap == g).nonzero().squeeze(1)
            alone = tracker._coarse(current, origin[rows], centres[rows], gap[rows])  # noqa: SLF001
            torch.testing.assert_close(mixed[rows], alone, atol=1e-3, rtol=0)
            assert float((mixed[rows] - origin[rows] - torch.tensor([shift, 0.0])).norm(dim=-1).median()) < 1.5
