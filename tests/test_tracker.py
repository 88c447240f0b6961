import contextlib
import math
import threading

import pytest
import torch
import torch.nn.functional as F
from kornia.color import rgb_to_grayscale

from saltorch.boxes import iou
from saltorch.config import dump_config, load_config
from saltorch.data import SyntheticClip, load_clip, open_clip
from saltorch.errors import ClipError, ConfigError
from saltorch.evaluation.metrics import success_auc
from saltorch.saliency.fusion import frame_difference_motion
from saltorch.tracking import cores
from saltorch.tracking.attention import ESTABLISHING, FOLLOWING, SEARCHING
from saltorch.tracking.filter import RESAMPLERS
from saltorch.tracking import likelihood as likelihood_module
from saltorch.tracking import target as target_module
from saltorch.tracking import tracker as tracker_module
from saltorch.tracking.protocol import track_frames
from saltorch.tracking.tracker import SalientTracker


def config(*overrides: str):
    """The default config, started from the true box unless an override says otherwise."""
    return load_config(None, ["tracker.init=groundtruth", *overrides])


@pytest.fixture(scope="module")
def moving_clip():
    return SyntheticClip("moving_object", seed=3, frames=40)


STATIC = "fusion.selection=static"


def test_tracks_the_synthetic_object_on_static_features(moving_clip):
    result = SalientTracker(config(STATIC)).run(moving_clip)
    assert result.boxes.shape == (40, 4)
    assert result.phases[0] == ESTABLISHING and set(result.phases[1:]) == {FOLLOWING}
    assert set(result.feature_sets) == {"static"}
    assert success_auc(result.boxes, moving_clip.groundtruth) > 0.75  # measured 0.86


def test_default_selects_motion_before_a_still_camera(moving_clip):
    # still camera, moving object: every frame after the first uses the motion set, with saliency-ratio
    # weights that change from frame to frame and sum to 1
    result = SalientTracker(config()).run(moving_clip)
    assert result.feature_sets[0] == "static" and set(result.feature_sets[1:]) == {"motion"}
    weights = [list(w.values()) for w in result.weights[1:]]
    assert all(abs(sum(w) - 1) < 1e-5 for w in weights) and len({tuple(w) for w in weights}) > 10
    assert set(result.weights[1]) == {"motion_contrast", "motion_center_surround", "motion_distribution"}
    assert success_auc(result.boxes, moving_clip.groundtruth) > 0.4  # measured 0.50: motion maps are weaker here


def test_camera_pan_selects_static_features():
    clip = SyntheticClip("camera_pan", seed=0, frames=30)
    result = SalientTracker(config()).run(clip)
    assert result.feature_sets.count("static") > 0.6 * len(clip)
    assert success_auc(result.boxes, clip.groundtruth) > 0.5


def test_streaming_equals_batched_run(moving_clip):
    tracker = SalientTracker(config("tracker.batch_frames=7"))
    batched = tracker.run(moving_clip)
    streamed = [tracker.init(moving_clip.frame(0), moving_clip.groundtruth[0]).box]
    streamed += [tracker.step(frame).box for frame in moving_clip.frames(1)]
    # batched and single-frame reductions round differently in float32: under 0.001 px apart
    assert torch.allclose(torch.stack(streamed), batched.boxes, atol=1e-3)


@pytest.mark.parametrize("name", ["default", "target_aware"])
def test_a_tracker_started_again_forgets_its_last_track(moving_clip, name):
    """A toolkit keeps one tracker for every sequence: init on a clip of another size after a track must give
    the track a new tracker gives (the last frame of the earlier clip is not the new one's previous frame)."""
    other = SyntheticClip("moving_object", seed=4, frames=6, size=(90, 150))
    fresh, reused = (SalientTracker(load_config(name, ["tracker.init=groundtruth"])) for _ in range(2))
    for frame_index, frame in enumerate(moving_clip.frames(0, 5)):
        reused.init(frame, moving_clip.groundtruth[0]) if frame_index == 0 else reused.step(frame)

    def track(tracker):
        boxes = [tracker.init(other.frame(0), other.groundtruth[0]).box]
        return torch.stack(boxes + [tracker.step(frame).box for frame in other.frames(1)])

    assert torch.equal(track(reused), track(fresh))


