"""Reading, writing and checking OTB-style ground-truth box files.

An OTB ground-truth file holds one ``x,y,w,h`` line per frame in **1-based** pixel coordinates, the
numbers separated by commas, tabs or spaces. Inside saltorch every box is **0-based**
(``x, y`` of the top-left corner, the top-left pixel of a frame is ``(0, 0)``). :func:`read_groundtruth`
and :func:`write_groundtruth` are the only two places where one convention is turned into the other, so an
off-by-one can only live here.

A target that is absent from a frame (out of view, fully occluded, not annotated) is written as
``NaN,NaN,NaN,NaN`` (UAV123 style) or ``0,0,0,0`` (older OTB files) and becomes a row of NaN in memory.
"""

from __future__ import annotations

import math
import os
import re
import secrets
from pathlib import Path

import numpy as np
import torch

from saltorch.errors import ClipError

__all__ = ["read_groundtruth", "write_groundtruth", "check_boxes_in_frame"]

# One separator is a comma with optional blanks around it, or a run of blanks (tabs, spaces). A comma is
# never merged with a following comma, so ``1,,2,3`` shows up as an empty (missing) number, not as three.
_SEPARATOR = re.compile(r"\s*,\s*|\s+")

# Shift between the 1-based coordinates on disk and the 0-based ones in memory, for x, y, w, h.
_ONE_BASED_OFFSET = np.array([1.0, 1.0, 0.0, 0.0])


def _parse_line(line: str, source: str, line_number: int) -> np.ndarray:
    """Parse one ``x,y,w,h`` line into 4 floats as written (1-based), NaN where the file says NaN."""
    where = f"{source} line {line_number}"
    fields = _SEPARATOR.split(line.strip())
    if len(fields) != 4 or "" in fields:
        raise ClipError(f"{where}: expected 4 numbers x,y,w,h, got {line.strip()!r}")
    values = []
    for field in fields:
        try:
            value = float(field)
        except ValueError:
            raise ClipError(f"{where}: {field!r} is not a number (line {line.strip()!r})") from None
        if math.isinf(value):
            raise ClipError(f"{where}: {field!r} is not a finite number (line {line.strip()!r})")
        values.append(value)
    return np.array(values, dtype=np.float64)


def _is_absent(box: np.ndarray) -> bool:
    """Whether a box read from disk marks the target as absent: any NaN, or the OTB ``0,0,0,0``."""
    return bool(np.isnan(box).any() or not box.any())


def read_groundtruth(path: str | os.PathLike) -> np.ndarray:
    """Read an OTB ground-truth file into 0-based boxes.

    Args:
        path: text file with one ``x,y,w,h`` line per frame, 1-based pixels, separated by commas, tabs or
            spaces (any mix). ``0,0,0,0`` or a line with a NaN marks the target absent. Empty lines at the
            end are ignored; an empty line in the middle is an error (it would shift every later frame).

    Returns:
        ``(T, 4)`` float64 array of ``(x, y, w, h)`` boxes in 0-based pixels, a row of NaN where the target
        is absent.

    Raises:
        ClipError: the file is missing, unreadable or empty, or a line (named by its 1-based number) does not
            hold exactly 4 finite numbers, or a present box has a width or height that is not positive.
    """
    path = Path(path)
    source = str(path)
    try:
        text = path.read_text(encoding="utf-8-sig")  # -sig: tolerate a BOM left by Windows editors
    except FileNotFoundError:
        raise ClipError(f"{source}: ground-truth file does not exist") from None
    except (OSError, UnicodeDecodeError) as error:
        raise ClipError(f"{source}: cannot read the ground-truth file ({error})") from None

    lines = text.splitlines()
    while lines and not lines[-1].strip():
        lines.pop()
    if not lines:
        raise ClipError(f"{source}: ground-truth file is empty")

    boxes = np.empty((len(lines), 4), dtype=np.float64)
    for index, line in enumerate(lines):
        box = _parse_line(line, source, index + 1)
        if _is_absent(box):
            boxes[index] = np.nan
            continue
        width, height = box[2], box[3]
        if width <= 0 or height <= 0:
            raise ClipError(
                f"{source} line {index + 1}: width and height must be positive, got w={width:g}, h={height:g} "
                f"(write NaN,NaN,NaN,NaN or 0,0,0,0 for an absent target)"
            )
        boxes[index] = box - _ONE_BASED_OFFSET
    return boxes


