"""The paper's experiment scripts end to end on two tiny OTB clips, their tables checked against independent
computations (brute-force loops here, or the evaluation runner called directly)."""

from __future__ import annotations

import csv
import json
import math
import statistics
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

import saltorch.evaluation.jobs as jobs
from saltorch.config import config_to_dict, load_config
from saltorch.data import SyntheticClip, open_clip, read_groundtruth
from saltorch.evaluation.metrics import success_auc
from saltorch.evaluation.runner import evaluate_trackers

from helpers import load_script, write_square_clips

FAST = ["tracker.particles=20"]
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def write_tiny_clips(root: Path, frames: int = 12) -> Path:
    """Two 64x48 clips: a coloured square moving right over blurred grey noise, boxes in groundtruth_rect.txt.
    clip0's square is red and near the top left, clip1's blue and lower right, so a splice moves the object."""
    return write_square_clips(root, [((30, 30, 220), 6, 6), ((220, 60, 30), 30, 24)], frames, (48, 64), 14, 1)


@pytest.fixture(scope="module")
def clips(tmp_path_factory) -> Path:
    return write_tiny_clips(tmp_path_factory.mktemp("tiny"))


def read_csv(path: Path) -> list[dict]:
    with open(path) as handle:
        return list(csv.DictReader(handle))


def boxes_of(path: Path) -> torch.Tensor:
    return torch.from_numpy(read_groundtruth(path))


def plain_iou(a, b) -> float:
    """IoU of two (x, y, w, h) boxes in plain Python; 0 when either has a NaN."""
    a, b = [float(v) for v in a], [float(v) for v in b]
    if any(math.isnan(v) for v in a + b):
        return 0.0
    width = min(a[0] + a[2], b[0] + b[2]) - max(a[0], b[0])
    height = min(a[1] + a[3], b[1] + b[3]) - max(a[1], b[1])
    inter = max(width, 0.0) * max(height, 0.0)
    return inter / (a[2] * a[3] + b[2] * b[3] - inter)


def assert_png(path: Path) -> None:
    assert path.read_bytes()[:8] == PNG_SIGNATURE and path.stat().st_size < 150_000


def assert_one_line_error(capsys, code: int, *fragments: str) -> None:
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and err.startswith("saltorch: error: "), err
    for fragment in fragments:
        assert fragment in err, err


# -- illumination (Fig. 5) --------------------------------------------------------------------------------


@pytest.mark.slow
def test_illumination_end_to_end(clips, tmp_path, capsys):
    out = tmp_path / "illumination"
    script = load_script("illumination")
    args = ["--clips", str(clips), "--out", str(out), "--workers", "1", "--quiet", "--trackers", "saltorch,meanshift",
            "--gains", "0.4", "--gammas", "2", *FAST]
    assert script.main(args) == 0
    table = read_csv(out / "table.csv")
    assert [(r["kind"], r["strength"], r["tracker"]) for r in table] == [
        (kind, strength, tracker) for kind, strength in (("gain", "1"), ("gain", "0.4"), ("gamma", "1"), ("gamma", "2"))
        for tracker in ("saltorch", "meanshift")
    ]
    # each mean AUC from the written boxes against the *source* clips' boxes: the ramp must not move them
    for row in table:
        folder = "none" if row["strength"] == "1" else f"{row['kind']}{row['strength']}"
        aucs = [success_auc(boxes_of(out / "runs" / row["tracker"] / f"clip{k}-{folder}.txt"),
                            boxes_of(clips / f"clip{k}" / "groundtruth_rect.txt")) for k in (0, 1)]
        assert float(row["auc"]) == pytest.approx(sum(aucs) / 2, abs=1e-6) and row["clips_scored"] == "2"
    # strength 1 is the clip itself: the same tracks as the runner on the original clips
    reference = evaluate_trackers(clips, "saltorch,meanshift", tmp_path / "reference", overrides=FAST, progress=False)
    for tracker in ("saltorch", "meanshift"):
        mean = sum(r.auc for r in reference if r.tracker == tracker) / 2
        for kind in ("gain", "gamma"):
            (row,) = [r for r in table if (r["kind"], r["strength"], r["tracker"]) == (kind, "1", tracker)]
            assert float(row["auc"]) == pytest.approx(mean, abs=1e-6)
    # the relit last frame is the source's times the last gain 0.4, rounded
    source = cv2.imread(str(clips / "clip1" / "img" / "0012.png")).astype(np.float64)
    relit = cv2.imread(str(out / "clips" / "clip1-gain0.4" / "img" / "0012.png"))
    assert np.array_equal(relit, np.floor(source * 0.4 + 0.5).astype(np.uint8))
    assert "| gain on the last frame | saltorch | meanshift |" in (out / "table.md").read_text()
    assert_png(out / "figure.png")
    # a rerun tracks nothing and rewrites no clip
    written = (out / "runs" / "saltorch" / "clip0-gamma2.txt", out / "clips" / "clip0-gamma2" / "img" / "0001.png")
    stamps = [p.stat().st_mtime_ns for p in written]
    assert script.main(args) == 0
    assert [p.stat().st_mtime_ns for p in written] == stamps


