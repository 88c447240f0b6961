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
