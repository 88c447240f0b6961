"""saltorch.tracking.color_names: the shipped table against its definition, and the look-up against a loop."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from saltorch.errors import SaltorchError
from saltorch.tracking.color_names import (
    COLOR_NAMES,
    color_name_cells,
    color_name_probabilities,
    color_name_table,
)


def test_the_table_is_eleven_probabilities_per_colour_cube():
    table = color_name_table()
    assert table.shape == (32768, 11) and table.dtype == torch.float32
    assert (table >= 0).all() and (table <= 1).all()
    assert torch.allclose(table.sum(dim=1), torch.ones(32768), atol=1e-5)


@pytest.mark.parametrize("rgb, name", [((255, 0, 0), "red"), ((0, 255, 0), "green"), ((0, 0, 255), "blue"),
                                       ((255, 255, 0), "yellow"), ((255, 255, 255), "white"), ((0, 0, 0), "black"),
                                       ((128, 128, 128), "grey"), ((255, 140, 0), "orange"), ((128, 0, 128), "purple"),
                                       ((255, 170, 200), "pink"), ((120, 70, 20), "brown")])
def test_a_pure_colour_is_named_by_its_name(rgb, name):
    pixel = torch.tensor(rgb, dtype=torch.float32).view(1, 3, 1, 1) / 255
    assert COLOR_NAMES[int(color_name_probabilities(pixel)[0, :, 0, 0].argmax())] == name


def test_probabilities_are_the_rows_a_loop_looks_up():
    generator = torch.Generator().manual_seed(0)
    values = torch.randint(0, 256, (2, 3, 5, 7), generator=generator)
    images = values.float() / 255
    probabilities = color_name_probabilities(images)
    table = color_name_table().numpy()
    for b in range(2):
        for y in range(5):
            for x in range(7):
                r, g, bl = (int(v) for v in values[b, :, y, x])
                row = r // 8 + 32 * (g // 8) + 1024 * (bl // 8)
                assert np.array_equal(probabilities[b, :, y, x].numpy(), table[row])


def test_cells_are_centred_means_of_the_probabilities():
    images = torch.rand(1, 3, 8, 12, generator=torch.Generator().manual_seed(1))
    cells = color_name_cells(images, cell=4)
    probabilities = color_name_probabilities(images)
    assert cells.shape == (1, 11, 2, 3)
    for i in range(2):
        for j in range(3):
            expected = probabilities[0, :, 4 * i:4 * i + 4, 4 * j:4 * j + 4].mean(dim=(1, 2)) - 1 / 11
            assert torch.allclose(cells[0, :, i, j], expected, atol=1e-6)
    assert torch.allclose(cells.sum(dim=1), torch.zeros(1, 2, 3), atol=1e-5)


def test_a_table_that_does_not_load_is_one_clear_error(tmp_path):
    broken = tmp_path / "broken.npz"
    broken.write_bytes(b"not an npz")
    with pytest.raises(SaltorchError, match=r"broken\.npz: cannot load the colour-names table"):
        color_name_table(broken)
    small = tmp_path / "small.npz"
    np.savez(small, w2c=np.zeros((10, 11), np.float32))
    with pytest.raises(SaltorchError, match=r"small\.npz: the colour-names table is \(10, 11\)"):
        color_name_table(small)
    with pytest.raises(ValueError, match=r"images: expected RGB"):
        color_name_probabilities(torch.rand(1, 1, 4, 4))
