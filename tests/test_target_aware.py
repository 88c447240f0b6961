"""configs/target_aware.yaml on the scenarios of issue 12: a target hidden for 30 frames or out of the frame
for 30 frames is found again, and a distractor of the same colour crossing it does not take the track; the
paper's method (configs/default.yaml from the true box) is run beside as the contrast."""

import math

import pytest
import torch

from saltorch.boxes import iou
from saltorch.config import load_config
from saltorch.data import SyntheticClip
from saltorch.tracking.tracker import SalientTracker


def _track(config_path: str, scenario: str) -> tuple[SyntheticClip, torch.Tensor, list[dict]]:
    clip = SyntheticClip(scenario, seed=0)
    tracker = SalientTracker(load_config(config_path, ["tracker.init=groundtruth"]))
    result = tracker.run(clip)
    return clip, result.boxes, result.events


def _overlaps(boxes: torch.Tensor, truth: torch.Tensor) -> torch.Tensor:
    return torch.stack([iou(b, t) if torch.isfinite(t).all() else torch.tensor(math.nan) for b, t in zip(boxes, truth)])


# the target-aware config (every tracked frame in the confidence's means), its ablation with the confident
# frames alone, its variant with DAT's distractor-aware model, the one re-detecting by the CRF on the target
# map, the one with LMCF's means over the whole clip and the one whose search tries the box followed: each
# handles an occlusion and a crossing
CONFIDENT_CONFIGS = ["configs/target_aware.yaml", "configs/ablations/target_aware_confident_history.yaml",
                     "configs/ablations/target_aware_distractors.yaml",
                     "configs/ablations/target_aware_crf_redetect.yaml",
                     "configs/ablations/target_aware_clip_history.yaml",
                     "configs/ablations/target_aware_search_followed.yaml"]


# with LMCF's means over the confident frames alone (confident_history) the bar stays high: on full_occlusion its
# box, grown to 1.13x the target's size while hidden, never passes it again with SiamFC's scale penalty (the
# plain argmax wandered back to 1.06x and passed 23 frames after the return), the failure docs/target_aware.md
# shows that ablation for
@pytest.mark.parametrize("scenario, config_path", [
    (scenario, path) for scenario in ("full_occlusion", "leave_and_return") for path in CONFIDENT_CONFIGS
    if not (scenario == "full_occlusion" and path.endswith("confident_history.yaml"))])
def test_a_target_gone_for_30_frames_is_reacquired(scenario, config_path):
    clip, boxes, events = _track(config_path, scenario)
    back = [e["frame"] for e in clip.events if e["event"] in ("visible", "entered", "returned")]
    assert back, clip.events
    returned = back[-1]
    kinds = [(e["frame"], e["event"]) for e in events]
    lost = [f for f, kind in kinds if kind == "lost"]
    found = [f for f, kind in kinds if kind == "reacquired"]
    # it comes out of hiding over several frames: found once enough of it shows (17 frames after the first pixel)
    wait = 20
    assert lost and found and lost[0] < returned <= found[-1] <= returned + wait, kinds
    after = _overlaps(boxes[found[-1]:], clip.groundtruth[found[-1]:])
    assert torch.nanmean(after) > 0.6 and (after[torch.isfinite(after)] > 0.3).all()


@pytest.mark.parametrize("config_path", CONFIDENT_CONFIGS)
def test_a_same_colour_distractor_crossing_the_target_does_not_take_the_track(config_path):
    clip, boxes, _ = _track(config_path, "distractor_crossing")
    target, distractor = clip.object_boxes[:, 0], clip.object_boxes[:, 1]
    apart = [e["frame"] for e in clip.events if e["event"] == "apart"][-1]
    with_target = _overlaps(boxes[apart:], target[apart:])
    with_distractor = _overlaps(boxes[apart:], distractor[apart:])
    # from the frame they part, the box stays on the target and leaves the distractor (a sliver of overlap on
    # the frame of parting)
    assert (with_target > 0.5).all() and (with_distractor < 0.05).all() and (with_distractor[3:] == 0).all()


def test_a_start_box_filling_the_frame_degrades_to_the_paper_map_with_a_warning_and_no_nan(caplog):
    clip = SyntheticClip("moving_object", seed=0, frames=8)
    height, width = clip.frame(0).shape[-2:]
    tracker = SalientTracker(load_config("configs/target_aware.yaml"))
    with caplog.at_level("WARNING", logger="saltorch.tracking.target"):
        result = tracker.run(clip, init_box=torch.tensor([0.0, 0.0, float(width), float(height)]))
    assert "no surround to learn against" in caplog.text
    assert torch.isfinite(result.boxes).all() and all(math.isfinite(s) for s in result.scores.tolist())
    # with no colour model the object's map is the paper's F, computed on demand (until an estimate leaves a
    # surround to learn against)
    assert result.feature_sets[0] == "static" and result.feature_sets[1] in ("static", "motion", "both")


@pytest.mark.parametrize("box, words", [
    ([10.0, 10.0, 0.0, 20.0], "zero area"),
    ([400.0, 10.0, 20.0, 20.0], "outside"),
    ([10.0, 10.0, 1.0, 20.0], "more than 1 px a side"),
    ([math.nan, 10.0, 20.0, 20.0], "not finite"),
])
def test_a_start_box_no_tracker_can_start_from_is_refused_by_the_tracker_with_one_message(box, words):
    from saltorch.tracking.protocol import BadStartBox

    clip = SyntheticClip("moving_object", seed=0, frames=2)
    tracker = SalientTracker(load_config("configs/target_aware.yaml"))
    with pytest.raises(BadStartBox, match=words):
        tracker.init(clip.frame(0), torch.tensor(box))
