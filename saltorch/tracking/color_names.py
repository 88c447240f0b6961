"""Colour Names (van de Weijer et al. 2009): each RGB colour's probabilities of the 11 basic colour terms of
English, as the correlation-filter trackers use them for cell features (CN, Danelljan et al. 2014; CSR-DCF;
ECO-HC).

The table is the authors' ``w2c.mat`` (J. van de Weijer, C. Schmid, J. Verbeek, D. Larlus, "Learning Color Names
for Real-World Applications", IEEE TIP 18(7), 2009), learnt from Google images of each name: 32768 rows, one per
RGB cube of side 8 (row ``R // 8 + 32 (G // 8) + 1024 (B // 8)`` of 8-bit values), 11 columns in the order of
:data:`COLOR_NAMES`, each row a probability distribution. It ships as ``saltorch/tables/color_names.npz``
(float32, as distributed), taken from the copy in the public repository endernewton/subdiscover
(``features/w2c.mat`` at f01e63f, created 2007-09-07); the 10-column tables that ECO (``CNnorm.mat``) and the
CN tracker (``w2crs.mat``) ship are an orthonormal projection of this one's centred rows (checked to 3e-8).

* :func:`color_name_table`: the table ``(32768, 11)``, loaded once;
* :func:`color_name_probabilities`: each pixel's 11 probabilities;
* :func:`color_name_cells`: their mean over each cell, centred (minus 1/11), for the template's cells
  (``template.features: fhog_cn``). A linear correlation filter answers an orthonormal change of its channels
  alike, so the 11 centred channels act as the 10 projected ones (the rows sum to 1: the 11th direction is a
  constant).

Shapes: images ``(B, 3, H, W)`` RGB in [0, 1] (8-bit values divided by 255).
"""

from __future__ import annotations

import functools
from importlib.resources import files

import numpy as np
import torch
import torch.nn.functional as F

from saltorch.errors import SaltorchError
from saltorch.saliency.features.utils import cached_tensors

__all__ = ["COLOR_NAMES", "TABLE", "color_name_cells", "color_name_probabilities", "color_name_table"]

COLOR_NAMES = ("black", "blue", "brown", "grey", "green", "orange", "pink", "purple", "red", "white", "yellow")
"""The table's columns, in order."""

TABLE = "tables/color_names.npz"
"""Where the table lies inside the package."""


@functools.lru_cache(maxsize=1)
def _table_array(path: str) -> np.ndarray:
    try:
        with np.load(path) as saved:
            table = np.asarray(saved["w2c"], dtype=np.float32)
    except (OSError, KeyError, ValueError) as error:
        raise SaltorchError(f"{path}: cannot load the colour-names table ({type(error).__name__}: {error}); "
                            "reinstall saltorch") from None
    if table.shape != (32768, len(COLOR_NAMES)) or not np.isfinite(table).all():
        raise SaltorchError(f"{path}: the colour-names table is {table.shape}, expected (32768, 11) finite "
                            "probabilities; reinstall saltorch")
    return table


def color_name_table(path: str | None = None) -> torch.Tensor:
    """``(32768, 11)`` float32: row ``R // 8 + 32 (G // 8) + 1024 (B // 8)`` (8-bit values) holds that colour's
    probabilities of :data:`COLOR_NAMES`. ``path``: another copy (default: the package's). Raises
    :class:`~saltorch.errors.SaltorchError` naming the file when it does not load."""
    return torch.from_numpy(_table_array(str(files("saltorch").joinpath(TABLE)) if path is None else str(path)))


@cached_tensors(maxsize=4)
def _table_on(device: torch.device) -> torch.Tensor:
    """:func:`color_name_table` on ``device``: the template looks colours up in every window of every frame,
    so the table goes to a device once."""
    return color_name_table().to(device).contiguous()  # row-major: the stored table is column-major


def _rows(images: torch.Tensor) -> torch.Tensor:
    if images.dim() != 4 or images.shape[1] != 3:
        raise ValueError(f"images: expected RGB (B, 3, H, W), got {tuple(images.shape)}")
    # the 8-bit value's cube of side 8 (>> 3 is // 8 on these non-negative integers, and int32 is faster)
    levels = (images.clamp(0, 1) * 255 + 0.5).floor().to(torch.int32) >> 3
    return levels[:, 0] + 32 * levels[:, 1] + 1024 * levels[:, 2]


def color_name_probabilities(images: torch.Tensor) -> torch.Tensor:
    """Each pixel's probabilities of the 11 colour names: ``(B, 3, H, W)`` -> ``(B, 11, H, W)`` (a table
    look-up: no gradient reaches the images; the result is a channels-last view).

    Example:
        >>> red = torch.tensor([1.0, 0.0, 0.0]).view(1, 3, 1, 1)
        >>> COLOR_NAMES[color_name_probabilities(red)[0, :, 0, 0].argmax()]
        'red'
    """
    rows = _rows(images)
    # each pixel's row whole (11 neighbouring values) in one read: about twice as fast as 11 reads along the
    # transposed table's rows
    names = _table_on(images.device).index_select(0, rows.flatten())
    return names.view(*rows.shape, len(COLOR_NAMES)).to(images.dtype).permute(0, 3, 1, 2)


def color_name_cells(images: torch.Tensor, cell: int = 4) -> torch.Tensor:
    """The colour names of ``images`` ``(B, 3, h * cell, w * cell)`` averaged over each ``cell`` x ``cell``
    cell and centred (minus 1/11, so a cell's channels sum to 0): ``(B, 11, h, w)``."""
    return F.avg_pool2d(color_name_probabilities(images), cell) - 1.0 / len(COLOR_NAMES)  # pooled channels-last
