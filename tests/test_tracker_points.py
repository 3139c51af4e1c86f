"""SELCTracker: the caller's start points, MISSING rows, scene cuts and updates from several threads."""

from __future__ import annotations

import threading

import cv2
import numpy as np
import pytest
import skimage.data
import torch
from _handmade import FilterBankDescriptor

from kornia_selc import DeviceError, DTypeError, SELCDescriptor, ShapeError, ValueRangeError
from kornia_selc.tracker import LossReason, SELCTracker, TrackStatus

TRACKED, NEW, LOST, MISSING = (int(TrackStatus[name]) for name in ("TRACKED", "NEW", "LOST", "MISSING"))

_CAMERA = skimage.data.camera()


def view(dx: int = 0, dy: int = 0) -> np.ndarray:
    """A 240x320 window of the camera photo whose content is moved by (dx, dy) pixels (no wrap-around)."""
    return np.ascontiguousarray(_CAMERA[100 - dy : 340 - dy, 100 - dx : 420 - dx])


@pytest.fixture(scope="module")
def shipped() -> SELCDescriptor:
    return SELCDescriptor.from_pretrained()


def _own_corners(image: np.ndarray, n: int) -> np.ndarray:
    """A VIO front end's own corners: OpenCV's Shi-Tomasi, refined to sub-pixel positions."""
    corners = cv2.goodFeaturesToTrack(image, n, 0.01, 15, blockSize=5)
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 30, 0.01)
    return cv2.cornerSubPix(image, corners, (5, 5), (-1, -1), criteria).reshape(-1, 2).astype(np.float64)


def test_user_points_are_tracked_to_the_truth_under_their_ids(shipped: SELCDescriptor) -> None:
    image = view()
    points = _own_corners(image, 40)
    tracker = SELCTracker(shipped, max_points=100, redetect=False)
    first = tracker.update(image, points=points[None])  # (1,N,2) numpy
    ids = tracker.point_ids
    assert ids.tolist() == list(range(40))  # every point started, ids in the points' order
    rows = {i: k for k, i in enumerate(first.ids.tolist())}
    assert sorted(rows) == ids.tolist() and bool(first.new.all()) and len(first) == 40  # no corner of its own
    np.testing.assert_allclose(first.positions[[rows[i] for i in ids.tolist()]].numpy(), points, atol=1e-4)
    for step, (dx, dy) in enumerate([(2, 1), (4, 2), (6, 3)], start=1):
        out = tracker.update(view(dx, dy))
        assert tracker.point_ids.numel() == 0  # no points given in this call
        tracked = out.tracked
        assert int(tracked.sum()) >= 38 and set(out.ids.tolist()) <= set(ids.tolist())  # ids stable, none new
        at = {i: p for i, p in zip(out.ids[tracked].tolist(), out.positions[tracked].numpy())}
        err = np.array([np.linalg.norm(at[i] - (points[i] + (dx, dy))) for i in at])
        assert err.max() < 0.5, (step, err.max())


def test_user_points_beside_the_trackers_own_corners() -> None:
    tracker = SELCTracker(FilterBankDescriptor(), max_points=50, min_distance=12.0)
    image = view()
    tracker.update(image)
    given = torch.tensor([[60.5, 70.25], [61.0, 70.0], [-1.0, 20.0], [319.5, 10.0]])
    out = tracker.update(view(1), points=given)
    # two points inside the image start (also closer to each other than min_distance), two outside do not
    started = tracker.point_ids
    assert started[2:].tolist() == [-1, -1] and started[0] >= 50 and started[1] == started[0] + 1
    new = dict(zip(out.ids[out.new].tolist(), out.positions[out.new].tolist()))
    assert new[int(started[0])] == [60.5, 70.25] and new[int(started[1])] == [61.0, 70.0]
    assert tracker.stats["new_points"] == 2
    # the tracker's own new corners keep min_distance from the caller's points
    own = torch.tensor([p for i, p in new.items() if i not in started.tolist()]).reshape(-1, 2)
    if own.numel():
        assert float(torch.cdist(own, given[:2]).min()) >= 12.0 - 0.75
    # ids are unique; N = 0 starts none
    assert len(set(out.ids.tolist())) == len(out)
    again = tracker.update(view(2), points=torch.zeros(0, 2))
    assert tracker.point_ids.numel() == 0 and len(set(again.ids.tolist())) == len(again)


