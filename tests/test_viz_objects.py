"""The multi-object overlay: each object in its own colour, with its id (issue 13, item 16)."""

import cv2
import numpy as np
import torch

from saltorch.evaluation.viz import OBJECT_COLORS, PREDICTION_COLOR, draw_objects, write_overlay_video


def edge_color(image: np.ndarray, box: tuple[int, int, int, int]) -> np.ndarray:
    """The mean colour along the middle of the box's left edge."""
    x, y, w, h = box
    return image[y + h // 4 : y + 3 * h // 4, x].reshape(-1, 3).mean(axis=0)


BOXES = torch.tensor([[10.0, 30.0, 30.0, 30.0], [70.0, 30.0, 30.0, 30.0]])


def test_each_object_has_its_own_colour_and_its_id():
    image = np.zeros((80, 120, 3), np.uint8)
    draw_objects(image, BOXES)
    assert np.allclose(edge_color(image, (10, 30, 30, 30)), PREDICTION_COLOR, atol=40)
    assert np.allclose(edge_color(image, (70, 30, 30, 30)), OBJECT_COLORS[1], atol=40)
    above = image[15:28, 70:82]  # the id "1" is written above object 1's box, in its colour
    assert (np.abs(above.astype(int) - OBJECT_COLORS[1]).sum(axis=-1) < 120).any()


def test_one_object_draws_no_id():
    image = np.zeros((80, 120, 3), np.uint8)
    draw_objects(image, BOXES[:1])
    assert not image[15:28, 10:22].any()


def test_the_overlay_video_colours_each_object(tmp_path):
    frames = [torch.full((3, 80, 120), 0.2) for _ in range(2)]
    write_overlay_video(tmp_path / "o.mp4", frames, BOXES.expand(2, 2, 4))
    ok, bgr = cv2.VideoCapture(str(tmp_path / "o.mp4")).read()
    assert ok
    rgb = bgr[..., ::-1].astype(float)
    first, second = edge_color(rgb, (10, 30, 30, 30)), edge_color(rgb, (70, 30, 30, 30))
    assert np.linalg.norm(first - PREDICTION_COLOR) < np.linalg.norm(first - OBJECT_COLORS[1])
    assert np.linalg.norm(second - OBJECT_COLORS[1]) < np.linalg.norm(second - PREDICTION_COLOR)
