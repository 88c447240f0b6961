"""Reading, writing and checking OTB-style ground-truth box files.

An OTB ground-truth file holds one ``x,y,w,h`` line per frame in **1-based** pixel coordinates, the
numbers separated by commas, tabs or spaces. Inside saltorch every box is **0-based**
(``x, y`` of the top-left corner, the top-left pixel of a frame is ``(0, 0)``). :func:`read_groundtruth`
and :func:`write_groundtruth` are the only two places where one convention is turned into the other, so an
off-by-one can only live here.

A target that is absent from a frame (out of view, fully occluded, not annotated) is written as
``NaN,NaN,NaN,NaN`` (UAV123 style) or ``0,0,0,0`` (older OTB files) and becomes a row of NaN in memory.

The other datasets' files are read here too (:mod:`saltorch.data.datasets` says which layout uses which):
files written 0-based (``one_based=False``: VOT, TrackingNet), VOT's polygons (:func:`read_vot_groundtruth`),
and per-frame absence flags (:func:`read_flags`: GOT-10k's ``absence.label``, LaSOT's ``full_occlusion.txt``
and ``out_of_view.txt``) that turn a frame's row into NaN.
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

__all__ = ["check_boxes_in_frame", "format_coordinate", "one_based_box", "read_flags", "read_groundtruth",
           "read_vot_groundtruth", "write_groundtruth"]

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


def _read_lines(path: Path, what: str = "ground-truth file") -> list[str]:
    """The lines of a text file, empty lines at its end dropped; ``ClipError`` when missing, unreadable or empty."""
    source = str(path)
    try:
        text = path.read_text(encoding="utf-8-sig")  # -sig: tolerate a BOM left by Windows editors
    except FileNotFoundError:
        raise ClipError(f"{source}: {what} does not exist") from None
    except (OSError, UnicodeDecodeError) as error:
        raise ClipError(f"{source}: cannot read the {what} ({error})") from None
    lines = text.splitlines()
    while lines and not lines[-1].strip():
        lines.pop()
    if not lines:
        raise ClipError(f"{source}: {what} is empty")
    return lines


def _check_absent(absent: np.ndarray | None, count: int, source: str) -> np.ndarray:
    if absent is None:
        return np.zeros(count, dtype=bool)
    absent = np.asarray(absent, dtype=bool).reshape(-1)
    if len(absent) != count:
        raise ClipError(f"{source}: {count} boxes, but the absence flags give {len(absent)} frames")
    return absent


def read_groundtruth(path: str | os.PathLike, one_based: bool = True, absent: np.ndarray | None = None) -> np.ndarray:
    """Read an OTB ground-truth file into 0-based boxes.

    Args:
        path: text file with one ``x,y,w,h`` line per frame, 1-based pixels, separated by commas, tabs or
            spaces (any mix). ``0,0,0,0`` or a line with a NaN marks the target absent. Empty lines at the
            end are ignored; an empty line in the middle is an error (it would shift every later frame).
        one_based: False for a file written in 0-based pixels (VOT, TrackingNet): its boxes are kept as read.
        absent: ``(T,)`` bool, frames the dataset marks absent (:func:`read_flags`): their rows are NaN, whatever
            the file says there (the box of an absent frame is not checked).

    Returns:
        ``(T, 4)`` float64 array of ``(x, y, w, h)`` boxes in 0-based pixels, a row of NaN where the target
        is absent.

    Raises:
        ClipError: the file is missing, unreadable or empty, or a line (named by its 1-based number) does not
            hold exactly 4 finite numbers, or a present box has a width or height that is not positive, or
            ``absent`` has another length.
    """
    path = Path(path)
    source = str(path)
    lines = _read_lines(path)
    flagged = _check_absent(absent, len(lines), source)
    offset = _ONE_BASED_OFFSET if one_based else np.zeros(4)

    boxes = np.empty((len(lines), 4), dtype=np.float64)
    for index, line in enumerate(lines):
        box = _parse_line(line, source, index + 1)
        if _is_absent(box) or flagged[index]:
            boxes[index] = np.nan
            continue
        width, height = box[2], box[3]
        if width <= 0 or height <= 0:
            raise ClipError(
                f"{source} line {index + 1}: width and height must be positive, got w={width:g}, h={height:g} "
                f"(write NaN,NaN,NaN,NaN or 0,0,0,0 for an absent target)"
            )
        boxes[index] = box - offset
    return boxes


def read_vot_groundtruth(path: str | os.PathLike) -> np.ndarray:
    """Read a VOT ``groundtruth.txt`` into 0-based axis-aligned boxes.

    Each line is a rectangle ``x,y,w,h`` or a polygon ``x1,y1,x2,y2,...`` (4 or more corners, VOT's rotated
    boxes), in 0-based pixels (VOT's toolkit rasterises them as array indices); a polygon becomes the smallest
    box holding it, ``(min x, min y, max x - min x, max y - min y)``. A line of NaN, of zeros, or a single
    number (VOT's special codes) marks the target absent. Mask lines (``m...``, VOT 2020 on) are not read.

    Returns:
        ``(T, 4)`` float64, a row of NaN where the target is absent.

    Raises:
        ClipError: the file is missing, unreadable or empty, or a line (named by its number) is a mask, not
            numbers, or has a count of numbers other than 1, 4 or an even 8 or more, or a box of no area.

    >>> import tempfile
    >>> path = Path(tempfile.mkdtemp()) / "groundtruth.txt"
    >>> _ = path.write_text("10,20,30,40\\n1,2,11,2,11,7,1,7\\nnan,nan,nan,nan\\n0\\n")
    >>> read_vot_groundtruth(path).tolist()[:2]
    [[10.0, 20.0, 30.0, 40.0], [1.0, 2.0, 10.0, 5.0]]
    """
    path = Path(path)
    source = str(path)
    lines = _read_lines(path)
    boxes = np.full((len(lines), 4), np.nan, dtype=np.float64)
    for index, line in enumerate(lines):
        where = f"{source} line {index + 1}"
        text = line.strip()
        if text.startswith("m"):
            raise ClipError(f"{where}: a VOT mask annotation; saltorch reads rectangles and polygons only")
        fields = _SEPARATOR.split(text)
        try:
            values = np.array([float(field) for field in fields], dtype=np.float64)
        except ValueError:
            raise ClipError(f"{where}: expected numbers (x,y,w,h or a polygon x1,y1,...,x4,y4), got {text!r}") from None
        if len(values) == 1 or np.isnan(values).any() or not values.any():
            continue  # a special code, NaN or zeros: absent
        if np.isinf(values).any():
            raise ClipError(f"{where}: {text!r} holds an infinite number")
        if len(values) == 4:
            box = values
        elif len(values) >= 8 and len(values) % 2 == 0:
            xs, ys = values[0::2], values[1::2]
            box = np.array([xs.min(), ys.min(), xs.max() - xs.min(), ys.max() - ys.min()])
        else:
            raise ClipError(f"{where}: expected 4 numbers x,y,w,h or a polygon of 4 or more x,y corners, got "
                            f"{len(values)} numbers")
        if box[2] <= 0 or box[3] <= 0:
            raise ClipError(f"{where}: the box has no area (w={box[2]:g}, h={box[3]:g})")
        boxes[index] = box
    return boxes


def read_flags(path: str | os.PathLike, what: str = "flag file") -> np.ndarray:
    """Per-frame 0/1 flags, separated by commas, blanks or line breaks (GOT-10k's ``absence.label`` has one a
    line, LaSOT's ``full_occlusion.txt`` and ``out_of_view.txt`` all on one line): ``(T,)`` bool.

    Raises:
        ClipError: the file is missing, unreadable or empty, or a value (named by its line and position) is not
            0 or 1.
    """
    path = Path(path)
    flags = []
    for number, line in enumerate(_read_lines(path, what), 1):
        for position, field in enumerate(f for f in _SEPARATOR.split(line.strip()) if f):
            if field not in ("0", "1"):
                raise ClipError(f"{path} line {number}: value {position + 1} is {field!r}, allowed: 0 or 1")
            flags.append(field == "1")
    return np.array(flags, dtype=bool)


def format_coordinate(value: float) -> str:
    """A box coordinate as every result file writes it: 6 significant digits (integers print as integers,
    0.001 px below 1000 px). One formatting for every file, so that each rescores to the same numbers.

    >>> format_coordinate(205.0), format_coordinate(204.80212), format_coordinate(4.123456)
    ('205', '204.802', '4.12346')
    """
    return f"{value:.6g}"


def one_based_box(box) -> list[str]:
    """A 0-based ``(x, y, w, h)`` box as written, 1-based: four :func:`format_coordinate` strings."""
    return [format_coordinate(value) for value in np.asarray(box, dtype=np.float64) + _ONE_BASED_OFFSET]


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
        lines.append(",".join(one_based_box(box)))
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