def illumination_raising_on(clip_name: str, error: BaseException, clips: Path, out: Path, monkeypatch):
    """The illumination script, its mean-shift command line into ``out``, and the runner's ``track`` patched to
    raise ``error`` on the job of ``clip_name``."""
    args = ["--clips", str(clips), "--out", str(out), "--workers", "1", "--quiet", "--trackers", "meanshift",
            "--gains", "0.5", "--gammas", "1"]
    real_track = jobs.track

    def raising(job, clip):
        if job.clip == clip_name:
            raise error
        return real_track(job, clip)

    monkeypatch.setattr(jobs, "track", raising)
    return load_script("illumination"), args


@pytest.mark.slow
def test_illumination_failed_job_is_recorded_and_retried(clips, tmp_path, capsys, monkeypatch):
    out = tmp_path / "illumination"
    script, args = illumination_raising_on("clip1-gain0.5", RuntimeError("worker crashed"), clips, out, monkeypatch)
    assert script.main(args) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "1 of 4 jobs failed: meanshift/clip1-gain0.5 (RuntimeError: worker crashed)" in err
    (row,) = [r for r in read_csv(out / "table.csv") if r["strength"] == "0.5"]
    assert row["clips_scored"] == "1" and row["clips"] == "2"
    assert float(row["auc"]) == pytest.approx(success_auc(boxes_of(out / "runs" / "meanshift" / "clip0-gain0.5.txt"),
                                                          boxes_of(clips / "clip0" / "groundtruth_rect.txt")), abs=1e-6)
    assert "meanshift / clip1-gain0.5: failed (RuntimeError: worker crashed)" in (out / "table.md").read_text()
    assert "clip1-gain0.5" in (out / "runs" / "errors.csv").read_text()
    kept = (out / "runs" / "meanshift" / "clip0-gain0.5.txt").stat().st_mtime_ns
    monkeypatch.undo()
    assert script.main(args) == 0  # the rerun retries the failed job only
    assert (out / "runs" / "meanshift" / "clip0-gain0.5.txt").stat().st_mtime_ns == kept
    assert [r["clips_scored"] for r in read_csv(out / "table.csv")] == ["2", "2", "2"]  # gain 1, 0.5; gamma 1


@pytest.mark.slow
def test_illumination_interrupted_run_resumes(clips, tmp_path, capsys, monkeypatch):
    out = tmp_path / "illumination"
    script, args = illumination_raising_on("clip0-gain0.5", KeyboardInterrupt(), clips, out, monkeypatch)
    assert script.main(args) == 130
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "interrupted" in err and "resumes" in err
    finished = out / "runs" / "meanshift" / "clip1-none.txt"
    stamp = finished.stat().st_mtime_ns
    assert not (out / "runs" / "meanshift" / "clip0-gain0.5.json").exists() and not (out / "table.csv").exists()
    monkeypatch.undo()
    assert script.main(args) == 0
    assert finished.stat().st_mtime_ns == stamp  # done before the interrupt: kept
    assert [r["clips_scored"] for r in read_csv(out / "table.csv")] == ["2", "2", "2"]


@pytest.mark.parametrize(
    ("extra", "fragments"),
    [(["--trackers", "saltorch,nope"], ["--trackers: unknown tracker 'nope'", "csrt", "meanshift"]),
     (["--gains", "1,abc"], ["--gains: 'abc' is not a number"]),
     (["--gammas", "2,-1"], ["--gammas: got -1"]),
     (["--max-frames", "0"], ["--max-frames: got 0"])],
)
def test_illumination_bad_input_is_one_line(clips, tmp_path, capsys, extra, fragments):
    code = load_script("illumination").main(["--clips", str(clips), "--out", str(tmp_path / "o"), "--quiet", *extra])
    assert_one_line_error(capsys, code, *fragments)
    assert not (tmp_path / "o").exists()  # nothing written before the input is checked


