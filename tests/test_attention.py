"""The attention policy of the tracker: the loss test, boxes inside the frame, suppression, pop-out; and the
behaviour it gives on the synthetic scenarios (an object leaving, one entering, several at once)."""

import math

import pytest
import torch

from saltorch.boxes import iou
from saltorch.config import AttentionConfig, ConfigError, load_config
from saltorch.data import SyntheticClip
from saltorch.saliency.detection import detect_salient_object
from saltorch.tracking.attention import (
    LEFT_FRAME,
    LOW_CONFIDENCE,
    SALIENCY_DROPPED,
    SEARCHING,
    SHIFT_POLICIES,
    SHIFTING,
    WEIGHTS_COLLAPSED,
    ObjectAttention,
    ShiftPolicy,
    attention_check,
    confidence_check,
    fraction_inside,
    pop_out,
    running_maximum,
    strongest_places,
    suppress_boxes,
    within_gate,
)
from saltorch.tracking.template import CorrelationTemplate
from saltorch.tracking.tracker import SalientTracker


def test_fraction_inside_by_hand():
    boxes = torch.tensor([[0.0, 0.0, 10.0, 10.0], [-5.0, 0.0, 10.0, 10.0], [95.0, 45.0, 10.0, 10.0], [200.0, 0, 5, 5],
                          [3.0, 3.0, 0.0, 4.0]])
    assert fraction_inside(boxes, (50, 100)).tolist() == [1.0, 0.5, 0.25, 0.0, 0.0]


def test_suppress_boxes_zeroes_the_grown_boxes_only():
    maps = torch.ones(1, 2, 10, 12)
    out = suppress_boxes(maps, torch.tensor([[2.0, 2.0, 2.0, 2.0]]), enlarge=2.0)  # grown to [1, 5) x [1, 5)
    expected = torch.ones(10, 12)
    expected[1:5, 1:5] = 0
    assert torch.equal(out[0, 0], expected) and torch.equal(out[0, 1], expected)
    two = suppress_boxes(maps, torch.tensor([[0.0, 0.0, 1.0, 1.0], [10.0, 8.0, 2.0, 2.0]]))
    assert two.sum().item() == 2 * (120 - 1 - 4) and torch.equal(suppress_boxes(maps, torch.zeros(0, 4)), maps)


def test_pop_out_by_hand():
    saliency = torch.zeros(1, 1, 10, 10)
    saliency[..., 0:2, 0:5] = 1.0  # 10 salient pixels: frame mean 0.1
    assert pop_out(saliency, torch.tensor([0.0, 0.0, 5.0, 2.0])) == pytest.approx(10.0)
    assert pop_out(saliency, torch.tensor([0.0, 0.0, 10.0, 10.0])) == pytest.approx(1.0)
    # the part of a box outside the frame does not dilute it
    assert pop_out(saliency, torch.tensor([-5.0, 0.0, 10.0, 2.0])) == pytest.approx(10.0)
    assert pop_out(torch.zeros(1, 1, 4, 4), torch.tensor([0.0, 0.0, 2.0, 2.0])) == 0.0


def test_attention_check_cases():
    settings = AttentionConfig(drop_ratio=0.5, patience=2, min_inside=0.5)
    assert attention_check(0.9, 0.9, 1.0, 1.0, 0, settings) == (None, 0)
    assert attention_check(0.9, 0.9, 0.4, 1.0, 0, settings) == (LEFT_FRAME, 0)
    assert attention_check(0.1, 0.1, 1.0, math.nan, 0, settings) == (None, 0)  # no level yet
    # one low frame is tolerated, the second is a loss; its reason is whether any particle still holds saliency
    assert attention_check(0.3, 0.8, 1.0, 1.0, 0, settings) == (None, 1)
    assert attention_check(0.3, 0.8, 1.0, 1.0, 1, settings) == (SALIENCY_DROPPED, 0)
    assert attention_check(0.3, 0.4, 1.0, 1.0, 1, settings) == (WEIGHTS_COLLAPSED, 0)
    assert attention_check(0.6, 0.6, 1.0, 1.0, 1, settings) == (None, 0)  # back up: the count restarts


