"""saltorch.evaluation.crossval: folds, bootstrap intervals, random search points,
the cached plain track and the fold fit."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch

from saltorch.config import load_config
from saltorch.data import open_clip
from saltorch.errors import SaltorchError
from saltorch.evaluation.crossval import (
    bootstrap_interval,
    cache_paths,
    make_folds,
    prepare_clip,
    random_points,
    read_folds,
    score_track,
    train_fold,
    write_folds,
)
from saltorch.evaluation.metrics import precision_at, success_auc
from saltorch.tracking.tracker import SalientTracker

from test_experiments_learn import synthetic_folders

NAMES = [f"clip{k}" for k in range(7)]
BASE = ["fusion.weighting=fixed", "fusion.selection=static", "tracker.init=groundtruth", "data.max_side=64",
        "tracker.particles=16", "output.video=false", "output.plots=false"]


def test_folds_partition_the_clips_evenly_and_reproducibly():
    folds = make_folds(NAMES, 3, seed=4)
    assert sorted(n for f in folds for n in f) == NAMES
    assert sorted(len(f) for f in folds) == [2, 2, 3]
    assert all(f == sorted(f) for f in folds)
    assert make_folds(NAMES, 3, seed=4) == folds
    assert any(make_folds(NAMES, 3, seed=s) != folds for s in range(5, 10))
    with pytest.raises(ValueError, match="cannot fill"):
        make_folds(NAMES[:2], 3)
    with pytest.raises(ValueError, match="count"):
        make_folds(NAMES, 1)


def test_folds_file_round_trip_and_its_mistakes(tmp_path):
    path = tmp_path / "folds.json"
    folds = make_folds(NAMES, 2)
    write_folds(path, folds, seed=0)
    assert read_folds(path, NAMES) == folds
    path.write_text(json.dumps({"folds": [["clip0", "clip9"], ["clip1"]]}))
    with pytest.raises(SaltorchError, match=r"folds.json: fold 1 names 'clip9', which is not a clip"):
        read_folds(path, NAMES)
    path.write_text(json.dumps({"folds": [["clip0"], ["clip0", "clip1"]]}))
    with pytest.raises(SaltorchError, match="'clip0' is in two folds"):
        read_folds(path, NAMES)
    path.write_text(json.dumps({"folds": [["clip0"]]}))
    with pytest.raises(SaltorchError, match="at least 2 non-empty folds"):
        read_folds(path, NAMES)
    path.write_text("{not json")
    with pytest.raises(SaltorchError, match="cannot read the folds"):
        read_folds(path, NAMES)


def test_bootstrap_interval_matches_the_normal_theory_of_a_mean():
    values = np.random.default_rng(3).normal(0.4, 0.2, size=400)
    low, high = bootstrap_interval(values, samples=20000)
    half = 1.96 * values.std(ddof=1) / math.sqrt(len(values))  # the textbook 95 % interval of a mean
    assert low == pytest.approx(values.mean() - half, abs=0.15 * half)
    assert high == pytest.approx(values.mean() + half, abs=0.15 * half)
    assert bootstrap_interval([0.2] * 5) == (0.2, 0.2)
    narrow = bootstrap_interval(values, level=0.5)
    assert low < narrow[0] < narrow[1] < high
    with pytest.raises(ValueError, match="finite"):
        bootstrap_interval([0.1, float("nan")])


def test_random_points_draw_the_target_aware_terms_the_twin_fits():
    config = load_config("configs/target_aware.yaml", ["fusion.target.mix=0.5"])
    points = random_points(config, 12, seed=3)
    for point in points:
        drawn = load_config("configs/target_aware.yaml", point)
        assert 0.0 <= drawn.fusion.target.mix <= 1.0
        for value, default in [(drawn.likelihood.template_gain, config.likelihood.template_gain),
                               (drawn.template.update, config.template.update),
                               (drawn.fusion.target.update, config.fusion.target.update),
                               (drawn.likelihood.reference_rate, config.likelihood.reference_rate)]:
            assert 1 / 4 - 1e-3 <= value / default <= 4 + 1e-3
    assert len({load_config("configs/target_aware.yaml", p).template.update for p in points}) == len(points)
    # the paper's config draws only the paper's terms, the same draws as before the target-aware ones
    assert all(len(point) == 6 for point in random_points(load_config(None), 3, seed=3))


def test_random_points_leave_out_a_term_the_config_leaves_out():
    config = load_config("configs/target_aware.yaml", ["likelihood.displacement_gain=0"])
    points = random_points(config, 5, seed=3)
    assert all(not any(line.startswith("likelihood.displacement_gain=") for line in point) for point in points)
    assert all(load_config("configs/target_aware.yaml", ["likelihood.displacement_gain=0", *point])
               .likelihood.displacement_gain == 0 for point in points)
    # the other terms are drawn as before: the same draws without the left-out one's
    assert all(any(line.startswith("likelihood.histogram_gain=") for line in point) for point in points)


def test_random_points_load_and_stay_within_their_factors():
    config = load_config(None)
    points = random_points(config, 20, seed=1)
    assert points == random_points(config, 20, seed=1) and points != random_points(config, 20, seed=2)
    for point in points:
        drawn = load_config(None, point)
        assert sum(drawn.fusion.weights) == pytest.approx(1.0, abs=1e-3)
        for name in ("object_gain", "spatial_gain", "displacement_gain", "histogram_gain"):
            ratio = getattr(drawn.likelihood, name) / getattr(config.likelihood, name)
            assert 1 / 4 - 1e-3 <= ratio <= 4 + 1e-3
        for value, default in zip(drawn.tracker.motion_noise, config.tracker.motion_noise):
            assert 1 / 3 - 1e-3 <= value / default <= 3 + 1e-3
    spread = np.array([load_config(None, p).fusion.weights for p in points])
    assert spread.min() < 0.1 and spread.max() > 0.6  # the simplex is covered, not a neighbourhood of the paper


@pytest.fixture(scope="module")
def cached(tmp_path_factory):
    root = tmp_path_factory.mktemp("crossval")
    clips = synthetic_folders(root / "clips", count=3, frames=7)
    cache = root / "cache"
    cache.mkdir()
    for folder in sorted(clips.iterdir()):
        prepare_clip({"folder": str(folder), "cache": str(cache), "key": "k", "config": None, "overrides": BASE,
                      "max_frames": None, "train_frames": 5})
    return clips, cache


def test_a_track_from_cached_maps_is_the_plain_trackers_run(cached):
    clips, cache = cached
    folder = clips / "synthetic1"
    for seed in (0, 3):
        overrides = [*BASE, f"seed={seed}", "fusion.weights=[0.6, 0.2, 0.2]"]
        scores = score_track({"folder": str(folder), "cache": str(cache), "key": "k", "config": None,
                              "overrides": overrides, "max_frames": None})
        clip = open_clip(str(folder), max_side=64)
        boxes = SalientTracker(load_config(None, overrides)).run(clip).boxes.double()
        scale = torch.tensor([*clip.scale, *clip.scale], dtype=torch.float64)
        truth = clip.groundtruth.double() / scale
        assert scores == {"auc": success_auc(boxes / scale, truth), "precision_20": precision_at(boxes / scale, truth, 20.0)}


def _fold_job(cached, tmp_path, **changes):
    clips, cache = cached
    windows = [str(cache_paths(cache, f"synthetic{k}", "k")[1]) for k in range(3)]
    job = {"fit": windows[:2], "validation": windows[2:], "config": None, "overrides": BASE, "alpha": 0.5,
           "lr": 0.05, "steps": 3, "patience": 8, "batch_clips": 1, "loss": "iou", "seed": 0,
           "state": str(tmp_path / "training.pt")}
    return {**job, **changes}


def test_fold_fit_keeps_its_best_validation_step_and_resumes(cached, tmp_path):
    first = train_fold(_fold_job(cached, tmp_path, steps=2))
    assert [e["step"] for e in first["log"]] == [0, 1, 2] and first["log"][-1]["train_loss"] is None
    losses = [e["validation_loss"] for e in first["log"]]
    assert first["best_loss"] == min(losses) and first["best_step"] == losses.index(min(losses))
    # asked for more steps, it goes on from the saved state: the first two steps are not redone
    more = train_fold(_fold_job(cached, tmp_path, steps=3))
    assert more["log"][:2] == first["log"][:2] and len(more["log"]) == 4
    # the same run from scratch gives the same log (the step's draws depend on the step, not on the history)
    again = train_fold(_fold_job(cached, tmp_path, steps=3, state=str(tmp_path / "other.pt")))
    assert again["log"] == more["log"]
    # what it returns are the values of its best step, loadable as config overrides
    config = load_config(None, [*BASE, *more["overrides"]])
    assert config.fusion.weights == pytest.approx(more["values"]["fusion.weights"], rel=1e-9)


def test_fold_fit_stops_after_its_patience(cached, tmp_path):
    result = train_fold(_fold_job(cached, tmp_path, steps=12, patience=1, lr=3.0))
    steps = [e["step"] for e in result["log"]]
    assert steps[-1] - result["best_step"] == 1 and steps[-1] < 12


def test_a_cached_clip_tracked_with_another_learned_map_is_the_plain_run_with_that_map(tmp_path):
    from saltorch.saliency.models import TinySaliencyNet

    clips = synthetic_folders(tmp_path / "clips", count=1, frames=6)
    folder = clips / "synthetic0"
    checkpoints = []
    for seed in (0, 1):
        torch.manual_seed(seed)
        checkpoints.append(tmp_path / f"net{seed}.pt")
        torch.save(TinySaliencyNet().state_dict(), checkpoints[-1])
    learned = [*BASE, "fusion.learned.module=saltorch.saliency.models:TinySaliencyNet", "fusion.learned.weight=2.0"]
    prepare_clip({"folder": str(folder), "cache": str(tmp_path), "key": "k", "config": None,
                  "overrides": [*learned, f"fusion.learned.checkpoint={checkpoints[0]}"], "max_frames": None,
                  "train_frames": 4})
    clip = open_clip(str(folder), max_side=64)
    scale = torch.tensor([*clip.scale, *clip.scale], dtype=torch.float64)
    truth = clip.groundtruth.double() / scale
    results = []
    for checkpoint in checkpoints:
        overrides = [*learned, f"fusion.learned.checkpoint={checkpoint}"]
        scores = score_track({"folder": str(folder), "cache": str(tmp_path), "key": "k", "config": None,
                              "overrides": overrides, "max_frames": None})
        boxes = SalientTracker(load_config(None, overrides)).run(clip).boxes.double() / scale
        assert scores == {"auc": success_auc(boxes, truth), "precision_20": precision_at(boxes, truth, 20.0)}
        results.append(boxes)
    assert not torch.equal(results[0], results[1])  # the second map was computed, not read from the cache


def test_random_points_keep_a_still_walk_component_still():
    config = load_config("configs/target_aware.yaml", ["fusion.target.mix=0.5"])  # its walk: [0.25, 0.25, 0, 0]
    for point in random_points(config, 5, seed=1):
        noise = load_config("configs/target_aware.yaml", point).tracker.motion_noise
        assert noise[2:] == [0.0, 0.0] and all(0.25 / 3 <= v <= 0.25 * 3 for v in noise[:2])
