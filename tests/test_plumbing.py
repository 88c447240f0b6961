"""saltorch.tracking.protocol's loop, saltorch.tracking.registry's registry and
saltorch.evaluation.experiment's shared command-line pieces."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest
import torch

from helpers import ConstantVelocity, HoldFirstBox

from saltorch.config import load_config
from saltorch.data import SyntheticClip
from saltorch.errors import SaltorchError
from saltorch.evaluation.experiment import (
    REQUIRED,
    TRACKING_CLIPS,
    add_arguments,
    command,
    failure_message,
    left_out_notes,
    markdown_table,
)
from saltorch.tracking.baselines import BASELINES
from saltorch.tracking.protocol import Tracker, TrackStep, result_of_steps, track_clip, track_frames
from saltorch.tracking.registry import (
    TRACKERS,
    build_tracker,
    load_user_tracker,
    run_tracker,
    takes_config,
    tracker_factory,
)
from saltorch.tracking.tracker import SalientTracker


@pytest.fixture(scope="module")
def clip():
    return SyntheticClip("moving_object", seed=1, frames=8, size=(48, 64))


# -- the protocol ---------------------------------------------------------------------------------------------


def test_track_clip_drives_init_then_step_and_times_each_frame(clip):
    done = []
    result = track_clip(ConstantVelocity(load_config(None)), clip, clip.groundtruth[0], progress=done.append)
    assert done == list(range(1, 9)) and len(result.seconds) == 8 and all(s >= 0 for s in result.seconds)
    expected = clip.groundtruth[0] + torch.arange(8.0)[:, None] * torch.tensor([1.0, 0, 0, 0])
    assert torch.equal(result.boxes, expected)
    # a one-object tracker's steps fill the per-object fields
    assert result.object_boxes.shape == (8, 1, 4) and result.object_phases == [["tracking"]] * 8
    assert result.scores.tolist() == [1.0] * 8 and result.num_objects == 1


def test_track_frames_rejects_a_step_that_is_not_a_track_step(clip):
    class ReturnsABox(HoldFirstBox):
        def step(self, frame):
            return self.box

    with pytest.raises(TypeError, match="ReturnsABox.step returned Tensor, expected a TrackStep"):
        track_clip(ReturnsABox(), clip, clip.groundtruth[0])
    with pytest.raises(SaltorchError, match="no frame to track"):
        track_frames(HoldFirstBox(), [], clip.groundtruth[0])


def test_result_of_steps_keeps_every_object_of_a_multi_object_step():
    boxes = torch.tensor([[1.0, 2, 3, 4], [5, 6, 7, 8]])
    step = TrackStep(boxes[0], 0.5, "tracking", boxes=boxes, scores=[0.5, 0.2], phases=["tracking", "searching"])
    result = result_of_steps([step, step], [0.1, 0.2])
    assert result.object_boxes.shape == (2, 2, 4) and result.object_phases[1] == ["tracking", "searching"]


def test_every_registered_tracker_follows_the_protocol():
    config = load_config(None)
    for name in TRACKERS:
        assert isinstance(build_tracker(name, config), Tracker), name
    assert set(BASELINES) < set(TRACKERS) and TRACKERS["saltorch"] is SalientTracker


def test_the_twin_runs_in_the_evaluation(tmp_path):
    from test_evaluate import write_clip

    from saltorch.evaluation.jobs import SCORED
    from saltorch.evaluation.runner import evaluate_trackers

    write_clip(tmp_path / "clips" / "clip0", frames=6)
    (row,) = evaluate_trackers(tmp_path / "clips", "learnable", tmp_path / "out", overrides=["tracker.particles=20"],
                               progress=False)
    assert row.status == SCORED and row.auc > 0.3, row


# -- the registry -------------------------------------------------------------------------------------------------


def test_the_config_convention():
    assert takes_config(SalientTracker) and takes_config(ConstantVelocity)
    assert not takes_config(HoldFirstBox) and not any(takes_config(f) for f in BASELINES.values())
    built = build_tracker("helpers:ConstantVelocity", load_config(None, ["seed=5"]))
    assert isinstance(built, ConstantVelocity) and built.seed == 5


def test_run_tracker_uses_the_trackers_own_run_or_the_loop(clip):
    class OwnRun(HoldFirstBox):
        def run(self, clip, init_box=None, progress=None):
            return track_clip(ConstantVelocity(load_config(None)), clip, init_box, progress)

    start = clip.groundtruth[0]
    assert torch.equal(run_tracker(HoldFirstBox(), clip, start).boxes, start.expand(8, 4))
    assert not torch.equal(run_tracker(OwnRun(), clip, start).boxes, start.expand(8, 4))


@pytest.mark.parametrize("reference, message", [
    ("nosuch.module:X", "cannot import nosuch.module"),
    ("os:path", "is a module, not a tracker class"),
    ("os:sep", "is a str, not a tracker class"),
    ("helpers:NoStep", "has no step method"),
    ("helpers:", "a user's tracker is named pkg.module:Class"),
])
def test_bad_user_trackers_name_the_option(reference, message):
    with pytest.raises(SaltorchError, match=message) as caught:
        load_user_tracker(reference, "--trackers")
    assert str(caught.value).startswith("--trackers: ")


def test_unknown_name_lists_the_registry():
    with pytest.raises(SaltorchError) as caught:
        tracker_factory("nope")
    assert ", ".join(TRACKERS) in str(caught.value)
    assert tracker_factory("helpers:HoldFirstBox") is HoldFirstBox


# -- saltorch.evaluation.experiment -----------------------------------------------------------------------------------


def test_add_arguments_adds_only_what_is_asked():
    parser = add_arguments(argparse.ArgumentParser(), clips=TRACKING_CLIPS, max_frames=100, workers=2, threads=True,
                           trackers="saltorch,kcf", quiet="no bar", overrides="overrides")
    args = parser.parse_args(["seed=3"])
    assert (args.clips, args.max_frames, args.workers, args.threads, args.trackers, args.quiet, args.overrides) == (
        TRACKING_CLIPS, 100, 2, None, "saltorch,kcf", False, ["seed=3"])
    assert not hasattr(args, "out") and not hasattr(args, "config")
    with pytest.raises(SystemExit):
        add_arguments(argparse.ArgumentParser(), trackers=REQUIRED).parse_args([])
    assert TRACKING_CLIPS == Path(__file__).resolve().parents[2] / "shared" / "data" / "tracking"


def test_command_turns_errors_and_interrupts_into_exit_codes(capsys):
    @command("nothing lost")
    def interrupted(argv=None):
        raise KeyboardInterrupt

    @command()
    def fine(argv=None):
        return 0

    @command()
    def bug(argv=None):
        raise RuntimeError("a bug keeps its traceback")

    assert interrupted() == 130 and capsys.readouterr().err == "saltorch: interrupted; nothing lost\n"
    assert fine() == 0
    with pytest.raises(RuntimeError):
        bug()


def test_failure_lines_and_tables():
    from saltorch.evaluation.jobs import FAILED, SCORED, SKIPPED, Row

    rows = [Row("a", "c0", status=SCORED), Row("a", "c1", status=FAILED, note="ValueError: x"),
            Row("b", "c0", status=SKIPPED, note="no box")]
    assert failure_message(rows) == "1 of 3 jobs failed: a/c1 (ValueError: x) (see errors.csv; a rerun retries them)"
    assert failure_message(rows[:1]) is None and left_out_notes(rows[:1]) == []
    assert left_out_notes(rows) == ["", "Left out:", "", "- a / c1: failed (ValueError: x)", "- b / c0: skipped (no box)"]
    assert markdown_table(["x"], []) == ["| x |", "|---|"]
