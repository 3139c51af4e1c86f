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


def test_the_legend_shows_what_draw_tracks_draws() -> None:
    from kornia_selc.visualization import track_color

    picture = np.zeros((60, 640, 3), np.uint8)
    band = add_caption(picture, "SELC tracker")[: -picture.shape[0]]
    for k in (1, 2, 3):  # tracked points get a colour per track: the legend shows several
        assert np.all(band == track_color(k), axis=-1).any(), k
