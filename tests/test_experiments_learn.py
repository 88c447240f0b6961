"""experiments/learn_weights.py end to end on tiny synthetic clips written as OTB folders."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from saltorch.config import load_config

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


ARGS = ["--max-side", "64", "--grid-step", "0.5", "--random", "2", "--seeds", "2", "--folds", "3",
        "--train-frames", "5", "--batch-clips", "2", "--workers", "1", "tracker.particles=16"]


@pytest.mark.slow
def test_learn_weights_writes_its_outputs_and_resumes(tmp_path, capsys):
    clips = synthetic_folders(tmp_path / "clips", count=6)
    out = tmp_path / "out"
    script = load_script("learn_weights")
    assert script.main(["--clips", str(clips), "--out", str(out), "--steps", "2", *ARGS]) == 0
    names = {p.name for p in out.iterdir()}
    assert {"folds.json", "table.csv", "table.md", "per_clip.csv", "learned.yaml", "training.csv",
            "training_curves.png", "grid.csv", "random.csv", "scores.json", "folds", "cache"} <= names
    folds = json.loads((out / "folds.json").read_text())["folds"]
    assert sorted(n for f in folds for n in f) == [f"synthetic{k}" for k in range(6)] and len(folds) == 3
    with open(out / "table.csv") as handle:
        table = list(csv.DictReader(handle))
    assert [row["row"] for row in table] == ["paper", "grid_best", "random", "learned"]
    assert list(table[0]) == ["row", "auc_mean", "auc_low", "auc_high", "precision_mean", "folds", "seeds"]
    for row in table:
        assert 0.0 <= float(row["auc_low"]) <= float(row["auc_mean"]) <= float(row["auc_high"]) <= 1.0
        assert (row["folds"], row["seeds"]) == ("3", "2")
    # the table's means are the per-clip scores', each clip held out once, each score the mean of its seeds
    with open(out / "per_clip.csv") as handle:
        per_clip = list(csv.DictReader(handle))
    paper = [r for r in per_clip if r["row"] == "paper"]
    assert sorted(r["clip"] for r in paper) == [f"synthetic{k}" for k in range(6)]
    for r in paper:
        assert float(r["auc"]) == pytest.approx((float(r["auc_seed0"]) + float(r["auc_seed1"])) / 2, abs=1e-4)
        assert r["clip"] in folds[int(r["fold"]) - 1]
    assert float(table[0]["auc_mean"]) == pytest.approx(sum(float(r["auc"]) for r in paper) / 6, abs=1e-3)
    # learned.yaml is an overlay the plain tracker loads as it is, with the fitted values
    learned = load_config(out / "learned.yaml")
    assert learned.fusion.weighting == "fixed" and learned.fusion.selection == "static"
    assert learned.data.max_side == 64 and learned.tracker.particles == 16
    assert sum(learned.fusion.weights) == pytest.approx(1.0) and learned.fusion.weights != [0.3, 0.45, 0.25]
    from saltorch.run import main as run_main

    assert run_main([str(out / "learned.yaml"), f"data.path={clips / 'synthetic0'}", f"output.dir={tmp_path / 'run'}",
                     "output.video=false", "output.plots=false"]) == 0
    assert {p.name for p in (out / "folds").iterdir()} == {"1", "2", "3", "all"}
    lines = (out / "training.csv").read_text().splitlines()
    assert lines[0] == "fold,step,train_loss,validation_loss" and len(lines) == 1 + 4 * 3  # steps 0, 1, 2 per fit
    assert "| learned - paper |" in capsys.readouterr().out
    # a rerun redoes nothing finished: the training states and the plain tracks' scores are kept
    stamps = {p: p.stat().st_mtime_ns for p in [out / "scores.json", *(out / "folds").glob("*/training.pt")]}
    assert script.main(["--clips", str(clips), "--out", str(out), "--steps", "2", *ARGS]) == 0
    assert {p: p.stat().st_mtime_ns for p in stamps} == stamps
    assert load_config(out / "learned.yaml").fusion.weights == learned.fusion.weights
    # more steps continue from the saved states
    assert script.main(["--clips", str(clips), "--out", str(out), "--steps", "3", *ARGS]) == 0
    assert len((out / "training.csv").read_text().splitlines()) == 1 + 4 * 4


@pytest.mark.slow
def test_learn_weights_fits_the_target_aware_terms(tmp_path):
    # configs/target_aware.yaml with a mix to learn: every term the twin fits is in learned.yaml, which loads.
    # learned.yaml holds the fit's step best on validation; on these synthetic clips that is step 1 with the fHOG
    # cells (with the Colour Names it is step 0, the config's own values, which would not show the terms written)
    clips = synthetic_folders(tmp_path / "clips", count=6)
    out = tmp_path / "out"
    script = load_script("learn_weights")
    arguments = ["--clips", str(clips), "--out", str(out), "--steps", "2", "--config", "configs/target_aware.yaml",
                 *ARGS, "fusion.target.mix=0.5", "template.features=fhog"]
    assert script.main(arguments) == 0
    learned = load_config(out / "learned.yaml")
    fitted = {learned.fusion.target.mix, learned.fusion.target.update, learned.template.update,
              learned.likelihood.template_gain, learned.likelihood.reference_rate}
    assert learned.fusion.target.mix != 0.5 and learned.template.update != 0.01 and len(fitted) == 5
    assert learned.likelihood.template_gain != 93.33 and learned.template.scales == 5  # the rest is the config's
    assert "template.update=" in (out / "random.csv").read_text().splitlines()[1]  # the search draws them too


def test_learn_weights_bad_input_is_one_line(tmp_path, capsys):
    script = load_script("learn_weights")
    clips = synthetic_folders(tmp_path / "clips", count=2, frames=3)
    out = str(tmp_path / "o")
    assert script.main(["--clips", str(clips), "--out", out, "--max-side", "64"]) == 2  # 2 clips, 3 folds
    assert script.main(["--clips", str(clips), "--out", out, "fusion.selection=auto"]) == 2
    assert script.main(["--clips", str(clips), "--out", out, "likelihood.spatial_gain=0"]) == 2
    folds = tmp_path / "folds.json"
    folds.write_text(json.dumps({"folds": [["synthetic0"], ["synthetic7"]]}))
    assert script.main(["--clips", str(clips), "--out", out, "--folds-file", str(folds)]) == 2
    (clips / "synthetic1" / "groundtruth_rect.txt").unlink()
    assert script.main(["--clips", str(clips), "--out", out, "--folds", "2"]) == 2
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 5 and all(line.startswith("saltorch: error: ") for line in lines)
    assert "found 2 clips" in lines[0] and "fewer than --folds 3" in lines[0]
    assert "fusion.selection" in lines[1] and "spatial_gain: expected positive" in lines[2]
    assert "fold 2 names 'synthetic7', which is not a clip" in lines[3] and str(folds) in lines[3]
    assert "synthetic1 has no ground truth" in lines[4]


@pytest.mark.slow
def test_learn_map_trains_the_saliency_network_through_the_tracker(tmp_path, blob_images):
    import torch

    from saltorch.saliency.models import TinySaliencyNet

    clips = synthetic_folders(tmp_path / "clips", count=6)
    images, _ = blob_images(tmp_path / "salient")
    torch.manual_seed(0)
    start = tmp_path / "start.pt"
    torch.save(TinySaliencyNet().state_dict(), start)
    out = tmp_path / "out"
    config = Path(__file__).resolve().parents[1] / "configs" / "learned_map.yaml"
    args = ["--clips", str(clips), "--out", str(out), "--steps", "2", "--patience", "5", "--config", str(config),
            "--learn-map", "--map-lr", "0.01", "--saliency-images", str(images.parent), *ARGS,
            f"fusion.learned.checkpoint={start}"]
    assert load_script("learn_weights").main(args) == 0
    first = torch.load(start, weights_only=True)
    for fold in ("1", "2", "3", "all"):
        fitted = torch.load(out / "folds" / fold / "learned_map.pt", weights_only=True)
        assert fitted.keys() == first.keys()
    state = torch.load(out / "folds" / "all" / "training.pt", weights_only=True)
    moved = any(not torch.equal(state["map"][k], first[k]) for k in first)
    assert moved  # the tracker's loss reached the network: Adam moved its weights
    learned = load_config(out / "learned.yaml")
    assert learned.fusion.learned.checkpoint == str((out / "folds" / "all" / "learned_map.pt").resolve())
    assert len(learned.fusion.weights) == 3 and learned.fusion.learned.weight > 0
    with open(out / "saliency.csv") as handle:
        rows = {row["map"]: row for row in csv.DictReader(handle)}
    assert set(rows) == {"hand-made fused (the default config)", "start (the config's network)", "fold 1", "fold 2",
                         "fold 3", "fold all"}
    for row in rows.values():
        assert row["images"] == "3" and all(0.0 <= float(row[k]) <= 1.0 for k in ("max_f", "s_measure", "mae"))
    # the start row is the start network's map, scored as saliency_eval scores it
    from saltorch.data.saliency import SaliencySet, read_pair
    from saltorch.evaluation.saliency import SaliencyEvaluator
    from saltorch.evaluation.saliency_metrics import SaliencyScores

    evaluator = SaliencyEvaluator(load_config(config, [f"fusion.learned.checkpoint={start}"]), 64, ["fused"])
    expected = SaliencyScores()
    for pair in SaliencySet(images, images.parent / "masks"):
        image, mask = read_pair(pair)
        expected.add(evaluator(image)[0]["learned"], mask)
    figures = expected.results()
    assert float(rows["start (the config's network)"]["max_f"]) == pytest.approx(figures["max_f"], abs=1e-4)
    assert float(rows["start (the config's network)"]["mae"]) == pytest.approx(figures["mae"], abs=1e-4)
    assert "On 3 salient-object images" in (out / "table.md").read_text()


@pytest.mark.slow
def test_map_only_trains_the_network_and_keeps_the_tracker_parameters(tmp_path, capsys):
    import torch

    from saltorch.saliency.models import TinySaliencyNet

    clips = synthetic_folders(tmp_path / "clips", count=6)
    torch.manual_seed(0)
    start = tmp_path / "start.pt"
    torch.save(TinySaliencyNet().state_dict(), start)
    out = tmp_path / "out"
    config = Path(__file__).resolve().parents[1] / "configs" / "ablations" / "learned_alone.yaml"
    args = ["--clips", str(clips), "--out", str(out), "--steps", "2", "--patience", "5", "--config", str(config),
            "--learn-map", "--map-only", "--map-lr", "0.01", "--saliency-images", str(tmp_path / "none"), *ARGS,
            "fusion.learned.module=saltorch.saliency.models:TinySaliencyNet", f"fusion.learned.checkpoint={start}"]
    assert load_script("learn_weights").main(args) == 0
    first = torch.load(start, weights_only=True)
    state = torch.load(out / "folds" / "all" / "training.pt", weights_only=True)
    assert any(not torch.equal(state["map"][k], first[k]) for k in first)
    before = load_config(config, ["fusion.learned.module=saltorch.saliency.models:TinySaliencyNet"])
    after = load_config(out / "learned.yaml")
    assert after.fusion.learned.checkpoint == str((out / "folds" / "all" / "learned_map.pt").resolve())
    for section, key in (("likelihood", "object_gain"), ("likelihood", "spatial_gain"), ("tracker", "motion_noise")):
        assert getattr(getattr(after, section), key) == pytest.approx(getattr(getattr(before, section), key))
    capsys.readouterr()
    assert load_script("learn_weights").main(["--clips", str(clips), "--out", str(tmp_path / "o2"), "--map-only"]) == 2
    assert "--map-only: allowed only with --learn-map" in capsys.readouterr().err
