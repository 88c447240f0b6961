"""Bad start boxes (issue 12): zero area, outside the frame, 1 px; one rule (protocol.check_start_box), one line
and exit 2 from saltorch.run, a per-clip skip line from saltorch.evaluate while the other clips go on."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from saltorch.data import open_clip
from saltorch.evaluate import main as evaluate_main
from saltorch.evaluation.jobs import FAILED, SCORED, SKIPPED
from saltorch.evaluation.runner import evaluate_trackers
from saltorch.run import main as run_main
from saltorch.tracking.protocol import BadStartBox, check_clip_start_box, check_start_box, track_clip

REPO = Path(__file__).resolve().parents[1]
DEFAULT = str(REPO / "configs" / "default.yaml")
GOOD = "21,16,16,16"  # 1-based, inside the 64x48 frames


def write_clip(folder: Path, first_line: str = GOOD, frames: int = 4) -> Path:
    """An OTB folder of ``frames`` 64x48 JPEGs (a red square moving right) whose ground truth's line 1 is
    ``first_line`` and the other lines the square's true box."""
    (folder / "img").mkdir(parents=True)
    for i in range(frames):
        image = np.full((48, 64, 3), 60, np.uint8)
        cv2.rectangle(image, (20 + i, 15), (35 + i, 30), (30, 40, 230), -1)
        cv2.imwrite(str(folder / "img" / f"{i + 1:04d}.jpg"), image)
    lines = [first_line] + [f"{21 + i},16,16,16" for i in range(1, frames)]
    (folder / "groundtruth_rect.txt").write_text("\n".join(lines) + "\n")
    return folder


def one_error_line(capsys) -> str:
    err = capsys.readouterr().err
    assert err.startswith("saltorch: error: ") and err.count("\n") == 1, err
    return err


# -- the rule --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("box, message", [
    ([10, 10, 0, 5], "has zero area"),
    ([10, 10, 5, -2], "has zero area"),
    ([float("nan"), 10, 5, 5], "is not finite"),
    ([64, 10, 5, 5], "lies outside the 64x48 frame"),  # left edge on the right border
    ([-5, 10, 5, 5], "lies outside the 64x48 frame"),  # right edge on the left border
    ([10, 48, 5, 5], "lies outside the 64x48 frame"),
    ([10, 10, 1, 5], "is 1x5 px inside the 64x48 frame; a start box needs more than 1 px a side"),
    ([10, 10, 5, 0.5], "is 5x0.5 px inside"),
    ([63, 10, 5, 5], "is 1x5 px inside"),  # mostly outside: a 1 px sliver left inside
])
def test_the_rule_refuses(box, message):
    with pytest.raises(BadStartBox, match=re.escape(message)) as caught:
        check_start_box(box, (48, 64), "gt.txt line 1")
    assert str(caught.value).startswith("gt.txt line 1: the start box x,y,w,h = ")
    assert "(1-based original pixels)" in str(caught.value)


@pytest.mark.parametrize("box", [[10, 10, 1.5, 1.5], [-3, -3, 5, 5], [0, 0, 64, 48], [62.5, 46.5, 10, 10]])
def test_the_rule_passes(box):
    check_start_box(box, (48, 64), "here")


def test_the_rule_is_in_original_pixels():
    # working frames at half size: a 0.75 px working box is 1.5 original px (passes), 0.5 is 1 px (refused)
    check_start_box(torch.tensor([5.0, 5.0, 0.75, 3.0]), (24, 32), "x", scale=(0.5, 0.5))
    with pytest.raises(BadStartBox, match=r"x,y,w,h = 11,11,1,6 .* is 1x6 px inside the 64x48 frame"):
        check_start_box(torch.tensor([5.0, 5.0, 0.5, 3.0]), (24, 32), "x", scale=(0.5, 0.5))


def test_the_clip_check_names_the_ground_truth_file_and_line(tmp_path):
    clip = open_clip(write_clip(tmp_path / "seq", "21,16,1,16"), max_side=32)
    gt = tmp_path / "seq" / "groundtruth_rect.txt"
    with pytest.raises(BadStartBox, match=re.escape(f"{gt} line 1: the start box x,y,w,h = 21,16,1,16")):
        check_clip_start_box(clip)
    with pytest.raises(BadStartBox, match=re.escape(f"{gt} line 1:")):  # the same box, in working pixels
        check_clip_start_box(clip, clip.groundtruth[0])
    with pytest.raises(BadStartBox, match=r"^the start box given for seq: .* is 1x16 px"):
        check_clip_start_box(clip, torch.tensor([5.0, 5.0, 0.5, 8.0]))
    check_clip_start_box(clip.slice(1, 4))  # line 2 onwards is fine
    assert clip.slice(1, 4).groundtruth_line(0) == f"{gt} line 2"


def test_track_clip_refuses_a_bad_start_box(tmp_path):
    from helpers import HoldFirstBox

    clip = open_clip(write_clip(tmp_path / "seq"))
    with pytest.raises(BadStartBox, match="has zero area"):
        track_clip(HoldFirstBox(), clip, torch.tensor([3.0, 3.0, 0.0, 4.0]))
    assert track_clip(HoldFirstBox(), clip, clip.groundtruth[0]).boxes.shape == (4, 4)


