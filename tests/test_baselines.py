import pytest
import torch

from saltorch.boxes import iou
from saltorch.data import SyntheticClip
from saltorch.errors import ConfigError
from saltorch.evaluation.metrics import success_auc
from saltorch.tracking.baselines import BASELINES, _int_box, make_baseline
from saltorch.tracking.protocol import StartBoxRequired, Tracker, TrackResult, TrackStep, track_clip


@pytest.fixture(scope="module")
def clip():
    return SyntheticClip("moving_object", seed=3, frames=30)


@pytest.mark.parametrize("name", sorted(BASELINES))
def test_baselines_follow_a_salient_object(clip, name):
    tracker = make_baseline(name)
    assert isinstance(tracker, Tracker)
    done = []
    result = tracker.run(clip, clip.groundtruth[0], progress=done.append)
    assert isinstance(result, TrackResult) and done == list(range(1, 31))
    boxes, seconds = result.boxes, result.seconds
    assert boxes.shape == (30, 4) and len(seconds) == 30 and torch.isfinite(boxes).all()
    assert result.object_boxes.shape == (30, 1, 4) and set(result.phases) <= {"tracking", "lost"}
    assert iou(boxes[0], clip.groundtruth[0]).item() > 0.95  # frame 1 is the start box (integer pixels)
    assert success_auc(boxes, clip.groundtruth) > 0.6  # measured 0.83 (MIL) to 0.95 (mean-shift) on 40 frames


def test_int_box_stays_inside_the_frame():
    assert _int_box(torch.tensor([-5.0, 2.4, 20.0, 10.6]), (20, 30)) == (0, 2, 15, 11)
    assert _int_box(torch.tensor([29.7, 19.9, 5.0, 5.0]), (20, 30)) == (29, 19, 1, 1)


def test_camshift_keeps_its_box_when_the_color_disappears(clip):
    tracker = make_baseline("camshift")
    start = tracker.init(clip.frame(0), clip.groundtruth[0])
    assert isinstance(start, TrackStep) and start.phase == "tracking" and start.score == 1.0
    step = tracker.step(torch.full((3, 240, 320), 0.5))  # a grey frame: nothing to back-project
    assert torch.isfinite(step.box).all() and step.box[2] > 0 and step.box[3] > 0


def test_run_is_the_protocol_loop_driven_step_by_step(clip):
    """A baseline's run gives exactly the boxes of init then step by hand (the one whole-clip loop)."""
    by_hand = make_baseline("kcf")
    frames = list(clip.frames())
    boxes = [by_hand.init(frames[0], clip.groundtruth[0]).box] + [by_hand.step(f).box for f in frames[1:]]
    assert torch.equal(make_baseline("kcf").run(clip, clip.groundtruth[0]).boxes, torch.stack(boxes))
    assert torch.equal(track_clip(make_baseline("kcf"), clip, clip.groundtruth[0]).boxes, torch.stack(boxes))


@pytest.mark.parametrize("name", sorted(BASELINES))
def test_a_baseline_cannot_start_without_a_box(clip, name):
    with pytest.raises(StartBoxRequired, match="needs a start box"):
        make_baseline(name).init(clip.frame(0))


def test_errors():
    with pytest.raises(ConfigError, match="baseline: got 'nope', allowed: csrt"):
        make_baseline("nope")
    with pytest.raises(RuntimeError, match="before init"):
        make_baseline("kcf").step(torch.zeros(3, 8, 8))
