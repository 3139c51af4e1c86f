import math

import pytest
import torch

from kornia_selc import DTypeError, ShapeError, ValueRangeError
from kornia_selc.eval import MatchingAccuracy, matching_accuracy, points_in_image


def _line(offsets: list[float]) -> torch.Tensor:
    """Points at (10 + dx, 20) for each offset dx."""
    return torch.tensor([[[10.0 + d, 20.0] for d in offsets]])


def test_mma_known_answer_displacements_0_2_4() -> None:
    target = _line([0.0, 0.0, 0.0])
    pred = _line([0.0, 2.0, 4.0])
    res = matching_accuracy(pred, target, thresholds=(1, 3, 5))
    assert torch.allclose(res["mma"], torch.tensor([[1 / 3, 2 / 3, 1.0]], dtype=torch.float64))
    # every keypoint is returned and in view: recall equals MMA
    assert torch.allclose(res["recall"], res["mma"])
    assert torch.allclose(res["errors"], torch.tensor([[0.0, 2.0, 4.0]], dtype=torch.float64))


def test_threshold_is_inclusive() -> None:
    res = matching_accuracy(_line([1.0]), _line([0.0]), thresholds=(0.999, 1.0))
    assert res["mma"].tolist() == [[0.0, 1.0]]


def test_recall_with_missing_points() -> None:
    target = _line([0.0, 0.0, 0.0, 0.0])
    pred = _line([0.0, 0.5, float("nan"), 10.0])  # correct, correct, not returned, wrong
    valid = torch.tensor([[True, True, False, True]])
    res = matching_accuracy(pred, target, valid, thresholds=(1,))
    assert res["num_returned"].item() == 3
    assert res["mma"].item() == pytest.approx(2 / 3)  # of the returned points
    assert res["recall"].item() == pytest.approx(2 / 4)  # of all keypoints


def test_points_outside_image_k_leave_recall_denominator_but_count_in_mma() -> None:
    target = _line([0.0, 0.0, 0.0])
    pred = _line([0.0, 0.0, 3.0])
    valid = torch.tensor([[True, False, True]])
    in_view = torch.tensor([[True, True, False]])  # the third keypoint's truth is outside image k
    res = matching_accuracy(pred, target, valid, in_view, thresholds=(1,))
    assert res["num_in_view"].item() == 2
    assert res["recall"].item() == pytest.approx(1 / 2)
    assert res["mma"].item() == pytest.approx(1 / 2)  # the out-of-view returned point is wrong at 1 px


def test_pair_returning_nothing_scores_zero_and_empty_view_has_no_recall() -> None:
    target = _line([0.0, 0.0])
    nothing = matching_accuracy(target, target, torch.zeros(1, 2, dtype=torch.bool), thresholds=(1, 5))
    assert nothing["mma"].tolist() == [[0.0, 0.0]]
    assert nothing["recall"].tolist() == [[0.0, 0.0]]
    out = matching_accuracy(target, target, in_view=torch.zeros(1, 2, dtype=torch.bool), thresholds=(1,))
    assert math.isnan(out["recall"].item())


def test_batch_is_mean_over_pairs_not_pooled() -> None:
    # pair 0: one keypoint, correct; pair 1: three keypoints, all wrong -> mean over pairs 0.5 (pooled: 0.25)
    target = torch.zeros(2, 3, 2)
    pred = torch.tensor([[[0.0, 0.0], [0.0, 0.0], [0.0, 0.0]], [[9.0, 0.0], [9.0, 0.0], [9.0, 0.0]]])
    valid = torch.tensor([[True, False, False], [True, True, True]])
    acc = MatchingAccuracy(thresholds=(1,))
    acc.update(pred, target, valid)
    summary = acc.compute()
    assert summary["num_pairs"] == 2
    assert summary["mma"] == [pytest.approx(0.5)]
    assert summary["mean_returned"] == pytest.approx(2.0)
    assert summary["recall"] == [pytest.approx((1 / 3 + 0.0) / 2)]


def test_accumulator_ignores_pairs_without_recall_and_resets() -> None:
    acc = MatchingAccuracy(thresholds=(2,))
    target = _line([0.0, 0.0])
    acc.update(target, target)  # recall 1
    acc.update(target, target, in_view=torch.zeros(1, 2, dtype=torch.bool))  # recall undefined
    assert acc.compute()["recall"] == [pytest.approx(1.0)]
    assert acc.compute()["mma"] == [pytest.approx(1.0)]
    acc.reset()
    assert acc.num_pairs == 0
    assert math.isnan(acc.compute()["mma"][0])


def test_empty_keypoints() -> None:
    empty = torch.zeros(1, 0, 2)
    res = matching_accuracy(empty, empty, thresholds=(1, 3))
    assert res["mma"].tolist() == [[0.0, 0.0]]
    assert math.isnan(res["recall"][0, 0].item())


def test_input_errors() -> None:
    target = _line([0.0, 0.0])
    with pytest.raises(ShapeError):
        matching_accuracy(_line([0.0]), target)
    with pytest.raises(ShapeError):
        matching_accuracy(target[0], target[0])
    with pytest.raises(DTypeError):
        matching_accuracy(target, target, valid=torch.ones(1, 2))
    with pytest.raises(ShapeError):
        matching_accuracy(target, target, in_view=torch.ones(1, 3, dtype=torch.bool))
    with pytest.raises(ValueRangeError):
        matching_accuracy(target, target, thresholds=(-1,))
    with pytest.raises(ValueRangeError):
        MatchingAccuracy(thresholds=())


def test_points_in_image_uses_pixel_centres() -> None:
    pts = torch.tensor([[[0.0, 0.0], [63.0, 47.0], [63.01, 0.0], [-0.01, 5.0], [float("nan"), 1.0]]])
    assert points_in_image(pts, 48, 64).tolist() == [[True, True, False, False, False]]
