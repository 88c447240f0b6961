"""Config sweeps: the spec's expansion checked by hand, its errors, and a tiny sweep end to end."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

import saltorch.evaluation.jobs as jobs
from saltorch.config import load_config, parse_override
from saltorch.errors import ConfigError
from saltorch.evaluation.sweep import (
    expand_points,
    load_sweep_spec,
    override_text,
    parse_spec,
    run_sweep,
    simplex_grid,
    simplex_neighborhood,
)
from saltorch.sweep import main
from test_evaluate import FAST, write_clip

REPO = Path(__file__).resolve().parents[1]


def points(tree):
    return expand_points(parse_spec(tree))


def test_simplex_grid_by_hand():
    assert simplex_grid(3, 0.5) == [
        [0.0, 0.0, 1.0], [0.0, 0.5, 0.5], [0.0, 1.0, 0.0], [0.5, 0.0, 0.5], [0.5, 0.5, 0.0], [1.0, 0.0, 0.0]]
    assert simplex_grid(2, 0.25) == [[0.0, 1.0], [0.25, 0.75], [0.5, 0.5], [0.75, 0.25], [1.0, 0.0]]
    fine = simplex_grid(3, 0.05)
    assert len(fine) == math.comb(20 + 2, 2) == 231  # stars and bars
    assert len({tuple(p) for p in fine}) == 231 and all(abs(sum(p) - 1) < 1e-9 and min(p) >= 0 for p in fine)
    assert [0.3, 0.45, 0.25] in fine  # the paper's weights lie on the 0.05 grid


def test_simplex_neighborhood_by_hand():
    assert simplex_neighborhood([0.3, 0.45, 0.25], 0.15) == [
        [0.3, 0.45, 0.25],
        [0.15, 0.45, 0.4], [0.15, 0.6, 0.25], [0.3, 0.3, 0.4], [0.3, 0.6, 0.1], [0.45, 0.3, 0.25], [0.45, 0.45, 0.1]]
    # near an edge, the moves that would make a weight negative are left out
    assert simplex_neighborhood([0.1, 0.9, 0.0], 0.15) == [[0.1, 0.9, 0.0], [0.1, 0.75, 0.15], [0.25, 0.75, 0.0]]
    assert len(simplex_neighborhood([0.4, 0.3, 0.3], 0.1, radius=2)) == 19  # the hexagon of radius 2: 1 + 6 + 12


def test_grid_is_the_product_of_every_parameter():
    grid = points({"parameters": {
        "tracker.resample": ["systematic", "stratified"],
        "likelihood.object_gain": {"low": 1, "high": 100, "num": 3, "log": True},
    }})
    assert grid == [
        {"tracker.resample": r, "likelihood.object_gain": g}
        for r in ("systematic", "stratified") for g in (1, 10, 100)]
    assert all(isinstance(p["likelihood.object_gain"], int) for p in grid)  # integer bounds give integers
    linear = points({"parameters": {"likelihood.band": {"low": 0.0, "high": 1.0, "num": 5}}})
    assert [p["likelihood.band"] for p in linear] == [0.0, 0.25, 0.5, 0.75, 1.0]
    simplex = points({"parameters": {"fusion.weights": {"simplex": 3, "step": 0.5}}})
    assert [p["fusion.weights"] for p in simplex] == simplex_grid(3, 0.5)


def test_random_is_reproducible_and_stays_in_range():
    tree = {"mode": "random", "samples": 400, "seed": 7, "parameters": {
        "fusion.weights": {"simplex": 3},
        "likelihood.object_gain": {"low": 1.0, "high": 100.0, "log": True},
        "tracker.particles": {"low": 20, "high": 200},
        "tracker.estimate": ["mean", "best"],
    }}
    drawn = points(tree)
    assert drawn == points(tree) and drawn != points({**tree, "seed": 8})
    weights = np.array([p["fusion.weights"] for p in drawn])
    assert np.allclose(weights.sum(1), 1, atol=1e-5) and (weights >= 0).all()
    assert np.allclose(weights.mean(0), 1 / 3, atol=0.03)  # Dirichlet(1): uniform on the simplex, mean 1/3 each
    gains = np.array([p["likelihood.object_gain"] for p in drawn])
    assert gains.min() >= 1 and gains.max() <= 100
    assert 0.4 < (gains < 10).mean() < 0.6  # log-uniform: half the draws below the geometric middle
    particles = [p["tracker.particles"] for p in drawn]
    assert all(isinstance(n, int) and 20 <= n <= 200 for n in particles)
    assert {p["tracker.estimate"] for p in drawn} == {"mean", "best"}


@pytest.mark.parametrize("key, value", [
    ("fusion.weights", [0.3, 0.45, 0.25]), ("likelihood.band", 0.5), ("likelihood.object_gain", 40),
    ("output.video", False), ("data.max_frames", None), ("tracker.resample", "stratified"), ("data.path", "2024"),
])
def test_override_text_reads_back(key, value):
    assert parse_override(override_text(key, value)) == (key, value)


@pytest.mark.parametrize("tree, message", [
    ({"parameters": {"tracker.particles": [10]}, "mdoe": "grid"}, "spec: mdoe: unknown key, allowed keys here: base"),
    ({"parameters": {"fusion.weights": {"simplex": 3, "step": 0.15}}},
     "parameters.fusion.weights.step: got 0.15, allowed: 1 / n"),
    ({"parameters": {"likelihood.band": {"low": 1, "high": 2}}}, "parameters.likelihood.band.num: got None"),
    ({"mode": "random", "parameters": {"likelihood.band": [1]}}, "samples: got None, allowed: an integer >= 1"),
    ({"parameters": {"likelihood.band": {"low": 2, "high": 1, "num": 2}}}, "got low=2, high=1"),
    ({"parameters": {"fusion.weights": {"simplex": 3, "step": 0.1, "around": [0.5, 0.6, 0.1]}}},
     "around: got [0.5, 0.6, 0.1], allowed: 3 non-negative numbers summing to 1"),
    ({"parameters": {"fusion.weights": {"simplex": 3, "step": 0.001}}}, "the grid has 501501 points"),
])
def test_bad_spec_names_the_key(tree, message):
    with pytest.raises(ConfigError) as caught:
        points(tree)
    assert message in str(caught.value)


def one_clip(root):
    write_clip(root / "clip0", "moving_object", seed=0)
    return root


def test_unknown_config_key_stops_before_anything_runs(tmp_path, capsys):
    spec = tmp_path / "spec.yaml"
    spec.write_text("parameters:\n  tracker.partcles: [10, 20]\n")
    out = tmp_path / "out"
    assert main([str(spec), "--clips", str(one_clip(tmp_path / "clips")), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"saltorch: error: {spec}: ")
    assert "tracker.partcles: unknown key" in err
    assert not out.exists()
    spec.write_text("parameters:\n  fusion.weights: [[0.5, 0.5]]\n")  # a value the schema rejects
    assert main([str(spec), "--clips", str(tmp_path / "clips"), "--out", str(out)]) == 2
    assert "fusion.weights: got 2 weights for 3 features" in capsys.readouterr().err
    assert main([str(tmp_path / "nope.yaml"), "--clips", str(tmp_path / "clips"), "--out", str(out)]) == 2
    assert "nope.yaml: sweep spec does not exist" in capsys.readouterr().err


def test_the_shipped_example_spec_expands_and_loads():
    spec = load_sweep_spec(REPO / "configs" / "sweeps" / "fusion_weights.yaml")
    grid = expand_points(spec)
    assert grid[0] == {"fusion.weights": [0.3, 0.45, 0.25]} and len(grid) == 7
    config = load_config(spec.base, [*spec.overrides, override_text("fusion.weights", grid[1]["fusion.weights"])])
    assert config.fusion.weighting == "fixed" and config.fusion.weights == [0.15, 0.45, 0.4]


@pytest.mark.slow
def test_tiny_sweep_end_to_end(tmp_path, monkeypatch):
    clips = one_clip(tmp_path / "clips")
    spec_path = tmp_path / "spec.yaml"
    spec_path.write_text(
        "overrides:\n" + "".join(f"  - {o}\n" for o in [*FAST, "fusion.weighting=fixed", "fusion.selection=static"])
        + "parameters:\n  fusion.weights: [[0.3, 0.45, 0.25], [0.0, 0.0, 1.0]]\n"
    )
    out = tmp_path / "out"
    assert main([str(spec_path), "--clips", str(clips), "--out", str(out), "--quiet"]) == 0
    with open(out / "sweep.csv") as stream:
        rows = list(csv.DictReader(stream))
    assert list(rows[0]) == ["point", "fusion.weights[0]", "fusion.weights[1]", "fusion.weights[2]", "auc", "precision_20"]
    assert sorted(r["point"] for r in rows) == ["p000", "p001"]
    aucs = [float(r["auc"]) for r in rows]
    assert aucs == sorted(aucs, reverse=True)
    for row in rows:  # each point's score is the mean over its clips of what the runner wrote
        with open(out / "points" / row["point"] / "summary.csv") as stream:
            clip_rows = list(csv.DictReader(stream))
        assert float(row["auc"]) == pytest.approx(np.mean([float(c["auc"]) for c in clip_rows]), abs=1e-6)
        assert float(row["precision_20"]) == pytest.approx(np.mean([float(c["precision_20"]) for c in clip_rows]), abs=1e-6)
    best = load_config(out / "best.yaml")
    assert best.fusion.weights == [float(rows[0][f"fusion.weights[{i}]"]) for i in range(3)]
    assert best.fusion.weighting == "fixed" and best.tracker.particles == 30
    assert best.tracker.init == "groundtruth"  # as every point was scored
    image = out / "sweep.png"
    assert image.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and cv2.imread(str(image)) is not None
    assert "**" in (out / "sweep.md").read_text()

    calls = []  # resumable: a rerun finds every job finished
    monkeypatch.setattr(jobs, "track", lambda *args: calls.append(args) or pytest.fail("rerun a finished job"))
    before = (out / "sweep.csv").read_text()
    run_sweep(load_sweep_spec(spec_path), clips, out, progress=False)
    assert calls == [] and (out / "sweep.csv").read_text() == before


def test_best_yaml_reproduces_its_score_when_run(tmp_path):
    """``python -m saltorch.run best.yaml data.path=CLIP`` on each clip gives the score the sweep gave it."""
    from saltorch.run import track_clip
    from saltorch.evaluation.sweep import run_sweep

    clips = tmp_path / "clips"
    write_clip(clips / "clip0", "moving_object", seed=0, frames=12)
    write_clip(clips / "clip1", "shape_scale_change", seed=1, frames=12)
    spec = parse_spec({"overrides": [*FAST, "output.video=false"], "parameters": {"tracker.particles": [30, 40]}})
    out = tmp_path / "out"
    rows = run_sweep(spec, clips, out, max_frames=8, progress=False)
    best_path = out / "best.yaml"
    import torch

    from saltorch.data import read_groundtruth
    from saltorch.evaluation.metrics import evaluate

    aucs = []
    for clip in ("clip0", "clip1"):
        config = load_config(best_path, [f"data.path={clips / clip}", f"output.dir={tmp_path / 'runs'}"])
        assert config.tracker.init == "groundtruth" and config.data.max_frames == 8
        folder, _ = track_clip(config, show_progress=False, config_file=str(best_path))
        boxes = read_groundtruth(folder / "boxes.txt")
        # the same track as the sweep's, box for box
        assert np.array_equal(boxes, read_groundtruth(out / "points" / rows[0].point / "saltorch" / f"{clip}.txt"))
        truth = read_groundtruth(clips / clip / "groundtruth_rect.txt")[:8]
        aucs.append(evaluate(torch.from_numpy(boxes), torch.from_numpy(truth))["auc"])
    assert np.mean(aucs) == pytest.approx(rows[0].auc, abs=1e-9)
    assert "over 2 clips, scored from the first ground-truth box" in best_path.read_text()