def test_illumination_missing_clips_folder_is_one_line(tmp_path, capsys):
    code = load_script("illumination").main(["--clips", str(tmp_path / "none"), "--out", str(tmp_path / "o")])
    assert_one_line_error(capsys, code, "does not exist")


# -- attention rebuilding (Fig. 7) ------------------------------------------------------------------------


def test_frames_to_hold_by_hand():
    script = load_script("attention_rebuilding")
    target = torch.tensor([[0.0, 0.0, 10.0, 10.0]]).repeat(12, 1)
    far = torch.tensor([50.0, 50.0, 10.0, 10.0])
    boxes = far.repeat(12, 1)
    boxes[[5, 6, 8, 9, 10]] = target[0]  # a run of 2, then a run of 3 from frame 8
    assert script.frames_to_hold(boxes, target, start=4) == 4
    assert script.frames_to_hold(boxes, target, start=9) is None  # 9, 10 and then a miss: no run of 3
    boxes[11] = target[0]
    assert script.frames_to_hold(boxes, target, start=9) == 0  # 9, 10, 11 ends the clip
    half = target.clone()
    half[:, 2] = 20.0  # IoU 0.5 exactly: not "> 0.5"
    assert script.frames_to_hold(half, target, start=0) is None
    target[8] = float("nan")  # the new object absent on frame 8 breaks the run there
    assert script.frames_to_hold(boxes, target, start=4) == 5


@pytest.mark.slow
def test_attention_rebuilding_end_to_end(clips, tmp_path, capsys):
    out = tmp_path / "attention"
    args = ["--clips", str(clips), "--out", str(out), "--workers", "1", "--quiet", "--seeds", "1",
            "--synthetic-frames", "20", "--max-frames", "12", "--cut", "5", *FAST]
    assert load_script("attention_rebuilding").main(args) == 0
    table = read_csv(out / "table.csv")
    names = ["synthetic-attention_shift-s0", "clip0+clip1-cut5", "clip1+clip0-cut5"]
    assert [(r["clip"], r["tracker"]) for r in table] == [(n, t) for n in names for t in ("saltorch", "csrt")]
    synthetic = SyntheticClip("attention_shift", seed=0, frames=20)
    entered = next(e["frame"] for e in synthetic.events if e["event"] == "entered")
    for row in table:
        folder = out / "clips" / row["clip"]
        new_object = read_groundtruth(folder / "object1_rect.txt")
        boxes = read_groundtruth(out / "runs" / row["tracker"] / f"{row['clip']}.txt")
        start = entered if row["set"] == "synthetic" else 5
        assert int(row["new_object_frame"]) == start and int(row["frames"]) == len(boxes)
        held = None  # brute force: the first frame from start with 3 frames in a row of IoU > 0.5
        for frame in range(start, len(boxes) - 2):
            if all(plain_iou(boxes[f], new_object[f]) > 0.5 for f in (frame, frame + 1, frame + 2)):
                held = frame
                break
        assert row["frames_to_hold"] == ("never" if held is None else str(held - start))
        assert row["held_from"] == ("" if held is None else str(held))
        best = max(plain_iou(boxes[f], new_object[f]) for f in range(start, len(boxes)))
        assert float(row["best_iou"]) == pytest.approx(best, abs=1e-6)
    # the splice's ground truth: clip0's first 5 boxes, then clip1's first 7 (same frame size: not scaled)
    spliced = read_groundtruth(out / "clips" / "clip0+clip1-cut5" / "groundtruth_rect.txt")
    first, second = (read_groundtruth(clips / name / "groundtruth_rect.txt") for name in ("clip0", "clip1"))
    assert np.array_equal(spliced, np.concatenate([first[:5], second[:7]]))
    assert len(open_clip(out / "clips" / "clip0+clip1-cut5")) == 12
    markdown = (out / "table.md").read_text()
    assert "| clip0+clip1-cut5 | 5 of 12 |" in markdown and "| splice | saltorch |" in markdown
    assert "mean best IoU with it" in markdown
    assert_png(out / "figure.png")


@pytest.mark.parametrize(
    ("extra", "fragments"),
    [(["--cut", "12"], ["--cut: got 12, allowed: 1 .. --max-frames - 1 = 11"]),
     (["--max-frames", "20"], ["--max-frames 20 with --cut 5: clip clip1 has only 12 frames, 15 are needed"]),
     (["--trackers", "saltorch,fancy"], ["unknown tracker 'fancy'"]),
     (["--synthetic-frames", "10"], ["--synthetic-frames: got 10, allowed: an integer >= 20"])],
)
def test_attention_bad_input_is_one_line(clips, tmp_path, capsys, extra, fragments):
    code = load_script("attention_rebuilding").main(
        ["--clips", str(clips), "--out", str(tmp_path / "o"), "--quiet", "--max-frames", "12", "--cut", "5", *extra])
    assert_one_line_error(capsys, code, *fragments)
    assert not (tmp_path / "o").exists()


