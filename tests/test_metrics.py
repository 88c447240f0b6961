import math

import pytest
import torch

from saltorch.boxes import center_error, iou
from saltorch.evaluation.metrics import evaluate, precision_at, precision_curve, success_auc, success_curve

NAN = float("nan")


@pytest.mark.parametrize(
    "a, b, expected",
    [
        ([0, 0, 2, 2], [1, 0, 2, 2], 1 / 3),  # half overlap: 2 / (4 + 4 - 2)
        ([0, 0, 4, 4], [1, 1, 2, 2], 4 / 16),  # contained
        ([0, 0, 2, 2], [2, 0, 2, 2], 0.0),  # touching edges share no area
        ([5, 5, 3, 7], [5, 5, 3, 7], 1.0),
        ([0, 0, 2, 2], [NAN, NAN, NAN, NAN], 0.0),
        ([0, 0, 0, 0], [0, 0, 0, 0], 0.0),  # empty boxes: no NaN
    ],
)
def test_iou_hand_cases(a, b, expected):
    assert iou(torch.tensor(a, dtype=torch.float64), torch.tensor(b, dtype=torch.float64)).item() == pytest.approx(expected)


def test_iou_symmetric_and_batched():
    a = torch.tensor([[0.0, 0, 10, 10], [3, 4, 5, 6]])
    b = torch.tensor([[5.0, 5, 10, 10], [0, 0, 1, 1]])
    assert torch.allclose(iou(a, b), iou(b, a))
    assert iou(a, b)[0].item() == pytest.approx(25 / 175)


def test_center_error():
    # centres (1, 1) and (4, 5): 3-4-5 triangle
    assert center_error(torch.tensor([0.0, 0, 2, 2]), torch.tensor([3.0, 4, 2, 2])).item() == pytest.approx(5.0)
    assert math.isinf(center_error(torch.tensor([NAN] * 4), torch.tensor([0.0, 0, 2, 2])).item())


def test_perfect_track_success_is_20_of_21():
    # a frame succeeds when IoU > t: IoU 1 fails only the last threshold, t = 1
    boxes = torch.tensor([[0.0, 0, 5, 5], [1, 1, 3, 3]])
    assert success_auc(boxes, boxes) == pytest.approx(20 / 21)


def test_success_curve_by_hand():
    gt = torch.tensor([[0.0, 0, 2, 2], [0, 0, 2, 2], [0, 0, 2, 2], [NAN] * 4])
    pred = torch.tensor([[0.0, 0, 2, 2], [1, 0, 2, 2], [9, 9, 1, 1], [0, 0, 2, 2]])
    # IoUs 1, 1/3, 0 (the absent frame is skipped): 1/3 > t for t = 0, .05, ..., .30 (7 thresholds)
    expected = torch.tensor([2 / 3] * 7 + [1 / 3] * 13 + [0.0], dtype=torch.float64)
    assert torch.allclose(success_curve(pred, gt), expected)
    assert success_auc(pred, gt) == pytest.approx(27 / 63)


def test_precision_by_hand():
    gt = torch.tensor([[0.0, 0, 2, 2]] * 4 + [[NAN] * 4])
    pred = torch.tensor([[0.0, 0, 2, 2], [20, 0, 2, 2], [20.5, 0, 2, 2], [NAN] * 4, [0, 0, 2, 2]])
    assert precision_at(pred, gt, 20) == pytest.approx(0.5)  # errors 0, 20, 20.5, inf
    curve = precision_curve(pred, gt)
    assert curve.shape == (51,)
    assert curve[0].item() == pytest.approx(0.25) and curve[20].item() == pytest.approx(0.5)
    assert curve[50].item() == pytest.approx(0.75)


def test_evaluate_summary():
    gt = torch.tensor([[0.0, 0, 2, 2], [0, 0, 2, 2], [NAN] * 4])
    pred = torch.tensor([[0.0, 0, 2, 2], [3, 4, 2, 2], [1, 1, 1, 1]])
    scores = evaluate(pred, gt, [0.1, 0.1, 0.2])
    assert scores["frames"] == 3 and scores["frames_scored"] == 2
    assert scores["center_error"] == pytest.approx(2.5)
    assert scores["fps"] == pytest.approx(7.5)
    assert scores["mean_iou"] == pytest.approx(0.5)


