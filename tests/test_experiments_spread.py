"""experiments/spread.py: the per-clip range of a tracker's AUC over runs, checked by hand."""

from __future__ import annotations

import pytest

from helpers import load_script


def write_summary(path, rows):
    path.write_text("tracker,clip,auc,precision_20,center_error,fps\n"
                    + "".join(f"{tracker},{clip},{auc},0.5,10.0,30.0\n" for tracker, clip, auc in rows))
    return path


@pytest.fixture
def runs(tmp_path):
    a = write_summary(tmp_path / "a.csv", [("t", "A", 0.5), ("t", "B", 0.70), ("t", "C", 0.2), ("csrt", "A", 0.9)])
    b = write_summary(tmp_path / "b.csv", [("t", "A", 0.6), ("t", "B", 0.70)])  # C not scored: left out
    c = write_summary(tmp_path / "c.csv", [("t", "A", 0.4), ("t", "B", 0.71), ("t", "C", 0.3)])
    return a, b, c


def test_spreads_by_hand(runs, tmp_path, capsys):
    script = load_script("spread")
    a, b, c = runs
    out = tmp_path / "table.md"
    assert script.main(["--tracker", "t", "--seeds", str(a), str(b), str(c), "--shifts", str(a), str(c),
                        "--out", str(out)]) == 0
    table = capsys.readouterr().out
    assert table == out.read_text()
    lines = table.splitlines()
    # seeds: A 0.5 / 0.6 / 0.4 (range 0.2), B 0.70 / 0.70 / 0.71 (0.01); C is not in b
    assert "| A | 0.500 / 0.600 / 0.400 | 0.200 | 0.500 / 0.400 | 0.100 |" in lines
    assert "| C |  |  | 0.200 / 0.300 | 0.100 |" in lines
    assert "| **median range** |  | **0.105** |  | **0.100** |" in lines
    # seeds: two ranges (0.2, 0.01): a resample's median is 0.01, 0.105 or 0.2 (1/4, 1/2, 1/4); shifts: 0.1,
    # 0.01 and 0.1, a resample's median 0.01 in 7 of the 27 (two or three draws of B)
    assert "| median range, 95 % interval over clips |  | 0.010 to 0.200 |  | 0.010 to 0.100 |" in lines
    assert "| **maximum range** |  | **0.200** |  | **0.100** |" in lines
    assert "| clips with a range > 0.10 |  | 1 of 2 |  | 0 of 3 |" in lines
    assert all(line.count("|") == 6 for line in lines)


def test_the_medians_interval_is_the_bootstrap_distributions_by_enumeration():
    # three clips: all 27 resamples are equally likely; the median of one is 0.01 in 7 of them (two or three
    # draws of 0.01), 0.05 in 7 and 0.02 in 13, so the 2.5th and 97.5th percentiles are 0.01 and 0.05
    script = load_script("spread")
    assert script.median_interval([0.05, 0.01, 0.02]) == pytest.approx((0.01, 0.05))
    assert script.median_interval([0.03] * 5) == pytest.approx((0.03, 0.03))
    low, high = script.median_interval(list(range(21)))  # the median of 21 resampled ranks
    assert 5 < low < 10 < high < 15


def test_bad_input_is_one_line_and_exit_2(runs, tmp_path, capsys):
    script = load_script("spread")
    a, b, _ = runs
    for args, message in ((["--seeds", str(a)], "--seeds: got 1 summary"),
                          (["--seeds", str(a), str(tmp_path / "none.csv")], "none.csv: no such file"),
                          (["--seeds", str(a), str(b), "--tracker", "kcf"], "--tracker: kcf not in"),
                          ([], "give at least one group")):
        if "--tracker" not in args:
            args = [*args, "--tracker", "t"]
        assert script.main(args) == 2
        error = capsys.readouterr().err.strip()
        assert message in error and "\n" not in error


def test_runs_in_one_summary_under_names_of_their_own(runs, tmp_path, capsys):
    # the three seed runs of the first case held in one summary as t, t_seed1 and t_seed2 give the same table
    script = load_script("spread")
    a, b, c = runs
    assert script.main(["--tracker", "t", "--seeds", str(a), str(b), str(c)]) == 0
    expected = capsys.readouterr().out
    one = write_summary(tmp_path / "one.csv", [("t", "A", 0.5), ("t", "B", 0.70), ("t", "C", 0.2),
                                               ("t_seed1", "A", 0.6), ("t_seed1", "B", 0.70),
                                               ("t_seed2", "A", 0.4), ("t_seed2", "B", 0.71), ("t_seed2", "C", 0.3)])
    assert script.main(["--tracker", "t", "--seeds", str(one), f"{one}:t_seed1", f"{one}:t_seed2"]) == 0
    assert capsys.readouterr().out == expected
    assert script.main(["--tracker", "t", "--seeds", str(one), f"{one}:t_seed9"]) == 2
    error = capsys.readouterr().err.strip()
    assert "--seeds: t_seed9 not in" in error and "\n" not in error
    assert script.main(["--tracker", "t", "--seeds", str(one), f"{tmp_path / 'none.csv'}:t_seed1"]) == 2
    assert "none.csv: no such file" in capsys.readouterr().err