# -- shape change (Fig. 6) --------------------------------------------------------------------------------


def test_area_bins_by_hand():
    script = load_script("shape_change")
    ratios = [1.0, 0.4, 0.5, 0.79, 0.8, 1.0, 1.25, 1.9, 2.0, 3.0, float("nan")]
    boxes = torch.tensor([[0.0, 0.0, 10.0, 10.0 * r] for r in ratios])  # area = 100 * ratio
    assert script.area_bins(boxes).tolist() == [-1, 0, 1, 1, 2, 2, 3, 3, 4, 4, -1]
    boxes[0] = float("nan")  # no first box: nothing to compare with
    assert script.area_bins(boxes).tolist() == [-1] * len(ratios)


def bin_of(ratio: float) -> int:
    """The bin of an area ratio, written out."""
    if ratio < 0.5:
        return 0
    if ratio < 0.8:
        return 1
    if ratio < 1.25:
        return 2
    if ratio < 2.0:
        return 3
    return 4


@pytest.mark.slow
def test_shape_change_end_to_end(clips, tmp_path, capsys):
    out = tmp_path / "shape"
    args = ["--clips", str(clips), "--out", str(out), "--workers", "1", "--quiet", "--seeds", "1",
            "--synthetic-frames", "16", "--trackers", "saltorch,camshift", *FAST]
    assert load_script("shape_change").main(args) == 0
    table = read_csv(out / "table.csv")
    assert [(r["set"], r["tracker"]) for r in table] == [
        ("synthetic", "saltorch"), ("synthetic", "camshift"), ("real", "saltorch"), ("real", "camshift")]
    labels = ("<0.5", "0.5-0.8", "0.8-1.25", "1.25-2", ">2")
    for row in table:
        if row["set"] == "real":
            pairs = [(boxes_of(out / "runs" / "real" / row["tracker"] / f"clip{k}.txt"),
                      boxes_of(clips / f"clip{k}" / "groundtruth_rect.txt")) for k in (0, 1)]
        else:
            truth = SyntheticClip("shape_scale_change", seed=0, frames=16).groundtruth.double()
            track = out / "runs" / "synthetic" / row["tracker"] / "synthetic-shape_scale_change-s0.txt"
            pairs = [(boxes_of(track), truth)]
        sums, counts = [0.0] * 5, [0] * 5
        for boxes, truth in pairs:
            first_area = float(truth[0, 2] * truth[0, 3])
            for frame in range(1, len(truth)):
                b = bin_of(float(truth[frame, 2] * truth[frame, 3]) / first_area)
                sums[b] += plain_iou(boxes[frame], truth[frame])
                counts[b] += 1
        assert [int(row[f"frames_{label}"]) for label in labels] == counts
        for label, total, count in zip(labels, sums, counts):
            if count == 0:
                assert row[f"iou_{label}"] == ""
            else:
                assert float(row[f"iou_{label}"]) == pytest.approx(total / count, abs=1e-4)
        mean_auc = sum(success_auc(boxes, truth) for boxes, truth in pairs) / len(pairs)
        assert float(row["auc"]) == pytest.approx(mean_auc, abs=1e-5)
    # the tiny clips keep their size, the synthetic object grows past twice its first area within 16 frames
    assert int(table[0]["frames_>2"]) > 0 and int(table[2]["frames_0.8-1.25"]) == 22
    assert "IoU 0.8-1.25 (22)" in (out / "table.md").read_text()
    assert_png(out / "figure.png")


def test_shape_change_bad_tracker_is_one_line(clips, tmp_path, capsys):
    code = load_script("shape_change").main(["--clips", str(clips), "--out", str(tmp_path / "o"),
                                             "--trackers", "kcf,x"])
    assert_one_line_error(capsys, code, "unknown tracker 'x'")


# -- particles --------------------------------------------------------------------------------------------


