"""experiments/learn_weights.py end to end on tiny synthetic clips written as OTB folders."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from saltorch.data import SyntheticClip, write_groundtruth

from helpers import load_script


def synthetic_folders(root: Path, count: int = 3, frames: int = 6) -> Path:
    """``count`` OTB folders (``img/*.png``, ``groundtruth_rect.txt``) of small moving-object clips."""
    for k in range(count):
        clip = SyntheticClip("moving_object", seed=k, frames=frames, size=(48, 64))
        folder = root / f"synthetic{k}"
        (folder / "img").mkdir(parents=True)
        for index, frame in enumerate(clip.frames()):
            image = (frame.permute(1, 2, 0).numpy() * 255).round().astype(np.uint8)
            cv2.imwrite(str(folder / "img" / f"{index + 1:04d}.png"), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
        write_groundtruth(folder / "groundtruth_rect.txt", clip.groundtruth)
    return root


ARGS = ["--holdout-fraction", "0.34", "--max-frames", "6", "--max-side", "64", "--grid-step", "0.5",
        "tracker.particles=16"]


@pytest.mark.slow
def test_learn_weights_writes_its_outputs_and_resumes(tmp_path, capsys):
    clips = synthetic_folders(tmp_path / "clips")
    out = tmp_path / "out"
    script = load_script("learn_weights")
    assert script.main(["--clips", str(clips), "--out", str(out), "--steps", "2", *ARGS]) == 0
    names = {p.name for p in out.iterdir()}
    assert {"weights.json", "table.csv", "table.md", "per_clip.csv", "grid.csv", "training.csv",
            "training_curve.png", "scores.json", "training.pt"} <= names
    with open(out / "table.csv") as handle:
        table = list(csv.DictReader(handle))
    assert [row["row"] for row in table] == ["paper", "grid_best", "learned"]
    assert all(0.0 <= float(row["auc"]) <= 1.0 and 0.0 <= float(row["precision_20"]) <= 1.0 for row in table)
    weights = json.loads((out / "weights.json").read_text())
    assert len(weights["fusion.weights"]) == 3 and sum(weights["fusion.weights"]) == pytest.approx(1.0)
    assert weights["fusion.weights"] != [0.3, 0.45, 0.25]  # two Adam steps moved them
    assert len(weights["held_out_clips"]) == 1 and len(weights["training_clips"]) == 2
    assert all(key in weights for key in ("likelihood.object_gain", "likelihood.histogram_gain", "tracker.motion_noise"))
    assert len((out / "grid.csv").read_text().splitlines()) == 1 + 6  # step 0.5 on 3 weights: 6 points
    assert len((out / "training.csv").read_text().splitlines()) == 1 + 2
    assert "| learned |" in capsys.readouterr().out
    # a rerun redoes nothing finished: the training state and the plain tracks' scores are kept
    stamps = {name: (out / name).stat().st_mtime_ns for name in ("training.pt", "scores.json")}
    assert script.main(["--clips", str(clips), "--out", str(out), "--steps", "2", *ARGS]) == 0
    assert {name: (out / name).stat().st_mtime_ns for name in stamps} == stamps
    assert json.loads((out / "weights.json").read_text())["fusion.weights"] == weights["fusion.weights"]
    # more steps continue from the saved state
    assert script.main(["--clips", str(clips), "--out", str(out), "--steps", "3", *ARGS]) == 0
    assert len((out / "training.csv").read_text().splitlines()) == 1 + 3


def test_learn_weights_bad_input_is_one_line(tmp_path, capsys):
    script = load_script("learn_weights")
    clips = synthetic_folders(tmp_path / "clips", count=1, frames=3)
    assert script.main(["--clips", str(clips), "--out", str(tmp_path / "o"), "--holdout-fraction", "1.5"]) == 2
    assert script.main(["--clips", str(clips), "--out", str(tmp_path / "o"), "--max-side", "64"]) == 2
    assert script.main(["--clips", str(clips), "--out", str(tmp_path / "o"), "fusion.selection=auto"]) == 2
    assert script.main(["--clips", str(clips), "--out", str(tmp_path / "o"), "likelihood.spatial_gain=0"]) == 2
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 4 and all(line.startswith("saltorch: error: ") for line in lines)
    assert "--holdout-fraction" in lines[0] and "need at least 2" in lines[1] and "fusion.selection" in lines[2]
    assert "spatial_gain: expected positive" in lines[3]
