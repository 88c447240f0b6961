import pytest
import torch

from saltorch.saliency.features.integral import box_sum, integral_image


def test_integral_image_by_hand():
    maps = torch.arange(6, dtype=torch.float64).view(1, 1, 2, 3)  # [[0, 1, 2], [3, 4, 5]]
    expected = torch.tensor([[0, 0, 0, 0], [0, 0, 1, 3], [0, 3, 8, 15]], dtype=torch.float64)
    assert torch.equal(integral_image(maps)[0, 0], expected)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_opencvs_integral_image_is_the_running_sums_bit_for_bit(dtype):
    # the tracker's maps (no gradient) go to cv2.integral; a map with a gradient to torch's two running sums
    generator = torch.Generator().manual_seed(5)
    maps = (torch.rand(2, 3, 57, 83, generator=generator) ** 3 * 7.3).to(dtype)
    by_opencv = integral_image(maps)
    by_torch = integral_image(maps.clone().requires_grad_(True)).detach()
    reference = torch.zeros(2, 3, 58, 84, dtype=torch.float64)
    reference[..., 1:, 1:] = maps.double().cumsum(dim=-1).cumsum(dim=-2)
    assert torch.equal(by_opencv, by_torch) and torch.equal(by_torch, reference)
    assert by_opencv.dtype == torch.float64 and by_opencv.shape == (2, 3, 58, 84)
    strided = maps.transpose(-1, -2)  # not contiguous: read plane by plane
    assert torch.equal(integral_image(strided), integral_image(strided.clone().requires_grad_(True)).detach())
    for height, width in [(1, 6), (6, 1)]:  # one row, one column
        line = maps[:1, :1, :height, :width]
        expected = torch.zeros(1, 1, height + 1, width + 1, dtype=torch.float64)
        expected[..., 1:, 1:] = line.double().cumsum(dim=-1).cumsum(dim=-2)
        assert torch.equal(integral_image(line), expected)


def test_integer_boxes_match_direct_sum():
    generator = torch.Generator().manual_seed(0)
    maps = torch.rand(3, 2, 31, 45, dtype=torch.float64, generator=generator)
    x = torch.randint(0, 40, (3, 50), generator=generator)
    y = torch.randint(0, 28, (3, 50), generator=generator)
    w = torch.randint(1, 20, (3, 50), generator=generator)
    h = torch.randint(1, 20, (3, 50), generator=generator)
    boxes = torch.stack([x, y, w, h], dim=-1).double()
    sums = box_sum(integral_image(maps), boxes)
    for b in range(3):
        for n in range(50):
            xi, yi, wi, hi = (int(v) for v in boxes[b, n])
            direct = maps[b, :, yi : yi + hi, xi : xi + wi].sum(dim=(-2, -1))  # slicing clips at the border
            assert torch.allclose(sums[b, n], direct, atol=1e-9)


def test_fractional_boxes_count_partial_pixels_by_area():
    # upsampling by 4 turns quarter-pixel boxes into integer ones: the brute force is a plain sum / 16
    generator = torch.Generator().manual_seed(1)
    maps = torch.rand(1, 1, 10, 12, dtype=torch.float64, generator=generator)
    fine = maps.repeat_interleave(4, dim=-2).repeat_interleave(4, dim=-1)
    quarters = torch.randint(0, 36, (1, 40, 2), generator=generator)
    sizes = torch.randint(1, 20, (1, 40, 2), generator=generator)
    boxes = torch.cat([quarters, sizes], dim=-1).double() / 4
    sums = box_sum(integral_image(maps), boxes)[0, :, 0]
    for n in range(40):
        x, y, w, h = (int(v) for v in (boxes[0, n] * 4))
        assert sums[n].item() == pytest.approx(fine[0, 0, y : y + h, x : x + w].sum().item() / 16, abs=1e-9)


def test_boxes_outside_the_map_add_nothing():
    maps = torch.ones(1, 1, 10, 10, dtype=torch.float64)
    boxes = torch.tensor([[[-5.0, -5.0, 10.0, 10.0], [20.0, 0.0, 5.0, 5.0], [8.0, 8.0, 10.0, 10.0]]])
    assert torch.allclose(box_sum(integral_image(maps), boxes)[0, :, 0], torch.tensor([25.0, 0.0, 4.0], dtype=torch.float64))


def test_gradcheck_map_and_boxes():
    maps = torch.rand(1, 1, 8, 9, dtype=torch.float64, requires_grad=True)
    # corners kept off the pixel grid, where the bilinear look-up is smooth
    boxes = torch.tensor([[[1.3, 2.2, 3.4, 4.1], [0.6, 0.7, 6.2, 5.1]]], dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda m, b: box_sum(integral_image(m), b), (maps, boxes))


def test_shape_errors():
    integral = integral_image(torch.rand(2, 1, 5, 5))
    with pytest.raises(ValueError, match=r"boxes: expected \(B=2, N, 4\)"):
        box_sum(integral, torch.zeros(1, 3, 4))


def test_box_derivatives_by_hand():
    # S(x, y, w, h) over a map constant along y: dS/dx = h (m[x1] - m[x0]), dS/dw = h m[x1] with x1 = x + w
    # inside the pixels holding the corners (the map is piecewise constant, the integral piecewise linear)
    columns = torch.tensor([1.0, 2.0, 4.0, 8.0, 16.0, 32.0], dtype=torch.float64)
    maps = columns.expand(1, 1, 5, 6).contiguous()
    boxes = torch.tensor([[[1.5, 0.5, 2.25, 3.0]]], dtype=torch.float64, requires_grad=True)  # x1 = 3.75
    box_sum(integral_image(maps), boxes).sum().backward()
    dx, dy, dw, dh = boxes.grad[0, 0].tolist()
    assert dx == pytest.approx(3.0 * (8.0 - 2.0))
    assert dw == pytest.approx(3.0 * 8.0)
    assert dy == pytest.approx(0.0, abs=1e-12)  # moving down inside the map: the same columns
    assert dh == pytest.approx(0.5 * 2.0 + 4.0 + 0.75 * 8.0)  # the row the bottom edge grows into


def test_gradcheck_boxes_across_the_border():
    # the part outside the map adds 0: its gradient is 0 there, and the inside part is still exact
    maps = torch.rand(2, 2, 6, 7, dtype=torch.float64, requires_grad=True)
    boxes = torch.tensor(
        [[[-1.3, 2.2, 3.4, 2.1], [4.6, -0.7, 3.9, 5.1]], [[0.4, 3.3, 2.2, 4.9], [-2.6, -1.1, 3.3, 2.8]]],
        dtype=torch.float64,
        requires_grad=True,
    )
    assert torch.autograd.gradcheck(lambda m, b: box_sum(integral_image(m), b), (maps, boxes))


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_box_sum_on_cuda_matches_cpu():
    maps = torch.rand(2, 1, 30, 40, dtype=torch.float64)
    boxes = torch.rand(2, 50, 4, dtype=torch.float64) * torch.tensor([30.0, 20.0, 15.0, 15.0], dtype=torch.float64)
    cpu = box_sum(integral_image(maps), boxes)
    cuda = box_sum(integral_image(maps.cuda()), boxes.cuda())
    assert cuda.device.type == "cuda" and torch.allclose(cuda.cpu(), cpu, atol=1e-9)