@pytest.mark.parametrize("name", ["default", "target_aware"])
def test_steps_in_inference_mode_give_the_track_without_it_and_the_callers_own_boxes(moving_clip, name, monkeypatch):
    # inference mode is for speed alone (no version counters, no autograd records on the many small ops): the
    # reference is the same tracker without it, and what it hands back is the caller's to change
    settings = load_config(name, ["tracker.init=groundtruth"])
    clip = moving_clip.slice(0, 8)
    tracker = SalientTracker(settings)
    result = tracker.run(clip)
    step = tracker.step(moving_clip.frame(8))
    assert tracker.objects[0].box.is_inference()  # its state was made in inference mode
    assert not result.boxes.is_inference() and not step.box.is_inference() and not step.boxes.is_inference()
    box = step.box.clone()
    step.box += 1  # in place: refused on an inference tensor outside inference mode
    assert torch.equal(step.box, box + 1) and torch.equal(step.boxes[0], step.box)
    with monkeypatch.context() as patched:
        patched.setattr(torch, "inference_mode", lambda mode=True: contextlib.nullcontext())
        plain = SalientTracker(settings)
        expected = plain.run(clip)
        expected_step = plain.step(moving_clip.frame(8))
        assert not plain.objects[0].box.is_inference()
    assert torch.equal(result.boxes, expected.boxes) and torch.equal(result.scores, expected.scores)
    assert result.events == expected.events and torch.equal(box, expected_step.box)


def test_same_seed_same_track_other_seed_other_track(moving_clip):
    first = SalientTracker(config("seed=5")).run(moving_clip).boxes
    assert torch.equal(first, SalientTracker(config("seed=5")).run(moving_clip).boxes)
    assert not torch.equal(first, SalientTracker(config("seed=6")).run(moving_clip).boxes)


@pytest.mark.parametrize("resample", sorted(set(RESAMPLERS) - {"systematic"}))
def test_every_resampler_tracks(moving_clip, resample):
    result = SalientTracker(config(f"tracker.resample={resample}", "tracker.estimate=best", STATIC)).run(moving_clip)
    assert success_auc(result.boxes, moving_clip.groundtruth) > 0.5


@pytest.mark.parametrize("overrides", [[], ["likelihood.spatial_gain=0"]])  # the first frame's grey made or not
def test_the_scene_cut_difference_on_demand_is_the_half_size_frame_difference(moving_clip, overrides):
    # without the maps (fusion.target.mix 1) each frame's difference is taken at half size, the previous
    # frame's half-size grey kept from its own step: it must equal the difference of the pair made afresh
    settings = load_config("configs/target_aware.yaml", ["tracker.init=groundtruth", *overrides])
    tracker = SalientTracker(settings)
    assert tracker.maps_on_demand
    seen = []
    change = tracker._change

    def recorded_change(frame, previous):
        seen.append((frame, previous, change(frame, previous)))
        return seen[-1][2]

    tracker._change = recorded_change
    tracker.run(moving_clip.slice(0, 6))
    assert seen[0][1] is None and math.isnan(seen[0][2])  # the first frame has none before it
    assert len(seen) == 6
    for frame, previous, value in seen[1:]:
        pair = F.avg_pool2d(rgb_to_grayscale(torch.cat([previous[None], frame])), 2)
        expected = frame_difference_motion(pair[:1], pair[1:], settings.fusion.band, settings.fusion.smoothing / 2)[1]
        assert value == float(expected[0]) and value > 0


