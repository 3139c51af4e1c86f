"""Long-term drift evaluation on short synthetic sequences."""

import math

import pytest
import skimage.data
import torch
from _handmade import FilterBankDescriptor

from kornia_selc import ValueRangeError
from kornia_selc.eval import drift_table, evaluate_drift, plot_drift, track_lk, track_selc


def _static_frames(t: int = 4) -> torch.Tensor:
    frame = torch.from_numpy(skimage.data.camera()[100:228, 100:292].copy()).float()[None] / 255
    return torch.stack([frame] * t)


def test_track_lk_static_sequence_keeps_points_in_place() -> None:
    frames = _static_frames()
    points = torch.tensor([[40.0, 30.0], [100.0, 64.0], [150.0, 90.0]])
    out = track_lk(frames, points)
    assert out["alive"].all()
    assert torch.allclose(out["positions"], points.double().expand(4, -1, -1), atol=0.05)


def test_track_lk_drops_a_failed_track_for_good() -> None:
    frames = _static_frames(3)
    frames[1] = 0.0  # a black frame: LK cannot follow anything into it
    out = track_lk(frames, torch.tensor([[100.0, 64.0]]))
    assert out["alive"][:, 0].tolist() == [True, False, False]
    assert torch.isnan(out["positions"][2]).all()


def test_track_selc_without_redetection() -> None:
    frames = _static_frames(5)
    out = track_selc(frames, FilterBankDescriptor(), max_points=30, anchor="correct")
    n = out["points0"].shape[0]
    assert 0 < n <= 30
    assert out["positions"].shape == (5, n, 2) and out["alive"].shape == (5, n)
    # a static sequence: tracks stay where they were detected, and no track is added
    alive = out["alive"][-1]
    assert alive.float().mean() > 0.8
    assert torch.allclose(out["positions"][-1, alive], out["points0"][alive], atol=0.25)


def test_evaluate_drift_on_a_clean_slow_sequence(tmp_path) -> None:
    res = evaluate_drift(
        FilterBankDescriptor(),
        methods=["selc", "selc-noanchor", "lk"],
        photos=["astronaut"],
        num_frames=12,
        max_points=30,
        image_size=(96, 128),
        motion="slow",
        degrade="none",
        summary_frames=(0, 10, 50),
        descriptor_source="hand-made filter bank",
        tracker_kwargs={"max_missing": 0},  # a missing track would come back: survival could rise again
    )
    assert res["summary_frames"] == [0, 10]  # frame 50 is past the end
    assert res["sequences"] == ["astronaut/seed0"]
    for m in res["methods"].values():
        per_frame = m["per_frame"]
        assert all(len(v) == 12 for v in per_frame.values())
        assert per_frame["survival"][0] == 1.0 and per_frame["mean_error"][0] == 0.0
        assert all(a >= b for a, b in zip(per_frame["survival"], per_frame["survival"][1:]))  # no re-detection
        assert 0 < m["num_tracks"] <= 30
    # the same FAST points of frame 0 for every method
    assert len({m["num_tracks"] for m in res["methods"].values()}) == 1
    # clean slow motion: LK stays sub-pixel over 10 frames
    lk10 = res["methods"]["lk"]["summary"]["10"]
    assert lk10["mean_error"] < 0.5 and lk10["survival"] > 0.5
    table = drift_table(res)
    assert table.splitlines()[0] == (
        "| Method | err@0 (px) | <1px@0 | alive@0 | err@10 (px) | <1px@10 | alive@10 | ms/frame |"
    )
    assert plot_drift(res, tmp_path / "d.png").read_bytes()[:4] == b"\x89PNG"


def test_evaluate_drift_lk_only_needs_no_weights() -> None:
    res = evaluate_drift(methods=["lk"], photos=["camera"], num_frames=3, max_points=10, image_size=(64, 80))
    assert res["descriptor"] == "none (LK only)"
    assert not math.isnan(res["methods"]["lk"]["per_frame"]["survival"][2])


def test_evaluate_drift_argument_errors() -> None:
    with pytest.raises(ValueRangeError):
        evaluate_drift(methods=["sift"])
    with pytest.raises(ValueRangeError):
        evaluate_drift(methods=["lk"], num_frames=1)
    with pytest.raises(ValueRangeError):
        evaluate_drift(methods=["lk"], seeds=())


def test_summary_settings_are_checked_before_the_run() -> None:
    from kornia_selc import DTypeError

    with pytest.raises(DTypeError, match="summary_frames"):
        evaluate_drift(methods=("lk",), summary_frames=5)  # type: ignore[arg-type]
    with pytest.raises(ValueRangeError, match="lk_fb_threshold"):
        evaluate_drift(methods=("lk",), lk_fb_threshold=float("nan"))
