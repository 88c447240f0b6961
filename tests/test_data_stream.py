import cv2
import numpy as np
import pytest
import torch

from saltorch.data.stream import CameraStream, parse_source
from saltorch.errors import ClipError


def test_parse_source():
    assert parse_source("0") == 0 and parse_source(" 12 ") == 12
    assert parse_source("rtsp://cam/1") == "rtsp://cam/1" and parse_source("clip.mp4") == "clip.mp4"


@pytest.fixture
def video(tmp_path):
    path = tmp_path / "feed.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (80, 40))
    for i in range(5):
        writer.write(np.full((40, 80, 3), (20 * i, 100, 200), np.uint8))  # BGR
    writer.release()
    return path


def test_stream_yields_resized_rgb_frames_up_to_max_frames(video):
    stream = CameraStream(str(video), max_side=40, max_frames=3)
    assert stream.name == "stream-feed" and stream.frame_size == (20, 40) and stream.scale == (0.5, 0.5)
    frames = list(stream)
    assert len(frames) == 3 and frames[0].shape == (3, 20, 40) and frames[0].dtype == torch.float32
    # RGB order: the red channel holds what was written as the third (BGR) value; MJPG is lossy
    assert abs(frames[0][0].mean().item() - 200 / 255) < 0.03 and abs(frames[0][2].mean().item()) < 0.03
    assert len(list(CameraStream(str(video)))) == 5


def test_unopenable_sources_are_clip_errors(tmp_path):
    with pytest.raises(ClipError, match="webcam 63: cannot be opened"):
        CameraStream(63)
    with pytest.raises(ClipError, match="max_side must be at least 16"):
        CameraStream(0, max_side=4)
