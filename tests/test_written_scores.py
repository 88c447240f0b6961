"""metrics.json scores the boxes as written (issue 13): rescoring boxes.txt or track.csv gives its numbers
exactly, also where rounding the boxes moves an IoU across a threshold."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
import torch

from saltorch.config import load_config
from saltorch.data import open_clip, read_groundtruth
from saltorch.data.groundtruth import format_coordinate, one_based_box
from saltorch.evaluation.metrics import evaluate
from saltorch.run import main, write_results
from saltorch.tracking.protocol import TrackResult
from test_run import DEFAULT


def write_clip(folder, truth: list[str]):
    (folder / "img").mkdir(parents=True)
    for i in range(len(truth)):
        cv2.imwrite(str(folder / "img" / f"{i + 1:04d}.png"), np.full((40, 60, 3), 80 + 10 * i, np.uint8))
    (folder / "groundtruth_rect.txt").write_text("\n".join(truth) + "\n")
    return folder


def rescore(folder, clip):
    """The scores of boxes.txt and of track.csv's box columns against the clip's ground truth."""
    written = torch.from_numpy(read_groundtruth(folder / "boxes.txt"))
    table = np.loadtxt(folder / "track.csv", delimiter=",", skiprows=1, usecols=(1, 2, 3, 4), ndmin=2)
    table[:, :2] -= 1
    return evaluate(written, clip.native_groundtruth), evaluate(torch.from_numpy(table), clip.native_groundtruth)


def test_a_box_whose_rounding_crosses_a_threshold_scores_as_written(tmp_path):
    clip = open_clip(write_clip(tmp_path / "seq", ["1,1,10,10", "1,1,10,10"]))
    # IoU 0.5000001 unrounded (above the 0.5 threshold), 0.5 as written ("5"): not above it
    boxes = torch.tensor([[0.0, 0.0, 10.0, 10.0], [0.0, 0.0, 5.000001, 10.0]])
    assert format_coordinate(5.000001) == "5"
    result = TrackResult(boxes=boxes, scores=torch.ones(2), phases=["following"] * 2, seconds=[0.1, 0.1])
    config = load_config(DEFAULT, ["output.video=false", "output.plots=false"])
    (tmp_path / "out").mkdir()
    metrics = write_results(tmp_path / "out", clip, config, result)
    from_file, from_csv = rescore(tmp_path / "out", clip)
    assert metrics["auc"] == from_file["auc"] == from_csv["auc"] == pytest.approx((20 + 10) / 42)
    assert evaluate(boxes.double(), clip.native_groundtruth)["auc"] == pytest.approx((20 + 11) / 42)  # unrounded
    assert json.loads((tmp_path / "out" / "metrics.json").read_text())["auc"] == metrics["auc"]


def test_a_tracked_clip_rescores_to_its_metrics_exactly(tmp_path):
    from test_run import make_folder

    folder = make_folder(tmp_path / "seq", frames=6, lines=[f"{21.37 + 1.11 * i},16.29,15.53,15.71" for i in range(6)])
    out = tmp_path / "out"
    assert main([DEFAULT, "--quiet", f"data.path={folder}", "tracker.init=groundtruth", "data.max_side=48",
                 "output.video=false", "output.plots=false", f"output.dir={out}", "output.name=run",
                 "tracker.particles=30"]) == 0
    metrics = json.loads((out / "run" / "metrics.json").read_text())
    from_file, from_csv = rescore(out / "run", open_clip(folder))
    for key in ("auc", "precision_20", "center_error", "mean_iou"):
        assert metrics[key] == from_file[key] == from_csv[key], key
    boxes = (out / "run" / "boxes.txt").read_text().splitlines()
    csv_boxes = [",".join(row.split(",")[1:5]) for row in (out / "run" / "track.csv").read_text().splitlines()[1:]]
    assert boxes == csv_boxes  # one formatting for both files


def test_one_based_box_is_the_written_format():
    assert one_based_box([203.802, -0.5, 4.123456, 10.0]) == ["204.802", "0.5", "4.12346", "10"]
