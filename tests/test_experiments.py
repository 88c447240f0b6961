"""The experiment scripts run end to end on a small data set."""

import importlib.util
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def load_script(name: str):
    spec = importlib.util.spec_from_file_location(name, REPO / "experiments" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_fig3_distribution(tmp_path, capsys, blob_images):
    images, masks = blob_images(tmp_path)
    out = tmp_path / "fig3"
    assert load_script("fig3_distribution").main(["--images", str(images), "--masks", str(masks), "--out", str(out)]) == 0
    assert {"table.csv", "table.md", "figure.png", "scatter.png", "per_image.csv"} <= {p.name for p in out.iterdir()}
    table = (out / "table.csv").read_text().splitlines()
    assert [line.split(",")[0] for line in table[1:]] == ["distribution_segmentation", "distribution_gmm"]
    assert "segmentation better on" in capsys.readouterr().out


def test_fig3_bad_folder_is_one_line(tmp_path, capsys):
    assert load_script("fig3_distribution").main(["--images", str(tmp_path / "x"), "--out", str(tmp_path / "o")]) == 2
    assert capsys.readouterr().err.count("\n") == 1
