import pytest
import torch
import torch.nn.functional as F
from kornia.geometry.transform import build_pyramid

from saltorch.saliency.features.contrast import MultiScaleContrast, multi_scale_contrast, neighborhood_contrast


def brute_force_neighborhood(field: torch.Tensor, window: int) -> torch.Tensor:
    """Plain double loop over the window's offsets, borders replicated."""
    radius = window // 2
    padded = F.pad(field, (radius,) * 4, mode="replicate")
    height, width = field.shape[-2:]
    out = torch.zeros(field.shape[0], 1, height, width, dtype=field.dtype)
    for dy in range(window):
        for dx in range(window):
            shifted = padded[..., dy : dy + height, dx : dx + width]
            out += ((field - shifted) ** 2).sum(dim=1, keepdim=True)
    return out


@pytest.mark.parametrize("window", [3, 5, 9])
def test_neighborhood_matches_brute_force(window):
    field = torch.rand(2, 3, 13, 17, dtype=torch.float64)
    assert torch.allclose(neighborhood_contrast(field, window), brute_force_neighborhood(field, window), atol=1e-10)


def test_eight_neighborhood_by_hand():
    # one bright pixel: it differs from its 8 neighbours by 1 each; each neighbour differs from it once
    field = torch.zeros(1, 1, 5, 5, dtype=torch.float64)
    field[0, 0, 2, 2] = 1.0
    contrast = neighborhood_contrast(field, 3)[0, 0]
    assert contrast[2, 2] == 8.0
    assert contrast[1, 1] == 1.0 and contrast[2, 3] == 1.0
    assert contrast[0, 0] == 0.0


def test_multi_scale_is_sum_of_resized_levels():
    field = torch.rand(1, 3, 32, 48, dtype=torch.float64)
    expected = torch.zeros(1, 1, 32, 48, dtype=torch.float64)
    for level in build_pyramid(field, 3):
        level_map = brute_force_neighborhood(level, 3)
        expected += F.interpolate(level_map, size=(32, 48), mode="bilinear", align_corners=False)
    assert torch.allclose(multi_scale_contrast(field, levels=3, normalize=False), expected, atol=1e-10)


def test_salient_square_stands_out_and_map_is_normalized():
    image = torch.full((2, 3, 64, 64), 0.3)
    image[:, 0, 24:40, 24:40] = 1.0
    contrast = multi_scale_contrast(image)
    assert contrast.shape == (2, 1, 64, 64)
    assert contrast.amin(dim=(1, 2, 3)).eq(0).all() and contrast.amax(dim=(1, 2, 3)).eq(1).all()
    inside = contrast[:, :, 22:42, 22:42].mean()
    outside = contrast[:, :, :16, :16].mean()
    assert inside > 10 * outside


def test_flat_image_gives_zero_map_not_nan():
    contrast = multi_scale_contrast(torch.full((1, 3, 40, 40), 0.5))
    assert torch.equal(contrast, torch.zeros_like(contrast))


def test_motion_field_with_two_channels():
    field = torch.zeros(1, 2, 48, 48)
    field[:, 0, 10:20, 10:20] = 3.0  # a patch moving right by 3 px
    contrast = multi_scale_contrast(field, levels=4)
    assert contrast[0, 0, 10, 10] > 0.5 and contrast[0, 0, 40, 40] < 0.05


def test_levels_are_capped_on_small_images():
    small = torch.rand(1, 3, 9, 9, dtype=torch.float64)
    assert torch.allclose(multi_scale_contrast(small, levels=12), multi_scale_contrast(small, levels=2))


def test_batch_equals_single_frames():
    frames = torch.rand(3, 3, 40, 56)
    batched = multi_scale_contrast(frames)
    for i in range(3):
        assert torch.allclose(batched[i : i + 1], multi_scale_contrast(frames[i : i + 1]), atol=1e-6)


def test_gradcheck():
    field = torch.rand(1, 2, 12, 12, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda f: multi_scale_contrast(f, levels=2, normalize=False), (field,))


def test_module_and_errors():
    image = torch.rand(1, 3, 32, 32)
    assert torch.equal(MultiScaleContrast(levels=3)(image), multi_scale_contrast(image, levels=3))
    with pytest.raises(ValueError, match=r"\(B, C, H, W\)"):
        multi_scale_contrast(torch.rand(3, 32, 32))
    with pytest.raises(ValueError, match="NaN"):
        multi_scale_contrast(torch.full((1, 3, 8, 8), float("nan")))
    with pytest.raises(ValueError, match="odd side"):
        neighborhood_contrast(image, 4)
    with pytest.raises(ValueError, match="floating"):
        multi_scale_contrast(torch.zeros(1, 3, 8, 8, dtype=torch.uint8))


def test_gaussian_pyramid_is_kornias():
    from saltorch.saliency.features.contrast import gaussian_pyramid

    field = torch.rand(2, 3, 37, 50, dtype=torch.float64)
    for ours, theirs in zip(gaussian_pyramid(field, 4), build_pyramid(field, 4), strict=True):
        assert torch.allclose(ours, theirs, atol=1e-12)


def test_working_side_shrinks_then_resizes_back():
    field = torch.rand(1, 3, 40, 64, dtype=torch.float64)
    small = F.interpolate(field, size=(20, 32), mode="area")
    expected = F.interpolate(multi_scale_contrast(small, 3, normalize=False), size=(40, 64), mode="bilinear",
                             align_corners=False)
    assert torch.allclose(multi_scale_contrast(field, 3, working_side=32, normalize=False), expected)
    assert torch.equal(multi_scale_contrast(field, 3, working_side=64), multi_scale_contrast(field, 3))
