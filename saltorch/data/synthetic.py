"""Procedurally rendered, seeded clips with exact ground truth: the built-in default clip and the test data.

A :class:`SyntheticClip` draws one or more compact, saturated objects over a cluttered but muted background,
in one of the :data:`SCENARIOS`: those the paper's figures show (still camera, camera pan, an illumination ramp,
a partial occlusion, a shape and scale change, an attention shift, several objects), then three of issue 12's
re-acquisition and distractor cases (a target hidden behind a wall for :data:`OCCLUSION_FRAMES` frames, one that
leaves the frame for as long and comes back, and a distractor of the target's own colour crossing it), which need
longer clips (:data:`SCENARIO_FRAMES`, :data:`MIN_FRAMES`). Everything random is drawn
from ``numpy.random`` streams seeded by ``seed`` at construction: the per-frame parameters (object centres,
semi-axes, angles, camera offsets, illumination gains, occluder position) are small ``(T,)`` arrays, and frame
``i`` is rendered from row ``i`` of them alone, so frames stream in any order and a long clip is never held.

Geometry is in continuous 0-based pixel coordinates in which pixel ``(x, y)`` covers ``[x, x + 1) x [y, y + 1)``.
An object is a closed outline (a superellipse with a mild radial wobble, sampled at :data:`OUTLINE_POINTS`
points); it is rendered as its area coverage (4x4 supersampled, so the edge is anti-aliased), its mask is the
coverage at or above one half, and its box is the outline's extent clipped to the frame: the ground truth
comes from the geometry that is drawn, never from a detector.

Example:
    >>> clip = SyntheticClip("attention_shift", seed=1, frames=60)
    >>> clip.batch().shape, clip.groundtruth.shape, clip.object_boxes.shape
    (torch.Size([60, 3, 240, 320]), torch.Size([60, 4]), torch.Size([60, 2, 4]))
    >>> [e["event"] for e in clip.events]
    ['left', 'entered']
    >>> hidden = SyntheticClip("full_occlusion", seed=1)  # 120 frames: the scenario's default length
    >>> [(e["frame"], e["event"]) for e in hidden.events]
    [(48, 'hidden'), (78, 'visible')]
"""

from __future__ import annotations

import colorsys
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, replace

import cv2
import numpy as np
import torch

from saltorch.data.base import Clip
from saltorch.errors import ClipError

__all__ = [
    "ASPECT_RANGE",
    "CROSS_AT",
    "CROSSING_OFFSET",
    "DEFAULT_FRAMES",
    "EXIT_SPEED",
    "GAP_FRAMES",
    "HIDE_AT",
    "ILLUMINATION_LOW",
    "LEAVE_AT",
    "MAX_SPEED",
    "MIN_FRAMES",
    "OCCLUDER_WIDTH",
    "OCCLUSION_FRAMES",
    "OUTLINE_POINTS",
    "PAN_SPEED",
    "REFERENCE_SIDE",
    "SCALE_RANGE",
    "SCENARIOS",
    "SCENARIO_FRAMES",
    "SUPERSAMPLE",
    "Occluder",
    "Palette",
    "SalientObject",
    "SyntheticClip",
    "circumradius",
    "clip_polygon",
    "distinct_hues",
    "illumination_ramp",
    "multiscale_noise",
    "muted_palette",
    "object_outline",
    "outline_boxes",
    "polygon_coverage",
    "render_background",
    "shaded_fill",
    "sinusoid_path",
    "smooth_noise",
]

SCENARIOS: tuple[str, ...] = (
    "moving_object",
    "camera_pan",
    "illumination_ramp",
    "partial_occlusion",
    "shape_scale_change",
    "attention_shift",
    "multi_object",
    "full_occlusion",
    "leave_and_return",
    "distractor_crossing",
)
"""The scenario names :class:`SyntheticClip` accepts (new ones are appended: a name's index never changes)."""

DEFAULT_FRAMES = 60
"""Frames of a clip whose scenario is not in :data:`SCENARIO_FRAMES`."""

SCENARIO_FRAMES: dict[str, int] = {"full_occlusion": 120, "leave_and_return": 120, "distractor_crossing": 120}
"""Default clip length of issue 12's scenarios, longer than :data:`DEFAULT_FRAMES`: room for 48 frames in view,
:data:`OCCLUSION_FRAMES` out of sight and 42 back in view (or for a slow crossing between two far-apart starts)."""

MIN_FRAMES: dict[str, tuple[int, str]] = {
    "attention_shift": (20, "A leaves, B enters"),
    "full_occlusion": (100, "40 % of the clip, 30 frames hidden, 30 frames visible again"),
    "leave_and_return": (100, "40 % of the clip, 30 frames outside, 30 frames back in view"),
    "distractor_crossing": (40, "the two far apart, crossing, far apart again"),
}
"""Shortest clip, and why, of the scenarios that need more than 2 frames."""

OUTLINE_POINTS = 128
"""Vertices of an object's outline polygon (a 50 px radius deviates from the true curve by < 0.02 px)."""

SUPERSAMPLE = 4
"""Coverage is rasterised on a grid this many times finer per axis, then box-averaged (the anti-aliasing)."""

REFERENCE_SIDE = 240.0
"""Short side at which the pixel speeds below hold; they scale linearly with the clip's short side."""

MAX_SPEED = 5.0
"""Upper bound on an object centre's speed, px per frame at a 240 px short side."""

EXIT_SPEED = 4.0
"""Speed of the leaving / entering objects of ``attention_shift``, px per frame at a 240 px short side."""

PAN_SPEED = 3.0
"""Peak camera pan speed of ``camera_pan``, px per frame at a 240 px short side."""

ILLUMINATION_LOW = 0.4
"""Darkest global brightness factor of ``illumination_ramp`` (1.0 at the start and the end)."""

SCALE_RANGE = (0.6, 1.6)
"""Scale factors ``shape_scale_change`` sweeps, relative to the object's base size."""

ASPECT_RANGE = (1.0, 2.5)
"""Semi-axis ratios ``shape_scale_change`` sweeps (ellipse to elongated rounded rectangle)."""

LEAVE_AT = 0.4
"""Fraction of the clip at which object A of ``attention_shift`` is first fully outside the frame."""

GAP_FRAMES = 3
"""Frames of ``attention_shift`` with no object in view, between A leaving and B entering."""

OCCLUDER_WIDTH = 0.42
"""Occluder bar width over the object's box width: a centred bar then hides about half of an ellipse."""

OCCLUSION_FRAMES = 30
"""Frames the target of ``full_occlusion`` is fully hidden, and that of ``leave_and_return`` fully outside the frame
(issue 12: out of sight for 30 frames, then re-acquired)."""

HIDE_AT = 0.4
"""Fraction of the clip at which the target of ``full_occlusion`` / ``leave_and_return`` is first out of sight."""

CROSS_AT = 0.5
"""Fraction of the clip at which the target and the distractor of ``distractor_crossing`` are at the same x."""

CROSSING_OFFSET = 0.4
"""Vertical distance of the two centres of ``distractor_crossing`` as they pass, over the target's box height:
the boxes then overlap (the distractor is 0.6 times the target's size) and the distractor shows above or below."""

_NOISE_STREAM = 0x5A17
"""Tag of the per-frame sensor-noise random streams, so they never collide with the construction streams."""


# -- random appearance -----------------------------------------------------------------------------------------


def _hsv_to_rgb(hue: float, saturation: float, value: float) -> np.ndarray:
    return np.array(colorsys.hsv_to_rgb(hue % 1.0, saturation, value), dtype=np.float32)


def _hue_distance(a: float, b: float) -> float:
    d = abs(a - b) % 1.0
    return min(d, 1.0 - d)