def test_every_shift_policy_is_a_registered_class():
    assert set(SHIFT_POLICIES) == {"redetect", "filter", "none"}
    assert all(issubclass(policy, ShiftPolicy) for policy in SHIFT_POLICIES.values())
    # the config's choices are the registry's names
    with pytest.raises(Exception, match="allowed: one of 'redetect', 'filter', 'none'"):
        load_config(None, ["attention.shift=sometimes"])
    assert [name for name, policy in SHIFT_POLICIES.items() if not policy.lets_go] == ["none"]
    with pytest.raises(TypeError):  # a policy must say what it does on a loss
        type("Incomplete", (ShiftPolicy,), {})()


def default(*overrides: str):
    return load_config(None, list(overrides))


def frames_to_hold(result, clip, start: int) -> int | None:
    """Frames from ``start`` until the track first overlaps the ground truth by more than 0.5."""
    overlap = iou(result.boxes, clip.groundtruth)
    held = [t for t in range(start, len(clip)) if overlap[t] > 0.5]
    return held[0] - start if held else None


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_attention_shifts_to_the_object_that_enters(seed):
    clip = SyntheticClip("attention_shift", seed=seed, frames=60)
    result = SalientTracker(default()).run(clip)
    left = next(e["frame"] for e in clip.events if e["event"] == "left")
    entered = next(e["frame"] for e in clip.events if e["event"] == "entered")
    kinds = [(e["event"], e["object"]) for e in result.events]
    assert kinds[0] == ("established", 0) and ("lost", 0) in kinds and ("shifted", 0) in kinds
    lost = next(e for e in result.events if e["event"] == "lost")
    assert left - 5 <= lost["frame"] <= left + 8  # the loss is noticed as A leaves, not long before or after
    shifted = next(e for e in result.events if e["event"] == "shifted")
    assert set(result.phases[lost["frame"]:shifted["frame"]]) == {SEARCHING}  # nothing to hold in between
    assert frames_to_hold(result, clip, entered) <= 12  # measured 9, 8, 7 (seeds 3-5: 9, 11, 9)
    assert torch.isfinite(result.boxes).all()


@pytest.mark.slow
def test_filter_shift_mode_moves_the_particles_to_the_new_object():
    clip = SyntheticClip("attention_shift", seed=1, frames=60)
    result = SalientTracker(default("attention.shift=filter")).run(clip)
    entered = next(e["frame"] for e in clip.events if e["event"] == "entered")
    assert "shifted" in [e["event"] for e in result.events]
    assert frames_to_hold(result, clip, entered) <= 20  # measured 15 (re-detection: 8)


@pytest.mark.slow
def test_an_object_that_never_comes_back():
    clip = SyntheticClip("attention_shift", seed=0, frames=60).slice(0, 27)  # A leaves at 24; B is not shown
    result = SalientTracker(default()).run(clip)
    assert [e["event"] for e in result.events][:2] == ["established", "lost"]
    lost = result.events[1]["frame"]
    assert set(result.phases[lost:]) == {SEARCHING}
    # while searching, the last box held is reported: defined, never NaN
    assert torch.isfinite(result.boxes).all() and torch.equal(result.boxes[-1], result.boxes[lost])


