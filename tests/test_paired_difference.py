"""experiments/paired_difference.py: two trackers compared clip by clip over runs, on a case worked by hand."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "experiments"))

from paired_difference import main  # noqa: E402


def _summary(path, table):
    rows = ["tracker,clip,auc,precision_20,center_error,fps"]
    rows += [f"{tracker},{clip},{auc},0,0,0" for tracker, clips in table.items() for clip, auc in clips.items()]
    path.write_text("\n".join(rows) + "\n")
    return str(path)


def test_runs_are_averaged_per_clip_and_compared_on_the_shared_clips(tmp_path, capsys):
    # t scores a: (0.6 + 0.8) / 2 = 0.7 and b: (0.4 + 0.6) / 2 = 0.5 over the two runs; csrt a 0.5, b 0.5, and
    # c (which only t's first run has) is not shared. Differences +0.2 and 0.0: mean +0.1, the bootstrap's
    # resampled means lie in [0.0, 0.2], t is ahead on one clip of two.
    first = _summary(tmp_path / "one.csv", {"t": {"a": 0.6, "b": 0.4, "c": 0.8}, "csrt": {"a": 0.5, "b": 0.5}})
    second = _summary(tmp_path / "two.csv", {"t": {"a": 0.8, "b": 0.6}})
    assert main([first, second, "--tracker", "t", "--against", "csrt"]) == 0
    out = capsys.readouterr().out
    assert "mean AUC 0.600 over 3 clips" in out and "mean AUC 0.700 over 2 clips" in out
    assert ("over the 2 clips both scored: 0.600 - 0.500 = +0.100 (95 % bootstrap +0.000 to +0.200); "
            "ahead on 1 of 2") in out


def test_an_unknown_tracker_or_file_is_one_message(tmp_path, capsys):
    first = _summary(tmp_path / "one.csv", {"t": {"a": 0.6}})
    assert main([first, "--tracker", "t", "--against", "kcf"]) == 2
    assert "kcf in none of the summaries" in capsys.readouterr().err
    assert main([str(tmp_path / "absent.csv"), "--tracker", "t", "--against", "kcf"]) == 2
    assert "absent.csv: no such file" in capsys.readouterr().err


def test_seeds_in_one_summary_pool_as_runs(tmp_path, capsys):
    # the first case with t's second run in the same summary under a name of its own: the same comparison
    one = _summary(tmp_path / "one.csv", {"t": {"a": 0.6, "b": 0.4, "c": 0.8}, "t_seed1": {"a": 0.8, "b": 0.6},
                                          "csrt": {"a": 0.5, "b": 0.5}})
    assert main([one, "--tracker", "t+t_seed1", "--against", "csrt"]) == 0
    out = capsys.readouterr().out
    assert "t in " in out and "mean AUC 0.600 over 3 clips" in out
    assert "t_seed1 in " in out and "mean AUC 0.700 over 2 clips" in out
    assert ("t+t_seed1 - csrt over the 2 clips both scored: 0.600 - 0.500 = +0.100 (95 % bootstrap +0.000 to "
            "+0.200); ahead on 1 of 2") in out
    assert main([one, "--tracker", "t+t_seed2", "--against", "csrt"]) == 2
    assert "t_seed2 in none of the summaries" in capsys.readouterr().err
