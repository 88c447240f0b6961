"""SyntheticClip: determinism, exact ground truth, and what each scenario promises."""

from __future__ import annotations

import json
import math
import zlib

import cv2
import numpy as np
import pytest
import torch

from saltorch.boxes import iou
from saltorch.data.base import Clip
from saltorch.data.synthetic import (
    ASPECT_RANGE,
    CROSS_AT,
    DEFAULT_FRAMES,
    GAP_FRAMES,
    HIDE_AT,
    ILLUMINATION_LOW,
    MIN_FRAMES,
    OCCLUSION_FRAMES,
    SCENARIO_FRAMES,
    SCENARIOS,
    SyntheticClip,
    illumination_ramp,
    object_outline,
    outline_boxes,
    polygon_coverage,
)
from saltorch.errors import ClipError

PAPER_SCENARIOS = SCENARIOS[:7]  # those the paper's figures show; issue 12's come after them


@pytest.fixture(scope="module", autouse=True)
def one_thread():
    """Frame conversion is a per-frame copy too small to share: with the cores busy, extra threads only wait."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="module")
def clips() -> dict[str, SyntheticClip]:
    return {scenario: SyntheticClip(scenario, seed=0) for scenario in SCENARIOS}


class _Batches(dict):
    """Each scenario's whole clip as one batch, rendered the first time a test asks for it."""

    def __init__(self, clips: dict[str, SyntheticClip]) -> None:
        super().__init__()
        self.clips = clips

    def __missing__(self, scenario: str) -> torch.Tensor:
        self[scenario] = self.clips[scenario].batch()
        return self[scenario]


@pytest.fixture(scope="module")
def batches(clips: dict[str, SyntheticClip]) -> dict[str, torch.Tensor]:
    return _Batches(clips)


def mask_box(mask: torch.Tensor) -> tuple[float, float, float, float] | None:
    """Tight ``(x, y, w, h)`` of a ``(1, H, W)`` or ``(H, W)`` bool mask in pixel-edge coordinates."""
    ys, xs = np.nonzero(mask.squeeze(0).numpy())
    if xs.size == 0:
        return None
    return float(xs.min()), float(ys.min()), float(xs.max() + 1 - xs.min()), float(ys.max() + 1 - ys.min())


def same_boxes(a: torch.Tensor, b: torch.Tensor) -> bool:
    return np.array_equal(a.numpy(), b.numpy(), equal_nan=True)


# -- the Clip contract ------------------------------------------------------------------------------------------


def test_is_a_clip_with_the_documented_shapes(clips: dict[str, SyntheticClip], batches) -> None:
    for scenario, clip in clips.items():
        assert isinstance(clip, Clip)
        assert clip.name == f"synthetic-{scenario}-s0"
        n = SCENARIO_FRAMES.get(scenario, DEFAULT_FRAMES)
        assert len(clip) == n and n == (60 if scenario in PAPER_SCENARIOS else 120)
        assert clip.native_size == clip.frame_size == (240, 320)
        assert clip.has_masks
        frames = batches[scenario]
        assert frames.shape == (n, 3, 240, 320) and frames.dtype == torch.float32
        assert 0.0 <= frames.min() and frames.max() <= 1.0
        assert clip.groundtruth.shape == (n, 4) and clip.groundtruth.dtype == torch.float32
        k = clip.object_boxes.shape[1]
        assert clip.object_boxes.shape == (n, k, 4) and clip.object_boxes.dtype == torch.float32
        assert clip.targets.shape == (n,)
        assert clip.mask(0).shape == (1, 240, 320) and clip.mask(0).dtype == torch.bool


def test_scenario_tuple_is_complete() -> None:
    # In this order: issue 12's scenarios are appended, so no earlier name moves.
    assert SCENARIOS == (
        "moving_object", "camera_pan", "illumination_ramp", "partial_occlusion",
        "shape_scale_change", "attention_shift", "multi_object",
        "full_occlusion", "leave_and_return", "distractor_crossing",
    )
    assert set(SCENARIO_FRAMES) | set(MIN_FRAMES) <= set(SCENARIOS)
    assert all(SCENARIO_FRAMES.get(s, DEFAULT_FRAMES) >= MIN_FRAMES.get(s, (2, ""))[0] for s in SCENARIOS)


