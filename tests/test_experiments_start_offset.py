"""experiments/start_offset.py: how much of a sub-pixel start a tracker keeps, checked by hand."""

from __future__ import annotations

import numpy as np
import pytest

from helpers import load_script, write_boxes


@pytest.fixture
def runs(tmp_path):
    """Clip A (truth: a 10x10 box moving 1 px right a frame, a frame absent), tracked in three runs started
    -0.5, 0 and +0.5 px off: a tracker that keeps all of its start's offset in x and half of it in y (and 2 px
    low throughout); clip B tracked in the first two runs only (left out)."""
    truth = np.array([[10.0 + t, 20.0, 10.0, 10.0] for t in range(5)])
    truth_lines = [list(row) for row in truth]
    truth_lines[2] = [0, 0, 0, 0]  # absent: not counted
    write_boxes(tmp_path / "clips" / "A" / "groundtruth_rect.txt", truth_lines)
    write_boxes(tmp_path / "clips" / "B" / "groundtruth_rect.txt", truth_lines)
    folders = []
    for shift in (-0.5, 0.0, 0.5):
        folder = tmp_path / f"run{shift:+g}"
        track = truth + np.array([shift, 0.5 * shift + 2.0, 0.0, 0.0])
        track[3] += [7.0, 0.0, 0.0, 0.0]  # one frame far off: the median does not follow it
        write_boxes(folder / "t" / "A.txt", track)
        if shift < 0.5:
            write_boxes(folder / "t" / "B.txt", truth)
        folders.append(folder)
    return tmp_path / "clips", folders


def test_offsets_and_kept_share_by_hand(runs, tmp_path, capsys):
    script = load_script("start_offset")
    clips, folders = runs
    out = tmp_path / "table.md"
    assert script.main(["--tracker", "t", "--clips", str(clips), "--runs", *map(str, folders),
                        "--shifts", "-0.5", "0", "0.5", "--out", str(out)]) == 0
    table = capsys.readouterr().out
    assert table == out.read_text()
    lines = table.splitlines()
    # offsets: x = shift, y = shift / 2 + 2; the slopes 1 and 0.5, kept (1 + 0.5) / 2
    # the offset alone: run 0's track moved by -0.5, 0, +0.5 px and scored (worked by hand in the next test)
    alone = script.offset_alone_range(np.loadtxt(folders[1] / "t" / "A.txt", delimiter=",") - [1, 1, 0, 0],
                                      script.read_groundtruth(clips / "A" / "groundtruth_rect.txt"), [-0.5, 0, 0.5])
    assert f"| A | -0.50, +1.75 | +0.00, +2.00 | +0.50, +2.25 | 0.75 | {alone:.3f} |" in lines
    assert not any(line.startswith("| B |") for line in lines)
    assert lines[-1] == f"| **median** | | | | **0.75** | **{alone:.3f}** |"


def test_the_offset_alone_by_hand():
    # a 10x10 box on the truth, then moved by 0.5 px in x and y: IoU 9.5^2 / (200 - 9.5^2) = 0.8196 on every
    # frame. The AUC is the success rate over the 21 thresholds t = 0, 0.05, ..., 1 (IoU > t): 20 of 21 at IoU
    # 1, 17 of 21 at 0.8196 (t up to 0.80)
    script = load_script("start_offset")
    truth = np.array([[10.0, 20.0, 10.0, 10.0]] * 4)
    assert script.offset_alone_range(truth, truth, [0.0, 0.5]) == pytest.approx((20 - 17) / 21)
    assert script.offset_alone_range(truth, truth, [0.0, 0.0]) == 0.0


def test_bad_input_is_one_line_and_exit_2(runs, tmp_path, capsys):
    script = load_script("start_offset")
    clips, folders = runs
    base = ["--clips", str(clips), "--runs", *map(str, folders)]
    for args, message in (([*base, "--tracker", "t", "--shifts", "0", "0.5"], "--shifts: expected one shift per run"),
                          ([*base, "--tracker", "t", "--shifts", "0", "0", "0"], "at least two of them different"),
                          ([*base, "--tracker", "kcf", "--shifts", "-0.5", "0", "0.5"], "has no tracks of kcf"),
                          (["--tracker", "t", "--clips", str(tmp_path), "--runs", *map(str, folders),
                            "--shifts", "-0.5", "0", "0.5"], "no clip has a track of t in every run")):
        assert script.main(args) == 2
        error = capsys.readouterr().err.strip()
        assert message in error and "\n" not in error
    (folders[1] / "t" / "A.txt").write_text("1,2,3\n")
    assert script.main([*base, "--tracker", "t", "--shifts", "-0.5", "0", "0.5"]) == 2
    error = capsys.readouterr().err.strip()
    assert "A.txt" in error and "line 1" in error and "\n" not in error
