"""saltorch.tracking.target: the object-vs-surround colour likelihood (DAT) and
the target-aware options of the tracker."""

import pytest
import torch

from saltorch.config import TargetConfig, load_config
from saltorch.data import SyntheticClip
from saltorch.evaluation.metrics import success_auc
from saltorch.saliency.features.histogram import quantize_field
from saltorch.tracking.attention import look_alikes
from saltorch.tracking.target import (
    TargetColorModel,
    object_distractor_likelihood,
    object_surround_likelihood,
    region_masks,
    target_probability_map,
)
from saltorch.tracking.tracker import SalientTracker


def brute_force_two_regions(frame, bins, in_object, in_other):
    """Pixel by pixel: count each colour bin where ``in_object(x, y)`` holds at the pixel's centre, and where
    ``in_other`` does instead; ``H_O / (H_O + H_other)``, 0.5 for a colour in neither."""
    obj, other = torch.zeros(bins ** 3), torch.zeros(bins ** 3)
    _, height, width = frame.shape
    for row in range(height):
        for col in range(width):
            px, py = col + 0.5, row + 0.5
            q = (frame[:, row, col] * bins).floor().clamp(0, bins - 1).long()
            index = int((q[0] * bins + q[1]) * bins + q[2])
            if in_object(px, py):
                obj[index] += 1
            elif in_other(px, py):
                other[index] += 1
    total = obj + other
    return torch.where(total > 0, obj / total.clamp(min=1), torch.full_like(total, 0.5))


def in_box(box, grow=1.0):
    x, y, w, h = box.tolist()
    return lambda px, py: abs(px - (x + w / 2)) < w * grow / 2 and abs(py - (y + h / 2)) < h * grow / 2


def brute_force_likelihood(frame, box, bins, surround):
    """Inside the box against the grown box outside it."""
    return brute_force_two_regions(frame, bins, in_box(box), in_box(box, surround))


def test_likelihood_matches_a_pixel_by_pixel_count():
    frames = torch.rand(2, 3, 18, 22, generator=torch.Generator().manual_seed(0))
    boxes = torch.tensor([[4.0, 3.0, 9.0, 7.5], [10.2, 6.4, 6.0, 8.0]])
    table, has_surround = object_surround_likelihood(frames, boxes, bins=3, surround=1.9)
    for b in range(2):
        assert torch.allclose(table[b], brute_force_likelihood(frames[b], boxes[b], 3, 1.9), atol=1e-6)
    assert has_surround.all()
    probability = target_probability_map(frames, table, 3)
    assert probability.shape == (2, 1, 18, 22) and 0 <= probability.min() and probability.max() <= 1


def test_frames_whose_bins_are_given_are_checked_for_their_shape_alone():
    # with the bins given the colours are not read: a frame holding NaN gives the clean frame's numbers, and
    # without them it is refused
    frames = torch.rand(1, 3, 18, 22, generator=torch.Generator().manual_seed(0))
    index = quantize_field(frames, 3)
    spoiled = frames.clone()
    spoiled[0, 1, 4, 5] = float("nan")
    box, others = torch.tensor([[4.0, 3.0, 9.0, 7.5]]), torch.tensor([[12.0, 6.0, 5.0, 5.0]])
    table, _ = object_surround_likelihood(frames, box, bins=3, index=index)
    assert torch.equal(object_surround_likelihood(spoiled, box, bins=3, index=index)[0], table)
    assert torch.equal(target_probability_map(spoiled, table, 3, index), target_probability_map(frames, table, 3))
    assert torch.equal(object_distractor_likelihood(spoiled, box[0], others, 3, index),
                       object_distractor_likelihood(frames, box[0], others, 3))
    for call in (lambda: object_surround_likelihood(spoiled, box, bins=3),
                 lambda: target_probability_map(spoiled, table, 3),
                 lambda: object_distractor_likelihood(spoiled, box[0], others, 3)):
        with pytest.raises(ValueError, match="contains NaN or inf"):
            call()
    with pytest.raises(ValueError, match=r"expected shape \(B, C, H, W\)"):
        target_probability_map(frames[0], table, 3, index)  # the shape is still checked


@pytest.mark.parametrize("boxes", [
    [[-3.0, -2.5, 8.0, 7.0], [15.5, 12.0, 9.0, 9.0]],  # surrounds cut by the frame's corners
    [[30.0, 4.0, 5.0, 5.0], [2.0, -20.0, 4.0, 4.0]],  # boxes outside the frame: nothing to count
    [[0.0, 0.0, 22.0, 18.0], [5.0, 5.0, 0.0, 0.0]],  # the whole frame; an empty box
])
def test_likelihood_near_and_outside_the_frame_matches_a_pixel_by_pixel_count(boxes):
    frames = torch.rand(2, 3, 18, 22, generator=torch.Generator().manual_seed(2))
    boxes = torch.tensor(boxes)
    table, has_surround = object_surround_likelihood(frames, boxes, bins=3, surround=1.9)
    for b in range(2):
        assert torch.allclose(table[b], brute_force_likelihood(frames[b], boxes[b], 3, 1.9), atol=1e-6)
        ring = brute_force_two_regions(frames[b], 1, lambda px, py: False, lambda px, py: in_box(boxes[b], 1.9)(px, py)
                                       and not in_box(boxes[b])(px, py))
        assert bool(has_surround[b]) == (float(ring[0]) == 0.0)  # 0 when any surround pixel was counted