def _format_number(value: float) -> str:
    # 6 significant digits: integers print as integers, sub-pixel precision of 0.001 below 1000 px.
    return f"{value:.6g}"


def write_groundtruth(path: str | os.PathLike, boxes: torch.Tensor | np.ndarray) -> None:
    """Write 0-based boxes as an OTB ground-truth file (1-based, comma separated).

    The file is written to a temporary file in the same folder and moved into place, so a reader never sees
    a half-written file and an interrupted run leaves the old file intact.

    Args:
        path: file to write (its folder must exist).
        boxes: ``(T, 4)`` boxes ``(x, y, w, h)`` in 0-based pixels, tensor or array; a row with any NaN is
            written as ``NaN,NaN,NaN,NaN`` (target absent).

    Raises:
        ClipError: ``boxes`` is not ``(T, 4)``, holds an infinite value, or a present box has a width or
            height that is not positive (it could not be read back), or the file cannot be written.
    """
    path = Path(path)
    if isinstance(boxes, torch.Tensor):
        boxes = boxes.detach().cpu().numpy()
    boxes = np.asarray(boxes, dtype=np.float64)
    if boxes.ndim != 2 or boxes.shape[1] != 4:
        raise ClipError(f"{path}: boxes must have shape (T, 4), got {tuple(boxes.shape)}")

    lines = []
    for index, box in enumerate(boxes):
        if np.isnan(box).any():
            lines.append("NaN,NaN,NaN,NaN")
            continue
        if np.isinf(box).any() or box[2] <= 0 or box[3] <= 0:
            raise ClipError(
                f"{path}: box {index} (line {index + 1}) = {box.tolist()} cannot be written as ground truth"
            )
        lines.append(",".join(_format_number(value) for value in box + _ONE_BASED_OFFSET))
    text = "".join(line + "\n" for line in lines)

    # A unique name in the target folder: os.replace is only atomic within one file system.
    temporary = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
    try:
        # os.open with 0o666 lets the umask decide the permissions, as for a plain open().
        descriptor = os.open(temporary, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        with os.fdopen(descriptor, "w", encoding="utf-8", newline="\n") as file:
            file.write(text)
            file.flush()
            os.fsync(file.fileno())
        os.replace(temporary, path)
    except OSError as error:
        temporary.unlink(missing_ok=True)
        raise ClipError(f"{path}: cannot write the ground-truth file ({error})") from None


def check_boxes_in_frame(boxes: torch.Tensor | np.ndarray, frame_size: tuple[int, int], source: str) -> None:
    """Check that every present box overlaps the frame.

    A box that only partly leaves the frame is accepted (real OTB annotations do that when the target
    reaches the border); one that lies entirely outside means the file does not belong to these frames or
    uses other units.

    Args:
        boxes: ``(T, 4)`` boxes ``(x, y, w, h)`` in 0-based pixels of the frame; NaN rows (absent) are skipped.
        frame_size: ``(H, W)`` of the frame the boxes refer to.
        source: where the boxes come from (a file path), named in the error.

    Raises:
        ClipError: naming ``source`` and the 1-based line of the first box entirely outside the frame.
    """
    if isinstance(boxes, torch.Tensor):
        boxes = boxes.detach().cpu().numpy()
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    height, width = frame_size
    x, y, w, h = boxes.T
    with np.errstate(invalid="ignore"):  # NaN rows compare False everywhere: they are never "outside"
        outside = (x >= width) | (y >= height) | (x + w <= 0) | (y + h <= 0)
    bad = np.flatnonzero(outside)
    if bad.size:
        first = bad[0]
        more = f" (and {bad.size - 1} more boxes)" if bad.size > 1 else ""
        values = ", ".join(f"{value:g}" for value in boxes[first])
        raise ClipError(
            f"{source} line {first + 1}: box x,y,w,h = ({values}) in 0-based pixels lies entirely outside the "
            f"{width}x{height} frame{more}"
        )
