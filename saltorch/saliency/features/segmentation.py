"""Felzenszwalb-Huttenlocher graph segmentation (IJCV 2004) through OpenCV contrib, the clustering step of the
paper's colour spatial distribution (eq. 6 of PAPER.md).

The paper segments each RGB channel on its own and merges the three results: two pixels share a segment only
if they share one in every channel. :func:`graph_segmentation` does that (or segments the colour image at
once); :func:`segment_mean_colors` paints each segment with its mean colour.

The segmentation itself is a discrete graph algorithm run in OpenCV on 8-bit copies of the frames: it is not
differentiable and its labels carry no gradient.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

import cv2
import numpy as np
import torch

from saltorch.saliency.features.utils import FeatureModule, check_field

__all__ = [
    "GraphSegmentation",
    "graph_segmentation",
    "merge_label_maps",
    "segment_mean_colors",
]


def _check_image(image: torch.Tensor, name: str = "image") -> None:
    check_field(image, name)
    if image.shape[1] != 3:
        raise ValueError(f"{name}: expected 3 colour channels (B, 3, H, W), got {tuple(image.shape)}")


def _check_labels(labels: torch.Tensor, image: torch.Tensor) -> None:
    if not isinstance(labels, torch.Tensor):
        raise ValueError(f"labels: expected a tensor (B, H, W), got {type(labels).__name__}")
    if labels.dim() != 3 or labels.shape[0] != image.shape[0] or labels.shape[-2:] != image.shape[-2:]:
        raise ValueError(
            f"labels: expected shape (B, H, W) = {(image.shape[0], *image.shape[-2:])}, got {tuple(labels.shape)}"
        )
    if labels.dtype not in (torch.int32, torch.int64):
        raise ValueError(f"labels: expected an integer dtype (int64), got {labels.dtype}")
    if labels.numel() and int(labels.min()) < 0:
        raise ValueError("labels: expected labels >= 0")


def _compact(labels: np.ndarray) -> np.ndarray:
    """Relabel to 0..n-1 (sorted by the old label)."""
    return np.unique(labels, return_inverse=True)[1].reshape(labels.shape)


def merge_label_maps(label_maps: list[np.ndarray]) -> np.ndarray:
    """Intersect several segmentations of one frame: pixels share a label only if they share one in every map.

    The label tuples are folded pairwise into one integer key (compacted after each fold, so the keys stay
    below ``(H W)^2`` and cannot overflow int64), i.e. a ``unique`` over label tuples.

    Args:
        label_maps: ``(H, W)`` integer arrays of one frame.

    Returns:
        ``(H, W)`` int64 labels ``0..n-1``.
    """
    merged = _compact(label_maps[0].astype(np.int64))
    for other in label_maps[1:]:
        other = _compact(other.astype(np.int64))
        merged = _compact(merged * (int(other.max()) + 1) + other)
    return merged


def graph_segmentation(
    image: torch.Tensor, sigma: float = 0.5, k: float = 300.0, min_size: int = 100, per_channel: bool = True
) -> torch.Tensor:
    """Felzenszwalb-Huttenlocher segmentation of each frame (OpenCV's 4-connected implementation).

    The frames are converted to 8-bit (``round(255 image)``), as the segmenter's threshold ``k`` is meant for
    0..255 intensities. ``k`` (larger: larger segments) and ``min_size`` (segments smaller than this are
    merged into a neighbour) are in pixels at the resolution of ``image`` itself: shrinking the image first
    makes the same values coarser relative to the scene.

    Not differentiable: a discrete algorithm run in OpenCV on numpy copies; the labels carry no gradient.

    Args:
        image: ``(B, 3, H, W)`` float RGB in [0, 1].
        sigma: Gaussian smoothing applied by the segmenter before building the graph.
        k: the segmenter's scale of observation.
        min_size: smallest segment, in pixels (post-processing merge).
        per_channel: the paper's way: segment R, G and B separately (each as a one-channel 8-bit image) and
            intersect the three segmentations. False: segment the colour image at once (Euclidean RGB edges;
            one segmentation instead of three, so faster).

    Returns:
        ``(B, H, W)`` int64 labels, ``0..n_b-1`` in each frame, on ``image``'s device.

    Example:
        >>> image = torch.zeros(1, 3, 40, 40); image[:, 0, 10:30, 10:30] = 1.0
        >>> labels = graph_segmentation(image)
        >>> labels.shape, int(labels.max()) + 1, bool(labels[0, 20, 20] != labels[0, 0, 0])
        (torch.Size([1, 40, 40]), 2, True)
    """
    _check_image(image)
    if sigma < 0:
        raise ValueError(f"sigma: expected >= 0, got {sigma}")
    if k <= 0:
        raise ValueError(f"k: expected > 0, got {k}")
    if min_size < 0:
        raise ValueError(f"min_size: expected >= 0, got {min_size}")
    batch, _, height, width = image.shape
    if batch == 0 or height == 0 or width == 0:
        return torch.zeros(batch, height, width, dtype=torch.long, device=image.device)
    frames_8bit = (image.detach() * 255.0).round().clamp(0, 255).to(torch.uint8).permute(0, 2, 3, 1).cpu().numpy()
    if per_channel:
        planes = [np.ascontiguousarray(frame[..., c]) for frame in frames_8bit for c in range(3)]
    else:
        planes = [np.ascontiguousarray(frame) for frame in frames_8bit]

    def segment(plane: np.ndarray) -> np.ndarray:
        # one segmenter per call: OpenCV algorithm objects are not meant to be shared between threads
        segmenter = cv2.ximgproc.segmentation.createGraphSegmentation(float(sigma), float(k), int(min_size))
        return segmenter.processImage(plane)

    # OpenCV releases the GIL while it segments: the planes run side by side on the machine's cores
    segmented = list(_pool().map(segment, planes)) if len(planes) > 1 else [segment(planes[0])]
    if per_channel:
        labels = [merge_label_maps(segmented[i : i + 3]) for i in range(0, len(segmented), 3)]
    else:
        labels = [_compact(plane.astype(np.int64)) for plane in segmented]
    return torch.from_numpy(np.stack(labels)).to(image.device)


_POOL: ThreadPoolExecutor | None = None


def _pool() -> ThreadPoolExecutor:
    global _POOL
    if _POOL is None:
        _POOL = ThreadPoolExecutor(max_workers=max(1, min(4, os.cpu_count() or 1)), thread_name_prefix="segment")
    return _POOL


def segment_mean_colors(image: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
    """Paint every pixel with the mean colour of its segment.

    Batched scatter-add over ``(frame, label)`` pairs; differentiable in ``image`` for fixed ``labels``.

    Args:
        image: ``(B, C, H, W)`` float (usually ``C = 3``).
        labels: ``(B, H, W)`` non-negative integer labels, per frame (e.g. from :func:`graph_segmentation`).

    Returns:
        ``(B, C, H, W)``, same dtype and device as ``image``.

    Example:
        >>> image = torch.tensor([[[[0.0, 1.0], [0.5, 0.5]]]]).expand(1, 3, 2, 2)
        >>> labels = torch.tensor([[[0, 0], [1, 1]]])
        >>> segment_mean_colors(image, labels)[0, 0]
        tensor([[0.5000, 0.5000],
                [0.5000, 0.5000]])
    """
    check_field(image, "image")
    _check_labels(labels, image)
    batch, channels, height, width = image.shape
    if image.numel() == 0:
        return image.clone()
    labels = labels.to(device=image.device, dtype=torch.long)
    slots = int(labels.max()) + 1
    # one slot per (frame, label), so frames never mix; the scatter runs over all frames at once
    keys = (labels + slots * torch.arange(batch, device=image.device).view(batch, 1, 1)).reshape(-1)
    values = image.permute(1, 0, 2, 3).reshape(channels, -1)  # (C, B * H * W)
    sums = values.new_zeros(channels, batch * slots).index_add(1, keys, values)
    counts = values.new_zeros(batch * slots).index_add(0, keys, values.new_ones(keys.shape[0]))
    means = sums / counts.clamp(min=1.0)  # empty slots are never read back
    painted = means[:, keys]  # (C, B * H * W)
    return painted.view(channels, batch, height, width).permute(1, 0, 2, 3).contiguous()


class GraphSegmentation(FeatureModule):
    """Module form of :func:`graph_segmentation`: ``(B, 3, H, W) -> (B, H, W)`` labels (no gradient); its
    keyword settings and defaults are the function's."""

    function = staticmethod(graph_segmentation)