@pytest.mark.parametrize("overrides", [[], ["likelihood.spatial_gain=0", "attention.cut_ratio=0"]])
def test_frames_read_ahead_give_the_track_of_frames_read_in_turn(moving_clip, overrides, monkeypatch):
    # the grey, edges and scene-cut change of each frame are made in the reading thread and taken by the step
    # (not made again): the boxes, scores and events are those of the frames read one by one
    settings = load_config("configs/target_aware.yaml", ["tracker.init=groundtruth", "threads=1", *overrides])
    clip = moving_clip.slice(0, 8)
    with cores.in_turn():
        in_turn = track_frames(SalientTracker(settings), clip.frames(), clip.groundtruth[0])
    threads = []
    made = tracker_module._gray_levels

    def recorded(frame):
        threads.append(threading.current_thread().name)
        return made(frame)

    quantized = []
    quantize = target_module.quantize_field

    def recorded_bins(frame, bins):
        quantized.append(threading.current_thread().name)
        return quantize(frame, bins)

    histogram_bins = []
    joint_bins = likelihood_module._joint_bins

    def recorded_joint_bins(position, bins):
        histogram_bins.append(threading.current_thread().name)
        return joint_bins(position, bins)

    monkeypatch.setattr(tracker_module, "_gray_levels", recorded)
    monkeypatch.setattr(tracker_module, "quantize_field", recorded_bins)
    monkeypatch.setattr(target_module, "quantize_field", recorded_bins)
    monkeypatch.setattr(likelihood_module, "_joint_bins", recorded_joint_bins)
    tracker = SalientTracker(settings)
    ahead = track_frames(tracker, tracker.read_ahead(clip.frames()), clip.groundtruth[0])
    assert torch.equal(ahead.boxes, in_turn.boxes) and torch.equal(ahead.scores, in_turn.scores)
    assert ahead.events == in_turn.events and ahead.phases == in_turn.phases
    assert len(threads) == len(clip) and all(name.startswith("frames") for name in threads)
    # the colour models took each frame's bins from the reading thread rather than quantise it again, and so
    # did eq. 14's colour integral histogram (its region's bins cropped from the frame's)
    assert len(quantized) == len(clip) and all(name.startswith("frames") for name in quantized)
    assert len(histogram_bins) == len(clip) and all(name.startswith("frames") for name in histogram_bins)
    assert tracker._ahead is None


def test_frames_read_ahead_after_a_start_in_turn_keep_the_scene_cut_test(moving_clip):
    # the first frame read ahead has none read before it: its scene-cut change is the step's own, from the
    # tracker's previous frame, so a reader started mid-track gives the track of frames read in turn
    settings = load_config("configs/target_aware.yaml", ["tracker.init=groundtruth", "threads=1"])
    clip = moving_clip.slice(0, 6)
    tracks = []
    for reads_ahead in (False, True):
        tracker = SalientTracker(settings)
        with contextlib.nullcontext() if reads_ahead else cores.in_turn():
            tracker.init(clip.frame(0), clip.groundtruth[0])
            frames = tracker.read_ahead(clip.frames(1)) if reads_ahead else clip.frames(1)
            boxes = torch.stack([tracker.step(frame).box for frame in frames])
        tracks.append((boxes, list(tracker.scene_cut.changes)))
    assert torch.equal(tracks[0][0], tracks[1][0])
    assert tracks[0][1] == tracks[1][1] and len(tracks[1][1]) == 5  # every frame after the first tested


def test_a_frame_that_fails_to_read_ahead_raises_in_the_track(moving_clip):
    tracker = SalientTracker(load_config("configs/target_aware.yaml", ["tracker.init=groundtruth", "threads=1"]))

    def frames():
        yield from moving_clip.frames(0, 3)
        raise ClipError("frame 4 does not decode")

    with pytest.raises(ClipError, match="frame 4"):
        track_frames(tracker, tracker.read_ahead(frames()), moving_clip.groundtruth[0])
    assert tracker._ahead is None
    # the same tracker starts again cleanly, frames read in turn
    with cores.in_turn():
        again = track_frames(tracker, moving_clip.frames(0, 3), moving_clip.groundtruth[0])
    fresh = SalientTracker(load_config("configs/target_aware.yaml", ["tracker.init=groundtruth", "threads=1"]))
    assert torch.equal(again.boxes, track_frames(fresh, moving_clip.frames(0, 3), moving_clip.groundtruth[0]).boxes)


