"""experiments/select_by_halves.py: the two-fold choice among variants, on a case worked by hand."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "experiments"))

from select_by_halves import main, read_scores, select_by_halves  # noqa: E402


def test_each_half_is_scored_by_the_variant_chosen_on_the_other(tmp_path, capsys):
    # clips a, c form half 1 and b, d half 2 (sorted, alternately). On half 1, "x" is best (0.9, 0.9 against
    # 0.1, 0.1); on half 2, "y" is best (0.8, 0.6 against 0.2, 0.2). So half 1 is scored by y (0.5, 0.5) and
    # half 2 by x (0.2, 0.2): the cross-validated mean is 0.35, though either variant's best half says 0.7+.
    rows = ["tracker,clip,auc,precision_20,center_error,fps"]
    table = {"x": {"a": 0.9, "b": 0.2, "c": 0.9, "d": 0.2}, "y": {"a": 0.5, "b": 0.8, "c": 0.5, "d": 0.6}}
    rows += [f"{tracker},{clip},{auc},0,0,0" for tracker, clips in table.items() for clip, auc in clips.items()]
    rows.append("z,a,,,,")  # an unscored row is left out
    path = tmp_path / "summary.csv"
    path.write_text("\n".join(rows) + "\n")
    scores = read_scores(str(path))
    assert "z" not in scores
    mean, chosen = select_by_halves(scores, ["x", "y"])
    assert abs(mean - 0.35) < 1e-12 and chosen == [("y", "a,c"), ("x", "b,d")]
    assert main([str(path), "--variants", "x,y"]) == 0 and "0.350" in capsys.readouterr().out
    assert main([str(path), "--variants", "x,w"]) == 2 and "w not in" in capsys.readouterr().err


def test_several_runs_are_averaged_per_clip(tmp_path, capsys):
    # on half 1 (a, c) x's two seeds average 0.9 and 0.9 against y's 0.5: x is chosen there and scores half 2
    # (b, d) with its means, (0.1 + 0.3) / 2 and 0.2; on half 2 y is best (0.8, 0.6) and scores a, c 0.5 each
    head = "tracker,clip,auc,precision_20,center_error,fps"
    first = {"x": {"a": 1.0, "b": 0.1, "c": 0.8, "d": 0.2}, "y": {"a": 0.5, "b": 0.8, "c": 0.5, "d": 0.6}}
    second = {"x": {"a": 0.8, "b": 0.3, "c": 1.0, "d": 0.2}}
    paths = []
    for index, table in enumerate((first, second)):
        path = tmp_path / f"s{index}.csv"
        path.write_text("\n".join([head] + [f"{t},{c},{v},0,0,0" for t, clips in table.items()
                                            for c, v in clips.items()]) + "\n")
        paths.append(str(path))
    assert main([*paths, "--variants", "x,y"]) == 0
    out = capsys.readouterr().out
    assert "half 1 (a,c): chosen on the other half: y" in out and "half 2 (b,d): chosen on the other half: x" in out
    assert "cross-validated mean AUC: 0.350" in out
    assert main([*paths, str(tmp_path / "none.csv"), "--variants", "x"]) == 2
    assert "none.csv: no such file" in capsys.readouterr().err


def test_seeds_in_one_summary_pool_as_runs(tmp_path, capsys):
    # the case above with x's second seed in the same summary as x_seed1: "x+x_seed1" is x over two runs
    head = "tracker,clip,auc,precision_20,center_error,fps"
    table = {"x": {"a": 1.0, "b": 0.1, "c": 0.8, "d": 0.2}, "x_seed1": {"a": 0.8, "b": 0.3, "c": 1.0, "d": 0.2},
             "y": {"a": 0.5, "b": 0.8, "c": 0.5, "d": 0.6}}
    path = tmp_path / "one.csv"
    path.write_text("\n".join([head] + [f"{t},{c},{v},0,0,0" for t, clips in table.items()
                                        for c, v in clips.items()]) + "\n")
    assert main([str(path), "--variants", "x+x_seed1,y"]) == 0
    out = capsys.readouterr().out
    assert "half 2 (b,d): chosen on the other half: x+x_seed1" in out and "cross-validated mean AUC: 0.350" in out
    assert main([str(path), "--variants", "x+x_seed9,y"]) == 2 and "x_seed9 not in" in capsys.readouterr().err