# -- determinism and streaming ----------------------------------------------------------------------------------


@pytest.mark.parametrize("scenario", ["moving_object", "partial_occlusion", "attention_shift"])
def test_same_seed_same_clip(scenario: str, batches) -> None:
    again = SyntheticClip(scenario, seed=0)
    assert torch.equal(again.batch(), batches[scenario])
    reference = SyntheticClip(scenario, seed=0)
    assert same_boxes(again.groundtruth, reference.groundtruth)
    assert same_boxes(again.object_boxes, reference.object_boxes)
    assert again.events == reference.events


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_different_seeds_differ(scenario: str, clips) -> None:
    other = SyntheticClip(scenario, seed=1)
    base = clips[scenario]
    assert not torch.equal(other.frame(0), base.frame(0))
    assert not same_boxes(other.groundtruth, base.groundtruth)
    # The background itself differs, not just the object.
    outside = ~(base.mask(0)[0] | other.mask(0)[0])
    assert (other.frame(0)[:, outside] - base.frame(0)[:, outside]).abs().mean() > 0.02


def test_noise_is_seeded_per_frame() -> None:
    noisy = SyntheticClip("moving_object", seed=2, frames=10, noise=3.0)
    clean = SyntheticClip("moving_object", seed=2, frames=10)
    assert torch.equal(noisy.frame(4), SyntheticClip("moving_object", seed=2, frames=10, noise=3.0).frame(4))
    difference = (noisy.frame(4) - clean.frame(4)) * 255
    assert 2.0 < difference.std() < 4.0
    assert not torch.equal(noisy.frame(4) - clean.frame(4), noisy.frame(5) - clean.frame(5))


@pytest.mark.parametrize("scenario", ["camera_pan", "shape_scale_change", "multi_object"])
def test_frames_are_streamed(scenario: str, batches) -> None:
    fresh = SyntheticClip(scenario, seed=0)
    assert torch.equal(fresh.frame(50), batches[scenario][50])
    assert torch.equal(torch.stack(list(fresh.frames(40, 43))), batches[scenario][40:43])


# -- ground truth agrees with the rendering ---------------------------------------------------------------------


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_groundtruth_is_the_tight_box_of_the_mask(scenario: str, clips) -> None:
    clip = clips[scenario]
    gt = clip.groundtruth
    for i in range(len(clip)):
        box = mask_box(clip.mask(i))
        if box is None:  # nothing rendered: absent, or a sliver thinner than a pixel at the border
            assert torch.isnan(gt[i]).all() or min(gt[i, 2].item(), gt[i, 3].item()) < 1.0, (scenario, i)
            continue
        assert not torch.isnan(gt[i]).any(), (scenario, i)
        x, y, w, h = gt[i].tolist()
        mx, my, mw, mh = box
        # Within 1 px while the object is whole inside the frame. Cut by the border, the visible part is widest
        # right at the border and narrows inside the first pixel row, which the mask (coverage >= 1/2) trims a
        # little more; a sliver under 3 px has tips thinner than half a pixel along its whole length.
        inside = x > 0.01 and y > 0.01 and x + w < 319.99 and y + h < 239.99
        tolerance = 1.0 if inside else 1.25 if min(w, h) >= 3 else 2.5
        assert abs(x - mx) <= tolerance and abs(y - my) <= tolerance, (scenario, i, gt[i], box)
        assert abs(x + w - (mx + mw)) <= tolerance and abs(y + h - (my + mh)) <= tolerance, (scenario, i, gt[i], box)


def test_groundtruth_follows_the_target_objects_boxes(clips) -> None:
    for clip in clips.values():
        for i, k in enumerate(clip.targets.tolist()):
            if k < 0:
                assert torch.isnan(clip.groundtruth[i]).all()
            else:
                assert torch.equal(clip.groundtruth[i], clip.object_boxes[i, k])