def distinct_hues(rng: np.random.Generator, count: int, avoid: Sequence[float], min_gap: float) -> list[float]:
    """Draw ``count`` hues in [0, 1) at least ``min_gap`` (in turns) from ``avoid`` and from each other.

    Each hue is the first of 64 candidates that keeps the gap, else the candidate farthest from the rest, so
    the draw always ends and is deterministic for a given generator state.
    """
    taken = list(avoid)
    hues: list[float] = []
    for _ in range(count):
        candidates = rng.random(64)
        gaps = [min((_hue_distance(c, t) for t in taken), default=1.0) for c in candidates]
        ok = [c for c, g in zip(candidates, gaps) if g >= min_gap]
        hue = float(ok[0] if ok else candidates[int(np.argmax(gaps))])
        hues.append(hue)
        taken.append(hue)
    return hues


@dataclass(frozen=True)
class Palette:
    """The background's muted colours: two low-saturation RGB colours of nearby hue, each ``(3,)`` in [0, 1]."""

    hues: tuple[float, float]
    first: np.ndarray
    second: np.ndarray


def muted_palette(rng: np.random.Generator) -> Palette:
    """Two muted (saturation 0.08 to 0.22, value 0.42 to 0.62) colours whose hues are at most 0.1 turn apart."""
    hue = float(rng.random())
    other = hue + float(rng.uniform(-0.1, 0.1))
    first = _hsv_to_rgb(hue, rng.uniform(0.08, 0.22), rng.uniform(0.42, 0.62))
    second = _hsv_to_rgb(other, rng.uniform(0.08, 0.22), rng.uniform(0.42, 0.62))
    return Palette((hue, other % 1.0), first, second)


def smooth_noise(rng: np.random.Generator, height: int, width: int, cell: float) -> np.ndarray:
    """``(height, width)`` float32 value noise of feature size ``cell`` px, zero mean, unit std.

    A grid of uniform values every ``cell`` pixels, bicubically upsampled.
    """
    grid_h = max(2, math.ceil(height / cell) + 2)
    grid_w = max(2, math.ceil(width / cell) + 2)
    grid = rng.uniform(-1.0, 1.0, size=(grid_h, grid_w)).astype(np.float32)
    big = cv2.resize(grid, (round(grid_w * cell), round(grid_h * cell)), interpolation=cv2.INTER_CUBIC)
    noise = big[:height, :width]
    return (noise - noise.mean()) / (noise.std() + 1e-6)


def multiscale_noise(rng: np.random.Generator, height: int, width: int, short_side: float) -> np.ndarray:
    """``(height, width)`` float32 noise summing five octaves (feature sizes 1/2 to 1/33 of ``short_side``).

    Octave amplitudes fall as 1, 0.6, 0.35, 0.2, 0.12 so that large, soft structures dominate; unit std.
    """
    total = np.zeros((height, width), np.float32)
    for fraction, amplitude in ((0.5, 1.0), (0.25, 0.6), (0.12, 0.35), (0.06, 0.2), (0.03, 0.12)):
        total += amplitude * smooth_noise(rng, height, width, max(2.0, fraction * short_side))
    return total / (total.std() + 1e-6)


def render_background(
    rng: np.random.Generator, palette: Palette, height: int, width: int, short_side: float
) -> np.ndarray:
    """A cluttered, low-contrast background: ``(height, width, 3)`` float32 RGB in [0, 1].

    Two muted colours mixed by a noise field, a multi-scale luminance texture (+-12 %), faint oriented stripes
    and a dozen soft blobs. Every structure is low in saturation and contrast and spread over the frame, so
    colour contrast and compact-colour saliency find nothing here that beats a saturated object.

    Args:
        palette: the two muted colours.
        height, width: size of the canvas (larger than the frame for a panning camera).
        short_side: the frame's short side, which sets the texture's feature sizes (so they look the same on a
            larger canvas).
    """
    mix = 1.0 / (1.0 + np.exp(-1.5 * multiscale_noise(rng, height, width, short_side)))
    image = palette.first * (1.0 - mix[..., None]) + palette.second * mix[..., None]
    luminance = 1.0 + 0.12 * multiscale_noise(rng, height, width, short_side)

    # Stripes whose phase wanders with the noise: clutter with edges, like fences or foliage, not a grating.
    angle = rng.uniform(0.0, math.pi)
    period = rng.uniform(0.08, 0.2) * short_side
    ys, xs = np.mgrid[0:height, 0:width].astype(np.float32)
    warp = smooth_noise(rng, height, width, 0.3 * short_side)
    phase = 2.0 * math.pi * (xs * math.cos(angle) + ys * math.sin(angle)) / period + 1.5 * warp
    luminance += 0.045 * np.sin(phase + rng.uniform(0.0, 2.0 * math.pi))
    image = image * luminance[..., None]

    # Soft blobs in the palette's own colours (+-6 % value), half transparent: regions, none of them salient.
    blobs = np.zeros_like(image)
    inside = np.zeros((height, width), np.float32)
    for _ in range(int(rng.integers(8, 15)) * max(1, round(height * width / (240 * 320)))):
        center = (int(rng.uniform(0, width)), int(rng.uniform(0, height)))
        axes = (int(rng.uniform(0.03, 0.15) * short_side) + 1, int(rng.uniform(0.03, 0.15) * short_side) + 1)
        angle = float(rng.uniform(0.0, 180.0))
        source = palette.first if rng.random() < 0.5 else palette.second
        color = np.clip(source * rng.uniform(0.94, 1.06), 0.0, 1.0)
        cv2.ellipse(blobs, center, axes, angle, 0, 360, tuple(float(c) for c in color), -1)
        cv2.ellipse(inside, center, axes, angle, 0, 360, 1.0, -1)
    # Blurring colour * indicator and the indicator alike keeps blob colours exact where they are opaque.
    sigma = max(0.7, 0.004 * short_side)  # soft but real edges: clutter for the edge term
    blobs = cv2.GaussianBlur(blobs, (0, 0), sigma)
    weight = 0.5 * cv2.GaussianBlur(inside, (0, 0), sigma)[..., None]
    image = image * (1.0 - weight) + 0.5 * blobs
    return np.clip(image, 0.0, 1.0).astype(np.float32)


# -- objects ----------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SalientObject:
    """One object: per-frame geometry (each ``(T,)`` float64) and constant appearance.

    The outline is a superellipse ``|u / a|^n + |v / b|^n = 1`` in the object's frame, its radius modulated by
    ``1 + wobble_amplitude * cos(wobble_lobes * theta + wobble_phase)``, rotated by ``angle`` and centred at
    ``(center_x, center_y)``.

    Attributes:
        center_x, center_y: centre in pixels, ``(T,)``.
        semi_a, semi_b: semi-axes in pixels, ``(T,)``.
        angle: rotation in radians, ``(T,)``.
        exponent: superellipse exponent ``n``, ``(T,)``: 2 an ellipse, 4 and up a rounded rectangle.
        colour: ``(3,)`` float32 saturated RGB in [0, 1].
        shading: relative brightness change from the object's centre to its rim along ``light_angle``.
    """

    center_x: np.ndarray
    center_y: np.ndarray
    semi_a: np.ndarray
    semi_b: np.ndarray
    angle: np.ndarray
    exponent: np.ndarray
    wobble_amplitude: float
    wobble_lobes: int
    wobble_phase: float
    color: np.ndarray
    shading: float
    light_angle: float


