"""FeatureModule: every module form of a feature runs its function, with the function's own defaults."""

import inspect

import pytest
import torch

from saltorch.saliency.features import (
    CenterSurroundHistogram,
    ColorSpatialDistribution,
    GmmSpatialDistribution,
    MultiScaleContrast,
    center_surround_histogram,
    color_spatial_distribution,
    gmm_spatial_distribution,
    multi_scale_contrast,
)
from saltorch.saliency.features.flow import LucasKanade, MotionField, SplatFlow, motion_field, splat_flow, track_points
from saltorch.saliency.features.segmentation import GraphSegmentation, graph_segmentation
from saltorch.saliency.features.utils import FeatureModule, cached_tensors
from saltorch.saliency.fusion import frame_difference_motion

MODULE_FORMS = [
    (MultiScaleContrast, multi_scale_contrast),
    (CenterSurroundHistogram, center_surround_histogram),
    (ColorSpatialDistribution, color_spatial_distribution),
    (GmmSpatialDistribution, gmm_spatial_distribution),
    (GraphSegmentation, graph_segmentation),
    (LucasKanade, track_points),
    (SplatFlow, splat_flow),
    (MotionField, motion_field),
]


@pytest.mark.parametrize(("module", "function"), MODULE_FORMS, ids=lambda item: item.__name__)
def test_module_settings_are_the_functions_parameters(module, function):
    settings = inspect.signature(module).parameters
    parameters = list(inspect.signature(function).parameters.values())[module.inputs :]
    assert [p.name for p in settings.values()] == [p.name for p in parameters]
    assert [p.default for p in settings.values()] == [p.default for p in parameters]


def test_image_modules_equal_their_functions_with_defaults_and_settings():
    image = torch.full((2, 3, 40, 48), 0.2)
    image[0, 0, 10:25, 12:30] = 0.9
    image[1, 2, 5:20, 20:40] = 0.7
    assert torch.equal(MultiScaleContrast()(image), multi_scale_contrast(image))
    assert torch.equal(MultiScaleContrast(levels=3, window=5)(image), multi_scale_contrast(image, 3, 5))
    assert torch.equal(CenterSurroundHistogram(bins=3)(image), center_surround_histogram(image, bins=3))
    assert torch.equal(ColorSpatialDistribution()(image), color_spatial_distribution(image))
    assert torch.equal(GraphSegmentation(k=50.0)(image), graph_segmentation(image, k=50.0))
    generator = torch.Generator().manual_seed(3)
    gmm = GmmSpatialDistribution(components=3, generator=generator)(image)
    assert torch.equal(gmm, gmm_spatial_distribution(image, 3, generator=torch.Generator().manual_seed(3)))


def test_flow_modules_equal_their_functions():
    y, x = torch.meshgrid(torch.arange(48.0), torch.arange(48.0), indexing="ij")
    prev = (0.5 + 0.25 * torch.sin(x / 4) * torch.cos(y / 5)).view(1, 1, 48, 48)
    next = (0.5 + 0.25 * torch.sin((x - 1.0) / 4) * torch.cos(y / 5)).view(1, 1, 48, 48)
    points = torch.tensor([[[20.0, 24.0], [30.0, 18.0]]])
    tracked, status = LucasKanade(win_size=15)(prev, next, points)
    expected = track_points(prev, next, points, win_size=15)
    assert torch.equal(tracked, expected[0]) and torch.equal(status, expected[1])
    splat = SplatFlow(sigma=3.0)(points, tracked - points, status, (48, 48))
    assert torch.equal(splat, splat_flow(points, tracked - points, status, (48, 48), sigma=3.0))
    field = MotionField(points="grid", spacing=12)(prev, next)[0]
    assert torch.equal(field, motion_field(prev, next, "grid", spacing=12)[0])


def test_wrong_settings_fail_at_construction():
    with pytest.raises(TypeError, match="MultiScaleContrast: .*'level'"):
        MultiScaleContrast(level=3)
    with pytest.raises(TypeError, match="SplatFlow: missing a required argument: 'sigma'"):
        SplatFlow()
    with pytest.raises(TypeError, match="positional"):
        MultiScaleContrast(3)


def test_forward_takes_exactly_its_inputs():
    with pytest.raises(TypeError, match="expected 1 input"):
        GmmSpatialDistribution()(torch.rand(1, 3, 8, 8), torch.Generator())


def test_repr_names_the_settings():
    assert repr(CenterSurroundHistogram(bins=8, stride=3)) == "CenterSurroundHistogram(bins=8, stride=3)"
    assert issubclass(CenterSurroundHistogram, FeatureModule)


def test_cached_tensors_are_built_outside_inference_mode_once():
    built = []

    @cached_tensors(maxsize=2)
    def ramp(side: int) -> torch.Tensor:
        built.append(side)
        return torch.arange(float(side))

    with torch.inference_mode():  # the tracker's steps: the first call builds it
        first = ramp(3)
    assert not first.is_inference() and ramp(3) is first and built == [3]
    x = torch.ones(3, requires_grad=True)
    (x * first).sum().backward()  # a later differentiable caller saves it for backward
    assert torch.equal(x.grad, first)


def test_a_mask_first_built_in_inference_mode_serves_a_differentiable_caller():
    # the frame-difference test's border band, cached per frame size (a size no other test uses): built on
    # the tracker's first frame in inference mode, then read with gradients (torch refuses to save an
    # inference tensor for backward)
    before, after = torch.rand(1, 1, 23, 17), torch.rand(1, 1, 23, 17)
    with torch.inference_mode():
        expected = frame_difference_motion(before, after, band=0.2, sigma=1.0)
    moved = after.clone().requires_grad_()
    border, whole = frame_difference_motion(before, moved, band=0.2, sigma=1.0)
    (border + whole).sum().backward()
    assert torch.equal(border, expected[0]) and torch.equal(whole, expected[1])
    assert moved.grad is not None and torch.isfinite(moved.grad).all() and moved.grad.abs().sum() > 0