def test_user_points_input_checks() -> None:
    tracker = SELCTracker(FilterBankDescriptor(), max_points=10, border=4)
    image = view()
    for bad, error, match in [
        (np.zeros((3, 3)), ShapeError, r"points must have shape \(N,2\) or \(1,N,2\)"),
        (torch.zeros(2, 3, 2), ShapeError, "points"),
        (np.zeros((3, 2), np.int64), DTypeError, "points must be a floating point array"),
        (torch.zeros(3, 2, dtype=torch.long), DTypeError, "points"),
        ([[1.0, 2.0]], DTypeError, "points"),
        (np.array([[10.0, 10.0], [np.nan, 5.0]]), ValueRangeError, "points must be finite, row 1"),
        (torch.tensor([[10.0, float("inf")]]), ValueRangeError, "points must be finite"),
        (torch.zeros(3, 2, device="meta"), DeviceError, "points is on the 'meta' device"),
    ]:
        with pytest.raises(error, match=match):
            tracker.update(image, points=bad)
    assert tracker.frame_index == -1 and tracker.num_tracks == 0  # a refused call changes nothing
    # border: a point closer than `border` pixels to the edge is not started
    tracker.update(image, points=np.array([[3.0, 50.0], [4.0, 50.0], [315.0, 235.0], [316.0, 200.0]], np.float32))
    assert tracker.point_ids.tolist()[0] == -1 and tracker.point_ids.tolist()[1:3] == [0, 1]
    assert tracker.point_ids.tolist()[3] == -1


def test_redetect_off_starts_only_the_given_points_and_none_gives_none() -> None:
    tracker = SELCTracker(FilterBankDescriptor(), max_points=30, redetect=False)
    out = tracker.update(view(), points=torch.zeros(0, 2))
    assert len(out) == 0 and tracker.num_tracks == 0
    out = tracker.update(view(1), points=torch.tensor([[100.0, 100.0]]))
    assert out.ids.tolist() == [0] and out.status.tolist() == [NEW]


def test_missing_rows_report_the_search_and_come_back_under_their_id() -> None:
    tracker = SELCTracker(FilterBankDescriptor(), max_points=60, max_missing=2)
    tracker.update(view())
    prev = tracker.update(view(1))
    occluded = view(2).copy()
    occluded[:, 150:] = 128  # the right half is covered by a flat board for one frame
    out = tracker.update(occluded)
    before = dict(zip(prev.ids.tolist(), prev.positions.numpy()))
    covered = {i for i, p in before.items() if p[0] > 150 + 16}
    row = {i: k for k, i in enumerate(out.ids.tolist())}
    missing = out.missing
    assert covered and all(out.status[row[i]] == MISSING for i in covered)
    # a MISSING row: searched for at its prediction (last position + last motion of 1 px, as measured: LK's
    # within 0.1 px), no confidence, the reason of the failed check, not alive; the counts agree with the rows
    for i in covered:
        k = row[i]
        np.testing.assert_allclose(out.positions[k].numpy(), before[i] + (1.0, 0.0), atol=0.1)
        assert torch.isnan(out.confidence[k]) and int(out.reason[k]) == int(LossReason.TEXTURELESS)
    assert not bool((out.alive & missing).any()) and bool((out.reason[out.alive] == 0).all())
    assert tracker.stats["missing"] == int(missing.sum()) == len(out) - int(out.alive.sum()) - int(out.lost.sum())
    counts = out.reason_counts(TrackStatus.MISSING)
    assert tracker.stats["missing_reasons"] == counts and sum(counts.values()) == int(missing.sum())
    assert counts["TEXTURELESS"] >= len(covered) and tracker.stats["lost_reasons"] == out.reason_counts()
    assert tracker.stats["tracked"] == int(out.tracked.sum())
    numpy = out.numpy()
    assert (numpy["status"] == MISSING).sum() == int(missing.sum())
    # every live track has a row: the ids of the tracker are those of the output's non-lost rows
    assert tracker.ids.tolist() == out.ids[~out.lost].tolist()
    # the board goes away: the missing tracks are found again under their ids
    back = tracker.update(view(3))
    status = dict(zip(back.ids.tolist(), back.status.tolist()))
    assert sum(status.get(i) == TRACKED for i in covered) >= 0.9 * len(covered)