def test_boxes_from_geometry_match_a_circle() -> None:
    # A circle of radius 10 centred at (50.3, 40.7): its box is (40.3, 30.7, 20, 20), clipped when it leaves.
    outline = object_outline(np.full(3, 10.0), np.full(3, 10.0), np.full(3, 2.0), np.zeros(3), points=720)
    centers = np.array([[50.3, 40.7], [5.0, 40.0], [-11.0, 40.0]])
    boxes = outline_boxes(outline + centers[:, None, :], 100, 100)
    np.testing.assert_allclose(boxes[0], [40.3, 30.7, 20.0, 20.0], atol=1e-3)
    np.testing.assert_allclose(boxes[1], [0.0, 30.0, 15.0, 20.0], atol=1e-3)
    assert np.isnan(boxes[2]).all()


def test_coverage_is_area_and_antialiased() -> None:
    outline = object_outline(np.array([8.0]), np.array([8.0]), np.array([2.0]), np.zeros(1), points=256)[0]
    alpha = polygon_coverage(outline + 10.0, 20, 20)
    assert abs(alpha.sum() - math.pi * 64) < 0.01 * math.pi * 64
    assert ((alpha > 0.05) & (alpha < 0.95)).any()  # an anti-aliased rim, not a hard edge


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_objects_stay_reasonably_sized_and_slow(scenario: str, clips) -> None:
    boxes = clips[scenario].object_boxes.numpy()
    sizes = np.sqrt(boxes[..., 2] * boxes[..., 3])
    full = np.all(boxes[..., :2] > 0, -1) & (boxes[..., 0] + boxes[..., 2] < 320) & (boxes[..., 1] + boxes[..., 3] < 240)
    assert np.nanmin(np.where(full, sizes, np.nan)) > 0.08 * 240
    assert np.nanmax(np.where(full, sizes, np.nan)) < 0.4 * 240
    centers = boxes[..., :2] + boxes[..., 2:] / 2
    fully_inside_steps = np.diff(centers, axis=0)[(full[1:] & full[:-1])]
    assert np.linalg.norm(fully_inside_steps, axis=-1).max() < 7.0


# -- saliency: the object stands out, the background is not flat ------------------------------------------------


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_object_is_salient_and_background_textured(scenario: str, clips, batches) -> None:
    clip = clips[scenario]
    for i in (5, 45):
        frame = batches[scenario][i]
        visible = clip.visible_mask(i)[0]
        if not visible.any():
            continue
        objects = torch.zeros_like(visible)
        for box in clip.object_boxes[i]:
            if not torch.isnan(box).any():
                x, y, w, h = box.tolist()
                objects[math.floor(y): math.ceil(y + h), math.floor(x): math.ceil(x + w)] = True
        background = ~objects
        object_color = frame[:, visible].mean(1)
        background_color = frame[:, background].mean(1)
        assert (object_color - background_color).norm() > 0.2, (scenario, i)
        # Distance to the frame's mean colour: the object beats 99 % of background pixels.
        distance = (frame - frame.mean((1, 2), keepdim=True)).norm(dim=0)
        assert distance[visible].median() > distance[background].quantile(0.99), (scenario, i)
        # Not flat: luminance varies and there are edges.
        gray = frame.mean(0)
        assert gray[background].std() > 0.02 * max(1.0, float(clip.illumination[i].mean()))
        gradient = np.abs(np.diff(gray.numpy(), axis=1))[:, :-1][background.numpy()[:, 1:-1]]
        assert np.quantile(gradient, 0.95) > 0.004 * float(clip.illumination[i].mean())


# -- scenario promises ------------------------------------------------------------------------------------------


def test_camera_pan_shifts_the_background(clips, batches) -> None:
    clip = clips["camera_pan"]
    frames = batches["camera_pan"]
    offsets = clip.camera_offsets
    for i in (10, 30):
        outside = ~(clip.mask(i)[0] | clip.mask(i + 1)[0])
        assert (frames[i + 1] - frames[i])[:, outside].abs().mean() > 0.003
    # Phase correlation on the background (object inpainted away) recovers the camera's frame-to-frame shift.
    window = cv2.createHanningWindow((320, 240), cv2.CV_64F)

    def background(i: int) -> np.ndarray:
        hole = cv2.dilate(clip.mask(i)[0].numpy().astype(np.uint8), np.ones((7, 7), np.uint8))
        image = (frames[i].permute(1, 2, 0).numpy() * 255).round().astype(np.uint8)
        return cv2.inpaint(image, hole, 5, cv2.INPAINT_TELEA).mean(-1).astype(np.float64)

    for i in (10, 30, 45):
        expected = -(offsets[i + 1] - offsets[i])  # content moves against the camera
        assert expected[0].abs() > 1.0
        (dx, dy), _ = cv2.phaseCorrelate(background(i), background(i + 1), window)
        assert abs(dx - expected[0].item()) < 0.75 and abs(dy - expected[1].item()) < 0.75, (i, dx, dy, expected)
    # A still camera has no background motion at all.
    still = clips["moving_object"]
    rim = torch.ones(1, 1, 3, 3)  # the anti-aliased rim lies just outside the mask
    near = torch.nn.functional.conv2d((still.mask(10) | still.mask(11)).float()[None], rim, padding=1)[0, 0]
    outside = near == 0
    assert torch.equal(batches["moving_object"][10][:, outside], batches["moving_object"][11][:, outside])