@pytest.mark.slow
def test_particles_end_to_end(clips, tmp_path, capsys):
    out = tmp_path / "particles"
    args = ["--clips", str(clips), "--out", str(out), "--workers", "1", "--quiet", "--particles", "30,8",
            "--max-frames", "8"]
    assert load_script("particles").main(args) == 0
    table = read_csv(out / "table.csv")
    assert [r["particles"] for r in table] == ["8", "30"]
    reference = evaluate_trackers(clips, "saltorch", tmp_path / "reference", overrides=["tracker.particles=30"],
                                  max_frames=8, progress=False)
    assert float(table[1]["auc"]) == pytest.approx(sum(r.auc for r in reference) / 2, abs=1e-6)
    for row in table:
        records = [json.loads((out / f"particles_{row['particles']}" / "saltorch" / f"clip{k}.json").read_text())
                   for k in (0, 1)]
        assert all(r["frames"] == 8 for r in records)
        median = statistics.median(1000 * sum(r["seconds"]) / len(r["seconds"]) for r in records)
        assert float(row["ms_per_frame"]) == pytest.approx(median, abs=1e-3)
    assert "| 30 |" in (out / "table.md").read_text()
    assert_png(out / "figure.png")


@pytest.mark.parametrize("counts", ["0,10", "10,abc", "10,10"])
def test_particles_bad_counts_are_one_line(clips, tmp_path, capsys, counts):
    code = load_script("particles").main(["--clips", str(clips), "--out", str(tmp_path / "o"), "--particles", counts])
    assert_one_line_error(capsys, code, "--particles: got")


# -- ablation ---------------------------------------------------------------------------------------------


def test_ablation_overlays_change_only_what_they_say():
    script = load_script("ablation")
    defaults = config_to_dict(load_config())

    def changed(path) -> dict:
        flat = {}

        def walk(a, b, prefix):
            for key in a:
                if isinstance(a[key], dict):
                    walk(a[key], b[key], f"{prefix}{key}.")
                elif a[key] != b[key]:
                    flat[prefix + key] = b[key]
        walk(defaults, config_to_dict(load_config(path)), "")
        return flat

    expected = {
        "full": {},
        "no_spatial_coherence": {"likelihood.spatial_gain": 0.0},
        "no_displacement": {"likelihood.displacement_gain": 0.0},
        "no_histogram": {"likelihood.histogram_gain": 0.0},
        "no_temporal_coherence": {"likelihood.displacement_gain": 0.0, "likelihood.histogram_gain": 0.0},
        "product_form": {"likelihood.form": "product"},
        "static_only": {"fusion.selection": "static"},
        "motion_only": {"fusion.selection": "motion"},
        "fixed_weights": {"fusion.weighting": "fixed"},
        "gmm_distribution": {"features.distribution.method": "gmm"},
    }
    assert {name: changed(path) for name, (path, _) in script.VARIANTS.items()} == expected


@pytest.mark.slow
def test_ablation_end_to_end(clips, tmp_path, capsys):
    out = tmp_path / "ablation"
    args = ["--clips", str(clips), "--out", str(out), "--workers", "1", "--quiet", "--max-frames", "8",
            "--variants", "full,no_displacement,product_form", *FAST]
    assert load_script("ablation").main(args) == 0
    table = read_csv(out / "table.csv")
    assert [r["variant"] for r in table] == ["full", "no_displacement", "product_form"]
    assert table[2]["config"] == "configs/ablations/product_form.yaml"
    # full is saltorch with the defaults
    reference = evaluate_trackers(clips, "saltorch", tmp_path / "reference", overrides=FAST, max_frames=8,
                                  progress=False)
    assert float(table[0]["auc"]) == pytest.approx(sum(r.auc for r in reference) / 2, abs=1e-6)
    assert float(table[0]["precision_20"]) == pytest.approx(sum(r.precision_20 for r in reference) / 2, abs=1e-6)
    for row in table:
        aucs = [success_auc(boxes_of(out / "runs" / row["variant"] / f"clip{k}.txt"),
                            boxes_of(clips / f"clip{k}" / "groundtruth_rect.txt")[:8]) for k in (0, 1)]
        assert float(row["auc"]) == pytest.approx(sum(aucs) / 2, abs=1e-6)
        assert float(row["auc_change"]) == pytest.approx(float(row["auc"]) - float(table[0]["auc"]), abs=2e-6)
    assert "| product_form |" in (out / "table.md").read_text()
    assert_png(out / "figure.png")


def test_ablation_unknown_variant_lists_the_valid_ones(clips, tmp_path, capsys):
    code = load_script("ablation").main(["--clips", str(clips), "--out", str(tmp_path / "o"),
                                         "--variants", "full,nope"])
    assert_one_line_error(capsys, code, "--variants: unknown variant 'nope'", "no_spatial_coherence",
                          "gmm_distribution")
