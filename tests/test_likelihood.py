import pytest
import torch

from saltorch.features.integral import integral_image
from saltorch.likelihood import object_description


def test_object_description_eq12():
    saliency = torch.zeros(1, 1, 20, 20)
    saliency[..., 5:10, 5:10] = 0.5
    boxes = torch.tensor([[[5.0, 5.0, 5.0, 5.0], [5.0, 5.0, 10.0, 10.0], [15.0, 15.0, 5.0, 5.0]]])
    scores = object_description(integral_image(saliency**2), boxes)
    assert torch.allclose(scores, torch.tensor([[0.25, 0.0625, 0.0]], dtype=torch.float64))


def test_object_description_gradcheck():
    maps = torch.rand(1, 1, 8, 9, dtype=torch.float64, requires_grad=True)
    boxes = torch.tensor([[[1.3, 2.2, 3.4, 4.1], [0.6, 0.7, 6.2, 5.1]]], dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda m, b: object_description(integral_image(m**2), b), (maps, boxes))


def test_object_description_shape_errors():
    with pytest.raises(ValueError, match="squared_integral"):
        object_description(integral_image(torch.rand(2, 3, 5, 5)), torch.zeros(2, 3, 4))