def test_illumination_follows_the_ramp(clips, batches) -> None:
    clip = clips["illumination_ramp"]
    frames = batches["illumination_ramp"]
    gains = clip.illumination
    assert torch.allclose(gains, torch.from_numpy(illumination_ramp(60)))
    means = frames.mean((2, 3))  # (T, 3)
    ratio = means / means[0]
    expected = gains / gains[0]
    assert (ratio - expected).abs().max() < 0.05
    brightness = means.mean(1)
    darkest = int(brightness.argmin())
    assert abs(darkest - 29.5) <= 2
    assert abs(brightness[darkest] / brightness[0] - ILLUMINATION_LOW) < 0.03
    down = brightness[7:29]
    up = brightness[31:53]
    assert (down[1:] < down[:-1]).all() and (up[1:] > up[:-1]).all()


def test_partial_occlusion_hides_up_to_about_half(clips) -> None:
    clip = clips["partial_occlusion"]
    fractions = []
    for i in range(len(clip)):
        full = clip.mask(i)[0].sum().item()
        fractions.append(clip.visible_mask(i)[0].sum().item() / full)
    fractions = np.array(fractions)
    assert fractions.min() < 0.65 and fractions.min() > 0.35
    assert (fractions < 0.8).sum() >= 3  # a passage, not a flicker
    assert (fractions == 1.0).sum() >= 20
    # The box stays the full object's while it is covered.
    occluded = int(fractions.argmin())
    assert mask_box(clip.visible_mask(occluded)) != mask_box(clip.mask(occluded))
    gt = clip.groundtruth[occluded]
    mx, my, mw, mh = mask_box(clip.mask(occluded))
    assert abs(gt[2].item() - mw) <= 1 and abs(gt[3].item() - mh) <= 1


def test_shape_and_scale_change(clips) -> None:
    boxes = clips["shape_scale_change"].groundtruth
    area = boxes[:, 2] * boxes[:, 3]
    assert area.max() / area.min() > 2.0
    aspect = torch.maximum(boxes[:, 2] / boxes[:, 3], boxes[:, 3] / boxes[:, 2])
    assert aspect.max() / aspect.min() > 1.5
    assert aspect.max() > 0.6 * ASPECT_RANGE[1]


def test_attention_shift(clips) -> None:
    clip = clips["attention_shift"]
    boxes, gt = clip.object_boxes, clip.groundtruth
    absent_a = torch.isnan(boxes[:, 0, 0])
    present_b = ~torch.isnan(boxes[:, 1, 0])
    gone = int(torch.nonzero(absent_a)[0])
    entered = int(torch.nonzero(present_b)[0])
    assert abs(gone - 0.4 * 59) <= 1
    assert absent_a[gone:].all() and not absent_a[:gone].any()  # A leaves for good
    assert entered == gone + GAP_FRAMES and present_b[entered:].all()
    # A is partly outside before it is gone: the box shrinks against the border.
    assert boxes[gone - 2, 0, 2] * boxes[gone - 2, 0, 3] < 0.8 * boxes[0, 0, 2] * boxes[0, 0, 3]
    assert clip.events == [
        {"frame": gone, "event": "left", "object": 0},
        {"frame": entered, "event": "entered", "object": 1},
    ]
    assert torch.equal(gt[:gone], boxes[:gone, 0])
    assert torch.isnan(gt[gone:entered]).all()
    assert torch.equal(gt[entered:], boxes[entered:, 1])
    assert clip.targets[:gone].eq(0).all() and clip.targets[gone:entered].eq(-1).all()
    assert clip.targets[entered:].eq(1).all()
    assert not clip.mask(gone + 1).any()
    # B ends up whole inside the frame.
    x, y, w, h = boxes[-1, 1].tolist()
    assert x > 0 and y > 0 and x + w < 320 and y + h < 240


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_attention_shift_events_on_other_seeds(seed: int) -> None:
    clip = SyntheticClip("attention_shift", seed=seed, frames=40)
    events = [(e["event"], e["object"]) for e in clip.events]
    assert events == [("left", 0), ("entered", 1)]
    assert clip.events[1]["frame"] - clip.events[0]["frame"] == GAP_FRAMES