def test_box_filling_the_frame_has_no_surround_and_no_model(caplog):
    frames = torch.rand(1, 3, 10, 10)
    box, ring = region_masks((10, 10), torch.tensor([[0.0, 0.0, 10.0, 10.0]]), 1.9)
    assert box.all() and not ring.any()
    model = TargetColorModel()
    with caplog.at_level("WARNING", logger="saltorch.tracking.target"):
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


def brute_force_distractor_likelihood(frame, box, distractors, bins):
    """Inside the box against inside any distractor box (the object's left out)."""
    in_distractor = [in_box(d) for d in distractors]
    return brute_force_two_regions(frame, bins, in_box(box), lambda px, py: any(f(px, py) for f in in_distractor))


def test_distractor_likelihood_matches_a_pixel_by_pixel_count():
    frame = torch.rand(1, 3, 18, 26, generator=torch.Generator().manual_seed(1))
    box = torch.tensor([4.0, 3.0, 7.0, 6.5])
    distractors = torch.tensor([[9.5, 2.0, 7.0, 6.5], [15.2, 9.4, 7.0, 6.5], [14.0, 8.0, 5.0, 5.0]])  # overlapping
    table = object_distractor_likelihood(frame, box, distractors, bins=3)
    assert torch.allclose(table[0], brute_force_distractor_likelihood(frame[0], box, distractors, 3), atol=1e-6)


def brute_force_look_alikes(probability, box, ratio, padding):
    """Every window of the box's size in the search region, by its mean; kept greedily from the strongest, no two
    (nor one and the box) within a window; those holding ratio of the box's mean."""
    _, _, height, width = probability.shape
    x, y, w, h = (int(v) for v in box.tolist())
    grow = int(padding * max(w, h) / 2)
    windows = []
    for top in range(max(0, y - grow), min(height, y + h + grow) - h + 1):
        for left in range(max(0, x - grow), min(width, x + w + grow) - w + 1):
            windows.append((float(probability[0, 0, top:top + h, left:left + w].mean()), left, top))
    own = float(probability[0, 0, y:y + h, x:x + w].mean())
    chosen = [(x, y)]
    found = []
    for mean, left, top in sorted(windows, reverse=True):
        if mean < ratio * own:
            break
        if all(abs(left - cx) >= w or abs(top - cy) >= h for cx, cy in chosen):
            chosen.append((left, top))
            found.append([float(left), float(top), float(w), float(h)])
    return found


def test_look_alikes_are_the_strong_windows_near_the_target_as_a_brute_force_search_finds():
    probability = torch.zeros(1, 1, 60, 90)
    probability[..., 20:30, 40:50] = 1.0  # the target
    probability[..., 22:32, 57:67] = 0.9  # a look-alike in reach
    probability[..., 5:15, 28:38] = 0.6  # a second one, weaker
    probability[..., 40:50, 40:50] = 0.3  # in reach, too weak (under half the target's)
    probability[..., 20:30, 78:88] = 1.0  # as strong, out of reach (the region: 20 px around the box)
    box = torch.tensor([40.0, 20.0, 10.0, 10.0])
    found = look_alikes(probability, box, ratio=0.5, padding=4.0)
    assert found.tolist() == brute_force_look_alikes(probability, box, 0.5, 4.0)
    assert found.tolist() == [[57.0, 22.0, 10.0, 10.0], [28.0, 5.0, 10.0, 10.0]]
    assert look_alikes(torch.zeros(1, 1, 60, 90), box).shape == (0, 4)  # a box its map says nothing of


def test_distractor_aware_model_lowers_the_colour_the_target_shares_with_a_look_alike():
    frame = torch.zeros(1, 3, 30, 60)
    frame[:, 0, 10:20, 10:20] = 1.0  # a red target ...
    frame[:, 2, 10:20, 15:20] = 1.0  # ... with a magenta half
    frame[:, 0, 10:20, 32:42] = 1.0  # a red look-alike beside it
    box, alike = torch.tensor([10.0, 10.0, 10.0, 10.0]), torch.tensor([[32.0, 10.0, 10.0, 10.0]])
    plain = TargetColorModel(TargetConfig(bins=2, update=0.5))
    aware = TargetColorModel(TargetConfig(bins=2, update=0.5, distractors=True))
    for model in (plain, aware):
        model.fit(frame, box)
        model.update(frame, box, alike)
    red, magenta = (0, 0, 15, 12), (0, 0, 15, 17)
    # the object-vs-distractor table: red 50 / 150, magenta 1; blended at 0.5 into the surround's start
    surround = object_surround_likelihood(frame, box.view(1, 4), bins=2, surround=1.9)[0]
    expected = 0.5 * (surround + 0.5 * surround + 0.5 * object_distractor_likelihood(frame, box, alike, bins=2))
    assert torch.allclose(aware.map(frame), target_probability_map(frame, expected, 2))
    assert aware.map(frame)[red] < plain.map(frame)[red]
    assert aware.map(frame)[magenta] == pytest.approx(float(plain.map(frame)[magenta]))  # only the object's
    plain_only = TargetColorModel(TargetConfig(bins=2, update=0.5))  # off: the look-alikes are not used
    plain_only.fit(frame, box)
    plain_only.update(frame, box, None)
    assert torch.equal(plain_only.map(frame), plain.map(frame))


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