def object_outline(
    semi_a: np.ndarray,
    semi_b: np.ndarray,
    exponent: np.ndarray,
    angle: np.ndarray,
    wobble_amplitude: float = 0.0,
    wobble_lobes: int = 3,
    wobble_phase: float = 0.0,
    points: int = OUTLINE_POINTS,
) -> np.ndarray:
    """Outline vertices relative to the object's centre, for every frame at once.

    Args:
        semi_a, semi_b, exponent, angle: ``(T,)`` shape parameters (see :class:`SalientObject`).
        wobble_amplitude, wobble_lobes, wobble_phase: the radial modulation.
        points: vertices per outline.

    Returns:
        ``(T, points, 2)`` float64 ``(x, y)`` offsets in pixels.
    """
    theta = np.linspace(0.0, 2.0 * math.pi, points, endpoint=False)
    cos, sin = np.cos(theta), np.sin(theta)
    power = (2.0 / np.asarray(exponent, np.float64))[:, None]
    radial = 1.0 + wobble_amplitude * np.cos(wobble_lobes * theta + wobble_phase)
    u = np.asarray(semi_a, np.float64)[:, None] * np.sign(cos) * np.abs(cos) ** power * radial
    v = np.asarray(semi_b, np.float64)[:, None] * np.sign(sin) * np.abs(sin) ** power * radial
    ca, sa = np.cos(angle)[:, None], np.sin(angle)[:, None]
    return np.stack([ca * u - sa * v, sa * u + ca * v], axis=-1)


def _outlines(obj: SalientObject, frames: slice | np.ndarray) -> np.ndarray:
    """``(T', P, 2)`` absolute outline vertices of ``obj`` in the selected frames."""
    offsets = object_outline(
        obj.semi_a[frames], obj.semi_b[frames], obj.exponent[frames], obj.angle[frames],
        obj.wobble_amplitude, obj.wobble_lobes, obj.wobble_phase,
    )
    centers = np.stack([obj.center_x[frames], obj.center_y[frames]], axis=-1)
    return offsets + centers[:, None, :]


def circumradius(obj_shape: dict, frames: int) -> float:
    """Largest distance of an outline vertex from the centre over the clip: the room the object needs."""
    offsets = object_outline(
        obj_shape["semi_a"], obj_shape["semi_b"], obj_shape["exponent"], np.zeros(frames),
        obj_shape["wobble_amplitude"], obj_shape["wobble_lobes"], obj_shape["wobble_phase"],
    )
    return float(np.linalg.norm(offsets, axis=-1).max())


def clip_polygon(vertices: np.ndarray, height: int, width: int) -> np.ndarray:
    """The part of a polygon inside the frame ``[0, width] x [0, height]`` (Sutherland-Hodgman).

    Args:
        vertices: ``(P, 2)`` ``(x, y)`` in pixels.

    Returns:
        ``(P', 2)`` vertices of the clipped polygon, ``P' = 0`` when nothing is inside.
    """
    for axis, limit, keep_below in ((0, 0.0, False), (0, float(width), True), (1, 0.0, False), (1, float(height), True)):
        if len(vertices) == 0:
            break
        inside = vertices[:, axis] <= limit if keep_below else vertices[:, axis] >= limit
        following = np.roll(vertices, -1, axis=0)
        following_inside = np.roll(inside, -1)
        out = []
        for p, q, p_in, q_in in zip(vertices, following, inside, following_inside):
            if p_in:
                out.append(p)
            if p_in != q_in:  # the edge crosses the line: keep the crossing point
                t = (limit - p[axis]) / (q[axis] - p[axis])
                crossing = p + t * (q - p)
                crossing[axis] = limit  # exactly on the border, not a rounding error to either side
                out.append(crossing)
        vertices = np.array(out).reshape(-1, 2)
    return vertices


def outline_boxes(outlines: np.ndarray, height: int, width: int) -> np.ndarray:
    """Tight boxes of the parts of outlines inside the frame.

    An outline that crosses the border is clipped to the frame first, so the box is that of the visible region
    in both directions (not the full box cut by the border), which is what the mask of the frame shows.

    Args:
        outlines: ``(T, P, 2)`` absolute vertices.
        height, width: frame size.

    Returns:
        ``(T, 4)`` float64 ``(x, y, w, h)``; a NaN row where nothing of the outline lies inside the frame.
    """
    low, high = outlines.min(1), outlines.max(1)  # (T, 2) each
    extents = np.concatenate([low, high], axis=-1)
    outside = (high[:, 0] <= 0) | (high[:, 1] <= 0) | (low[:, 0] >= width) | (low[:, 1] >= height)
    crossing = (low[:, 0] < 0) | (low[:, 1] < 0) | (high[:, 0] > width) | (high[:, 1] > height)
    extents[outside] = np.nan
    for i in np.flatnonzero(crossing & ~outside):  # the few frames that straddle the border
        inside = clip_polygon(outlines[i], height, width)
        extents[i] = np.concatenate([inside.min(0), inside.max(0)]) if len(inside) else np.nan
    x0, y0, x1, y1 = extents.T
    boxes = np.stack([x0, y0, x1 - x0, y1 - y0], axis=-1)
    boxes[~((x1 > x0) & (y1 > y0))] = np.nan
    return boxes


def polygon_coverage(vertices: np.ndarray, height: int, width: int) -> np.ndarray:
    """Fraction of each pixel of a ``height x width`` window that a polygon covers.

    Rasterised on a :data:`SUPERSAMPLE` times finer grid with sub-pixel vertex precision, then box-averaged:
    the result is the anti-aliased alpha of the shape.

    Args:
        vertices: ``(P, 2)`` ``(x, y)`` in pixels of the window (pixel ``(x, y)`` covers ``[x, x+1) x [y, y+1)``).
        height, width: window size.

    Returns:
        ``(height, width)`` float32 coverage in [0, 1].
    """
    fine = np.zeros((height * SUPERSAMPLE, width * SUPERSAMPLE), np.uint8)
    # cv2.fillPoly fills each scanline from its left to its right crossing inclusively, one fine sample wider
    # than the shape; pulling every vertex half a sample inwards removes that bias (the area comes out right).
    vertices = _offset_polygon(vertices, -0.5 / SUPERSAMPLE)
    # OpenCV puts sample centres on integers; ours sit at (j + 0.5) / SUPERSAMPLE, hence the half-sample shift.
    shift_bits = 4
    points = np.round((vertices * SUPERSAMPLE - 0.5) * (1 << shift_bits)).astype(np.int32)
    cv2.fillPoly(fine, [points], 255, lineType=cv2.LINE_8, shift=shift_bits)
    return cv2.resize(fine, (width, height), interpolation=cv2.INTER_AREA).astype(np.float32) / 255.0


def _offset_polygon(vertices: np.ndarray, distance: float) -> np.ndarray:
    """Move each vertex ``distance`` px along its outward normal (negative: inwards); ``(P, 2)`` in and out."""
    tangent = np.roll(vertices, -1, axis=0) - np.roll(vertices, 1, axis=0)
    normal = np.stack([tangent[:, 1], -tangent[:, 0]], axis=-1)
    normal /= np.linalg.norm(normal, axis=-1, keepdims=True) + 1e-12
    x, y = vertices[:, 0], vertices[:, 1]
    signed_area = 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))
    return vertices + (distance if signed_area > 0 else -distance) * normal


def _window(vertices: np.ndarray, height: int, width: int) -> tuple[int, int, int, int] | None:
    """The integer pixel window ``(x0, y0, x1, y1)`` that holds ``vertices``, clipped to the frame, or ``None``."""
    x0 = max(0, math.floor(vertices[:, 0].min()))
    y0 = max(0, math.floor(vertices[:, 1].min()))
    x1 = min(width, math.ceil(vertices[:, 0].max()))
    y1 = min(height, math.ceil(vertices[:, 1].max()))
    if x1 <= x0 or y1 <= y0:
        return None
    return x0, y0, x1, y1


def shaded_fill(obj: SalientObject, index: int, window: tuple[int, int, int, int], radius: float) -> np.ndarray:
    """The object's colour over a window, ``(h, w, 3)`` float32: a linear light gradient across the object.

    Mild (``obj.shading``, about +-12 %) so the object reads as one compact colour, yet not perfectly flat.
    """
    x0, y0, x1, y1 = window
    xs = np.arange(x0, x1, dtype=np.float32) + 0.5 - obj.center_x[index]
    ys = np.arange(y0, y1, dtype=np.float32) + 0.5 - obj.center_y[index]
    along = (xs[None, :] * math.cos(obj.light_angle) + ys[:, None] * math.sin(obj.light_angle)) / radius
    factor = 1.0 + obj.shading * np.clip(along, -1.0, 1.0)
    return np.clip(obj.color[None, None, :] * factor[..., None], 0.0, 1.0).astype(np.float32)