def test_multi_object(clips) -> None:
    clip = clips["multi_object"]
    boxes = clip.object_boxes
    assert boxes.shape[1] in (2, 3)
    assert not torch.isnan(boxes).any()
    area = (boxes[..., 2] * boxes[..., 3]).mean(0)
    assert int(area.argmax()) == 0
    assert torch.equal(clip.groundtruth, boxes[:, 0])
    centers = boxes[..., :2] + boxes[..., 2:] / 2
    assert (centers[1:] - centers[:-1]).norm(dim=-1).mean(0).min() > 0.3  # all of them move


# -- issue 12: out of sight for 30 frames, and a distractor of the target's colour ----------------------------


def out_of_sight(frames: int = 120) -> range:
    """The frames the target of full_occlusion / leave_and_return is meant to be out of sight."""
    first = round(HIDE_AT * (frames - 1))
    return range(first, first + OCCLUSION_FRAMES)


def hsv(pixels: torch.Tensor) -> np.ndarray:
    """``(3, ...)`` RGB in [0, 1] -> ``(N, 3)`` float HSV in [0, 1] (hue in turns)."""
    rgb = pixels.reshape(3, -1).T.numpy().astype(np.float32)
    out = cv2.cvtColor(rgb[None], cv2.COLOR_RGB2HSV)[0]
    return out / np.array([360.0, 1.0, 1.0], np.float32)


def hue_gap(a: float, b: float) -> float:
    d = abs(a - b) % 1.0
    return min(d, 1.0 - d)


def mean_hue(hues: np.ndarray) -> float:
    angles = 2 * math.pi * hues
    return (math.atan2(np.sin(angles).mean(), np.cos(angles).mean()) / (2 * math.pi)) % 1.0


def centers_of(boxes: torch.Tensor) -> torch.Tensor:
    return boxes[..., :2] + boxes[..., 2:] / 2