@pytest.mark.slow
def test_several_objects_are_each_held_by_their_own_filter():
    clip = SyntheticClip("multi_object", seed=0, frames=30)
    result = SalientTracker(default("tracker.objects=2")).run(clip)
    assert result.object_boxes.shape == (30, 2, 4) and result.num_objects == 2
    objects = clip.object_boxes
    overlap = torch.stack([
        torch.stack([iou(result.object_boxes[:, k], objects[:, j]).mean() for j in range(objects.shape[1])])
        for k in range(2)
    ])  # (track, object) mean IoU
    best = overlap.argmax(dim=1)
    assert best[0] != best[1]  # two filters, two objects
    assert overlap.max(dim=1).values.min() > 0.5  # measured 0.65, 0.66
    assert torch.equal(result.boxes, result.object_boxes[:, 0])


def test_more_objects_than_salient_ones_keep_searching_with_a_message():
    clip = SyntheticClip("moving_object", seed=0, frames=12)
    result = SalientTracker(default("tracker.objects=3")).run(clip)
    searching = [e for e in result.events if e["event"] == "searching"]
    assert [(e["frame"], e["object"], e["reason"]) for e in searching] == [(0, 1, "nothing salient"), (0, 2, "nothing salient")]
    assert all(p[1:] == [SEARCHING, SEARCHING] for p in result.object_phases)
    assert torch.isfinite(result.object_boxes).all()
    assert iou(result.boxes, clip.groundtruth).mean() > 0.6


def test_streaming_equals_batched_with_two_objects():
    clip = SyntheticClip("multi_object", seed=1, frames=10)
    tracker = SalientTracker(default("tracker.objects=2", "tracker.batch_frames=4"))
    batched = tracker.run(clip)
    steps = [tracker.init(clip.frame(0))] + [tracker.step(frame) for frame in clip.frames(1)]
    # batched and single-frame float32 reductions round differently: under 0.001 px apart
    assert torch.allclose(torch.stack([s.boxes for s in steps]), batched.object_boxes, atol=1e-3)
    assert [s.phases for s in steps] == batched.object_phases


@pytest.mark.slow
@pytest.mark.parametrize(
    "scenario, least_auc, least_precision",
    [("illumination_ramp", 0.7, 0.9), ("partial_occlusion", 0.6, 0.7), ("shape_scale_change", 0.35, 0.65)],
)
def test_default_tracker_follows_through_the_hard_scenarios(scenario, least_auc, least_precision):
    # measured on seed 0: illumination AUC 0.81, occlusion 0.68 (P@20 0.77), shape change 0.44 (P@20 0.73:
    # the box follows the object, but its size changes slower than the object's)
    from saltorch.evaluation.metrics import precision_at, success_auc

    clip = SyntheticClip(scenario, seed=0, frames=60)
    result = SalientTracker(default("tracker.init=groundtruth")).run(clip)
    assert success_auc(result.boxes, clip.groundtruth) > least_auc
    assert precision_at(result.boxes, clip.groundtruth) > least_precision


@pytest.mark.slow
def test_a_scene_cut_loses_every_object_and_re_detects(shared_data):
    from saltorch.data import open_clip
    from saltorch.data.transforms import splice_clips

    first = open_clip(str(shared_data / "tracking" / "David"), max_side=160).slice(0, 12)
    second = open_clip(str(shared_data / "tracking" / "RedTeam"), max_side=160).slice(0, 8)
    clip = splice_clips(first, second, 12)  # measured: the cut's difference 0.32, David's own at most 0.08
    result = SalientTracker(default("tracker.init=groundtruth")).run(clip)
    cuts = [e for e in result.events if e.get("reason") == "scene_cut"]
    assert [e["frame"] for e in cuts] == [12]
    assert result.phases[12] in (SHIFTING, SEARCHING) and torch.isfinite(result.boxes).all()
    # without the cut test the filter stays where the old object was
    kept = SalientTracker(default("tracker.init=groundtruth", "attention.cut_ratio=0")).run(clip)
    assert not any(e.get("reason") == "scene_cut" for e in kept.events)