def test_init_from_saliency_finds_the_object(moving_clip):
    tracker = SalientTracker(config("tracker.init=saliency", STATIC))
    first = tracker.init(moving_clip.frame(0))
    assert first.phase == ESTABLISHING
    assert iou(first.box, moving_clip.groundtruth[0]).item() > 0.5
    result = tracker.run(moving_clip)
    assert success_auc(result.boxes, moving_clip.groundtruth) > 0.5


def test_default_config_starts_from_the_detection(moving_clip):
    tracker = SalientTracker(load_config(None))
    result = tracker.run(moving_clip)
    assert result.phases[0] == ESTABLISHING
    assert iou(result.boxes[0], moving_clip.groundtruth[0]).item() > 0.5
    assert success_auc(result.boxes, moving_clip.groundtruth) > 0.4


def test_flat_frame_keeps_searching_then_establishes(moving_clip):
    tracker = SalientTracker(config("tracker.init=saliency"))
    flat = torch.full((3, 240, 320), 0.5)
    searching = tracker.init(flat)
    # nothing salient: said so in an event, the whole frame reported (never NaN), then a start when it appears
    assert searching.phase == SEARCHING and searching.score == 0.0
    assert searching.box.tolist() == [0.0, 0.0, 320.0, 240.0]
    assert searching.events == [{"frame": 0, "event": "searching", "object": 0, "reason": "nothing salient"}]
    assert tracker.step(flat).phase == SEARCHING
    found = tracker.step(moving_clip.frame(0))
    assert found.phase == ESTABLISHING and iou(found.box, moving_clip.groundtruth[0]).item() > 0.5
    assert [e["event"] for e in found.events] == ["established"] and found.events[0]["frame"] == 2


def test_one_frame_clip(moving_clip):
    result = SalientTracker(config()).run(moving_clip.slice(0, 1))
    assert result.boxes.shape == (1, 4) and result.phases == [ESTABLISHING]
    assert torch.equal(result.boxes[0], moving_clip.groundtruth[0])


def test_a_tiny_start_box_is_grown_to_the_minimum_size_and_a_zero_one_refused(moving_clip):
    from saltorch.tracking.protocol import BadStartBox

    tracker = SalientTracker(config("tracker.min_size=6"))
    box = moving_clip.groundtruth[0].clone()
    box[2:] = 0.0
    with pytest.raises(BadStartBox, match="zero area"):  # issue 12: nothing to start from
        tracker.init(moving_clip.frame(0), box)
    box[2:] = 2.0
    first = tracker.init(moving_clip.frame(0), box)
    assert first.phase == ESTABLISHING and first.box[2:].tolist() == [6.0, 6.0]
    steps = [tracker.step(frame) for frame in moving_clip.frames(1, 10)]
    assert all(torch.isfinite(s.box).all() and (s.box[2:] >= 6.0).all() for s in steps)


def test_groundtruth_init_without_groundtruth_is_a_config_error(tmp_path):
    import cv2
    import numpy as np

    for i in range(3):
        cv2.imwrite(str(tmp_path / f"{i:04d}.png"), np.full((40, 40, 3), 90, np.uint8))
    clip = open_clip(str(tmp_path))
    with pytest.raises(ConfigError, match="tracker.init: got 'groundtruth'"):
        SalientTracker(config()).run(clip)


def test_step_errors(moving_clip):
    tracker = SalientTracker(config())
    with pytest.raises(RuntimeError, match="before init"):
        tracker.step(moving_clip.frame(0))
    tracker.init(moving_clip.frame(0), moving_clip.groundtruth[0])
    with pytest.raises(ValueError, match="expected size"):
        tracker.step(torch.rand(3, 100, 100))