def test_full_occlusion_hides_the_whole_target_for_30_frames(clips, batches) -> None:
    clip, frames = clips["full_occlusion"], batches["full_occlusion"]
    hidden = out_of_sight()
    first, last = hidden[0], hidden[-1]
    assert (first, len(hidden)) == (48, 30)
    gt = clip.groundtruth
    absent = torch.isnan(gt).all(1)
    assert torch.equal(torch.isnan(gt).any(1), absent)  # whole rows
    assert torch.nonzero(absent).flatten().tolist() == list(hidden)
    assert torch.equal(torch.isnan(clip.object_boxes[:, 0]).all(1), absent)
    assert clip.targets[absent].eq(-1).all() and clip.targets[~absent].eq(0).all()
    assert clip.events == [
        {"frame": first, "event": "hidden", "object": 0},
        {"frame": last + 1, "event": "visible", "object": 0},
    ]
    # Not one pixel of the target shows: with a still camera and nothing else moving, the hidden frames are all
    # the same image, and the frames either side differ from it only inside the target's box.
    for i in hidden:
        assert torch.equal(frames[i], frames[first]), i
        assert not clip.mask(i).any() and not clip.visible_mask(i).any()
    for i in (first - 1, last + 1):
        ys, xs = torch.nonzero((frames[i] != frames[first]).any(0), as_tuple=True)
        assert xs.numel() > 0, i
        x, y, w, h = gt[i].tolist()
        assert math.floor(x) <= xs.min() and xs.max() < math.ceil(x + w), i
        assert math.floor(y) <= ys.min() and ys.max() < math.ceil(y + h), i
        assert clip.visible_mask(i).any() and clip.visible_mask(i).sum() < 0.2 * clip.mask(i).sum()
    # Constant horizontal velocity: extrapolating the motion before the wall predicts where the target comes out,
    # on the other side of where it went in.
    cx = centers_of(gt)[:, 0].double()
    step = float(cx[-1] - cx[0]) / (len(clip) - 1)
    assert abs(step) > 1.0
    shown = ~absent
    assert torch.allclose(cx[shown], cx[0] + step * torch.nonzero(shown).flatten().double(), atol=1e-3)
    assert (cx[last + 1] - cx[first - 1]) * step > gt[first - 1, 2]
    # What covers it is the wall: every pixel of the columns the target spans while hidden is muted.
    for i in (first, first + 15, last):
        x = float(cx[0] + step * i - gt[0, 2] / 2)
        columns = frames[i][:, :, math.floor(x): math.ceil(x + gt[0, 2].item())]
        assert hsv(columns)[:, 1].max() < 0.35, i
    # The target itself is saturated, whole in view at the start and the end, and in view for >= 30 frames after.
    assert hsv(frames[0][:, clip.visible_mask(0)[0]])[:, 1].mean() > 0.6
    for i in (0, len(clip) - 1):
        assert torch.equal(clip.visible_mask(i), clip.mask(i)) and clip.mask(i).sum() > 300
    after = [i for i in range(last + 1, len(clip)) if clip.visible_mask(i).any()]
    assert after == list(range(last + 1, len(clip))) and len(after) >= 30


def test_leave_and_return_is_out_of_the_frame_for_30_frames(clips, batches) -> None:
    clip, frames = clips["leave_and_return"], batches["leave_and_return"]
    out = out_of_sight()
    first, last = out[0], out[-1]
    gt = clip.groundtruth
    absent = torch.isnan(gt).all(1)
    assert torch.nonzero(absent).flatten().tolist() == list(out)
    assert clip.events == [
        {"frame": first, "event": "left", "object": 0},
        {"frame": last + 1, "event": "entered", "object": 0},
    ]
    # The target is the only saturated thing in the clip: none of it while out, some of it either side.
    saturated = torch.tensor([(hsv(frames[i])[:, 1] > 0.5).sum() for i in range(len(clip))])
    assert saturated[absent].eq(0).all() and saturated[~absent].gt(0).all()
    assert not any(clip.mask(i).any() for i in out)
    # It leaves and comes back through the same border, near where it left.
    def borders(box: torch.Tensor) -> set[str]:
        x, y, w, h = box.tolist()
        return {name for name, touching in
                (("left", x < 0.01), ("top", y < 0.01), ("right", x + w > 319.99), ("bottom", y + h > 239.99))
                if touching}
    assert len(borders(gt[first - 1])) == 1 and borders(gt[first - 1]) == borders(gt[last + 1])
    side = borders(gt[first - 1]).pop()
    across = 0 if side in ("top", "bottom") else 1
    length = 320 if across == 0 else 240
    assert abs(centers_of(gt[last + 1])[across] - centers_of(gt[first - 1])[across]) < 0.15 * length
    # Whole in view at the start and the end, in view from its return on (>= 30 frames).
    assert not absent[last + 1:].any() and len(clip) - (last + 1) >= 30
    for i in (0, len(clip) - 1):
        x, y, w, h = gt[i].tolist()
        assert x > 0 and y > 0 and x + w < 320 and y + h < 240