def test_never_shift_keeps_following_the_lost_box():
    from saltorch.tracking.attention import FOLLOWING, FrameView

    clip = SyntheticClip("moving_object", seed=0, frames=2)
    tracker = SalientTracker(load_config(None, ["tracker.init=groundtruth", "attention.shift=none"]))
    tracker.init(clip.frame(0), clip.groundtruth[0])
    target = tracker.objects[0]
    frame = clip.frame(1)[None]
    fused = tracker.fuse(tracker.analyze(frame, clip.frame(0)), target.box)[0]
    view = FrameView(frame, fused, None, 1, lambda suppress: None,
                     lambda saliency, box, histogram: tracker._scorer(saliency, frame, box, histogram))
    box = target.box + 1.0
    held, score, phase = target.policy.shift(target, view, fused, box, [])
    assert phase == FOLLOWING and torch.equal(held, box) and target.box is box and score > 0


def test_confidence_check_cases():
    settings = AttentionConfig(patience=3, min_inside=0.5)
    assert confidence_check(True, 0.4, 0, settings) == (LEFT_FRAME, 0)  # confident, but left the frame
    assert confidence_check(True, 1.0, 2, settings) == (None, 0)  # a confident frame resets the count
    assert confidence_check(False, 1.0, 1, settings) == (None, 2)
    assert confidence_check(False, 1.0, 2, settings) == (LOW_CONFIDENCE, 0)  # the third unconfident frame


@pytest.mark.parametrize("radius", [0, 1, 2, 3, 7, 12, 40])
def test_running_maximum_matches_a_loop_over_each_window(radius):
    generator = torch.Generator().manual_seed(radius)
    values = torch.randn(2, 3, 17, 29, generator=generator)
    for dim in (-1, -2):
        moved = values.movedim(dim, -1)
        length = moved.shape[-1]
        expected = torch.stack([moved[..., max(0, i - radius): i + radius + 1].amax(dim=-1) for i in range(length)],
                               dim=-1).movedim(-1, dim)
        assert torch.equal(running_maximum(values, radius, dim=dim), expected)


def test_strongest_places_match_a_brute_force_window_search():
    generator = torch.Generator().manual_seed(3)
    saliency = torch.nn.functional.avg_pool2d(torch.rand(1, 1, 44, 56, generator=generator), 5, 1, 2)
    size = torch.tensor([9.0, 7.0])
    places = strongest_places(saliency, size, count=3)
    # the brute force: every window's mean, the best first, skipping windows within a window of a chosen one
    means = {(x, y): saliency[0, 0, y:y + 7, x:x + 9].mean().item() for y in range(44 - 6) for x in range(56 - 8)}
    # a chosen place is a local maximum over the windows within half a window
    def local_max(x, y):
        return all(means[(x, y)] >= means.get((x + dx, y + dy), -1) for dx in range(-4, 5) for dy in range(-3, 4))
    chosen = []
    for (x, y), _ in sorted(means.items(), key=lambda item: -item[1]):
        if len(chosen) == 3:
            break
        if local_max(x, y) and all(abs(x - a) >= 9 or abs(y - b) >= 7 for a, b in chosen):
            chosen.append((x, y))
    assert places.tolist() == [[x + 4.5, y + 3.5] for x, y in chosen]


def test_strongest_places_allowed_are_the_best_windows_whose_centres_pass():
    generator = torch.Generator().manual_seed(5)
    saliency = torch.nn.functional.avg_pool2d(torch.rand(1, 1, 44, 56, generator=generator), 5, 1, 2)
    saliency[..., 30:37, 40:49] += 1.0  # the strongest window, outside what is allowed
    size = torch.tensor([9.0, 7.0])
    allowed = lambda centers: centers[:, 0] < 30  # noqa: E731 (the left half of the frame)
    places = strongest_places(saliency, size, count=3, allowed=allowed)
    everywhere = strongest_places(saliency, size, count=10)
    assert everywhere[0].tolist() == [44.5, 33.5]
    # by hand: the frame's best windows in order, the disallowed ones left out, no two within a window
    chosen = []
    for center in everywhere[everywhere[:, 0] < 30].tolist():
        if len(chosen) < 3 and all(abs(center[0] - a) >= 9 or abs(center[1] - b) >= 7 for a, b in chosen):
            chosen.append(center)
    assert places.tolist() == chosen and len(chosen) == 3
    assert strongest_places(saliency, size, count=2, allowed=lambda centers: centers[:, 0] < 0).shape == (0, 2)


