"""Clip transforms: the illumination ramps and the splice checked by hand on tiny clips, and the OTB writer."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
import torch

from saltorch.data import SyntheticClip, open_clip, read_groundtruth
from saltorch.data.transforms import (
    apply_illumination,
    illumination_ramp_clip,
    ramp_values,
    splice_clips,
    write_clip,
    written_description,
)
from saltorch.errors import ClipError

LEVELS = np.array([0, 30, 100, 200, 255], dtype=np.uint8)


def folder_clip(folder, frames, boxes=None):
    """An OTB folder of the given ``(H, W, 3)`` uint8 RGB frames (lossless PNG) and 1-based ``boxes``."""
    (folder / "img").mkdir(parents=True)
    for index, frame in enumerate(frames):
        cv2.imwrite(str(folder / "img" / f"{index + 1:04d}.png"), cv2.cvtColor(frame, cv2.COLOR_RGB2BGR))
    if boxes is not None:
        (folder / "groundtruth_rect.txt").write_text("".join(",".join(map(str, b)) + "\n" for b in boxes))
    return open_clip(folder)


def level_frames(count, height=4, width=5):
    """``count`` frames whose every row is LEVELS (grey, the same in R, G and B)."""
    row = np.repeat(LEVELS[None, :width, None], 3, axis=2)
    return [np.repeat(row, height, axis=0).copy() for _ in range(count)]


def as_uint8(frame: torch.Tensor) -> np.ndarray:
    return (frame.permute(1, 2, 0).numpy() * 255).round().astype(np.uint8)


@pytest.fixture
def levels_clip(tmp_path):
    return folder_clip(tmp_path / "levels", level_frames(3), boxes=[(1, 1, 2, 2), (2, 1, 2, 2), (3, 2, 2, 2)])


def test_ramp_values_are_linear_from_one():
    assert ramp_values(0.2, 5).tolist() == pytest.approx([1.0, 0.8, 0.6, 0.4, 0.2])
    assert ramp_values(3.0, 3).tolist() == [1.0, 2.0, 3.0]
    assert ramp_values(0.5, 1).tolist() == [1.0]


def test_gain_ramp_by_hand(levels_clip):
    dark = illumination_ramp_clip(levels_clip, "gain", 0.5)
    assert len(dark) == 3 and dark.name == "levels-gain0.5" and dark.ramp.tolist() == [1.0, 0.75, 0.5]
    frames = [as_uint8(f) for f in dark.frames()]
    # gains 1, 0.75, 0.5 of 0 30 100 200 255, rounded half up: 22.5 -> 23, 191.25 -> 191, 127.5 -> 128
    assert frames[0][0, :, 0].tolist() == [0, 30, 100, 200, 255]
    assert frames[1][0, :, 0].tolist() == [0, 23, 75, 150, 191]
    assert frames[2][0, :, 0].tolist() == [0, 15, 50, 100, 128]
    assert all((f == f[:1, :, :1]).all() for f in frames)  # every row, every channel alike
    # only the light changes: boxes (0-based in memory) are the clip's
    assert torch.equal(dark.groundtruth, levels_clip.groundtruth)
    assert dark.groundtruth[2].tolist() == [2.0, 1.0, 2.0, 2.0]


def test_gain_above_one_clips_at_white(levels_clip):
    bright = illumination_ramp_clip(levels_clip, "gain", 2.0)
    # gain 1.5 on the middle frame: 45, 150, 300 -> 255, 382.5 -> 255
    assert as_uint8(bright.frame(1))[0, :, 1].tolist() == [0, 45, 150, 255, 255]
    assert as_uint8(bright.frame(2))[0, :, 1].tolist() == [0, 60, 200, 255, 255]


def test_gamma_ramp_by_hand(levels_clip):
    gamma = illumination_ramp_clip(levels_clip, "gamma", 3.0)
    frames = [as_uint8(f) for f in gamma.frames()]
    # gamma 2: 255 (v / 255)^2 = v^2 / 255: 3.53 -> 4, 39.2 -> 39, 156.9 -> 157; gamma 3: v^3 / 255^2: 0.42, 15.4, 123.0
    assert frames[0][1, :, 2].tolist() == [0, 30, 100, 200, 255]
    assert frames[1][1, :, 2].tolist() == [0, 4, 39, 157, 255]
    assert frames[2][1, :, 2].tolist() == [0, 0, 15, 123, 255]


def test_strength_one_is_the_clip_and_streaming_matches_batch(levels_clip):
    same = illumination_ramp_clip(levels_clip, "gamma", 1.0)
    assert torch.equal(same.batch(), levels_clip.batch())
    dark = illumination_ramp_clip(levels_clip, "gain", 0.5)
    assert torch.equal(dark.batch(1, 3), torch.stack([dark.frame(1), dark.frame(2)]))
    # a slice of the ramped clip keeps each frame's own gain
    assert torch.equal(dark.slice(2, 3).frame(0), dark.frame(2))


def test_ramp_then_max_side_resizes_once(tmp_path):
    frames = [np.full((40, 64, 3), 200, np.uint8) for _ in range(2)]
    clip = open_clip(folder_clip(tmp_path / "big", frames).path, max_side=32)
    dark = illumination_ramp_clip(clip, "gain", 0.5)
    assert dark.frame_size == (20, 32)
    assert as_uint8(dark.frame(1)).tolist() == np.full((20, 32, 3), 100).tolist()


@pytest.mark.parametrize(
    ("kind", "strength", "named"),
    [("brightness", 0.5, "kind: got 'brightness', allowed: gain, gamma"), ("gain", 0, "strength: got 0"),
     ("gamma", float("nan"), "strength: got nan"), ("gain", "0.5", "strength: got '0.5'")],
)
def test_bad_ramp_names_the_argument(levels_clip, kind, strength, named):
    with pytest.raises(ClipError, match=named):
        illumination_ramp_clip(levels_clip, kind, strength)
    with pytest.raises(ClipError, match=named.split(":")[0]):
        apply_illumination(level_frames(1)[0], kind, strength)


# -- splice -----------------------------------------------------------------------------------------------


@pytest.fixture
def two_clips(tmp_path):
    """A: 5 frames 8x10, frame i all 10 * i, box (i+1, 2, 4, 3) 1-based; B: 4 frames 4x5, all 200 + i."""
    a_frames = [np.full((8, 10, 3), 10 * i, np.uint8) for i in range(5)]
    b_frames = [np.full((4, 5, 3), 200 + i, np.uint8) for i in range(4)]
    first = folder_clip(tmp_path / "A", a_frames, boxes=[(i + 1, 2, 4, 3) for i in range(5)])
    second = folder_clip(tmp_path / "B", b_frames, boxes=[(2, 1, 2, 1), (3, 1, 2, 2), (2, 2, 1, 1), (1, 1, 5, 4)])
    return first, second


def test_splice_frames_boxes_and_events_by_hand(two_clips):
    first, second = two_clips
    spliced = splice_clips(first, second, cut=3)
    assert len(spliced) == 3 + 4 and spliced.name == "A+B" and spliced.frame_size == (8, 10)
    values = [int(as_uint8(f)[0, 0, 0]) for f in spliced.frames()]
    assert values == [0, 10, 20, 200, 201, 202, 203]
    assert all((as_uint8(f) == v).all() for f, v in zip(spliced.frames(), values))  # resized B stays flat
    # ground truth: A's boxes (0-based), then B's scaled by 10 / 5 and 8 / 4: B's 1-based (2,1,2,1) is 0-based
    # (1, 0, 2, 1) -> (2, 0, 4, 2)
    expected = [[0, 1, 4, 3], [1, 1, 4, 3], [2, 1, 4, 3], [2, 0, 4, 2], [4, 0, 4, 4], [2, 2, 2, 2], [0, 0, 10, 8]]
    assert spliced.groundtruth.tolist() == expected
    objects = spliced.object_boxes
    assert objects.shape == (7, 2, 4)
    assert objects[:3, 0].tolist() == expected[:3] and torch.isnan(objects[3:, 0]).all()
    assert objects[3:, 1].tolist() == expected[3:] and torch.isnan(objects[:3, 1]).all()
    assert spliced.targets.tolist() == [0, 0, 0, 1, 1, 1, 1]
    assert spliced.events == [{"frame": 3, "event": "left", "object": 0}, {"frame": 3, "event": "entered", "object": 1}]


def test_splice_streams_across_the_cut_and_resizes_like_opencv(tmp_path):
    rng = np.random.default_rng(0)
    first = folder_clip(tmp_path / "A", [rng.integers(0, 256, (8, 12, 3), dtype=np.uint8) for _ in range(3)])
    b_frames = [rng.integers(0, 256, (16, 24, 3), dtype=np.uint8) for _ in range(3)]
    second = folder_clip(tmp_path / "B", b_frames)
    spliced = splice_clips(first, second, cut=2)
    middle = spliced.batch(1, 4)  # frames 1 (A's last kept), 2 and 3 (B's first two)
    assert torch.equal(middle[0], first.frame(1))
    # B is larger: area averaging to A's 12 x 8
    for index in (0, 1):
        expected = cv2.resize(b_frames[index], (12, 8), interpolation=cv2.INTER_AREA)
        assert (as_uint8(middle[1 + index]) == expected).all()
    assert spliced.groundtruth is None and spliced.events[0]["frame"] == 2
    whole = splice_clips(first, second, cut=3)
    assert len(whole) == 6 and whole.frame(3).shape == (3, 8, 12)


@pytest.mark.parametrize("cut", [0, 6, 2.5, True])
def test_splice_bad_cut_names_it(two_clips, cut):
    with pytest.raises(ClipError, match=r"cut: got .*allowed: an integer in 1\.\.5"):
        splice_clips(*two_clips, cut=cut)


# -- writing clips ----------------------------------------------------------------------------------------


def test_write_clip_round_trips_and_is_reused(two_clips, tmp_path):
    spliced = splice_clips(*two_clips, cut=3)
    folder = tmp_path / "out" / "A+B"
    assert write_clip(spliced, folder, {"cut": 3}) is True
    back = open_clip(folder)
    assert torch.equal(back.batch(), spliced.batch())  # PNG: bit-identical
    assert torch.equal(back.groundtruth, spliced.groundtruth)
    new_object = read_groundtruth(folder / "object1_rect.txt")
    assert np.isnan(new_object[:3]).all() and new_object[3:].tolist() == spliced.object_boxes[3:, 1].tolist()
    assert json.loads((folder / "events.json").read_text()) == spliced.events
    assert written_description(folder) == {"name": "A+B", "frames": 7, "description": {"cut": 3}}
    stamp = (folder / "img" / "0001.png").stat().st_mtime_ns
    assert write_clip(spliced, folder, {"cut": 3}) is False  # the same clip: reused, not rewritten
    assert (folder / "img" / "0001.png").stat().st_mtime_ns == stamp
    shorter = splice_clips(*two_clips, cut=2)
    assert write_clip(shorter, folder, {"cut": 2}) is True and len(open_clip(folder)) == 6
    assert sorted(p.name for p in folder.parent.iterdir()) == ["A+B"]  # no partial folder left


def test_write_clip_synthetic_objects_match(tmp_path):
    clip = SyntheticClip("attention_shift", seed=2, frames=20, size=(48, 64))
    write_clip(clip, tmp_path / "s")
    boxes = clip.object_boxes.double().numpy()
    for k in range(2):
        written = read_groundtruth(tmp_path / "s" / f"object{k}_rect.txt")
        assert np.array_equal(np.isnan(written), np.isnan(boxes[:, k]))
        assert np.allclose(written[~np.isnan(written)], boxes[:, k][~np.isnan(boxes[:, k])], atol=1e-3)


def test_interrupted_write_leaves_nothing_that_looks_whole(two_clips, tmp_path, monkeypatch):
    spliced = splice_clips(*two_clips, cut=3)
    calls = {"n": 0}
    real_imwrite = cv2.imwrite

    def imwrite_then_stop(path, image):
        calls["n"] += 1
        if calls["n"] == 4:
            raise KeyboardInterrupt
        return real_imwrite(path, image)

    monkeypatch.setattr(cv2, "imwrite", imwrite_then_stop)
    folder = tmp_path / "out" / "A+B"
    with pytest.raises(KeyboardInterrupt):
        write_clip(spliced, folder)
    monkeypatch.undo()
    assert not folder.exists() and list(folder.parent.iterdir()) == []
    assert write_clip(spliced, folder) is True and len(open_clip(folder)) == 7