def test_distractor_crossing(clips, batches) -> None:
    clip, frames = clips["distractor_crossing"], batches["distractor_crossing"]
    boxes = clip.object_boxes
    n = len(clip)
    assert boxes.shape == (n, 2, 4) and not torch.isnan(boxes).any()
    assert torch.equal(clip.groundtruth, boxes[:, 0]) and clip.targets.eq(0).all()
    # The boxes overlap for a few frames around the crossing, one stretch, and nowhere else.
    overlapping = torch.nonzero(iou(boxes[:, 0], boxes[:, 1]) > 0).flatten().tolist()
    assert 3 <= len(overlapping) <= 30
    assert overlapping == list(range(overlapping[0], overlapping[-1] + 1))
    assert overlapping[0] <= round(CROSS_AT * (n - 1)) <= overlapping[-1]
    assert clip.events == [
        {"frame": overlapping[0], "event": "overlap", "object": 1},
        {"frame": overlapping[-1] + 1, "event": "apart", "object": 1},
    ]
    # Far apart at the start and at the end, having swapped sides: opposite, constant velocities.
    centers = centers_of(boxes).double()  # (T, 2 objects, 2)
    for i in (0, n - 1):
        assert (centers[i, 0] - centers[i, 1]).norm() > 0.5 * 320, i
    velocity = centers[1:] - centers[:-1]
    assert torch.allclose(velocity, velocity[0].expand_as(velocity), atol=1e-3)
    assert velocity[0, 0, 0] * velocity[0, 1, 0] < 0 and velocity[0, :, 0].abs().min() > 1.0
    # Told apart by size: the target's box has well over the distractor's area in every frame.
    area = boxes[..., 2] * boxes[..., 3]
    assert (area[:, 0] > 1.8 * area[:, 1]).all()
    # Of the same colour: the saturated pixels of each box have the same hue, saturation and brightness.
    for i in (0, n - 1):
        stats = []
        for box in boxes[i]:
            x, y, w, h = box.tolist()
            pixels = hsv(frames[i][:, math.floor(y): math.ceil(y + h), math.floor(x): math.ceil(x + w)])
            pixels = pixels[pixels[:, 1] > 0.5]
            assert len(pixels) > 100
            stats.append((mean_hue(pixels[:, 0]), pixels[:, 1].mean(), pixels[:, 2].mean()))
        (hue_t, s_t, v_t), (hue_d, s_d, v_d) = stats
        assert hue_gap(hue_t, hue_d) < 0.01 and abs(s_t - s_d) < 0.03 and abs(v_t - v_d) < 0.05, (i, stats)
    # The distractor passes behind the target, a part of it showing: saturated pixels beyond the target's rim.
    middle = round(CROSS_AT * (n - 1))
    rim = torch.nn.functional.max_pool2d(clip.mask(middle).float()[None], 5, stride=1, padding=2)[0, 0] > 0
    beyond = torch.from_numpy(hsv(frames[middle])[:, 1] > 0.5).reshape(240, 320) & ~rim
    assert beyond.sum() > 20


@pytest.mark.parametrize("scenario", SCENARIOS[7:])
def test_issue_12_scenarios_are_deterministic_and_streamed(scenario: str, clips, batches) -> None:
    again = SyntheticClip(scenario, seed=0)
    for i in (119, 0, 48, 77, 60):  # any order
        assert torch.equal(again.frame(i), batches[scenario][i]), i
    assert same_boxes(again.groundtruth, clips[scenario].groundtruth)
    assert same_boxes(again.object_boxes, clips[scenario].object_boxes)
    assert again.events == clips[scenario].events
    other = SyntheticClip(scenario, seed=5)
    assert torch.equal(other.frame(48), SyntheticClip(scenario, seed=5).frame(48))


@pytest.mark.parametrize("scenario", ["full_occlusion", "leave_and_return"])
@pytest.mark.parametrize("seed, frames, size", [(1, 100, (240, 320)), (2, 150, (240, 320)), (3, 120, (120, 160))])
def test_out_of_sight_for_30_frames_on_other_seeds_and_sizes(scenario: str, seed: int, frames: int, size) -> None:
    clip = SyntheticClip(scenario, seed=seed, frames=frames, size=size)
    out = out_of_sight(frames)
    names = ("hidden", "visible") if scenario == "full_occlusion" else ("left", "entered")
    assert [(e["frame"], e["event"]) for e in clip.events] == [(out[0], names[0]), (out[-1] + 1, names[1])]
    absent = torch.isnan(clip.groundtruth).all(1)
    assert torch.nonzero(absent).flatten().tolist() == list(out)
    assert frames - (out[-1] + 1) >= 30
    if scenario == "full_occlusion":
        inside = clip.frame(out[0])
        assert torch.equal(clip.frame(out[-1]), inside)
        assert not torch.equal(clip.frame(out[0] - 1), inside) and not torch.equal(clip.frame(out[-1] + 1), inside)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_distractor_crossing_on_other_seeds(seed: int) -> None:
    clip = SyntheticClip("distractor_crossing", seed=seed, frames=80)
    boxes = clip.object_boxes
    assert [e["event"] for e in clip.events] == ["overlap", "apart"]
    assert 3 <= clip.events[1]["frame"] - clip.events[0]["frame"] <= 30
    for i in (0, 79):
        assert (centers_of(boxes[i, 0]) - centers_of(boxes[i, 1])).norm() > 0.4 * 320