def _search_record(target, view, box, mine, windows, found) -> tuple:
    """One search as the tests of the places read it: (frame, the filter's box, its map, the windows searched, the
    lost box, the frames missing so far, the walk's x, y noise)."""
    return (view.frame, box.clone(), mine.clone(), windows.clone(), target.lost_box.clone(), target.missing,
            target.filter.base_noise[:2].clone())


def _recorded_searches(monkeypatch, overrides: list[str], record=_search_record) -> list[tuple]:
    """target_aware with ``overrides`` on the synthetic occlusion, with each search of the lost target recorded
    as it calls the template's locate: ``record(target, view, box, mine, windows, (found, response))``, by
    default :func:`_search_record` (``target.missing`` is already this frame's count)."""
    tracker = SalientTracker(load_config("configs/target_aware.yaml", overrides))
    searches = []
    search_known = ObjectAttention.search_known

    def recording(self, view, events, box, value, confident, mine, scorer):
        locate = self.template.locate
        def recorded(frame, windows):
            found = locate(frame, windows)
            searches.append(record(self, view, box, mine, windows, found))
            return found
        monkeypatch.setattr(self.template, "locate", recorded)
        try:
            return search_known(self, view, events, box, value, confident, mine, scorer)
        finally:
            monkeypatch.delattr(self.template, "locate")

    monkeypatch.setattr(ObjectAttention, "search_known", recording)
    tracker.run(SyntheticClip("full_occlusion", seed=0))
    return searches


@pytest.mark.parametrize("redetect", ["places", "crf"])
def test_a_lost_target_is_looked_for_at_its_maps_strongest_places_and_with_crf_at_the_crfs_box(redetect, monkeypatch):
    # ungated: every place is searched (test_a_gated_search_... checks what the gate keeps)
    searches = _recorded_searches(monkeypatch, ["tracker.init=groundtruth", f"attention.redetect={redetect}",
                                                "attention.reacquire_gate=0"])
    assert len(searches) >= 10
    segmented_boxes = 0
    for frame, box, mine, windows, _, _, _ in searches:
        centers = windows[:, :2] + windows[:, 2:] / 2
        places = strongest_places(mine, box[2:], count=4)
        assert torch.allclose(centers[: len(places)], places)  # then where it was lost
        _, segmented = detect_salient_object(mine, frame, [1.0], single_component=True)
        if redetect == "places" or not torch.isfinite(segmented).all():
            assert len(centers) == len(places) + 1
        else:  # the CRF's box of the target map, computed here on its own
            assert len(centers) == len(places) + 2
            assert torch.allclose(centers[-1], segmented[0, :2] + segmented[0, 2:] / 2)
            segmented_boxes += 1
        assert torch.allclose(windows[:, 2:], box[2:].expand(len(windows), 2))  # each of the box's size
    assert redetect == "places" or segmented_boxes >= 10


@pytest.mark.parametrize("gate, inside", [(1.0, 1 - math.exp(-0.5)), (3.03, 0.99)])
def test_within_gate_keeps_the_chi_square_share_of_where_the_walk_goes(gate, inside):
    # Monte Carlo of the walk itself: k independent normal steps of noise x the box's side, from the lost centre;
    # the share inside the gate is the chi-square (2 degrees of freedom) probability of gate^2
    generator = torch.Generator().manual_seed(0)
    lost, noise, frames = torch.tensor([30.0, 40.0, 12.0, 24.0]), torch.tensor([0.25, 0.1]), 9
    steps = torch.randn(40_000, frames, 2, generator=generator, dtype=torch.float64) * noise * lost[2:]
    ends = lost[:2] + lost[2:] / 2 + steps.sum(dim=1)
    share = within_gate(ends, lost.view(1, 4), noise, frames, gate).double().mean().item()
    assert share == pytest.approx(inside, abs=0.006)


