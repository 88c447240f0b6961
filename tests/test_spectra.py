import math

import pytest
import torch

from saltorch.tracking.spectra import (FFT_RADICES, TRANSFORMS, by_side_irfft2_shifted, by_side_rfft2,
                                      dft_irfft2_shifted, dft_rfft2, fft_friendly)

SIDES = [(35, 41), (7, 10), (8, 9), (4, 4), (1, 5), (6, 1)]


def dft_by_definition(x: torch.Tensor) -> torch.Tensor:
    """The half spectrum by the DFT's double sum, term by term in float64: X[k, l] = sum_j sum_n x[j, n]
    exp(-2 pi i (k j / h + l n / w))."""
    height, width = x.shape[-2:]
    out = torch.zeros(*x.shape[:-2], height, width // 2 + 1, dtype=torch.complex128)
    for k in range(height):
        for l in range(width // 2 + 1):
            for j in range(height):
                for n in range(width):
                    angle = -2 * math.pi * (k * j / height + l * n / width)
                    out[..., k, l] += x[..., j, n].to(torch.complex128) * complex(math.cos(angle), math.sin(angle))
    return out


def inverse_by_definition(spectrum: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """The real signal of a half spectrum by the definition: the full spectrum completed by Hermitian symmetry
    (X[-k, -l] = conj(X[k, l])), its inverse DFT's double sum, then the zero index moved to the middle."""
    height, width = size
    full = torch.zeros(*spectrum.shape[:-2], height, width, dtype=torch.complex128)
    for k in range(height):
        for l in range(width):
            if l <= width // 2:
                full[..., k, l] = spectrum[..., k, l]
            else:
                full[..., k, l] = spectrum[..., (-k) % height, width - l].conj()
    signal = torch.zeros(*spectrum.shape[:-2], height, width, dtype=torch.float64)
    for j in range(height):
        for n in range(width):
            for k in range(height):
                for l in range(width):
                    angle = 2 * math.pi * (k * j / height + l * n / width)
                    signal[..., j, n] += (full[..., k, l] * complex(math.cos(angle), math.sin(angle))).real
    signal /= height * width
    return signal.roll((height // 2, width // 2), dims=(-2, -1))


@pytest.mark.parametrize("size", [(5, 7), (4, 6), (3, 1)])
def test_the_forward_transform_is_the_dfts_double_sum(size):
    x = torch.randn(2, *size, dtype=torch.float64, generator=torch.Generator().manual_seed(0))
    torch.testing.assert_close(dft_rfft2(x), dft_by_definition(x), atol=1e-12, rtol=0)


@pytest.mark.parametrize("size", [(5, 7), (4, 6), (3, 1)])
def test_the_inverse_is_the_definitions_signal_moved_to_the_middle(size):
    x = torch.randn(2, *size, dtype=torch.float64, generator=torch.Generator().manual_seed(1))
    spectrum = dft_by_definition(x)
    torch.testing.assert_close(dft_irfft2_shifted(spectrum, size), inverse_by_definition(spectrum, size),
                               atol=1e-12, rtol=0)
    torch.testing.assert_close(dft_irfft2_shifted(spectrum, size), x.roll((size[0] // 2, size[1] // 2), dims=(-2, -1)),
                               atol=1e-12, rtol=0)


@pytest.mark.parametrize("size", SIDES + [(37, 30), (30, 37), (38, 34)])
@pytest.mark.parametrize("name", ["matrix", "by_side"])
def test_the_transforms_agree_with_torchs_fft_in_float32(size, name):
    forward, inverse_shifted = TRANSFORMS[name]
    generator = torch.Generator().manual_seed(2)
    x = torch.randn(3, 39, *size, generator=generator)
    reference = torch.fft.rfft2(x.double())
    scale = float(reference.abs().max())
    assert float((forward(x) - reference).abs().max()) < 1e-6 * scale
    # any half spectrum, not only a real signal's: torch's irfft2 ignores the same imaginary parts
    spectrum = torch.randn(3, 2, size[0], size[1] // 2 + 1, dtype=torch.complex64, generator=generator)
    expected = torch.fft.fftshift(torch.fft.irfft2(spectrum.to(torch.complex128), s=size), dim=(-2, -1))
    assert float((inverse_shifted(spectrum, size) - expected).abs().max()) < 1e-6 * float(expected.abs().max())


def test_a_friendly_side_is_a_product_of_the_radices_alone():
    # by trial division with every prime up to the side: its largest prime factor is at most 13
    def largest_prime_factor(n):
        largest, p = 1, 2
        while n > 1:
            while n % p == 0:
                largest, n = p, n // p
            p += 1
        return largest
    assert FFT_RADICES == (2, 3, 5, 7, 11, 13)
    assert [fft_friendly(n) for n in range(1, 200)] == [largest_prime_factor(n) <= 13 for n in range(1, 200)]


@pytest.mark.parametrize("size", [(36, 40), (39, 33), (26, 1), (1, 1)])
def test_by_side_is_torchs_fft_bit_for_bit_where_both_sides_are_friendly(size):
    x = torch.randn(2, 39, *size, generator=torch.Generator().manual_seed(4))
    assert torch.equal(by_side_rfft2(x), torch.fft.rfft2(x))
    spectrum = torch.fft.rfft2(x)[:, :1]
    assert torch.equal(by_side_irfft2_shifted(spectrum, size),
                       torch.fft.fftshift(torch.fft.irfft2(spectrum, s=size), dim=(-2, -1)))


@pytest.mark.parametrize("size", [(37, 30), (30, 37), (38, 34)])
def test_by_side_is_the_matrix_on_an_unfriendly_side_and_the_fft_on_a_friendly_one(size):
    # a grid of two unfriendly sides is the matrices' alone, bit for bit; one of each is neither the FFT's nor the
    # matrices' values (seeded: the roundings differ somewhere), and as close to the exact spectrum as either
    x = torch.randn(2, 39, *size, generator=torch.Generator().manual_seed(5))
    spectrum = torch.fft.rfft2(x)[:, :1]
    forward, inverse = by_side_rfft2(x), by_side_irfft2_shifted(spectrum, size)
    fft_inverse = torch.fft.fftshift(torch.fft.irfft2(spectrum, s=size), dim=(-2, -1))
    if not fft_friendly(size[0]) and not fft_friendly(size[1]):
        assert torch.equal(forward, dft_rfft2(x))
        assert torch.equal(inverse, dft_irfft2_shifted(spectrum, size))
    else:
        assert not torch.equal(forward, dft_rfft2(x)) and not torch.equal(forward, torch.fft.rfft2(x))
        assert not torch.equal(inverse, dft_irfft2_shifted(spectrum, size)) and not torch.equal(inverse, fft_inverse)
    exact = torch.fft.rfft2(x.double())
    assert float((forward - exact).abs().max()) < 1e-6 * float(exact.abs().max())


def test_the_registrys_pairs_invert_each_other_to_the_shifted_signal():
    x = torch.randn(2, 3, 9, 13, dtype=torch.float64)
    for name, transform in TRANSFORMS.items():
        restored = transform.inverse_shifted(transform.forward(x), (9, 13))
        torch.testing.assert_close(restored, torch.fft.fftshift(x, dim=(-2, -1)), atol=1e-12, rtol=0, msg=name)


@pytest.mark.parametrize("name", ["matrix", "by_side"])
@pytest.mark.parametrize("size", [(35, 41), (37, 30)])
def test_a_batchs_parts_give_the_wholes_values_bit_for_bit(name, size):
    # the template makes a search's windows in two parts on two cores (saltorch.tracking.cores.in_parts)
    forward, inverse_shifted = TRANSFORMS[name]
    x = torch.randn(5, 39, *size, generator=torch.Generator().manual_seed(3))
    whole = forward(x)
    assert torch.equal(torch.cat([forward(x[:3]), forward(x[3:])]), whole)
    spectrum = whole[:, :1]
    response = inverse_shifted(spectrum, size)
    assert torch.equal(torch.cat([inverse_shifted(spectrum[:3], size), inverse_shifted(spectrum[3:], size)]), response)


@pytest.mark.parametrize("name", ["matrix", "by_side"])
@pytest.mark.parametrize("size", [(5, 6), (17, 4), (4, 19)])  # by_side: both sides by the matrix, and one each way
def test_the_transforms_are_differentiable(name, size):
    forward, inverse_shifted = TRANSFORMS[name]
    x = torch.randn(2, *size, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda t: torch.view_as_real(forward(t)), (x,))
    spectrum = torch.randn(2, size[0], size[1] // 2 + 1, dtype=torch.complex128, requires_grad=True)
    assert torch.autograd.gradcheck(lambda s: inverse_shifted(s, size), (spectrum,))


def test_wrong_inputs_are_named():
    with pytest.raises(ValueError, match="x: expected a real floating tensor"):
        dft_rfft2(torch.zeros(4, 4, dtype=torch.complex64))
    with pytest.raises(ValueError, match="x: expected a real floating tensor"):
        dft_rfft2(torch.zeros(4, dtype=torch.int64))
    for inverse_shifted in (dft_irfft2_shifted, by_side_irfft2_shifted):
        with pytest.raises(ValueError, match=r"spectrum: expected complex \(\.\.\., 4, 3\) for size \(4, 5\)"):
            inverse_shifted(torch.zeros(4, 4, dtype=torch.complex64), (4, 5))
    with pytest.raises(ValueError, match="x: expected a real floating tensor"):
        by_side_rfft2(torch.zeros(17, 4, dtype=torch.complex64))
