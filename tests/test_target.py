"""saltorch.target: the object-vs-surround colour likelihood (DAT) and the target-aware options of the tracker."""

import pytest
import torch

from saltorch.config import TargetConfig, load_config
from saltorch.data import SyntheticClip
from saltorch.metrics import success_auc
from saltorch.target import TargetColorModel, object_surround_likelihood, region_masks, target_probability_map
from saltorch.tracker import SalientTracker


def brute_force_likelihood(frame, box, bins, surround):
    """Pixel by pixel: count each colour bin inside the box and in the grown box outside it."""
    x, y, w, h = box.tolist()
    cx, cy = x + w / 2, y + h / 2
    obj, sur = torch.zeros(bins ** 3), torch.zeros(bins ** 3)
    _, height, width = frame.shape
    for row in range(height):
        for col in range(width):
            px, py = col + 0.5, row + 0.5
            q = (frame[:, row, col] * bins).floor().clamp(0, bins - 1).long()
            index = int((q[0] * bins + q[1]) * bins + q[2])
            if abs(px - cx) < w / 2 and abs(py - cy) < h / 2:
                obj[index] += 1
            elif abs(px - cx) < w * surround / 2 and abs(py - cy) < h * surround / 2:
                sur[index] += 1
    total = obj + sur
    return torch.where(total > 0, obj / total.clamp(min=1), torch.full_like(total, 0.5))


def test_likelihood_matches_a_pixel_by_pixel_count():
    frames = torch.rand(2, 3, 18, 22, generator=torch.Generator().manual_seed(0))
    boxes = torch.tensor([[4.0, 3.0, 9.0, 7.5], [10.2, 6.4, 6.0, 8.0]])
    table, has_surround = object_surround_likelihood(frames, boxes, bins=3, surround=1.9)
    for b in range(2):
        assert torch.allclose(table[b], brute_force_likelihood(frames[b], boxes[b], 3, 1.9), atol=1e-6)
    assert has_surround.all()
    probability = target_probability_map(frames, table, 3)
    assert probability.shape == (2, 1, 18, 22) and 0 <= probability.min() and probability.max() <= 1


def test_box_filling_the_frame_has_no_surround_and_no_model(caplog):
    frames = torch.rand(1, 3, 10, 10)
    box, ring = region_masks((10, 10), torch.tensor([[0.0, 0.0, 10.0, 10.0]]), 1.9)
    assert box.all() and not ring.any()
    model = TargetColorModel()
    with caplog.at_level("WARNING", logger="saltorch.target"):
        model.fit(frames, torch.tensor([0.0, 0.0, 10.0, 10.0]))
    assert model.map(frames) is None  # the tracker then keeps the paper's F for this object
    assert "no surround" in caplog.text


def test_update_blends_at_the_rate():
    frames = torch.zeros(1, 3, 20, 20)
    frames[:, 0, 5:15, 5:15] = 1.0
    model = TargetColorModel(TargetConfig(bins=2, update=0.25))
    model.fit(frames, torch.tensor([5.0, 5.0, 10.0, 10.0]))
    before = model.table.clone()
    model.update(frames, torch.tensor([0.0, 0.0, 6.0, 6.0]))  # a box on the background: black is "object"
    after_black = 0.75 * before[0, 0] + 0.25 * object_surround_likelihood(
        frames, torch.tensor([[0.0, 0.0, 6.0, 6.0]]), 2)[0][0, 0]
    assert model.table[0, 0] == pytest.approx(float(after_black))


def test_the_target_map_follows_a_target_that_is_not_the_most_salient_thing():
    # here the object is the salient thing: the target map alone (no bottom-up F) must track it as well
    clip = SyntheticClip("moving_object", seed=3, frames=30)
    paper = SalientTracker(load_config(None, ["tracker.init=groundtruth"])).run(clip)
    aware = SalientTracker(load_config("configs/target_aware.yaml", ["tracker.init=groundtruth"])).run(clip)
    assert success_auc(aware.boxes, clip.groundtruth) > 0.6
    assert success_auc(aware.boxes, clip.groundtruth) >= success_auc(paper.boxes, clip.groundtruth) - 0.05


@pytest.mark.parametrize("reference", ["first", "running"])
def test_anchored_colour_references_track(reference):
    clip = SyntheticClip("moving_object", seed=3, frames=20)
    config = load_config(None, ["tracker.init=groundtruth", "fusion.selection=static", f"likelihood.reference={reference}"])
    tracker = SalientTracker(config)
    result = tracker.run(clip)
    assert success_auc(result.boxes, clip.groundtruth) > 0.6
    if reference == "first":  # the reference is the first box's histogram, kept
        first = SalientTracker(config)
        first.init(clip.frame(0), clip.groundtruth[0])
        assert torch.equal(first.objects[0].histogram, tracker.objects[0].histogram)


def test_speed_widens_the_walk_within_its_bounds():
    clip = SyntheticClip("moving_object", seed=3, frames=15)
    tracker = SalientTracker(load_config(None, ["tracker.init=groundtruth", "tracker.speed_noise_gain=10.0",
                                                "tracker.max_motion_noise=0.2"]))
    tracker.run(clip)
    noise = tracker.objects[0].filter.noise
    assert (noise[:2] >= 0.08 - 1e-6).all() and (noise[:2] <= 0.2 + 1e-6).all() and noise[0] > 0.08