def test_within_gate_of_a_walk_still_along_an_axis_reaches_the_origin_alone_along_it():
    boxes = torch.tensor([[0.0, 0.0, 10.0, 20.0], [100.0, 0.0, 10.0, 20.0]])  # centres (5, 10), (105, 10)
    centers = torch.tensor([[5.0, 10.0], [5.0, 30.0], [6.0, 10.0], [105.0, 10.0]])
    # noise only in y: a place off the centres' x is out of reach, however near; the two centres are in
    assert within_gate(centers, boxes, torch.tensor([0.0, 0.25]), frames=4, gate=3.0).tolist() == [True, True, False, True]


def test_within_gate_of_a_walk_on_the_mean_side_reaches_as_far_in_x_as_in_y():
    from saltorch.tracking.filter import mean_side

    thin = torch.tensor([[0.0, 0.0, 4.0, 16.0]])  # centre (2, 8), mean side 10: sigma 2.5 a step in x and y
    centers = torch.tensor([[2.0 + 7.4, 8.0], [2.0, 8.0 + 7.4], [2.0 + 7.6, 8.0], [2.0 + 2.9, 8.0]])
    noise = torch.tensor([0.25, 0.25])
    assert within_gate(centers, thin, noise, frames=1, gate=3.0, scale_of=mean_side).tolist() == [True, True, False, True]
    # on the box's own sides sigma is (1, 4): 7.4 px in x is out of reach, 7.4 px in y within it
    assert within_gate(centers, thin, noise, frames=1, gate=3.0).tolist() == [False, True, False, True]


def test_a_gated_search_looks_only_within_the_walks_reach_of_the_lost_box(monkeypatch):
    gate = 1.0
    searches = _recorded_searches(monkeypatch, ["tracker.init=groundtruth", f"attention.reacquire_gate={gate}"])
    assert len(searches) >= 10
    dropped = 0
    def reach(x, y, origin, steps):  # by hand: the distance in deviations of `steps` steps of the walk
        cx, cy, w, h = origin[0] + origin[2] / 2, origin[1] + origin[3] / 2, origin[2], origin[3]
        return math.hypot((x - cx) / (noise[0] * w * math.sqrt(steps)), (y - cy) / (noise[1] * h * math.sqrt(steps)))

    for _, box, mine, windows, lost, missing, noise in searches:
        centers = windows[:, :2] + windows[:, 2:] / 2
        # each place within the gate of where the target was lost or of the filter's box now
        assert all(min(reach(x, y, lost.tolist(), missing), reach(x, y, box.tolist(), missing)) <= gate
                   for x, y in centers.tolist())
        assert torch.allclose(centers[-1], lost[:2] + lost[2:] / 2)  # where it was lost is always looked at
        places = strongest_places(mine, box[2:], count=4)
        dropped += len(places) + 1 - len(centers)
    assert dropped > 0  # the gate did leave places out


def test_gated_places_are_the_strongest_windows_inside_the_gate(monkeypatch):
    # attention.reacquire_places: gate: the places are chosen among the windows the gate keeps, not over the
    # frame and then gated (where the frame's strongest lie outside the gate, others inside it are looked at)
    gate = 1.0
    searches = _recorded_searches(monkeypatch, ["tracker.init=groundtruth", f"attention.reacquire_gate={gate}",
                                                "attention.reacquire_places=gate"])
    assert len(searches) >= 10
    more = 0
    for _, box, mine, windows, lost, missing, noise in searches:
        centers = windows[:, :2] + windows[:, 2:] / 2
        gated = lambda c: within_gate(c, torch.stack([lost, box]), noise, missing, gate)  # noqa: E731
        places = strongest_places(mine, box[2:], count=4, allowed=gated)
        assert torch.allclose(centers[:-1], places) and torch.allclose(centers[-1], lost[:2] + lost[2:] / 2)
        assert gated(centers).all()
        framewide = strongest_places(mine, box[2:], count=4)
        more += len(places) - int(gated(framewide).sum())
    assert more > 0  # it looked at places the frame's strongest four left out


