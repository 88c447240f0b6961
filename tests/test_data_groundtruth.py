"""Tests of saltorch.data.groundtruth: OTB ground-truth parsing, writing and the in-frame check."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import numpy as np
import pytest
import torch

from saltorch.data.groundtruth import check_boxes_in_frame, read_groundtruth, write_groundtruth
from saltorch.errors import ClipError

# Two boxes as written on disk (1-based) and the 0-based boxes they must become.
ONE_BASED = [(51, 47, 25, 62), (10.5, 1, 3, 4)]
ZERO_BASED = np.array([[50, 46, 25, 62], [9.5, 0, 3, 4]], dtype=np.float64)


def write_text(tmp_path: Path, text: str, name: str = "groundtruth_rect.txt") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    "separator", [",", "\t", " ", ", ", " ,\t", "  "], ids=["comma", "tab", "space", "comma-space", "mixed", "spaces"]
)
def test_read_separators_give_zero_based_boxes(tmp_path, separator):
    text = "".join(separator.join(f"{v:g}" for v in box) + "\n" for box in ONE_BASED)
    boxes = read_groundtruth(write_text(tmp_path, text))
    assert boxes.dtype == np.float64
    assert boxes.shape == (2, 4)
    np.testing.assert_array_equal(boxes, ZERO_BASED)


def test_read_mixed_separators_per_line_and_surrounding_blanks(tmp_path):
    path = write_text(tmp_path, "  51,47\t25 62 \n10.5 ,1,  3\t4\r\n")
    np.testing.assert_array_equal(read_groundtruth(path), ZERO_BASED)


def test_read_ignores_trailing_empty_lines(tmp_path):
    path = write_text(tmp_path, "51,47,25,62\n10.5,1,3,4\n\n  \n\n")
    np.testing.assert_array_equal(read_groundtruth(path), ZERO_BASED)


def test_read_without_final_newline(tmp_path):
    path = write_text(tmp_path, "51,47,25,62\n10.5,1,3,4")
    np.testing.assert_array_equal(read_groundtruth(path), ZERO_BASED)


@pytest.mark.parametrize(
    "absent", ["0,0,0,0", "NaN,NaN,NaN,NaN", "nan,nan,nan,nan", "5,NaN,3,4", "0\t0\t0\t0", "0.0,0,0,0"]
)
def test_read_absent_rows_become_nan(tmp_path, absent):
    path = write_text(tmp_path, f"51,47,25,62\n{absent}\n2,3,4,5\n")
    boxes = read_groundtruth(path)
    np.testing.assert_array_equal(boxes[0], [50, 46, 25, 62])
    assert np.isnan(boxes[1]).all()
    np.testing.assert_array_equal(boxes[2], [1, 2, 4, 5])


def test_read_box_at_origin_is_not_absent(tmp_path):
    # 1-based (1, 1) is the top-left pixel, 0-based (0, 0): a real box, not the 0,0,0,0 absent marker.
    boxes = read_groundtruth(write_text(tmp_path, "1,1,5,6\n"))
    np.testing.assert_array_equal(boxes, [[0, 0, 5, 6]])


@pytest.mark.parametrize(
    ("text", "line", "what"),
    [
        ("1,2,3,4\n5,6,7,8\nabc,3\n", 3, r"expected 4 numbers x,y,w,h, got 'abc,3'"),
        ("1,2,3\n", 1, r"expected 4 numbers x,y,w,h, got '1,2,3'"),
        ("1,2,3,4\n1,2,3,4,5\n", 2, r"expected 4 numbers"),
        ("1,2,3,4\n1,,3,4\n", 2, r"expected 4 numbers"),
        ("1,2,3,4\n\n1,2,3,4\n", 2, r"expected 4 numbers"),
        ("1,2,3,4\n1,2,x,4\n", 2, r"'x' is not a number"),
        ("1,2,3,4\n1,2,inf,4\n", 2, r"'inf' is not a finite number"),
        ("1,2,3,4\n1,2,3,4\n1,2,0,4\n", 3, r"width and height must be positive, got w=0, h=4"),
        ("1,2,-3,4\n", 1, r"width and height must be positive, got w=-3, h=4"),
        ("1,2,3,-0.5\n", 1, r"width and height must be positive"),
    ],
    ids=[
        "two-numbers", "three-numbers", "five-numbers", "empty-field", "empty-line",
        "letter", "inf", "zero-w", "negative-w", "negative-h",
    ],
)
def test_read_errors_name_file_and_line(tmp_path, text, line, what):
    path = write_text(tmp_path, text)
    with pytest.raises(ClipError, match=rf"groundtruth_rect\.txt line {line}: {what}"):
        read_groundtruth(path)


def test_read_missing_file(tmp_path):
    with pytest.raises(ClipError, match=r"nothere\.txt: ground-truth file does not exist"):
        read_groundtruth(tmp_path / "nothere.txt")


@pytest.mark.parametrize("text", ["", "\n\n", "   \n"])
def test_read_empty_file(tmp_path, text):
    with pytest.raises(ClipError, match=r"groundtruth_rect\.txt: ground-truth file is empty"):
        read_groundtruth(write_text(tmp_path, text))


def test_read_unreadable_file(tmp_path):
    # A folder in place of the file: unreadable on every platform, also when the tests run as root.
    folder = tmp_path / "groundtruth_rect.txt"
    folder.mkdir()
    with pytest.raises(ClipError, match=r"groundtruth_rect\.txt: cannot read"):
        read_groundtruth(folder)


def test_read_binary_garbage(tmp_path):
    path = tmp_path / "groundtruth_rect.txt"
    path.write_bytes(b"\xff\xfe\x00\x81garbage")
    with pytest.raises(ClipError, match=r"groundtruth_rect\.txt"):
        read_groundtruth(path)


def test_write_is_one_based_comma_separated_and_compact(tmp_path):
    path = tmp_path / "out.txt"
    boxes = np.array([[50, 46, 25, 62], [np.nan, np.nan, np.nan, np.nan], [9.5, 0, 3.25, 4], [0, 0, 1, 1]])
    write_groundtruth(path, boxes)
    assert path.read_text() == "51,47,25,62\nNaN,NaN,NaN,NaN\n10.5,1,3.25,4\n1,1,1,1\n"


def test_write_row_with_one_nan_is_absent(tmp_path):
    path = tmp_path / "out.txt"
    write_groundtruth(path, np.array([[1.0, np.nan, 3.0, 4.0]]))
    assert path.read_text() == "NaN,NaN,NaN,NaN\n"


def test_write_read_round_trip_tensor(tmp_path):
    path = tmp_path / "out.txt"
    boxes = torch.tensor([[0.0, 0.0, 10.0, 20.0], [float("nan")] * 4, [123.456, 7.125, 33.5, 1.0]], dtype=torch.float32)
    write_groundtruth(path, boxes)
    back = read_groundtruth(path)
    assert np.isnan(back[1]).all()
    np.testing.assert_allclose(back[[0, 2]], boxes.numpy()[[0, 2]].astype(np.float64), atol=1e-3)


def test_write_read_round_trip_exact_for_half_pixels(tmp_path):
    path = tmp_path / "out.txt"
    rng = np.random.default_rng(0)
    boxes = np.round(rng.uniform(0, 600, size=(50, 4)) * 2) / 2 + np.array([0, 0, 1, 1])
    write_groundtruth(path, boxes)
    np.testing.assert_array_equal(read_groundtruth(path), boxes)


def test_write_replaces_atomically_and_leaves_no_temporary(tmp_path):
    path = tmp_path / "out.txt"
    path.write_text("old\n")
    write_groundtruth(path, np.array([[0, 0, 2, 2]]))
    assert path.read_text() == "1,1,2,2\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.txt"]
    # Permissions follow the umask like a plain open(), not the 0600 of a temporary file.
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~umask


def test_write_into_missing_folder(tmp_path):
    path = tmp_path / "missing-folder" / "out.txt"
    with pytest.raises(ClipError, match=r"out\.txt: cannot write"):
        write_groundtruth(path, np.array([[0, 0, 2, 2]]))


@pytest.mark.parametrize(
    "boxes", [np.zeros((3,)), np.zeros((2, 5)), np.array([[0, 0, 0, 2.0]]), np.array([[0, 0, np.inf, 2.0]])],
    ids=["1d", "five-columns", "zero-width", "inf"],
)
def test_write_rejects_what_cannot_be_read_back(tmp_path, boxes):
    path = tmp_path / "out.txt"
    with pytest.raises(ClipError, match=r"out\.txt"):
        write_groundtruth(path, boxes)
    assert not path.exists()


def test_check_boxes_in_frame_accepts_partial_overlap_and_absent():
    boxes = np.array(
        [
            [0, 0, 10, 10],  # inside
            [-5, -5, 10, 10],  # crosses the top-left corner
            [95, 45, 20, 20],  # crosses the bottom-right corner
            [np.nan] * 4,  # absent
            [99.5, 49.5, 1, 1],  # last pixel, barely
            [-9.5, 0, 10, 5],  # half a pixel inside on the left
        ]
    )
    check_boxes_in_frame(boxes, (50, 100), "gt.txt")
    check_boxes_in_frame(torch.from_numpy(boxes), (50, 100), "gt.txt")


@pytest.mark.parametrize(
    ("box", "shown"),
    [
        ([100, 0, 5, 5], "100, 0, 5, 5"),  # starts at x = W
        ([0, 50, 5, 5], "0, 50, 5, 5"),  # starts at y = H
        ([-5, 0, 5, 5], "-5, 0, 5, 5"),  # ends at x = 0
        ([0, -7, 5, 7], "0, -7, 5, 7"),  # ends at y = 0
        ([500, 500, 5, 5], "500, 500, 5, 5"),
    ],
)
def test_check_boxes_in_frame_names_source_and_line(box, shown):
    boxes = np.array([[0, 0, 10, 10], [np.nan] * 4, box, box])
    message = rf"seq/gt\.txt line 3: box x,y,w,h = \({shown}\) .*outside the 100x50 frame \(and 1 more"
    with pytest.raises(ClipError, match=message):
        check_boxes_in_frame(boxes, (50, 100), "seq/gt.txt")
