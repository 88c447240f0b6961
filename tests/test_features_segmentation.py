import cv2
import numpy as np
import pytest
import torch

from saltorch.saliency.features.segmentation import (
    GraphSegmentation,
    graph_segmentation,
    merge_label_maps,
    segment_mean_colors,
)


def blocky_image(batch: int = 1, height: int = 24, width: int = 32, seed: int = 0) -> torch.Tensor:
    """Random 4x4-pixel blocks with independent channels: the three per-channel segmentations differ."""
    generator = torch.Generator().manual_seed(seed)
    blocks = torch.rand(batch, 3, height // 4, width // 4, generator=generator)
    return blocks.repeat_interleave(4, dim=2).repeat_interleave(4, dim=3)


def to_8bit_hwc(frame: torch.Tensor) -> np.ndarray:
    return (frame * 255.0).round().clamp(0, 255).to(torch.uint8).permute(1, 2, 0).numpy()


def same_partition(labels_a: np.ndarray, labels_b: np.ndarray) -> bool:
    """True when the two label maps group the pixels identically (labels equal up to a renaming)."""
    forward, backward = {}, {}
    for a, b in zip(labels_a.ravel().tolist(), labels_b.ravel().tolist()):
        if forward.setdefault(a, b) != b or backward.setdefault(b, a) != a:
            return False
    return True


def brute_force_merge(label_maps: list[np.ndarray]) -> np.ndarray:
    """Plain dict over label triples, in raster order."""
    merged = np.zeros(label_maps[0].shape, dtype=np.int64)
    seen: dict[tuple, int] = {}
    for i in range(merged.shape[0]):
        for j in range(merged.shape[1]):
            key = tuple(int(m[i, j]) for m in label_maps)
            merged[i, j] = seen.setdefault(key, len(seen))
    return merged


def test_merge_of_hand_made_maps():
    red = np.array([[0, 0, 1], [0, 0, 1]])
    green = np.array([[5, 7, 7], [5, 7, 7]])
    blue = np.array([[2, 2, 2], [3, 3, 3]])
    merged = merge_label_maps([red, green, blue])
    # triples (0,5,2) (0,7,2) (1,7,2) / (0,5,3) (0,7,3) (1,7,3): six distinct segments
    assert merged.dtype == np.int64 and sorted(np.unique(merged).tolist()) == list(range(6))
    assert same_partition(merged, brute_force_merge([red, green, blue]))


def test_per_channel_merge_matches_brute_force_on_opencv_labels():
    image = blocky_image(height=24, width=32)
    labels = graph_segmentation(image, k=50, min_size=4, per_channel=True)
    frame = to_8bit_hwc(image[0])
    segmenter = cv2.ximgproc.segmentation.createGraphSegmentation(0.5, 50.0, 4)
    channel_labels = [segmenter.processImage(np.ascontiguousarray(frame[..., c])) for c in range(3)]
    expected = brute_force_merge(channel_labels)
    assert labels.shape == (1, 24, 32) and labels.dtype == torch.long
    assert same_partition(labels[0].numpy(), expected)
    assert int(labels.max()) + 1 == len(np.unique(expected))  # labels are compact 0..n-1
    # the merge refines every channel's segmentation
    for channel in channel_labels:
        assert len(np.unique(expected)) >= len(np.unique(channel))


def test_color_at_once_matches_opencv():
    image = blocky_image(seed=1)
    labels = graph_segmentation(image, k=50, min_size=4, per_channel=False)
    segmenter = cv2.ximgproc.segmentation.createGraphSegmentation(0.5, 50.0, 4)
    expected = segmenter.processImage(to_8bit_hwc(image[0]))
    assert same_partition(labels[0].numpy(), expected)


def test_square_on_background_gives_two_segments():
    image = torch.full((1, 3, 40, 40), 0.2)
    image[:, :, 10:30, 10:30] = 0.9
    labels = graph_segmentation(image)
    assert int(labels.max()) == 1
    assert (labels[0, 10:30, 10:30] == labels[0, 20, 20]).all() and labels[0, 0, 0] != labels[0, 20, 20]


def test_uniform_and_one_pixel_images_are_one_segment():
    assert torch.equal(graph_segmentation(torch.full((2, 3, 9, 7), 0.4)), torch.zeros(2, 9, 7, dtype=torch.long))
    assert torch.equal(graph_segmentation(torch.rand(1, 3, 1, 1)), torch.zeros(1, 1, 1, dtype=torch.long))


def test_batch_equals_single_frames_and_module():
    frames = blocky_image(batch=3, seed=2)
    batched = graph_segmentation(frames, k=50, min_size=4)
    for i in range(3):
        assert torch.equal(batched[i], graph_segmentation(frames[i : i + 1], k=50, min_size=4)[0])
    assert torch.equal(GraphSegmentation(k=50, min_size=4)(frames), batched)


def test_segment_mean_colors_match_numpy():
    generator = torch.Generator().manual_seed(3)
    image = torch.rand(2, 3, 8, 10, generator=generator, dtype=torch.float64)
    labels = torch.randint(0, 5, (2, 8, 10), generator=generator)
    labels[1] = labels[1] * 2  # gaps in the labels (no label 1, 3, ...) must not matter
    painted = segment_mean_colors(image, labels)
    image_np, labels_np = image.numpy(), labels.numpy()
    expected = np.zeros_like(image_np)
    for b in range(2):
        for label in np.unique(labels_np[b]):
            where = labels_np[b] == label
            for c in range(3):
                expected[b, c][where] = image_np[b, c][where].mean()
    assert painted.shape == image.shape and painted.dtype == torch.float64
    np.testing.assert_allclose(painted.numpy(), expected, atol=1e-12)


def test_segment_mean_colors_carry_gradient_for_fixed_labels():
    image = torch.rand(1, 3, 4, 4, dtype=torch.float64, requires_grad=True)
    labels = torch.tensor([[[0, 0, 1, 1]] * 4])
    assert torch.autograd.gradcheck(lambda x: segment_mean_colors(x, labels), (image,))


@pytest.mark.parametrize(
    ("image", "word"),
    [
        (torch.rand(1, 1, 8, 8), "image"),  # one channel
        (torch.rand(3, 8, 8), "image"),  # no batch dimension
        (torch.randint(0, 255, (1, 3, 8, 8), dtype=torch.uint8), "image"),  # not floating
        (torch.full((1, 3, 8, 8), float("nan")), "image"),
    ],
)
def test_bad_images_raise_naming_the_argument(image, word):
    with pytest.raises(ValueError, match=word):
        graph_segmentation(image)


def test_bad_labels_raise():
    image = torch.rand(1, 3, 4, 4)
    with pytest.raises(ValueError, match="labels"):
        segment_mean_colors(image, torch.zeros(1, 4, 5, dtype=torch.long))
    with pytest.raises(ValueError, match="labels"):
        segment_mean_colors(image, torch.zeros(1, 4, 4))
    with pytest.raises(ValueError, match="labels"):
        segment_mean_colors(image, -torch.ones(1, 4, 4, dtype=torch.long))
    with pytest.raises(ValueError, match="k"):
        graph_segmentation(image, k=0)