# -- trajectories -----------------------------------------------------------------------------------------------


def sinusoid_path(
    rng: np.random.Generator, frames: int, center: float, amplitude: float, max_speed: float
) -> np.ndarray:
    """A smooth 1-D path: two sinusoids of random period (70 to 160 frames, and 1.5 to 2.5 times shorter).

    The amplitudes are scaled down until the speed bound holds, so the path stays within
    ``centre +- amplitude`` and moves at most ``max_speed`` px per frame.

    Returns:
        ``(frames,)`` float64 positions.
    """
    t = np.arange(frames, dtype=np.float64)
    long_period = rng.uniform(70.0, 160.0)
    periods = np.array([long_period, long_period / rng.uniform(1.5, 2.5)])
    share = rng.uniform(0.6, 0.85)
    amplitudes = max(0.0, amplitude) * np.array([share, 1.0 - share])
    phases = rng.uniform(0.0, 2.0 * math.pi, size=2)
    speed = 2.0 * math.pi * float((amplitudes / periods).sum())
    if speed > max_speed:
        amplitudes *= max_speed / speed
    waves = amplitudes[:, None] * np.sin(2.0 * math.pi * t[None, :] / periods[:, None] + phases[:, None])
    return center + waves.sum(0)


def _softplus(x: np.ndarray) -> np.ndarray:
    return np.logaddexp(0.0, x)


def _inverse_softplus(y: float) -> float:
    return float(y + math.log(-math.expm1(-y))) if y > 0 else -math.inf


def illumination_ramp(frames: int, low: float = ILLUMINATION_LOW) -> np.ndarray:
    """Per-frame per-channel gains of a global illumination change.

    Brightness stays 1 for the first 10 % of the clip, falls linearly to ``low`` at 50 %, rises back to 1 at
    90 % and stays there; the light warms as it dims (red up to +10 %, blue down to -10 % at ``low``), a
    colour-temperature shift on top of the brightness one.

    Returns:
        ``(frames, 3)`` float32 RGB gains.
    """
    phase = np.arange(frames, dtype=np.float64) / max(1, frames - 1)
    darkness = np.interp(phase, [0.0, 0.1, 0.5, 0.9, 1.0], [0.0, 0.0, 1.0, 0.0, 0.0])
    brightness = 1.0 - (1.0 - low) * darkness
    tint = 1.0 + 0.1 * darkness[:, None] * np.array([1.0, 0.0, -1.0])
    return (brightness[:, None] * tint).astype(np.float32)


@dataclass(frozen=True)
class Occluder:
    """A vertical bar in front of everything: a pole (``partial_occlusion``) or a wall (``full_occlusion``) in
    background colours.

    Attributes:
        left: ``(T,)`` x of its left edge in pixels.
        width: its width in pixels.
        row_colors: ``(H, 3)`` float32 RGB down the bar (a 1-D texture, so it needs no horizontal resampling).
    """

    left: np.ndarray
    width: float
    row_colors: np.ndarray

    def coverage(self, index: int, frame_width: int) -> np.ndarray:
        """``(frame_width,)`` float32 fraction of each pixel column the bar covers in frame ``index``."""
        columns = np.arange(frame_width, dtype=np.float64)
        left, right = self.left[index], self.left[index] + self.width
        return np.clip(np.minimum(columns + 1.0, right) - np.maximum(columns, left), 0.0, 1.0).astype(np.float32)

    def hides(self, low: np.ndarray, high: np.ndarray) -> np.ndarray:
        """Whether the bar paints over every pixel a shape spanning ``[low, high]`` in x draws, frame by frame.

        Exact for the rendering: such a shape draws only into columns ``floor(low) .. ceil(high) - 1`` (its
        window), and a column inside ``[left, left + width]`` has coverage exactly 1, so it is painted over whole
        and the shape changes no pixel of the frame. (The bar spans the frame's full height.)

        Args:
            low, high: ``(T,)`` the shape's smallest and largest x in each frame, pixels.

        Returns:
            ``(T,)`` bool.
        """
        return (self.left <= np.floor(low)) & (np.ceil(high) <= self.left + self.width)

    def paint(self, image: np.ndarray, index: int) -> None:
        """Composite the bar over ``image`` (``(H, W, 3)`` float32, in place), with a round shading across it."""
        alpha = self.coverage(index, image.shape[1])
        columns = np.flatnonzero(alpha > 0)
        if columns.size == 0:
            return
        across = (columns + 0.5 - self.left[index]) / self.width
        shade = (0.85 + 0.15 * np.sin(math.pi * np.clip(across, 0.0, 1.0))).astype(np.float32)
        color = self.row_colors[:, None, :] * shade[None, :, None]
        a = alpha[columns][None, :, None]
        image[:, columns] = image[:, columns] * (1.0 - a) + color * a


# -- the clip ---------------------------------------------------------------------------------------------------


