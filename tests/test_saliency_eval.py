import csv
import re
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from saltorch.evaluation.saliency import ALL_MAPS
from saltorch.saliency_eval import main

ROWS = ["contrast", "center_surround", "distribution_segmentation", "distribution_gmm", "fused", "crf",
        "opencv_spectral_residual"]


def read_table(path: Path) -> dict[str, dict[str, str]]:
    with open(path) as handle:
        return {row["map"]: row for row in csv.DictReader(handle)}


def test_scores_every_map_on_blobs(tmp_path, capsys, blob_images):
    images, masks = blob_images(tmp_path)
    out = tmp_path / "out"
    assert main(["--images", str(images), "--masks", str(masks), "--out", str(out), "--save-maps", "--quiet"]) == 0
    table = read_table(out / "table.csv")
    assert list(table) == ROWS == list(ALL_MAPS)
    assert list(next(iter(table.values()))) == ["map", "max_f", "mean_f", "adaptive_f", "mae", "s_measure", "max_e",
                                                "mean_e", "adaptive_e", "weighted_f", "box_precision", "box_recall",
                                                "box_f", "images"]
    assert float(table["fused"]["max_f"]) > 0.8 and float(table["fused"]["s_measure"]) > 0.7
    assert float(table["crf"]["box_f"]) > 0.8  # the detected box is the ellipse's box
    assert table["fused"]["box_f"] == ""
    for name in ROWS:
        saved = cv2.imread(str(out / "maps" / name / "0001.png"), cv2.IMREAD_UNCHANGED)
        assert saved.dtype == np.uint8 and saved.shape == (72, 96)
    assert (out / "table.md").read_text().count("\n| ") == len(ROWS) + 1
    assert cv2.imread(str(out / "figure.png")) is not None
    assert "max F" in capsys.readouterr().out


def test_resume_keeps_finished_images(tmp_path, blob_images):
    images, masks = blob_images(tmp_path)
    out = tmp_path / "out"
    args = ["--images", str(images), "--masks", str(masks), "--out", str(out), "--quiet"]
    assert main(args + ["--limit", "2"]) == 0
    first = (out / "per_image.csv").read_text().splitlines()
    assert main(args + ["--resume"]) == 0
    lines = (out / "per_image.csv").read_text().splitlines()
    assert lines[: len(first)] == first and len(lines) == 1 + 3 * len(ROWS)
    assert read_table(out / "table.csv")["fused"]["images"] == "3"
    whole = tmp_path / "whole"
    assert main(["--images", str(images), "--masks", str(masks), "--out", str(whole), "--quiet"]) == 0
    # the data set's max F needs every image's curve: the resumed run read the first two back from curves/
    assert read_table(out / "table.csv") == read_table(whole / "table.csv")