def test_a_search_with_the_followed_box_moves_the_target_only_to_a_place_answering_above_it(monkeypatch):
    # attention.search_followed: the box the filter follows is one of the windows searched, so the place found
    # is elsewhere only where the template answers there above the box followed
    def record(target, view, box, mine, windows, found):
        _, followed = CorrelationTemplate.locate(target.template, view.frame, box.view(1, 4))  # its window alone
        return box.clone(), windows.clone(), float(found[1].map.max()), float(followed.map.max())

    searches = _recorded_searches(monkeypatch, ["tracker.init=groundtruth", "attention.search_followed=true"], record)
    assert len(searches) >= 10
    elsewhere = 0
    for box, windows, peak, followed_peak in searches:
        centers = windows[:, :2] + windows[:, 2:] / 2
        assert torch.allclose(centers[-1], box[:2] + box[2:] / 2)  # after the places and where it was lost
        assert peak >= followed_peak
        elsewhere += peak > followed_peak
    assert 0 < elsewhere < len(searches)  # both: another place answered above the box, and the box best


def test_a_lost_target_is_searched_for_while_its_filter_follows_and_models_do_not_learn():
    config = load_config("configs/target_aware.yaml", ["tracker.init=groundtruth"])
    clip = SyntheticClip("full_occlusion", seed=0)
    tracker = SalientTracker(config)
    searched, before = 0, None
    for index, frame in enumerate(clip):
        step = tracker.init(frame, clip.groundtruth[0]) if index == 0 else tracker.step(frame)
        target = tracker.objects[0]
        if step.phase == SEARCHING:
            assert target.holds  # the filter keeps following
            if before is not None:  # and neither the template nor the colour model learns
                assert torch.equal(target.template.numerator, before[0]) and torch.equal(target.target.table, before[1])
            before, searched = (target.template.numerator.clone(), target.target.table.clone()), searched + 1
        else:
            before = None
    assert searched >= 20  # the 30 hidden frames, less the frames it takes to lose it


def test_a_translation_filter_keeps_learning_while_the_lost_target_is_searched_for():
    # LCT's translation filter: the judging filter and the colour model are frozen while searching, the
    # translation filter (behind the particle score) learns on every followed frame
    config = load_config("ablations/target_aware_translation_filter", ["tracker.init=groundtruth"])
    clip = SyntheticClip("full_occlusion", seed=0)
    tracker = SalientTracker(config)
    searched, learnt, before = 0, 0, None
    for index, frame in enumerate(clip):
        step = tracker.init(frame, clip.groundtruth[0]) if index == 0 else tracker.step(frame)
        template = tracker.objects[0].template
        if step.phase == SEARCHING:
            if before is not None:
                assert torch.equal(template.numerator, before[0])
                learnt += not torch.equal(template.translation[0], before[1])
            before, searched = (template.numerator.clone(), template.translation[0].clone()), searched + 1
        else:
            before = None
    assert searched >= 20 and learnt == searched - 1  # every searched frame after the first taught it