class SyntheticClip(Clip):
    """A procedurally rendered, seeded clip of salient objects with exact boxes and masks.

    Args:
        scenario: one of :data:`SCENARIOS`.
        seed: non-negative integer; the same ``(scenario, seed, size, frames)`` gives bit-identical frames and
            boxes, a different seed a different background, colours and trajectories.
        frames: number of frames ``T``; ``None`` (the default) is the scenario's length in
            :data:`SCENARIO_FRAMES`, else :data:`DEFAULT_FRAMES` (60). At least 2, and at least the scenario's
            :data:`MIN_FRAMES` (``attention_shift`` 20, ``full_occlusion`` and ``leave_and_return`` 100,
            ``distractor_crossing`` 40).
        size: native ``(H, W)``, each at least 32.
        max_side: cap on the long side of the yielded frames (see :class:`~saltorch.data.base.Clip`).
        noise: standard deviation of per-frame Gaussian sensor noise, in 0..255 units (0: none). Each frame's
            noise is seeded by ``(seed, frame)``, so streaming stays deterministic.

    Attributes:
        scenario, seed: as given.
        events: ``[{"frame": i, "event": name, "object": k}, ...]`` sorted by frame: ``left`` at the first frame
            object ``k`` is fully outside, ``entered`` at the first frame it is partly inside again; ``hidden`` at
            the first frame the occluder covers every pixel of it, ``visible`` at the first frame a part of it
            shows again; for ``distractor_crossing``, ``overlap`` at the first frame the distractor's box
            (``k = 1``) overlaps the target's and ``apart`` at the first frame after that it no longer does.

    Frames are ``(3, H, W)`` float32 RGB in [0, 1] (see the base class); ``groundtruth`` is ``(T, 4)``, the box
    of the object the tracker should attend (``targets``), NaN where none is in view: outside the frame, or
    hidden whole behind the occluder (the OTB convention for an absent target: the scores skip such frames, see
    :mod:`saltorch.evaluation.metrics`). A partly occluded object keeps its full box.

    Raises:
        ClipError: an unknown scenario or an invalid argument.
    """

    def __init__(
        self,
        scenario: str = "moving_object",
        seed: int = 0,
        frames: int | None = None,
        size: tuple[int, int] = (240, 320),
        max_side: int | None = None,
        *,
        noise: float = 0.0,
    ) -> None:
        super().__init__(max_side)
        if scenario not in SCENARIOS:
            raise ClipError(f"unknown synthetic scenario {scenario!r}; allowed: {', '.join(SCENARIOS)}")
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ClipError(f"seed must be a non-negative integer, got {seed!r}")
        if frames is None:
            frames = SCENARIO_FRAMES.get(scenario, DEFAULT_FRAMES)
        if isinstance(frames, bool) or not isinstance(frames, (int, np.integer)) or frames < 2:
            raise ClipError(f"frames must be an integer of at least 2, got {frames!r}")
        least, why = MIN_FRAMES.get(scenario, (2, ""))
        if frames < least:
            raise ClipError(f"{scenario} needs at least {least} frames ({why}), got {frames}")
        if (
            not isinstance(size, Sequence)
            or len(size) != 2
            or not all(isinstance(s, (int, np.integer)) and not isinstance(s, bool) for s in size)
            or min(size) < 32
        ):
            raise ClipError(f"size must be (H, W) integers, each at least 32, got {size!r}")
        if not isinstance(noise, (int, float)) or not math.isfinite(noise) or noise < 0:
            raise ClipError(f"noise must be a finite non-negative number, got {noise!r}")

        self.scenario = scenario
        self.seed = int(seed)
        self.noise = float(noise)
        self._length = int(frames)
        height, width = int(size[0]), int(size[1])
        self.native_size = (height, width)
        self.name = f"synthetic-{scenario}-s{self.seed}"
        self._short_side = float(min(height, width))
        self._unit = self._short_side / REFERENCE_SIDE  # pixel speeds and sizes scale with this

        # Separate streams: the background's draws never shift the scene's, whatever the scenario asks for.
        palette_stream, scene_stream, background_stream = np.random.SeedSequence(self.seed).spawn(3)
        self._palette = muted_palette(np.random.default_rng(palette_stream))
        rng = np.random.default_rng(scene_stream)

        self._objects: list[SalientObject] = []
        self._camera: np.ndarray | None = None  # (T, 2) top-left of the view in the canvas
        self._gains: np.ndarray | None = None  # (T, 3)
        self._occluder: Occluder | None = None
        canvas_size = (height, width)
        build = getattr(self, f"_build_{scenario}")
        canvas_size = build(rng) or canvas_size

        self._background = render_background(
            np.random.default_rng(background_stream), self._palette, *canvas_size, self._short_side
        )
        self._finish_annotations()

    # -- scene construction -------------------------------------------------------------------------------------
    def _object_hues(self, rng: np.random.Generator, count: int) -> list[float]:
        return distinct_hues(rng, count, avoid=self._palette.hues, min_gap=0.22 if count < 3 else 0.18)

    def _random_shape(self, rng: np.random.Generator, diameter: float, rigid: bool = False) -> dict:
        """Constant shape parameters as ``(T,)`` arrays: semi-axes for the given equivalent diameter, etc.

        ``rigid`` objects keep their angle (their box then depends only on their position).
        """
        frames = self._length
        aspect = rng.uniform(1.0, 1.6)
        radius = diameter / 2.0
        spin = 0.0 if rigid else rng.uniform(-0.01, 0.01)  # rad per frame, under 0.6 degree
        return {
            "semi_a": np.full(frames, radius * math.sqrt(aspect)),
            "semi_b": np.full(frames, radius / math.sqrt(aspect)),
            "exponent": np.full(frames, rng.uniform(2.0, 4.0)),
            "angle": rng.uniform(0.0, math.pi) + spin * np.arange(frames),
            "wobble_amplitude": float(rng.uniform(0.0, 0.05)),
            "wobble_lobes": int(rng.integers(3, 6)),
            "wobble_phase": float(rng.uniform(0.0, 2.0 * math.pi)),
        }

    def _make_object(
        self, rng: np.random.Generator, shape: dict, hue: float, center_x: np.ndarray, center_y: np.ndarray
    ) -> SalientObject:
        color = _hsv_to_rgb(hue, rng.uniform(0.75, 0.95), rng.uniform(0.8, 0.95))
        return SalientObject(
            center_x=np.asarray(center_x, np.float64),
            center_y=np.asarray(center_y, np.float64),
            color=color,
            shading=float(rng.uniform(0.08, 0.14)),
            light_angle=float(rng.uniform(0.0, 2.0 * math.pi)),
            **shape,
        )

    def _wandering_object(self, rng: np.random.Generator, shape: dict, hue: float) -> SalientObject:
        """An object on a smooth two-sinusoid path that keeps it whole inside the frame."""
        height, width = self.native_size
        room = circumradius(shape, self._length) + 0.03 * self._short_side
        axis_speed = MAX_SPEED * self._unit / math.sqrt(2.0)
        center_x = sinusoid_path(rng, self._length, width / 2.0, width / 2.0 - room, axis_speed)
        center_y = sinusoid_path(rng, self._length, height / 2.0, height / 2.0 - room, axis_speed)
        return self._make_object(rng, shape, hue, center_x, center_y)

    def _single_wanderer(self, rng: np.random.Generator) -> None:
        (hue,) = self._object_hues(rng, 1)
        shape = self._random_shape(rng, rng.uniform(0.16, 0.22) * self._short_side)
        self._objects = [self._wandering_object(rng, shape, hue)]

    def _build_moving_object(self, rng: np.random.Generator) -> None:
        self._single_wanderer(rng)

    def _build_camera_pan(self, rng: np.random.Generator) -> tuple[int, int]:
        """The object wanders in frame coordinates; the view slides over a wider canvas (eased, one way)."""
        self._single_wanderer(rng)
        height, width = self.native_size
        frames = self._length
        peak = PAN_SPEED * self._unit
        # An eased sweep (1 - cos) / 2 of length L peaks at L * pi / (2 (T - 1)) px per frame.
        sweep = min(0.4 * width, peak * 2.0 * (frames - 1) / math.pi)
        progress = (1.0 - np.cos(math.pi * np.arange(frames) / (frames - 1))) / 2.0
        direction = 1.0 if rng.random() < 0.5 else -1.0
        offset_x = sweep * (progress if direction > 0 else 1.0 - progress)
        bob = 0.03 * self._short_side  # a gentle vertical sway, as a hand-held camera has
        offset_y = bob * (1.0 + np.sin(2.0 * math.pi * np.arange(frames) / rng.uniform(80, 140) + rng.uniform(0, 6.3)))
        self._camera = np.stack([offset_x, offset_y], axis=-1)
        return height + math.ceil(2 * bob) + 2, width + math.ceil(sweep) + 2

    def _build_illumination_ramp(self, rng: np.random.Generator) -> None:
        self._single_wanderer(rng)
        self._gains = illumination_ramp(self._length)

    def _build_partial_occlusion(self, rng: np.random.Generator) -> None:
        """An upright object and a pole that slides across it around mid-clip, hiding up to about half of it."""
        (hue,) = self._object_hues(rng, 1)
        shape = self._random_shape(rng, rng.uniform(0.17, 0.22) * self._short_side, rigid=True)
        shape["angle"][:] = 0.0
        shape["exponent"][:] = rng.uniform(2.0, 3.0)  # rounder objects: the bar then hides close to half
        obj = self._wandering_object(rng, shape, hue)
        self._objects = [obj]

        frames = self._length
        middle = (frames - 1) / 2.0
        box_width = float(outline_boxes(_outlines(obj, slice(round(middle), round(middle) + 1)), *self.native_size)[0, 2])
        bar = OCCLUDER_WIDTH * box_width
        passage = box_width + bar + 4.0 * self._unit  # relative travel from touching to clear
        relative_speed = float(np.clip(passage / (0.35 * frames), 0.5 * self._unit, 4.0 * self._unit))
        relative = relative_speed * (np.arange(frames) - middle) * (1.0 if rng.random() < 0.5 else -1.0)
        left = obj.center_x + relative - bar / 2.0

        height = self.native_size[0]
        grain = smooth_noise(rng, height, 1, 0.05 * self._short_side)[:, 0]
        base = 0.8 * (self._palette.first + self._palette.second) / 2.0
        row_colors = np.clip(base[None, :] * (1.0 + 0.08 * grain[:, None]), 0.0, 1.0).astype(np.float32)
        self._occluder = Occluder(left=left, width=bar, row_colors=row_colors)

    def _build_shape_scale_change(self, rng: np.random.Generator) -> None:
        """Scale sweeps 1 -> 1.6 -> 0.6 -> 1 (log-sinusoid); aspect and roundness go ellipse -> elongated box."""
        (hue,) = self._object_hues(rng, 1)
        frames = self._length
        shape = self._random_shape(rng, 0.15 * self._short_side, rigid=True)
        shape["angle"][:] = rng.uniform(-0.3, 0.3)
        period = float(np.clip(frames - 1, 40, 150))
        t = np.arange(frames)
        low, high = math.log(SCALE_RANGE[0]), math.log(SCALE_RANGE[1])
        scale = np.exp((high + low) / 2.0 + (high - low) / 2.0 * np.sin(2.0 * math.pi * t / period))
        swing = (1.0 - np.cos(2.0 * math.pi * t / period)) / 2.0  # 0 -> 1 -> 0 over one period
        aspect = ASPECT_RANGE[0] + (ASPECT_RANGE[1] - ASPECT_RANGE[0]) * swing
        radius = 0.075 * self._short_side * scale
        shape["semi_a"] = radius * np.sqrt(aspect)
        shape["semi_b"] = radius / np.sqrt(aspect)
        shape["exponent"] = 2.0 + 2.5 * swing
        shape["wobble_amplitude"] = 0.0
        self._objects = [self._wandering_object(rng, shape, hue)]

    def _build_attention_shift(self, rng: np.random.Generator) -> None:
        """A leaves through one side (fully out at 40 % of the clip); B enters through another 3 frames later."""
        height, width = self.native_size
        frames = self._length
        hues = distinct_hues(rng, 2, avoid=self._palette.hues, min_gap=0.22)
        sides = ["left", "right", "top", "bottom"]
        exit_side = sides[int(rng.integers(4))]
        enter_side = [s for s in sides if s != exit_side][int(rng.integers(3))]
        gone = round(LEAVE_AT * (frames - 1))
        enter = gone + GAP_FRAMES
        tau = 4.0  # frames over which the exit / entry speed eases in and out

        leaving_shape = self._random_shape(rng, rng.uniform(0.16, 0.2) * self._short_side, rigid=True)
        entering_shape = self._random_shape(rng, rng.uniform(0.16, 0.2) * self._short_side, rigid=True)
        t = np.arange(frames, dtype=np.float64)

        def half_extents(shape: dict) -> tuple[float, float]:
            offsets = object_outline(shape["semi_a"][:1], shape["semi_b"][:1], shape["exponent"][:1],
                                     shape["angle"][:1], shape["wobble_amplitude"], shape["wobble_lobes"],
                                     shape["wobble_phase"])[0]
            return float(np.abs(offsets[:, 0]).max()), float(np.abs(offsets[:, 1]).max())

        def axes(side: str) -> tuple[int, float]:
            # The axis (0 = x, 1 = y) the object crosses and the length of the frame along it.
            return (0, width) if side in ("left", "right") else (1, height)

        def across_path(shape: dict, axis: int) -> np.ndarray:
            # Wandering along the other axis, within the frame.
            length = height if axis == 0 else width
            room = (half_extents(shape)[1 - axis]) + 0.03 * self._short_side
            return sinusoid_path(rng, frames, length / 2.0, length / 2.0 - room, MAX_SPEED * self._unit / 2.0)

        # A, in "outward depth" d (its centre's distance past the far edge, <0 inside): d = d_gone at `gone`.
        axis_a, length_a = axes(exit_side)
        extent_a = half_extents(leaving_shape)[axis_a]
        speed = EXIT_SPEED * self._unit
        depth_gone = extent_a + 0.5 * speed  # the near edge half a step past the frame edge
        start_depth = -(length_a / 2.0) + rng.uniform(-0.1, 0.1) * length_a
        while True:
            # d(t) = d_start + v tau softplus((t - t_s) / tau): still, then leaving at speed v; solve t_s.
            lead = _inverse_softplus((depth_gone - start_depth) / (speed * tau))
            depth = start_depth + speed * tau * _softplus((t - (gone - tau * lead)) / tau)
            if depth[0] + extent_a <= -0.02 * length_a or speed > 4 * EXIT_SPEED * self._unit:
                break
            speed *= 1.1  # a short clip: leave faster so that A starts whole inside the frame
        along_a = length_a + depth if exit_side in ("right", "bottom") else -depth
        across_a = across_path(leaving_shape, axis_a)

        # B, in "inward depth" q (its centre's distance inside the near edge): q = q_enter at `enter`, then rests.
        axis_b, length_b = axes(enter_side)
        extent_b = half_extents(entering_shape)[axis_b]
        depth_enter = -extent_b + 0.5 * speed
        rest_depth = rng.uniform(0.4, 0.55) * length_b
        lag = _inverse_softplus((rest_depth - depth_enter) / (speed * tau))
        inward = rest_depth - speed * tau * _softplus(((enter + tau * lag) - t) / tau)
        along_b = inward if enter_side in ("left", "top") else length_b - inward
        across_b = across_path(entering_shape, axis_b)

        def centers(axis: int, along: np.ndarray, across: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            return (along, across) if axis == 0 else (across, along)

        self._objects = [
            self._make_object(rng, leaving_shape, hues[0], *centers(axis_a, along_a, across_a)),
            self._make_object(rng, entering_shape, hues[1], *centers(axis_b, along_b, across_b)),
        ]

    def _build_multi_object(self, rng: np.random.Generator) -> None:
        """Two or three wanderers; object 0 is the largest (the target) and is drawn on top.

        Each object wanders around its own column of the frame (columns in random order), so they pass near
        each other and overlap only now and then instead of piling up in the middle.
        """
        height, width = self.native_size
        count = int(rng.integers(2, 4))
        hues = self._object_hues(rng, count)
        diameters = [0.21 * self._short_side] + [rng.uniform(0.11, 0.15) * self._short_side for _ in hues[1:]]
        columns = rng.permutation(count)
        axis_speed = MAX_SPEED * self._unit / math.sqrt(2.0)
        objects = []
        for diameter, hue, column in zip(diameters, hues, columns):
            shape = self._random_shape(rng, diameter)
            room = circumradius(shape, self._length) + 0.03 * self._short_side
            home = (column + 0.5) * width / count
            reach = min(width / (2.0 * count), home - room, width - room - home)
            center_x = sinusoid_path(rng, self._length, home, reach, axis_speed)
            center_y = sinusoid_path(rng, self._length, height / 2.0, height / 2.0 - room, axis_speed)
            objects.append(self._make_object(rng, shape, hue, center_x, center_y))
        self._objects = objects

    def _rigid_offsets(self, shape: dict) -> np.ndarray:
        """``(P, 2)`` outline offsets from the centre of a rigid shape (the same in every frame)."""
        return object_outline(shape["semi_a"][:1], shape["semi_b"][:1], shape["exponent"][:1], shape["angle"][:1],
                              shape["wobble_amplitude"], shape["wobble_lobes"], shape["wobble_phase"])[0]

    def _build_full_occlusion(self, rng: np.random.Generator) -> None:
        """One object crossing the frame at a steady speed, hidden whole behind a still wall for 30 frames.

        The object moves left to right or right to left at constant horizontal speed (and wanders slowly up and
        down), so that its motion before the wall predicts where it comes out: re-acquisition is the test, not a
        guess. The wall is a static, full-height bar in the background's muted colours (the partial occlusion's
        pole, widened), its edges on whole pixels, and as wide as the object's box plus the 30 frames of travel:
        the object is behind it in every pixel from frame ``round(HIDE_AT * (T - 1))`` for exactly
        :data:`OCCLUSION_FRAMES` frames (its trailing edge half a step inside the wall in the first of them, its
        leading edge half a step out of it in the first frame after), so those frames are identical images.
        Around them the object slides in and out partly covered, keeping its full box.
        """
        height, width = self.native_size
        frames = self._length
        (hue,) = self._object_hues(rng, 1)
        shape = self._random_shape(rng, rng.uniform(0.15, 0.18) * self._short_side, rigid=True)
        offsets = self._rigid_offsets(shape)
        low, high = float(offsets[:, 0].min()), float(offsets[:, 0].max())
        box_width = high - low
        room = circumradius(shape, frames) + 0.03 * self._short_side
        hide = round(HIDE_AT * (frames - 1))

        # Across the free width over the clip; the wall a whole number of pixels, the speed fitted to it so that
        # the object travels the wall's width less its own in exactly OCCLUSION_FRAMES steps.
        nominal = min(MAX_SPEED * self._unit / 2.0, (width - 2.0 * room) / (frames - 1))
        wall = math.ceil(box_width + OCCLUSION_FRAMES * nominal)
        speed = (wall - box_width) / OCCLUSION_FRAMES
        direction = 1.0 if rng.random() < 0.5 else -1.0
        center_x = width / 2.0 + direction * speed * (np.arange(frames, dtype=np.float64) - (frames - 1) / 2.0)
        if direction > 0:  # the trailing (left) edge half a step inside the wall's left edge at `hide`
            left = round(center_x[hide] + low - speed / 2.0)
            center_x += left + speed / 2.0 - (center_x[hide] + low)
        else:  # the trailing (right) edge half a step inside the wall's right edge
            right = round(center_x[hide] + high + speed / 2.0)
            center_x += right - speed / 2.0 - (center_x[hide] + high)
            left = right - wall
        center_y = sinusoid_path(rng, frames, height / 2.0, 0.6 * (height / 2.0 - room), MAX_SPEED * self._unit / 4.0)
        self._objects = [self._make_object(rng, shape, hue, center_x, center_y)]

        grain = smooth_noise(rng, height, 1, 0.05 * self._short_side)[:, 0]
        base = 0.8 * (self._palette.first + self._palette.second) / 2.0
        row_colors = np.clip(base[None, :] * (1.0 + 0.08 * grain[:, None]), 0.0, 1.0).astype(np.float32)
        self._occluder = Occluder(left=np.full(frames, float(left)), width=float(wall), row_colors=row_colors)

    def _build_leave_and_return(self, rng: np.random.Generator) -> None:
        """One object that leaves through a side, stays out for 30 frames and comes back in through the same side.

        Along the axis it leaves by, the depth of its near edge past the border is a Gaussian bump
        ``e(t) = -rest + H exp(-(t - m)^2 / (2 s^2))``: at rest inside the frame, out and back in one smooth
        excursion (like a ball thrown out that falls back). ``H`` and ``s`` are solved so that ``e >= 0`` (fully
        outside) for exactly :data:`OCCLUSION_FRAMES` frames from ``round(HIDE_AT * (T - 1))`` and the edge
        crosses the border at :data:`EXIT_SPEED`; across that axis it wanders slowly, so it re-enters near where
        it left.
        """
        height, width = self.native_size
        frames = self._length
        (hue,) = self._object_hues(rng, 1)
        shape = self._random_shape(rng, rng.uniform(0.16, 0.2) * self._short_side, rigid=True)
        offsets = self._rigid_offsets(shape)
        side = ("left", "right", "top", "bottom")[int(rng.integers(4))]
        axis, length = (0, width) if side in ("left", "right") else (1, height)
        gone = round(HIDE_AT * (frames - 1))
        middle = gone + (OCCLUSION_FRAMES - 1) / 2.0
        half = OCCLUSION_FRAMES / 2.0  # e(middle +- half) = 0: frames strictly within are outside
        rest = rng.uniform(0.35, 0.45) * length
        speed = EXIT_SPEED * self._unit
        sigma2 = rest * half / speed  # |e'| at the border = rest * half / s^2
        bump = rest * math.exp(half**2 / (2.0 * sigma2))
        t = np.arange(frames, dtype=np.float64)
        depth = -rest + bump * np.exp(-((t - middle) ** 2) / (2.0 * sigma2))
        if side in ("right", "bottom"):  # the near edge is the smallest offset; outside when centre + it >= length
            along = length - float(offsets[:, axis].min()) + depth
        else:  # the near edge is the largest offset; outside when centre + it <= 0
            along = -float(offsets[:, axis].max()) - depth
        across_length = height if axis == 0 else width
        room = float(np.abs(offsets[:, 1 - axis]).max()) + 0.03 * self._short_side
        across = sinusoid_path(rng, frames, across_length / 2.0, across_length / 2.0 - room,
                               MAX_SPEED * self._unit / 6.0)
        center_x, center_y = (along, across) if axis == 0 else (across, along)
        self._objects = [self._make_object(rng, shape, hue, center_x, center_y)]

    def _build_distractor_crossing(self, rng: np.random.Generator) -> None:
        """The target and a distractor of its exact colour and shading, on straight paths that cross mid-clip.

        Object 0 (the target) is round and larger; object 1 (the distractor) is a rounded box about 0.6 times its
        size, with the same RGB colour, shading and light direction, so nothing in the colour tells them apart.
        They move at constant velocity in opposite horizontal directions from the two sides of the frame (so
        they start and end far apart), on lines of different slopes that put both centres at the frame's middle
        x at ``CROSS_AT * (T - 1)``, :data:`CROSSING_OFFSET` box heights apart vertically: their boxes overlap for
        about 20 frames of a 120-frame clip (the two approach at about 4 px per frame). The distractor passes *behind* the target (object 0 is drawn last, as in every scenario, so
        the target's box stays its visible extent), its top or bottom showing. What tells the target apart
        after the crossing is its motion (direction and continuity) and its size and shape.
        """
        height, width = self.native_size
        frames = self._length
        (hue,) = self._object_hues(rng, 1)
        target_shape = self._random_shape(rng, rng.uniform(0.19, 0.22) * self._short_side, rigid=True)
        target_shape["exponent"][:] = rng.uniform(2.0, 2.5)  # round
        distractor_shape = self._random_shape(rng, rng.uniform(0.11, 0.13) * self._short_side, rigid=True)
        distractor_shape["exponent"][:] = rng.uniform(4.0, 5.0)  # boxy

        crossing = CROSS_AT * (frames - 1)
        reach = max(crossing, frames - 1 - crossing)  # frames from the crossing to the farther end of the clip
        t = np.arange(frames, dtype=np.float64) - crossing
        direction = 1.0 if rng.random() < 0.5 else -1.0
        target_height = float(np.ptp(self._rigid_offsets(target_shape)[:, 1]))
        offset = CROSSING_OFFSET * target_height * (1.0 if rng.random() < 0.5 else -1.0)
        slope = rng.uniform(0.1, 0.3) * (1.0 if rng.random() < 0.5 else -1.0)
        slopes = (slope, -slope * rng.uniform(0.5, 1.0))  # of opposite signs: the two lines cross

        def path(shape: dict, sign: float, slope: float, shift: float, pace: float) -> tuple[np.ndarray, np.ndarray]:
            room = circumradius(shape, frames) + 0.03 * self._short_side
            speed = pace * min(0.6 * MAX_SPEED * self._unit, (width / 2.0 - room) / max(reach, 1.0))
            center_x = width / 2.0 + sign * speed * t
            return center_x, height / 2.0 + shift + slope * (center_x - width / 2.0)

        target_x, target_y = path(target_shape, direction, slopes[0], offset / 2.0, 1.0)
        target = self._make_object(rng, target_shape, hue, target_x, target_y)
        pace = rng.uniform(0.85, 1.0)  # the distractor a little slower
        distractor_x, distractor_y = path(distractor_shape, -direction, slopes[1], -offset / 2.0, pace)
        distractor = replace(target, center_x=distractor_x, center_y=distractor_y, **distractor_shape)
        self._objects = [target, distractor]

    def _finish_annotations(self) -> None:
        """Per-object boxes from the outlines, the target of each frame, its ground truth, and the events."""
        height, width = self.native_size
        frames = self._length
        outlines = [_outlines(o, slice(None)) for o in self._objects]
        boxes = np.stack([outline_boxes(outline, height, width) for outline in outlines], 1)
        in_view = ~np.isnan(boxes[..., 0])  # (T, K): some of the outline inside the frame
        hidden = np.zeros_like(in_view)  # (T, K): inside the frame, but painted over whole by the occluder
        if self._occluder is not None:
            for k, outline in enumerate(outlines):
                hidden[:, k] = in_view[:, k] & self._occluder.hides(outline[..., 0].min(1), outline[..., 0].max(1))
        boxes[hidden] = np.nan  # out of sight: absent, like an object outside the frame
        visible = in_view & ~hidden

        targets = np.zeros(frames, np.int64)
        if self.scenario == "attention_shift":
            gone = np.flatnonzero(~visible[:, 0])
            if gone.size:
                first_gone = int(gone[0])
                targets[first_gone:] = np.where(visible[first_gone:, 1], 1, -1)
        targets[~visible[np.arange(frames), np.maximum(targets, 0)]] = -1

        groundtruth = np.full((frames, 4), np.nan)
        shown = targets >= 0
        groundtruth[shown] = boxes[np.flatnonzero(shown), targets[shown]]

        events = []
        for k in range(len(self._objects)):
            for i in range(1, frames):
                if visible[i - 1, k] and not visible[i, k]:
                    events.append({"frame": i, "event": "hidden" if hidden[i, k] else "left", "object": k})
                elif visible[i, k] and not visible[i - 1, k]:
                    events.append({"frame": i, "event": "visible" if hidden[i - 1, k] else "entered", "object": k})
        if self.scenario == "distractor_crossing":
            (x0, y0, w0, h0), (x1, y1, w1, h1) = boxes[:, 0].T, boxes[:, 1].T
            overlap = (np.minimum(x0 + w0, x1 + w1) > np.maximum(x0, x1)) & (
                np.minimum(y0 + h0, y1 + h1) > np.maximum(y0, y1))
            for i in range(1, frames):
                if overlap[i] != overlap[i - 1]:
                    events.append({"frame": i, "event": "overlap" if overlap[i] else "apart", "object": 1})
        self.events: list[dict] = sorted(events, key=lambda e: (e["frame"], e["object"]))
        self._object_boxes = boxes
        self._targets = targets
        self._native_groundtruth = groundtruth

    # -- annotations at the yielded size ------------------------------------------------------------------------
    def _scaled_boxes(self, boxes: np.ndarray) -> torch.Tensor:
        sx, sy = self.scale
        return torch.from_numpy((boxes * np.array([sx, sy, sx, sy])).astype(np.float32))

    @property
    def object_boxes(self) -> torch.Tensor:
        """``(T, K, 4)`` float32 ``(x, y, w, h)`` of every object in yielded pixels; NaN rows where absent."""
        return self._scaled_boxes(self._object_boxes)

    @property
    def targets(self) -> torch.Tensor:
        """``(T,)`` int64 index of the object ``groundtruth`` follows in each frame, -1 where none is in view."""
        return torch.from_numpy(self._targets.copy())

    @property
    def camera_offsets(self) -> torch.Tensor:
        """``(T, 2)`` float32 ``(x, y)`` of the view's top-left corner on the background, in yielded pixels.

        Frame content moves by minus the change of this offset; zeros for a still camera.
        """
        if self._camera is None:
            return torch.zeros(self._length, 2)
        sx, sy = self.scale
        return torch.from_numpy((self._camera * np.array([sx, sy])).astype(np.float32))

    @property
    def illumination(self) -> torch.Tensor:
        """``(T, 3)`` float32 RGB gains applied to every frame; ones where the light does not change."""
        if self._gains is None:
            return torch.ones(self._length, 3)
        return torch.from_numpy(self._gains.copy())

    @property
    def has_masks(self) -> bool:
        return True

    def visible_mask(self, index: int) -> torch.Tensor:
        """``(1, H, W)`` bool pixels of the target that are actually seen in frame ``index`` (mask minus occluder)."""
        self._check_range(index, index + 1)
        mask = self._read_mask(index)
        if self._occluder is not None:
            mask &= self._occluder.coverage(index, self.native_size[1])[None, :] < 0.5
        height, width = self.frame_size
        if mask.shape != (height, width):
            mask = cv2.resize(mask.astype(np.uint8), (width, height), interpolation=cv2.INTER_NEAREST) > 0
        return torch.from_numpy(np.ascontiguousarray(mask)).unsqueeze(0)

    # -- rendering ----------------------------------------------------------------------------------------------
    def __len__(self) -> int:
        return self._length

    def _object_coverage(self, k: int, index: int) -> tuple[tuple[int, int, int, int], np.ndarray] | None:
        """The window and anti-aliased coverage of object ``k`` in frame ``index``, or ``None`` when out of view."""
        vertices = _outlines(self._objects[k], np.array([index]))[0]
        window = _window(vertices, *self.native_size)
        if window is None:
            return None
        x0, y0, x1, y1 = window
        return window, polygon_coverage(vertices - (x0, y0), y1 - y0, x1 - x0)

    def _read_mask(self, index: int) -> np.ndarray:
        """The ``(H, W)`` bool mask of frame ``index``'s target at native size (empty when none is in view)."""
        mask = np.zeros(self.native_size, bool)
        target = int(self._targets[index])
        if target >= 0:
            drawn = self._object_coverage(target, index)
            if drawn is not None:
                (x0, y0, x1, y1), alpha = drawn
                mask[y0:y1, x0:x1] = alpha >= 0.5
        return mask

    def _view(self, index: int) -> np.ndarray:
        """The background seen in frame ``index``: ``(H, W, 3)`` float32, a fresh array."""
        height, width = self.native_size
        if self._camera is None:
            return self._background.copy()
        offset_x, offset_y = self._camera[index]
        # getRectSubPix samples bilinearly around a centre given in OpenCV's integer-centred pixel coordinates.
        center = (float(offset_x + (width - 1) / 2.0), float(offset_y + (height - 1) / 2.0))
        return cv2.getRectSubPix(self._background, (width, height), center)

    def render(self, index: int) -> np.ndarray:
        """Frame ``index`` as an ``(H, W, 3)`` uint8 RGB array at native size, from its own parameters alone."""
        self._check_range(index, index + 1)
        image = self._view(index)
        for k in reversed(range(len(self._objects))):  # object 0 last: the target is never hidden by another
            drawn = self._object_coverage(k, index)
            if drawn is None:
                continue
            window, alpha = drawn
            x0, y0, x1, y1 = window
            radius = float(max(self._objects[k].semi_a[index], self._objects[k].semi_b[index]))
            fill = shaded_fill(self._objects[k], index, window, radius)
            a = alpha[..., None]
            image[y0:y1, x0:x1] = image[y0:y1, x0:x1] * (1.0 - a) + fill * a
        if self._occluder is not None:
            self._occluder.paint(image, index)
        if self._gains is not None:
            image *= self._gains[index]
        image *= 255.0
        if self.noise > 0:
            noise_rng = np.random.default_rng([self.seed, _NOISE_STREAM, index])
            image += noise_rng.normal(0.0, self.noise, size=image.shape).astype(np.float32)
        return np.clip(image + 0.5, 0.0, 255.0).astype(np.uint8)

    def _read(self, start: int, stop: int) -> Iterator[np.ndarray]:
        for index in range(start, stop):
            yield self.render(index)