def test_missing_rows_end_after_max_missing() -> None:
    tracker = SELCTracker(FilterBankDescriptor(), max_points=20, max_missing=2, redetect=False)
    tracker.update(view())
    first = tracker.update(view(1))
    flat = np.full_like(view(), 128)
    statuses = []
    for _ in range(3):
        out = tracker.update(flat)
        statuses.append({i: s for i, s in zip(out.ids.tolist(), out.status.tolist())})
    ids = first.ids.tolist()
    assert all(statuses[0][i] == MISSING and statuses[1][i] == MISSING for i in ids)
    assert all(statuses[2][i] == LOST for i in ids) and tracker.num_tracks == 0


def test_scene_cut_never_reports_an_old_id_as_tracked(shipped: SELCDescriptor) -> None:
    a = view()
    b = cv2.cvtColor(skimage.data.coffee(), cv2.COLOR_RGB2GRAY)[50:290, 100:420]  # an unrelated frame
    tracker = SELCTracker(shipped, max_points=200)
    first = tracker.update(a)
    old = set(first.ids.tolist())
    cut = tracker.update(b)
    assert not any(i in old and s == TRACKED for i, s in zip(cut.ids.tolist(), cut.status.tolist()))
    # the old tracks are searched for (MISSING) or lost, never reported seen in the unrelated frame
    assert set(cut.ids[cut.alive].tolist()).isdisjoint(old)
    after = tracker.update(a)
    # ids stay unique in every frame
    assert len(set(after.ids.tolist())) == len(after)


def test_two_threads_share_one_tracker_without_duplicate_ids() -> None:
    tracker = SELCTracker(FilterBankDescriptor(), max_points=40)
    frames = [view(k % 3) for k in range(8)]
    outputs: list = []
    errors: list = []

    def work() -> None:
        try:
            for f in frames:
                outputs.append((tracker.update(f), tracker.num_tracks))
        except Exception as e:  # pragma: no cover - reported below
            errors.append(e)

    threads = [threading.Thread(target=work) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    assert len(outputs) == 16
    born: list[int] = []
    for out, live in outputs:
        assert len(set(out.ids.tolist())) == len(out)  # no duplicate id within a frame
        assert int((~out.lost).sum()) <= 40 and live <= 40
        born += out.ids[out.new].tolist()
    assert len(born) == len(set(born))  # every id is started once
    assert sorted(o.frame_index for o, _ in outputs) == list(range(16))  # one frame at a time


def test_missing_rows_carry_the_scores_of_their_failed_match() -> None:
    tracker = SELCTracker(FilterBankDescriptor(), max_points=30, diagnostics=True, redetect=False)
    tracker.update(view())
    tracker.update(view(1))
    out = tracker.update(np.full_like(view(), 128))  # flat: every track fails the texture test
    assert out.diagnostics is not None and bool(out.missing.all()) and len(out) > 20
    texture = out.diagnostics["texture"]
    assert bool((texture[out.missing] < tracker.config.min_texture).all())
    assert torch.isnan(out.confidence).all()
