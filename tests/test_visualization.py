"""Drawing tracks: trails are limited to ``tail`` frames and fade with age; captions; the track files."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from kornia_selc import ShapeError, ValueRangeError
from kornia_selc.tracker import TrackStatus
from kornia_selc.visualization import TrackHistory, add_caption, draw_tracks


class _Output:
    """The part of a TrackerOutput that the drawing reads: one frame's rows."""

    def __init__(self, frame: int, ids, positions, status) -> None:
        self.frame_index = frame
        self._rows = {
            "ids": np.asarray(ids, np.int64),
            "positions": np.asarray(positions, np.float32).reshape(-1, 2),
            "status": np.asarray(status, np.uint8),
            "confidence": np.ones(len(ids), np.float32),
            "age": np.full(len(ids), frame, np.int64),
        }

    def numpy(self) -> dict:
        return self._rows


def _moving_point(frames: int = 30, step: float = 10.0) -> tuple[TrackHistory, _Output]:
    """One track moving right by ``step`` px per frame along y = 50."""
    history = TrackHistory()
    out = None
    for t in range(frames):
        status = TrackStatus.NEW if t == 0 else TrackStatus.TRACKED
        out = _Output(t, [7], [[10.0 + step * t, 50.0]], [int(status)])
        history.add(out)
    return history, out


def test_trail_is_limited_to_tail_and_fades_with_age() -> None:
    history, out = _moving_point()  # the point is at x = 300 in the last frame
    canvas = draw_tracks(np.zeros((100, 320), np.uint8), out, history, tail=10)
    row = canvas[50].max(axis=1).astype(int)  # brightest channel along the track's row
    assert row[:200].max() == 0  # positions older than 10 frames are not drawn
    old, new = row[212:228].mean(), row[272:288].mean()  # the oldest and the newest segment
    assert 0 < old < 0.5 * new
    assert np.count_nonzero(canvas.max(axis=2)) < 0.02 * canvas.shape[0] * canvas.shape[1]
    with pytest.raises(ValueRangeError, match="tail"):
        draw_tracks(np.zeros((100, 320), np.uint8), out, history, tail=0)


def test_colour_frames_stay_in_colour_and_lost_tracks_get_a_cross() -> None:
    frame = np.zeros((60, 80, 3), np.uint8)
    frame[..., 0] = 200  # blue in BGR
    out = _Output(0, [1, 2], [[20.0, 20.0], [60.0, 40.0]], [int(TrackStatus.TRACKED), int(TrackStatus.LOST)])
    canvas = draw_tracks(frame, out)
    assert (canvas[0, 0] == (200, 0, 0)).all()  # the picture keeps its colours
    assert canvas[40, 60, 2] > 200 and canvas[40, 60, 0] < 100  # a red cross at the lost track


def test_caption_band_holds_the_lines() -> None:
    picture = np.full((120, 400, 3), 90, np.uint8)
    one = add_caption(picture, "SELC tracker", legend=False)
    three = add_caption(picture, "SELC tracker", ["settings", "metrics"])
    assert one.shape[1:] == three.shape[1:] == (400, 3)
    assert 120 < one.shape[0] < three.shape[0]
    assert (three[-120:] == picture).all()  # the picture itself is untouched, below the band
    band = three[:-120]
    assert (band > 200).mean() > 0.005  # white text on the dark band
    with pytest.raises(ShapeError, match="BGR uint8"):
        add_caption(np.zeros((10, 10), np.uint8), "gray")