def test_the_displacement_is_counted_on_doubted_frames_alone_with_displacement_frames_doubted(monkeypatch):
    clip = SyntheticClip("moving_object", seed=0, frames=9)
    config = load_config("ablations/target_aware_doubted_displacement", ["tracker.init=groundtruth"])
    tracker = SalientTracker(config)
    tracker.init(clip.frame(0), clip.groundtruth[0])
    target = tracker.objects[0]
    verdicts, judged, counted = iter([True, False] * 4), [], []

    def judge(response, remember=True):
        judged.append(next(verdicts))
        return judged[-1]

    monkeypatch.setattr(target.template, "judge", judge)
    original = target.scorer
    def scorer(view, mine, coherent=True, template=None, displacement=True):
        made = original(view, mine, coherent, template, displacement)
        if coherent:
            counted.append(made.previous_box is not None)
        return made
    monkeypatch.setattr(target, "scorer", scorer)
    for index in range(1, 9):
        tracker.step(clip.frame(index))
    assert judged == [True, False] * 4
    assert counted == [not confident for confident in judged]  # the last box given to eq. 14 on doubted frames
    with pytest.raises(ConfigError, match="likelihood.displacement_frames: got doubted with attention.confidence"):
        load_config("ablations/target_aware_doubted_displacement", ["attention.confidence=saliency"])
    from saltorch.tracking.learning import LearnableTracker

    with pytest.raises(ValueError, match="likelihood.displacement_frames: the displacement on doubted frames alone"):
        LearnableTracker(config)


def test_a_scorer_without_the_last_box_scores_as_a_displacement_gain_of_zero():
    # what ObjectAttention.scorer(displacement=False) leaves out: eq. 14's move, the colour chi2 kept
    from dataclasses import replace

    from saltorch.tracking.likelihood import RegionScorer

    generator = torch.Generator().manual_seed(5)
    frame = torch.rand(1, 3, 60, 80, generator=generator)
    saliency = torch.rand(1, 1, 60, 80, generator=generator)
    likelihood = load_config("ablations/target_aware_displacement_term").likelihood  # the term at the paper's 5
    last = torch.tensor([20.0, 15.0, 24.0, 18.0], dtype=torch.float64)
    particles = last.float() + torch.randn(1, 40, 4, generator=generator) * torch.tensor([4.0, 4.0, 0.0, 0.0])
    histogram = RegionScorer(saliency, frame, likelihood).histograms(last.view(1, 1, 4))[:, 0]
    without = RegionScorer(saliency, frame, likelihood, None, histogram)(particles)
    zero = RegionScorer(saliency, frame, replace(likelihood, displacement_gain=0.0), last, histogram)(particles)
    counted = RegionScorer(saliency, frame, likelihood, last, histogram)(particles)
    assert torch.allclose(without, zero, atol=1e-4)
    assert (counted < without - 1e-3).any()  # the move from the last box costs where it is counted


@pytest.mark.parametrize("scale_frames", ["confident", "every"])
def test_the_size_is_searched_on_doubted_frames_only_with_scale_frames_every(scale_frames, monkeypatch):
    # every frame judged unconfident: with scale_frames confident the size is never searched (nor learnt), with
    # every it is searched on each followed frame while the models stay frozen
    clip = SyntheticClip("moving_object", seed=0, frames=8)
    config = load_config("configs/target_aware.yaml", ["tracker.init=groundtruth", f"template.scale_frames={scale_frames}"])
    tracker = SalientTracker(config)
    tracker.init(clip.frame(0), clip.groundtruth[0])
    target = tracker.objects[0]
    searched, updated = [], []
    monkeypatch.setattr(target.template, "judge", lambda response, remember=True: False)
    original = target.template.search_scale
    monkeypatch.setattr(target.template, "search_scale", lambda *a, **k: searched.append(1) or original(*a, **k))
    # a doubted frame's update (confident=False) teaches only a translation filter, which this config has not
    monkeypatch.setattr(target.template, "update", lambda *a, confident=True, **k: confident and updated.append(1))
    for index in range(1, 5):
        tracker.step(clip.frame(index))
    assert updated == [] and len(searched) == (4 if scale_frames == "every" else 0)