# -- saltorch.run ------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("line, message", [
    ("21,16,0,16", "line 1: width and height must be positive, got w=0, h=16"),
    ("100,16,16,16", "line 1: box x,y,w,h = (99, 15, 16, 16) in 0-based pixels lies entirely outside the 64x48 frame"),
    ("21,16,1,16", "line 1: the start box x,y,w,h = 21,16,1,16 (1-based original pixels) is 1x16 px inside the "
                   "64x48 frame; a start box needs more than 1 px a side"),
    ("64,16,16,16", "line 1: the start box x,y,w,h = 64,16,16,16 (1-based original pixels) is 1x16 px inside"),
])
def test_run_refuses_a_bad_first_ground_truth_box(tmp_path, capsys, line, message):
    folder = write_clip(tmp_path / "seq", line)
    out = tmp_path / "out"
    code = run_main([DEFAULT, "--quiet", f"data.path={folder}", "tracker.init=groundtruth", f"output.dir={out}"])
    assert code == 2
    err = one_error_line(capsys)
    assert f"{folder / 'groundtruth_rect.txt'} {message}" in err, err
    assert not out.exists() or not any(out.iterdir())  # refused before any result folder


@pytest.mark.parametrize("box, message", [
    ("21,16,0,16", "--init-box: the start box x,y,w,h = 21,16,0,16 (1-based original pixels) has zero area"),
    ("500,10,5,5", "--init-box: the start box x,y,w,h = 500,10,5,5 (1-based original pixels) lies outside the "
                   "64x48 frame"),
    ("21,16,16,1", "--init-box: the start box x,y,w,h = 21,16,16,1 (1-based original pixels) is 16x1 px inside"),
])
def test_run_refuses_a_bad_init_box(tmp_path, capsys, box, message):
    folder = write_clip(tmp_path / "seq")
    out = tmp_path / "out"
    code = run_main([DEFAULT, "--quiet", f"data.path={folder}", f"--init-box={box}", f"output.dir={out}"])
    assert code == 2
    assert message in one_error_line(capsys)


def test_run_bad_start_box_in_a_fresh_process_is_one_line_no_traceback(tmp_path):
    folder = write_clip(tmp_path / "seq", "21,16,1,16")
    completed = subprocess.run(
        [sys.executable, "-m", "saltorch.run", DEFAULT, "--quiet", f"data.path={folder}", "tracker.init=groundtruth",
         f"output.dir={tmp_path / 'out'}"], capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert completed.returncode == 2
    assert completed.stderr.count("\n") == 1 and "Traceback" not in completed.stderr, completed.stderr
    assert f"{folder / 'groundtruth_rect.txt'} line 1: the start box" in completed.stderr


# -- saltorch.evaluate ------------------------------------------------------------------------------------------


def test_evaluate_skips_a_clip_whose_start_box_is_refused_and_goes_on(tmp_path, capsys):
    root = tmp_path / "clips"
    write_clip(root / "a_good")
    write_clip(root / "b_one_px", "21,16,1,16")
    write_clip(root / "c_sliver", "64,16,16,16")
    out = tmp_path / "out"
    assert evaluate_main(["--clips", str(root), "--trackers", "kcf,meanshift", "--out", str(out), "--quiet"]) == 0
    printed = capsys.readouterr().out
    gt = root / "b_one_px" / "groundtruth_rect.txt"
    assert (f"skipped b_one_px (kcf, meanshift): {gt} line 1: the start box x,y,w,h = 21,16,1,16 (1-based original "
            "pixels) is 1x16 px inside the 64x48 frame; a start box needs more than 1 px a side") in printed
    assert f"skipped c_sliver (kcf, meanshift): {root / 'c_sliver' / 'groundtruth_rect.txt'} line 1:" in printed
    summary = {tuple(line.split(",")[:2]): line.split(",")[2] for line in
               (out / "summary.csv").read_text().splitlines()[1:]}
    assert summary["kcf", "a_good"] and summary["meanshift", "a_good"]  # the good clip is scored
    assert summary["kcf", "b_one_px"] == "" and summary["meanshift", "c_sliver"] == ""
    assert not (out / "kcf" / "b_one_px.txt").exists()  # not run
    assert f"kcf / b_one_px: {gt} line 1: the start box" in (out / "summary.md").read_text()


def test_evaluate_skips_a_bad_start_box_for_saltorch_too(tmp_path):
    root = tmp_path / "clips"
    write_clip(root / "one_px", "21,16,1,16")
    rows = evaluate_trackers(root, "saltorch", tmp_path / "out", progress=False)
    assert [(row.status, row.ran) for row in rows] == [(SKIPPED, True)]
    assert "line 1: the start box" in rows[0].note


def test_evaluate_a_zero_area_first_box_fails_that_clip_naming_the_file_and_the_others_go_on(tmp_path, capsys):
    # a zero-area box is a malformed ground-truth file (read_groundtruth refuses it on any line): the clip's jobs
    # fail naming the file and line, the other clips are scored
    root = tmp_path / "clips"
    write_clip(root / "good")
    write_clip(root / "zero", "21,16,0,16")
    out = tmp_path / "out"
    assert evaluate_main(["--clips", str(root), "--trackers", "kcf", "--out", str(out), "--quiet"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert (f"kcf/zero (ClipError: {root / 'zero' / 'groundtruth_rect.txt'} line 1: width and height must be "
            "positive") in err
    rows = evaluate_trackers(root, "kcf", out, progress=False)
    assert {row.clip: row.status for row in rows} == {"good": SCORED, "zero": FAILED}