def test_paper_scenarios_are_unchanged(batches, clips) -> None:
    """Digests of the paper's scenarios (seed 0, 60 frames) as rendered before issue 12's were added: the new
    scenarios draw nothing from the old ones' random streams and leave their frames, boxes and events as they
    were (tests/test_pinned_tracks.py pins the tracks on some of them). Rendering is meant to change: update."""
    expected = {
        "moving_object": 0x9126347E, "camera_pan": 0x541A0F12, "illumination_ramp": 0x3E55F59A,
        "partial_occlusion": 0x588ED823, "shape_scale_change": 0x94E0F2DA, "attention_shift": 0xC44F1A11,
        "multi_object": 0xB04DF0CB,
    }
    for scenario in PAPER_SCENARIOS:
        clip = clips[scenario]
        crc = zlib.crc32(batches[scenario].numpy().data)  # a checksum, not a cryptographic hash: 10x faster
        for tensor in (clip.groundtruth, clip.object_boxes, clip.targets):
            crc = zlib.crc32(np.ascontiguousarray(tensor.numpy()).data, crc)
        crc = zlib.crc32(json.dumps(clip.events).encode(), crc)
        assert crc == expected[scenario], (scenario, hex(crc))


# -- resizing and arguments -------------------------------------------------------------------------------------


def test_max_side_scales_frames_boxes_and_masks(clips) -> None:
    small = SyntheticClip("attention_shift", seed=0, max_side=160)
    assert small.frame_size == (120, 160) and small.frame(3).shape == (3, 120, 160)
    full = clips["attention_shift"]
    assert torch.allclose(small.groundtruth, full.groundtruth * 0.5, equal_nan=True)
    assert torch.allclose(small.object_boxes, full.object_boxes * 0.5, equal_nan=True)
    box = mask_box(small.mask(10))
    assert box is not None
    assert np.allclose(box, small.groundtruth[10].numpy(), atol=1.5)


def test_other_sizes() -> None:
    clip = SyntheticClip("camera_pan", seed=4, frames=5, size=(48, 64))
    assert clip.batch().shape == (5, 3, 48, 64)
    assert not torch.isnan(clip.groundtruth).any()


@pytest.mark.parametrize(
    "kwargs",
    [
        {"scenario": "nope"},
        {"frames": 1},
        {"frames": 2.5},
        {"size": (31, 100)},
        {"size": (100,)},
        {"seed": -1},
        {"seed": "a"},
        {"max_side": 8},
        {"noise": -1.0},
        {"scenario": "attention_shift", "frames": 10},
        {"scenario": "full_occlusion", "frames": 99},
        {"scenario": "leave_and_return", "frames": 60},
        {"scenario": "distractor_crossing", "frames": 39},
        {"scenario": "full_occlusion", "frames": None, "seed": -1},
    ],
)
def test_bad_arguments_raise_clip_error(kwargs: dict) -> None:
    with pytest.raises(ClipError):
        SyntheticClip(**kwargs)


def test_too_short_a_clip_says_how_long_it_must_be() -> None:
    with pytest.raises(ClipError, match=r"full_occlusion needs at least 100 frames .*got 60"):
        SyntheticClip("full_occlusion", frames=60)
    assert len(SyntheticClip("full_occlusion", frames=100)) == 100
    assert len(SyntheticClip("moving_object")) == DEFAULT_FRAMES == 60


def test_unknown_scenario_lists_the_allowed_names() -> None:
    with pytest.raises(ClipError, match="moving_object.*multi_object"):
        SyntheticClip("walking")


def test_frame_range_is_checked(clips) -> None:
    with pytest.raises(ClipError):
        clips["moving_object"].render(60)
    with pytest.raises(ClipError):
        clips["moving_object"].visible_mask(-1)