def test_cuda_device_without_cuda_is_a_config_error():
    if torch.cuda.is_available():
        pytest.skip("CUDA is available here")
    with pytest.raises(ConfigError, match="device: got 'cuda'"):
        SalientTracker(config("device=cuda"))


def test_real_clip_reaches_its_measured_auc(shared_data):
    # RedTeam (OTB), first 150 frames: the contrast-only first tracker follows the van (measured AUC 0.74)
    clip = open_clip(str(shared_data / "tracking" / "RedTeam"))
    result = SalientTracker(config()).run(clip.slice(0, 150))
    assert success_auc(result.boxes, clip.groundtruth[:150]) > 0.6


def test_a_learned_map_joins_the_tracker_fusion(tmp_path, moving_clip):
    from saltorch.saliency.models import TinySaliencyNet

    torch.manual_seed(0)
    checkpoint = tmp_path / "net.pt"
    torch.save(TinySaliencyNet().state_dict(), checkpoint)
    tracker = SalientTracker(config(STATIC, "fusion.learned.module=saltorch.saliency.models:TinySaliencyNet",
                                    f"fusion.learned.checkpoint={checkpoint}", "fusion.learned.weight=0.5"))
    assert tracker.static.names[-1] == "learned"
    result = tracker.run(moving_clip.slice(0, 4))
    # frame 1: the fixed weights 0.3 / 0.45 / 0.25 / 0.5 renormalised; then saliency-ratio weights over four maps
    assert result.weights[0]["learned"] == pytest.approx(0.5 / 1.5)
    assert set(result.weights[1]) == {"contrast", "center_surround", "distribution", "learned"}
    assert torch.isfinite(result.boxes).all()


@pytest.mark.slow
def test_the_config_owns_the_thread_count(shared_data):
    # PyTorch's CPU kernels round differently at each thread count (Crossing's tracks part at frame 1 between
    # 1 and 2 threads), so the count is a config key: whatever the caller's torch threads, one config gives one
    # track, and the count is recorded in the resolved config
    overrides = [f"data.path={shared_data / 'tracking' / 'Crossing'}", "data.max_frames=12", "tracker.init=groundtruth"]
    tracks = {}
    for caller in (1, 2):
        torch.set_num_threads(caller)
        for threads in (1, 2):
            config = load_config(None, [*overrides, f"threads={threads}"])
            tracks[caller, threads] = SalientTracker(config).run(load_clip(config.data, config.seed)).boxes
            assert torch.get_num_threads() == threads
    assert torch.equal(tracks[1, 1], tracks[2, 1]) and torch.equal(tracks[1, 2], tracks[2, 2])
    assert not torch.equal(tracks[1, 1], tracks[1, 2])  # the count does matter: it is not a dead key
    assert "threads: 2" in dump_config(load_config(None, overrides))
    torch.set_num_threads(2)


def test_a_learned_map_with_the_motion_set_is_said_in_the_log(caplog):
    learned = ["fusion.learned.module=torch.nn:Identity"]
    with caplog.at_level("WARNING", logger="saltorch.tracking.tracker"):
        SalientTracker(config(*learned, STATIC))
        assert not caplog.records  # the static set only: the learned map is in every frame's fusion
        SalientTracker(config(*learned))
    assert "fusion.learned joins the static set only" in caplog.text and "auto" in caplog.text


def test_start_shift_moves_the_start_box_in_original_pixels():
    clip = SyntheticClip("moving_object", seed=0, frames=3, size=(120, 160), max_side=80)  # half size
    plain = SalientTracker(config()).initial_box(clip)
    assert torch.equal(plain, clip.groundtruth[0])
    shifted = SalientTracker(config("data.start_shift=[1.0,-0.5]")).initial_box(clip)
    assert torch.allclose(shifted - plain, torch.tensor([0.5, -0.25, 0.0, 0.0]), atol=1e-5)
    assert SalientTracker(config("tracker.init=saliency", "data.start_shift=[1.0,-0.5]")).initial_box(clip) is None
