"""A frame that does not decode mid-clip: stop (naming it), skip or hold (data.on_bad_frame, issue 13 item 9)."""

import cv2
import numpy as np
import pytest
import torch

from saltorch.config import load_config
from saltorch.data import load_clip, open_clip
from saltorch.errors import ClipError, ConfigError


@pytest.fixture
def folder(tmp_path):
    (tmp_path / "seq").mkdir()
    for i in range(5):
        cv2.imwrite(str(tmp_path / "seq" / f"{i + 1:04d}.png"), np.full((24, 32, 3), 40 * i, np.uint8))
    (tmp_path / "seq" / "0003.png").write_bytes(b"garbage")
    return tmp_path / "seq"


def test_stop_names_the_frame(folder):
    clip = open_clip(folder)
    with pytest.raises(ClipError, match=r"0003\.png: image does not decode \(frame 3 of seq; data\.on_bad_frame"):
        list(clip.frames())


def test_hold_repeats_the_last_good_frame(folder):
    clip = open_clip(folder)
    clip.on_bad_frame = "hold"
    frames = list(clip.frames())
    assert len(frames) == 5 and torch.equal(frames[2], frames[1]) and not torch.equal(frames[3], frames[1])
    assert clip.bad_frames == {2: "held"}
    assert torch.equal(clip.frame(2), frames[1])  # read on its own: the nearest good frame before it
    assert clip.batch().shape[0] == 5


def test_skip_leaves_it_out(folder):
    clip = open_clip(folder)
    clip.on_bad_frame = "skip"
    assert len(list(clip.frames())) == 4 and clip.bad_frames == {2: "skipped"}
    assert clip.batch().shape[0] == 4 and [b.shape[0] for b in clip.batches(2)] == [2, 1, 1]
    with pytest.raises(ClipError, match=r"frame 3 does not decode \(skipped\)"):
        clip.frame(2)


def test_the_config_key_reaches_the_clip_and_its_slices(folder):
    config = load_config(None, [f"data.path={folder}", "data.on_bad_frame=hold", "data.max_frames=4"])
    clip = load_clip(config.data)
    assert clip.on_bad_frame == "hold" and len(list(clip.frames())) == 4 and clip.bad_frames == {2: "held"}
    assert load_config(None).data.on_bad_frame == "stop"
    with pytest.raises(ConfigError, match=r"data\.on_bad_frame: got .drop."):
        load_config(None, ["data.on_bad_frame=drop"])
