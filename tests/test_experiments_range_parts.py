"""experiments/range_parts.py: a clip's AUC range over runs split into its centres' and its sizes' parts,
checked by hand."""

from __future__ import annotations

import numpy as np
import pytest

from helpers import load_script, write_boxes


@pytest.fixture
def runs(tmp_path):
    """Clip A (truth: a 10x10 box, still, 4 frames) in three runs: on the truth; moved 1 px right (its size the
    truth's); grown to 12x12 about the truth's centre. Runs 0 and 1 in one folder under two names (as a seed
    run's are). Clip B in runs 0 and 1 only (left out)."""
    truth = np.array([[10.0, 20.0, 10.0, 10.0]] * 4)
    write_boxes(tmp_path / "clips" / "A" / "groundtruth_rect.txt", truth)
    write_boxes(tmp_path / "clips" / "B" / "groundtruth_rect.txt", truth)
    write_boxes(tmp_path / "main" / "t" / "A.txt", truth)
    write_boxes(tmp_path / "main" / "t_seed1" / "A.txt", truth + [1.0, 0.0, 0.0, 0.0])
    write_boxes(tmp_path / "grown" / "t" / "A.txt", truth + [-1.0, -1.0, 2.0, 2.0])
    write_boxes(tmp_path / "main" / "t" / "B.txt", truth)
    write_boxes(tmp_path / "main" / "t_seed1" / "B.txt", truth)
    return tmp_path / "clips", [str(tmp_path / "main"), f"{tmp_path / 'main'}:t_seed1", str(tmp_path / "grown")]


def test_parts_by_hand(runs, tmp_path, capsys):
    # IoUs: the truth 1 (above 20 of the 21 thresholds 0, 0.05, ..., 1), moved 1 px 90 / 110 = 0.818 (17 of
    # 21: t up to 0.80), grown 100 / 144 = 0.694 (14: t up to 0.65). Whole: 20 - 14. Centres with run 0's sizes:
    # the truth, moved, the truth (the grown box's centre is the truth's): 20 - 17. Sizes with run 0's
    # centres: the truth, the truth, grown: 20 - 14
    script = load_script("range_parts")
    clips, folders = runs
    out = tmp_path / "table.md"
    assert script.main(["--tracker", "t", "--clips", str(clips), "--runs", *folders, "--out", str(out)]) == 0
    table = capsys.readouterr().out
    assert table == out.read_text()
    lines = table.splitlines()
    whole, centres, sizes = 6 / 21, 3 / 21, 6 / 21
    assert f"| A | {whole:.3f} | {centres:.3f} | {sizes:.3f} |" in lines
    assert not any(line.startswith("| B |") for line in lines)
    assert lines[-2] == f"| **median** | **{whole:.4f}** | **{centres:.4f}** | **{sizes:.4f}** |"
    # with the grown run as the reference: centres with 12x12 sizes (a 12x12 box moved 1 px still covers the
    # truth: IoU 100 / 144 each, 14 of 21), sizes at the truth's centre (20, 20, 14)
    assert script.main(["--tracker", "t", "--clips", str(clips), "--runs", *folders, "--reference", "2"]) == 0
    assert f"| A | {whole:.3f} | {0:.3f} | {sizes:.3f} |" in capsys.readouterr().out.splitlines()


def test_recombined_boxes_by_hand():
    script = load_script("range_parts")
    centres_of = np.array([[0.0, 0.0, 10.0, 4.0]])  # centre (5, 2)
    sizes_of = np.array([[7.0, 7.0, 2.0, 6.0]])
    assert script.recombined(centres_of, sizes_of).tolist() == [[4.0, -1.0, 2.0, 6.0]]


def test_bad_input_is_one_line_and_exit_2(runs, tmp_path, capsys):
    script = load_script("range_parts")
    clips, folders = runs
    base = ["--tracker", "t", "--clips", str(clips)]
    for args, message in (([*base, "--runs", folders[0]], "expected at least two runs"),
                          ([*base, "--runs", *folders, "--reference", "3"], "--reference: expected a place"),
                          ([*base, "--runs", folders[0], f"{folders[0]}:kcf"], "has no tracks of kcf"),
                          (["--tracker", "t", "--clips", str(tmp_path), "--runs", *folders],
                           "no clip has a track in every run")):
        assert script.main(args) == 2
        error = capsys.readouterr().err.strip()
        assert message in error and "\n" not in error
    (tmp_path / "grown" / "t" / "A.txt").write_text("1,2,3\n")
    assert script.main([*base, "--runs", *folders]) == 2
    error = capsys.readouterr().err.strip()
    assert "A.txt" in error and "\n" not in error