def test_no_target_frames_give_zero_not_nan():
    gt = torch.full((3, 4), NAN)
    pred = torch.zeros(3, 4)
    assert success_auc(pred, gt) == 0.0 and precision_at(pred, gt) == 0.0


def test_shape_errors():
    with pytest.raises(ValueError, match=r"\(T, 4\)"):
        success_curve(torch.zeros(3, 4), torch.zeros(2, 4))
    with pytest.raises(ValueError, match=r"\(\.\.\., 4\)"):
        iou(torch.zeros(3), torch.zeros(3))


# -- saliency map scores -----------------------------------------------------------------------------------

from saltorch.evaluation.metrics import (  # noqa: E402
    box_pixel_scores,
    f_measure,
    max_f_measure,
    mean_absolute_error,
    precision_recall_curve,
    roc_auc,
)


def test_mae_by_hand():
    saliency = torch.tensor([[1.0, 0.5], [0.0, 0.25]])
    mask = torch.tensor([[1, 1], [0, 0]], dtype=torch.bool)
    assert mean_absolute_error(saliency, mask) == pytest.approx((0 + 0.5 + 0 + 0.25) / 4)


def test_precision_recall_and_max_f_by_hand():
    saliency = torch.tensor([1.0, 1.0, 0.6, 0.2, 0.0, 0.6])
    mask = torch.tensor([1, 1, 1, 0, 0, 0], dtype=torch.bool)
    precision, recall = precision_recall_curve(saliency, mask)
    level = round(0.6 * 255)  # pixels >= 0.6: 3 salient of 4 predicted
    assert precision[level].item() == pytest.approx(3 / 4) and recall[level].item() == pytest.approx(1.0)
    assert precision[255].item() == pytest.approx(1.0) and recall[255].item() == pytest.approx(2 / 3)
    assert precision[0].item() == pytest.approx(0.5) and recall[0].item() == pytest.approx(1.0)
    best = max(f_measure(0.75, 1.0), f_measure(1.0, 2 / 3), f_measure(0.6, 1.0))
    assert max_f_measure(saliency, mask) == pytest.approx(best)
    assert f_measure(0.75, 1.0) == pytest.approx(1.3 * 0.75 / (0.3 * 0.75 + 1))


def test_roc_auc_against_pairwise_brute_force():
    generator = torch.Generator().manual_seed(0)
    saliency = (torch.rand(200, generator=generator) * 20).round() / 20  # many ties
    mask = torch.rand(200, generator=generator) < 0.3
    pos, neg = saliency[mask], saliency[~mask]
    wins = (pos[:, None] > neg[None, :]).double() + 0.5 * (pos[:, None] == neg[None, :]).double()
    assert roc_auc(saliency, mask) == pytest.approx(wins.mean().item(), abs=1e-12)
    assert roc_auc(mask.double(), mask) == 1.0 and roc_auc(torch.zeros(5), torch.zeros(5, dtype=torch.bool)) == 0.5


def test_box_pixel_scores_by_hand():
    scores = box_pixel_scores(torch.tensor([0.0, 0, 4, 4]), torch.tensor([2.0, 0, 4, 2]))
    assert scores["box_precision"] == pytest.approx(4 / 16) and scores["box_recall"] == pytest.approx(4 / 8)
    assert box_pixel_scores(torch.tensor([NAN] * 4), torch.tensor([0.0, 0, 1, 1]))["box_f"] == 0.0


def test_saliency_score_input_errors():
    with pytest.raises(ValueError, match="differ in shape"):
        max_f_measure(torch.zeros(3, 3), torch.zeros(3, 4, dtype=torch.bool))
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        roc_auc(torch.full((2, 2), 2.0), torch.zeros(2, 2, dtype=torch.bool))