def test_resume_refuses_a_per_image_file_of_another_version(tmp_path, capsys, blob_images):
    images, masks = blob_images(tmp_path, 2)
    out = tmp_path / "out"
    out.mkdir()
    (out / "per_image.csv").write_text("image,map,mae,max_f,roc_auc\n0000.jpg,fused,0.1,0.9,0.9\n")
    assert main(["--images", str(images), "--masks", str(masks), "--out", str(out), "--quiet", "--resume"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "per_image.csv: its columns are not this version's" in err, err


def test_the_table_is_pysodmetrics_of_the_saved_maps(tmp_path, shared_data):
    """End to end: pysodmetrics run on the PNG maps the benchmark saved gives the benchmark's table."""
    from test_saliency_metrics import reference_results

    root = shared_data / "saliency" / "ECSSD"
    out = tmp_path / "out"
    assert main(["--images", str(root / "images"), "--masks", str(root / "masks"), "--out", str(out),
                 "--limit", "3", "--save-maps", "--quiet"]) == 0
    table = read_table(out / "table.csv")
    for name in ("fused", "crf", "opencv_spectral_residual"):
        pairs = [(cv2.imread(str(path), cv2.IMREAD_GRAYSCALE),
                  cv2.imread(str(root / "masks" / path.name), cv2.IMREAD_GRAYSCALE))
                 for path in sorted((out / "maps" / name).glob("*.png"))]
        assert len(pairs) == 3
        expected = reference_results(pairs)
        for key, value in expected.items():
            assert float(table[name][key]) == pytest.approx(value, abs=6e-5), (name, key)  # 4 decimals written


@pytest.mark.parametrize("case", ["missing mask", "size mismatch", "unreadable image", "no folder"])
def test_bad_files_are_one_line_naming_the_file(tmp_path, capsys, case, blob_images):
    images, masks = blob_images(tmp_path, 2)
    if case == "missing mask":
        (masks / "0001.png").unlink()
        expected = r"0001\.jpg: no mask of this stem in .*masks"
    elif case == "size mismatch":
        cv2.imwrite(str(masks / "0001.png"), np.zeros((10, 10), np.uint8))
        expected = r"0001\.png: mask is 10x10, image 0001\.jpg is 96x72"
    elif case == "unreadable image":
        (images / "0001.jpg").write_text("not an image")
        expected = r"0001\.jpg: image does not decode"
    else:
        images = tmp_path / "nowhere"
        expected = r"--images .*nowhere: not a folder"
    args = ["--images", str(images), "--masks", str(masks), "--out", str(tmp_path / "out"), "--quiet"]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and re.search(expected, err), err
    if case != "no folder":
        assert main(args + ["--skip-bad"]) == 0  # the other image is still scored
        assert "saltorch: skipped:" in capsys.readouterr().err


def test_real_images_beat_spectral_residual(tmp_path, shared_data):
    root = shared_data / "saliency" / "ECSSD"
    out = tmp_path / "out"
    assert main(["--images", str(root / "images"), "--masks", str(root / "masks"), "--out", str(out),
                 "--limit", "4", "--quiet"]) == 0
    table = read_table(out / "table.csv")
    assert float(table["fused"]["max_f"]) > float(table["opencv_spectral_residual"]["max_f"])
    assert 0 <= float(table["crf"]["box_f"]) <= 1


class CornerMap(torch.nn.Module):
    """A learned map that is always wrong: the frame's top-left quarter (the ellipses lie elsewhere)."""

    def forward(self, frames):
        out = torch.zeros(frames.shape[0], 1, *frames.shape[-2:])
        out[..., : frames.shape[-2] // 2, : frames.shape[-1] // 3] = 1.0
        return out


def test_learned_map_config_scores_the_fused_map_with_the_learned_map_in_it(tmp_path, blob_images):
    images, masks = blob_images(tmp_path)
    config = Path(__file__).resolve().parents[1] / "configs" / "learned_map.yaml"
    base = ["--images", str(images), "--masks", str(masks), "--quiet", "--save-maps"]
    assert main(base + ["--out", str(tmp_path / "plain")]) == 0
    assert main(base + ["--out", str(tmp_path / "learned"), "--config", str(config),
                        f"fusion.learned.module={__name__}:CornerMap", "fusion.learned.checkpoint=null",
                        "fusion.learned.weight=1.0"]) == 0
    plain, learned = read_table(tmp_path / "plain" / "table.csv"), read_table(tmp_path / "learned" / "table.csv")
    assert "learned" in learned and "learned" not in plain  # the learned map is scored on a row of its own
    assert float(learned["fused"]["max_f"]) < float(plain["fused"]["max_f"]) - 0.05  # the wrong map pulls it down
    # the fused map is the tracker's: the four maps with weights 0.3 / 0.45 / 0.25 / 1.0, renormalised
    names = ("contrast", "center_surround", "distribution_segmentation", "learned")
    maps = {name: cv2.imread(str(tmp_path / "learned" / "maps" / name / "0000.png"), cv2.IMREAD_UNCHANGED) / 255.0
            for name in names + ("fused",)}
    weighted = sum(w * maps[n] for n, w in zip(names, (0.3, 0.45, 0.25, 1.0)))
    expected = (weighted - weighted.min()) / (weighted.max() - weighted.min())
    assert np.abs(maps["fused"] - expected).mean() < 0.01  # 8-bit rounding of the saved maps
