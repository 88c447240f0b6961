"""SyntheticClip: determinism, exact ground truth, and what each scenario promises."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
import torch

from saltorch.data.base import Clip
from saltorch.data.synthetic import (
    ASPECT_RANGE,
    GAP_FRAMES,
    ILLUMINATION_LOW,
    SCENARIOS,
    SyntheticClip,
    illumination_ramp,
    object_outline,
    outline_boxes,
    polygon_coverage,
)
from saltorch.errors import ClipError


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


@pytest.fixture(scope="module")
def batches(clips: dict[str, SyntheticClip]) -> dict[str, torch.Tensor]:
    return {scenario: clip.batch() for scenario, clip in clips.items()}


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
        assert len(clip) == 60
        assert clip.native_size == clip.frame_size == (240, 320)
        assert clip.has_masks
        frames = batches[scenario]
        assert frames.shape == (60, 3, 240, 320) and frames.dtype == torch.float32
        assert 0.0 <= frames.min() and frames.max() <= 1.0
        assert clip.groundtruth.shape == (60, 4) and clip.groundtruth.dtype == torch.float32
        k = clip.object_boxes.shape[1]
        assert clip.object_boxes.shape == (60, k, 4) and clip.object_boxes.dtype == torch.float32
        assert clip.targets.shape == (60,)
        assert clip.mask(0).shape == (1, 240, 320) and clip.mask(0).dtype == torch.bool


def test_scenario_tuple_is_complete() -> None:
    assert set(SCENARIOS) == {
        "moving_object", "camera_pan", "illumination_ramp", "partial_occlusion",
        "shape_scale_change", "attention_shift", "multi_object",
    }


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
    ],
)
def test_bad_arguments_raise_clip_error(kwargs: dict) -> None:
    with pytest.raises(ClipError):
        SyntheticClip(**kwargs)


def test_unknown_scenario_lists_the_allowed_names() -> None:
    with pytest.raises(ClipError, match="moving_object.*multi_object"):
        SyntheticClip("walking")


def test_frame_range_is_checked(clips) -> None:
    with pytest.raises(ClipError):
        clips["moving_object"].render(60)
    with pytest.raises(ClipError):
        clips["moving_object"].visible_mask(-1)