def test_track_files_are_written_atomically(tmp_path) -> None:
    history, _ = _moving_point(frames=3)
    npz = history.save_npz(tmp_path / "t.data")  # any suffix: numpy must not add ".npz"
    assert npz.name == "t.data" and np.load(npz, allow_pickle=False)["x"].tolist() == [10.0, 20.0, 30.0]
    path = history.save_csv(tmp_path / "t.csv")
    with path.open() as fh:
        rows = list(csv.DictReader(fh))
    assert [r["status"] for r in rows] == ["new", "tracked", "tracked"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.csv", "t.data"]


def test_drift_plot_colours_follow_the_method_not_its_position(tmp_path, monkeypatch) -> None:
    from matplotlib.axes import Axes

    from kornia_selc.eval import plot_drift

    drawn: list[tuple[str, str]] = []
    real_plot = Axes.plot

    def spy(self, *args, **kwargs):
        drawn.append((kwargs.get("label"), kwargs.get("color")))
        return real_plot(self, *args, **kwargs)

    monkeypatch.setattr(Axes, "plot", spy)
    per_frame = {"mean_error": [0.0, 0.5], "survival": [1.0, 0.9]}
    colours = []
    for methods in (["selc", "lk"], ["lk"]):
        drawn.clear()
        results = {"methods": {m: {"label": m, "per_frame": per_frame} for m in methods}}
        plot_drift(results, tmp_path / "drift.png")
        colours.append(dict(drawn))
    assert colours[0]["lk"] == colours[1]["lk"] != colours[0]["selc"]


def _has_colour(region: np.ndarray, colour, background) -> bool:
    """Whether some pixel of ``region`` is ``colour`` drawn over ``background`` (anti-aliased edges cover a
    pixel in part: the pixel lies between the two, on the line from the background to the colour)."""
    diff = region.reshape(-1, 3).astype(float) - np.asarray(background, float)
    target = np.asarray(colour, float) - np.asarray(background, float)
    strong = np.abs(diff).max(axis=1) > 0.5 * np.abs(target).max()
    cosine = diff @ target / (np.linalg.norm(diff, axis=1) * np.linalg.norm(target) + 1e-9)
    return bool((strong & (cosine > 0.995)).any())


def _one_of_each_status() -> _Output:
    order = [TrackStatus.TRACKED, TrackStatus.NEW, TrackStatus.MISSING, TrackStatus.LOST]
    return _Output(12, [1, 2, 3, 4], [[20.0 + 40 * k, 30.0] for k in range(4)], [int(s) for s in order])


def test_markers_and_legend_take_their_colours_from_one_table() -> None:
    from kornia_selc.visualization import STATUS_COLORS

    assert len(set(STATUS_COLORS.values())) == 4 and set(STATUS_COLORS) == set(TrackStatus)
    canvas = draw_tracks(np.zeros((60, 180, 3), np.uint8), _one_of_each_status())
    order = [TrackStatus.TRACKED, TrackStatus.NEW, TrackStatus.MISSING, TrackStatus.LOST]
    for k, status in enumerate(order):  # each marker in its status's colour, and in no other
        window = canvas[30 - 7 : 30 + 8, 20 + 40 * k - 7 : 20 + 40 * k + 8]
        for other, colour in STATUS_COLORS.items():
            assert _has_colour(window, colour, (0, 0, 0)) == (other == status), (status, other)
    picture = np.zeros((60, 640, 3), np.uint8)
    band = add_caption(picture, "SELC tracker")[: -picture.shape[0]]
    for status, colour in STATUS_COLORS.items():  # the legend shows each of them, over the band's gray
        assert _has_colour(band, colour, (32, 32, 32)), status
    narrow = add_caption(picture[:, :128], "SELC")[: -picture.shape[0]]  # a legend in rows: every entry shows
    assert narrow.shape[0] > band.shape[0] and narrow.shape[1] == 128
    for status, colour in STATUS_COLORS.items():
        assert _has_colour(narrow, colour, (32, 32, 32)), status
    no_legend = add_caption(picture, "SELC tracker", legend=False)[: -picture.shape[0]]
    assert not any(_has_colour(no_legend, c, (32, 32, 32)) for c in STATUS_COLORS.values())


def test_video_frames_show_the_frame_number_counts_and_legend(monkeypatch) -> None:
    import cv2

    from kornia_selc.visualization import STATUS_COLORS, annotate_frame

    written: list[str] = []
    real = cv2.putText

    def spy(img, text, *args, **kwargs):
        written.append(text)
        return real(img, text, *args, **kwargs)

    monkeypatch.setattr(cv2, "putText", spy)
    picture = np.zeros((60, 320, 3), np.uint8)
    frame = annotate_frame(picture, _one_of_each_status(), frame=7)
    assert written[:2] == ["frame 7", "tracked 1   new 1   missing 1   lost 1"]
    assert written[2:] == ["tracked", "new", "missing", "lost", "recent path"]
    band = frame[: -picture.shape[0]]
    assert all(_has_colour(band, c, (32, 32, 32)) for c in STATUS_COLORS.values())
    many = _Output(123456, list(range(4000)), np.zeros((4000, 2)), [int(TrackStatus.TRACKED)] * 4000)
    assert annotate_frame(picture, many).shape == frame.shape  # every frame of a video has one size
    assert annotate_frame(picture, _one_of_each_status()).shape == frame.shape
    assert written[-7] == "frame 12"  # the output's own frame index by default
