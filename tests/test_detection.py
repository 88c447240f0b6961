import itertools

import pytest
import torch

from saltorch.saliency.detection import detect_salient_box, otsu_threshold, salient_box


def brute_force_smallest_box(mask: torch.Tensor, fraction: float) -> float:
    """Area of the smallest rectangle holding >= fraction of the mask's pixels, by trying them all."""
    height, width = mask.shape
    total, best = mask.sum().item(), float("inf")
    for top, left in itertools.product(range(height), range(width)):
        for bottom, right in itertools.product(range(top + 1, height + 1), range(left + 1, width + 1)):
            if mask[top:bottom, left:right].sum().item() >= fraction * total:
                best = min(best, (bottom - top) * (right - left))
    return best


def test_box_of_a_blob_with_outliers():
    mask = torch.zeros(1, 1, 60, 80, dtype=torch.bool)
    mask[0, 0, 20:40, 30:50] = True  # 400 pixels
    mask[0, 0, 2, 2] = mask[0, 0, 58, 78] = True  # 2 outliers: 0.5 % of the pixels
    assert salient_box(mask, 0.95)[0].tolist() == [30.0, 20.0, 20.0, 20.0]
    assert salient_box(mask, 1.0)[0].tolist() == [2.0, 2.0, 77.0, 57.0]


def test_box_is_the_smallest_by_brute_force():
    generator = torch.Generator().manual_seed(0)
    for _ in range(4):
        mask = torch.zeros(12, 12, dtype=torch.bool)
        top, left = torch.randint(0, 5, (2,), generator=generator).tolist()
        h, w = torch.randint(3, 7, (2,), generator=generator).tolist()
        mask[top : top + h, left : left + w] = True
        noise = torch.rand(12, 12, generator=generator) < 0.02
        mask |= noise
        box = salient_box(mask[None, None], 0.9)[0]
        inside = mask[int(box[1]) : int(box[1] + box[3]), int(box[0]) : int(box[0] + box[2])].sum()
        assert inside >= 0.9 * mask.sum()
        assert box[2] * box[3] == brute_force_smallest_box(mask, 0.9)


def test_empty_mask_gives_nan_box():
    assert torch.isnan(salient_box(torch.zeros(1, 1, 5, 5, dtype=torch.bool))).all()


def test_otsu_splits_two_modes():
    maps = torch.cat([torch.full((1, 1, 10, 10), 0.2), torch.full((1, 1, 10, 10), 0.8)], dim=-1)
    level = otsu_threshold(maps).item()
    assert 0.2 <= level < 0.8


def test_detect_salient_box_on_a_map():
    saliency = torch.full((2, 1, 50, 50), 0.05)
    saliency[0, 0, 10:20, 30:45] = 0.9
    saliency[1, 0, 5:40, 5:15] = 0.7
    boxes = detect_salient_box(saliency)
    assert boxes.tolist() == [[30.0, 10.0, 15.0, 10.0], [5.0, 5.0, 10.0, 34.0]]  # 95 % of 350 pixels fit in 34 rows; ties: topmost
    assert torch.isnan(detect_salient_box(torch.zeros(1, 1, 8, 8))).all()


def test_bad_input():
    with pytest.raises(ValueError, match=r"\(B, 1, H, W\)"):
        salient_box(torch.zeros(5, 5, dtype=torch.bool))
    with pytest.raises(ValueError, match="fraction"):
        salient_box(torch.zeros(1, 1, 5, 5, dtype=torch.bool), 0.0)
