"""The evaluation runner: trackers on clip folders, scored, resumable, parallel, and every bad input handled."""

from __future__ import annotations

import json
import math
import sys

import cv2
import numpy as np
import pytest
import torch

import saltorch.evaluation.jobs as jobs
import saltorch.evaluation.results as results
from saltorch.config import named_configs
from saltorch.data import SyntheticClip, read_groundtruth, write_groundtruth
from saltorch.errors import SaltorchError
from saltorch.evaluate import main
from saltorch.evaluation.jobs import FAILED, SCORED, SKIPPED, UNSCORED, Row, plan_jobs, resolve_tracker
from saltorch.evaluation.metrics import evaluate
from saltorch.evaluation.results import summarise
from saltorch.evaluation.runner import evaluate_trackers
from saltorch.tracking.registry import TRACKERS

FAST = ["tracker.particles=30", "flow.backend=opencv"]
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def write_clip(folder, scenario="moving_object", seed=0, frames=15, groundtruth=True):
    """A synthetic clip as an OTB folder: lossless PNG frames in img/ and groundtruth_rect.txt."""
    clip = SyntheticClip(scenario, seed=seed, frames=frames, size=(72, 96))
    (folder / "img").mkdir(parents=True)
    for index, frame in enumerate(clip.frames()):
        rgb = (frame.permute(1, 2, 0).numpy() * 255).round().astype(np.uint8)
        cv2.imwrite(str(folder / "img" / f"{index + 1:04d}.png"), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    if groundtruth:
        write_groundtruth(folder / "groundtruth_rect.txt", clip.groundtruth)
    return folder


@pytest.fixture(scope="module")
def clips(tmp_path_factory):
    root = tmp_path_factory.mktemp("clips")
    write_clip(root / "clip0", "moving_object", seed=0)
    write_clip(root / "clip1", "shape_scale_change", seed=1)
    return root


@pytest.fixture(scope="module")
def reference(clips, tmp_path_factory):
    """saltorch and KCF on ``clips`` in this process: the table other backends must reproduce."""
    out = tmp_path_factory.mktemp("reference")
    evaluate_trackers(clips, "saltorch,kcf", out, overrides=FAST, progress=False)
    return out


def table(out, columns=5):
    """summary.csv as rows of cells; the first ``columns`` (fps, a timing, is the sixth)."""
    return [line.split(",")[:columns] for line in (out / "summary.csv").read_text().splitlines()]


def assert_png(path):
    assert path.stat().st_size > 0 and path.read_bytes()[:8] == PNG_SIGNATURE
    assert cv2.imread(str(path)) is not None


def test_end_to_end_scores_match_metrics_on_the_written_boxes(clips, tmp_path):
    out = tmp_path / "out"
    # working size 48 px (half): the boxes on disk must still be in the original frames' pixels
    rows = evaluate_trackers(clips, "saltorch,kcf", out, overrides=[*FAST, "data.max_side=48"], progress=False)
    assert [(r.tracker, r.clip, r.status) for r in rows] == [
        ("saltorch", "clip0", SCORED), ("saltorch", "clip1", SCORED), ("kcf", "clip0", SCORED), ("kcf", "clip1", SCORED)]
    lines = (out / "summary.csv").read_text().splitlines()
    assert lines[0] == "tracker,clip,auc,precision_20,center_error,fps" and len(lines) == 5
    for line in lines[1:]:
        tracker, clip, auc, precision, center, fps = line.split(",")
        boxes = read_groundtruth(out / tracker / f"{clip}.txt")
        truth = read_groundtruth(clips / clip / "groundtruth_rect.txt")
        assert np.allclose(boxes[0], truth[0], atol=1e-3)  # started from the first true box, original pixels
        seconds = json.loads((out / tracker / f"{clip}.json").read_text())["seconds"]
        assert len(seconds) == len(boxes) == 15
        reference = evaluate(torch.from_numpy(boxes), torch.from_numpy(truth), seconds)
        assert float(auc) == pytest.approx(reference["auc"], abs=1e-6)
        assert float(precision) == pytest.approx(reference["precision_20"], abs=1e-6)
        assert float(center) == pytest.approx(reference["center_error"], abs=1e-3)
        assert float(fps) == pytest.approx(reference["fps"], rel=1e-3)
    assert all(float(line.split(",")[2]) > 0.3 for line in lines[1:])  # a lone salient object: both follow it
    markdown = (out / "summary.md").read_text()
    mean_auc = (rows[0].auc + rows[1].auc) / 2
    assert f"| saltorch | 2 of 2 | {mean_auc:.3f} |" in markdown
    assert f"| clip0 | {rows[0].auc:.3f} ({rows[0].precision_20:.2f}) | {rows[2].auc:.3f}" in markdown
    assert (out / "errors.csv").read_text() == "tracker,clip,error\n"
    assert_png(out / "success.png")
    assert_png(out / "precision.png")
    assert not list(out.rglob("*.partial*")) and not list(out.rglob(".*"))


def test_resume_after_an_interruption_reruns_only_unfinished_jobs(clips, reference, tmp_path, monkeypatch):
    out = tmp_path / "out"
    real_track = jobs.track
    calls = []

    def interrupted(job, clip):
        calls.append((job.tracker, job.clip))
        if len(calls) == 2:
            raise KeyboardInterrupt  # Ctrl-C in the middle of the second job
        return real_track(job, clip)

    monkeypatch.setattr(jobs, "track", interrupted)
    with pytest.raises(KeyboardInterrupt):
        evaluate_trackers(clips, "saltorch,kcf", out, overrides=FAST, progress=False)
    assert (out / "saltorch" / "clip0.json").is_file() and not (out / "saltorch" / "clip1.json").exists()
    assert not (out / "summary.csv").exists()
    # a half-made result (boxes, no record) from some earlier crash must not count as finished
    (out / "kcf").mkdir(exist_ok=True)  # made (and checked) before the first job
    (out / "kcf" / "clip0.txt").write_text("1,1,5,5\n")

    def counted(job, clip):
        calls.append((job.tracker, job.clip))
        return real_track(job, clip)

    calls.clear()
    monkeypatch.setattr(jobs, "track", counted)
    rows = evaluate_trackers(clips, "saltorch,kcf", out, overrides=FAST, progress=False)
    assert calls == [("saltorch", "clip1"), ("kcf", "clip0"), ("kcf", "clip1")]
    assert [r.ran for r in rows] == [False, True, True, True]
    assert table(out) == table(reference)  # the same table as a run that was never interrupted

    calls.clear()  # nothing left to do; then another saltorch config under the same name stops before any job
    evaluate_trackers(clips, "saltorch,kcf", out, overrides=FAST, progress=False)
    assert calls == []
    with pytest.raises(SaltorchError, match=r"saltorch/ holds results of another config or --max-frames of saltorch"):
        evaluate_trackers(clips, "saltorch,kcf", out, overrides=[*FAST, "tracker.particles=31"], progress=False)
    assert calls == [] and table(out) == table(reference)
    # asked to (--overwrite), it replaces them: saltorch's jobs only are run again
    evaluate_trackers(clips, "saltorch,kcf", out, overrides=[*FAST, "tracker.particles=31"], progress=False,
                      overwrite=True)
    assert calls == [("saltorch", "clip0"), ("saltorch", "clip1")]
    calls.clear()  # a result that no longer fits its clip (here: boxes for 1 of 15 frames) is made again
    (out / "kcf" / "clip1.txt").write_text("1,1,5,5\n")
    evaluate_trackers(clips, "kcf", out, progress=False)
    assert calls == [("kcf", "clip1")] and read_groundtruth(out / "kcf" / "clip1.txt").shape == (15, 4)


def test_a_crashing_job_is_recorded_and_the_others_finish(clips, tmp_path, monkeypatch, capsys):
    real_track = jobs.track

    def crash_on_clip1(job, clip):
        if job.tracker == "saltorch" and job.clip == "clip1":
            raise RuntimeError("boom")
        return real_track(job, clip)

    monkeypatch.setattr(jobs, "track", crash_on_clip1)
    out = tmp_path / "out"
    code = main(["--clips", str(clips), "--trackers", "saltorch,kcf", "--out", str(out), "--quiet", *FAST])
    assert code == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "1 of 4 jobs failed: saltorch/clip1 (RuntimeError: boom)" in err
    assert (out / "errors.csv").read_text().splitlines() == ["tracker,clip,error", "saltorch,clip1,RuntimeError: boom"]
    assert "saltorch,clip1,,,," in (out / "summary.csv").read_text().splitlines()
    assert "RuntimeError: boom" in (out / "saltorch" / "clip1.error.txt").read_text()
    assert not (out / "saltorch" / "clip1.txt").exists()
    assert {(r[0], r[1]) for r in table(out)[1:] if r[2]} == {("saltorch", "clip0"), ("kcf", "clip0"), ("kcf", "clip1")}
    assert "| saltorch | 1 of 2 |" in (out / "summary.md").read_text()

    monkeypatch.setattr(jobs, "track", real_track)  # the rerun retries the failed job, and clears its error
    assert main(["--clips", str(clips), "--trackers", "saltorch,kcf", "--out", str(out), "--quiet", *FAST]) == 0
    assert not (out / "saltorch" / "clip1.error.txt").exists()
    assert (out / "errors.csv").read_text() == "tracker,clip,error\n"


def test_clip_without_ground_truth(clips, tmp_path):
    root = tmp_path / "clips"
    write_clip(root / "annotated", seed=2)
    write_clip(root / "bare", seed=3, groundtruth=False)
    out = tmp_path / "out"
    rows = evaluate_trackers(root, ["saltorch", "camshift"], out, overrides=FAST, progress=False)
    by_name = {(r.tracker, r.clip): r for r in rows}
    tracked = by_name["saltorch", "bare"]  # saltorch starts from its own detection; nothing to score against
    assert tracked.status == UNSCORED and tracked.auc is None and tracked.fps > 0
    assert "no score possible" in tracked.note
    assert read_groundtruth(out / "saltorch" / "bare.txt").shape == (15, 4)
    assert json.loads((out / "saltorch" / "bare.json").read_text())["start"] == "saliency"
    skipped = by_name["camshift", "bare"]  # a comparison tracker cannot start without a box
    assert skipped.status == SKIPPED and skipped.fps is None and "no ground-truth box on frame 1" in skipped.note
    assert not (out / "camshift" / "bare.txt").exists()
    lines = (out / "summary.csv").read_text().splitlines()
    assert "camshift,bare,,,," in lines
    assert any(line.startswith("saltorch,bare,,,,") and line.split(",")[5] for line in lines)
    assert by_name["camshift", "annotated"].status == SCORED
    markdown = (out / "summary.md").read_text()
    assert "| saltorch | 1 of 2 |" in markdown and "| bare (not in the means) | no score | not run |" in markdown
    assert "camshift / bare: camshift cannot start on bare" in markdown
    assert (out / "errors.csv").read_text() == "tracker,clip,error\n"  # not an error: nothing to start from


@pytest.mark.slow
def test_two_workers_give_the_same_table_as_one(clips, reference, tmp_path):
    rows = evaluate_trackers(clips, "saltorch,kcf", tmp_path, overrides=FAST, workers=2, progress=False)
    assert all(r.ran and r.status == SCORED for r in rows)
    assert table(tmp_path) == table(reference)


@pytest.mark.slow
def test_a_job_that_raises_in_a_worker_process(clips, tmp_path):
    root = tmp_path / "clips"
    write_clip(root / "good", seed=4, frames=6)
    write_clip(root / "broken", seed=5, frames=6)
    (root / "broken" / "img" / "0004.png").write_bytes(b"not a png")  # frame 4 does not decode
    rows = evaluate_trackers(root, "kcf,camshift", tmp_path / "out", workers=2, progress=False)
    status = {(r.tracker, r.clip): (r.status, r.note) for r in rows}
    assert status["kcf", "good"][0] == status["camshift", "good"][0] == SCORED
    assert status["kcf", "broken"][0] == FAILED and "0004.png: image does not decode" in status["kcf", "broken"][1]
    failed = (tmp_path / "out" / "errors.csv").read_text().splitlines()[1:]
    assert [line.split(",")[:2] for line in failed] == [["kcf", "broken"], ["camshift", "broken"]]


@pytest.mark.slow
def test_ray_backend_in_local_mode(clips, reference, tmp_path):
    ray = pytest.importorskip("ray", reason="ray is not installed (pip install 'saltorch[ray]')")
    distributed = tmp_path / "ray"
    ray.init(num_cpus=2, include_dashboard=False)
    try:
        rows = evaluate_trackers(clips, "saltorch,kcf", distributed, overrides=FAST, backend="ray", progress=False)
    finally:
        ray.shutdown()
    assert all(r.ran and r.status == SCORED for r in rows)
    assert table(distributed) == table(reference)


def test_ray_missing_is_one_clear_error(clips, tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray now raises ImportError
    code = main(["--clips", str(clips), "--trackers", "kcf", "--out", str(tmp_path / "o"), "--backend", "ray"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1
    assert "--backend ray: ray is not installed; pip install 'saltorch[ray]'" in err
    assert not list((tmp_path / "o").rglob("*.txt"))


@pytest.mark.parametrize(
    "args, message",
    [
        (["--trackers", "saltorch,nope"],
         f"--trackers: unknown tracker 'nope', allowed: {', '.join(TRACKERS)}, a class as pkg.module:Class, "
         "the path of a saltorch config YAML or a named config (default, "),
        (["--trackers", "missing.yaml"], "--trackers: missing.yaml: config file does not exist"),
        (["--trackers", "kcf,kcf"], "--trackers: two trackers are named 'kcf'"),
        (["--trackers", "saltorch", "tracker.partcles=3"], "tracker.partcles: unknown key"),
        (["--trackers", "kcf", "--max-frames", "0"], "--max-frames: got 0, allowed: an integer >= 1"),
        (["--trackers", "kcf", "--workers", "0"], "--workers: got 0, allowed: an integer >= 1"),
        (["--trackers", "kcf@data.max_side=48"],
         "--trackers: kcf@data.max_side=48: a tracker with overrides needs a name of its own, "
         "NAME=kcf@data.max_side=48"),
        (["--trackers", "k=kcf@seed=1"], "--trackers: k=kcf@seed=1: kcf is built without a saltorch config: only "
                                         "data.max_side and data.start_shift bear on its track, not seed"),
        (["--trackers", "k=kcf@seed"], "--trackers: k=kcf@seed: override 'seed' is not key.sub=value"),
        (["--trackers", "../k=kcf"], "--trackers: ../k=kcf: the name '../k' is not allowed"),
        (["--trackers", "kcf,kcf=saltorch"], "--trackers: two trackers are named 'kcf'"),
        (["--trackers", "few=saltorch@tracker.particles=0"],
         "--trackers few: config: tracker.particles: got 0, allowed: an integer in [1, 100000]"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(clips, tmp_path, capsys, args, message):
    out = tmp_path / "out"
    assert main(["--clips", str(clips), "--out", str(out), "--quiet", *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith("saltorch: error: ") and err.count("\n") == 1 and message in err, err
    assert not out.exists() or not any(out.rglob("*.txt")), "bad input must stop before any job runs"


def test_missing_or_empty_clips_folder(tmp_path, capsys):
    assert main(["--clips", str(tmp_path / "nowhere"), "--trackers", "kcf", "--out", str(tmp_path / "o")]) == 2
    assert "--clips " + str(tmp_path / "nowhere") + ": does not exist" in capsys.readouterr().err
    (tmp_path / "empty" / "notes").mkdir(parents=True)
    assert main(["--clips", str(tmp_path / "empty"), "--trackers", "kcf", "--out", str(tmp_path / "o")]) == 2
    assert "no clip folders" in capsys.readouterr().err


def test_cli_error_has_no_traceback(clips, tmp_path):
    import subprocess

    completed = subprocess.run(
        [sys.executable, "-m", "saltorch.evaluate", "--clips", str(clips), "--trackers", "nope", "--out",
         str(tmp_path / "o")], capture_output=True, text=True, timeout=120,
    )
    assert completed.returncode == 2 and "Traceback" not in completed.stderr
    assert completed.stderr.strip().splitlines() == [
        f"saltorch: error: --trackers: unknown tracker 'nope', allowed: {', '.join(TRACKERS)}, "
        "a class as pkg.module:Class, the path of a saltorch config YAML or a named config (default, "
        "fixed_weights, gmm_distribution, learned_map, learned_saliency, motion_only, no_spatial_coherence, "
        "no_temporal_coherence, static_only, target_aware, ablations/...)"
    ]


def test_a_config_yaml_is_a_tracker_named_by_its_stem(clips, tmp_path):
    config = tmp_path / "few_particles.yml"
    config.write_text("tracker:\n  particles: 20\n")
    spec = resolve_tracker(str(config))
    assert spec.name == "few_particles" and spec.config_path == str(config) and spec.factory == "saltorch"
    assert resolve_tracker("mil").factory == "mil" and resolve_tracker("saltorch").config_path is None
    named = resolve_tracker("ablations/target_aware_hog")  # a named config: its file, named by its stem
    assert named.name == "target_aware_hog" and named.config_path == str(named_configs()["ablations/target_aware_hog"])
    jobs = plan_jobs([clips / "clip0"], ["saltorch", str(config), "kcf"], tmp_path / "out", overrides=["seed=3"])
    assert [j.tracker for j in jobs] == ["saltorch", "few_particles", "kcf"]
    assert [j.config.tracker.particles for j in jobs] == [100, 20, 100]
    assert all(j.config.tracker.init == "groundtruth" and j.config.seed == 3 for j in jobs)
    assert jobs[0].fingerprint != jobs[1].fingerprint
    assert str(jobs[1].boxes_path) == str(tmp_path / "out" / "few_particles" / "clip0.txt")


def test_a_tracker_of_its_own_name_takes_overrides_of_its_own(clips, tmp_path):
    specs = ["kcf", "kcf_half=kcf@data.max_side=48", "saltorch", "five=saltorch@seed=5@tracker.particles=20"]
    jobs = plan_jobs([clips / "clip0"], specs, tmp_path / "out", overrides=["seed=3", "data.max_side=64"])
    assert [j.tracker for j in jobs] == ["kcf", "kcf_half", "saltorch", "five"]
    assert [j.factory for j in jobs] == ["kcf", "kcf", "saltorch", "saltorch"]
    # the tracker's own overrides come after the run's: they win
    assert [j.config.data.max_side for j in jobs] == [64, 48, 64, 64]
    assert [(j.config.seed, j.config.tracker.particles) for j in jobs[2:]] == [(3, 100), (5, 20)]
    assert len({j.fingerprint for j in jobs}) == 4
    assert str(jobs[1].boxes_path) == str(tmp_path / "out" / "kcf_half" / "clip0.txt")
    named = resolve_tracker("ta=ablations/target_aware_hog@seed=1")
    assert (named.name, named.config_path, named.overrides) == (
        "ta", str(named_configs()["ablations/target_aware_hog"]), ("seed=1",))


def test_one_run_holds_a_tracker_at_two_sizes(clips, tmp_path):
    """KCF at half the clips' size under a name of its own tracks as KCF does in a run whose every tracker is at
    that size: the override reaches the job, and only that job."""
    both, alone = tmp_path / "both", tmp_path / "alone"
    evaluate_trackers(clips, "kcf,kcf_half=kcf@data.max_side=48", both, progress=False, plots=False)
    evaluate_trackers(clips, "kcf", alone, overrides=["data.max_side=48"], progress=False, plots=False)
    for clip in ("clip0", "clip1"):
        half = read_groundtruth(both / "kcf_half" / f"{clip}.txt")
        assert np.array_equal(half, read_groundtruth(alone / "kcf" / f"{clip}.txt"))
        assert not np.array_equal(half, read_groundtruth(both / "kcf" / f"{clip}.txt"))
    assert {row[0] for row in table(both)[1:]} == {"kcf", "kcf_half"}


def test_summarise_by_hand(tmp_path):
    success = torch.linspace(1, 0, 21, dtype=torch.float64)
    rows = [
        Row("a", "c0", auc=0.2, precision_20=0.5, center_error=10.0, fps=4.0, success=success * 0.4,
            precision=torch.ones(51, dtype=torch.float64)),
        Row("a", "c1", auc=0.4, precision_20=1.0, center_error=math.inf, fps=2.0, success=success * 0.8,
            precision=torch.ones(51, dtype=torch.float64)),
        Row("a", "c2", fps=8.0, status=UNSCORED, note="c2 has no ground truth"),
        Row("b", "c0", status=FAILED, note="ValueError: bad"),
    ]
    summarise(rows, tmp_path)
    assert (tmp_path / "summary.csv").read_text().splitlines() == [
        "tracker,clip,auc,precision_20,center_error,fps",
        "a,c0,0.200000,0.500000,10.000,4.000",
        "a,c1,0.400000,1.000000,inf,2.000",
        "a,c2,,,,8.000",
        "b,c0,,,,",
    ]
    markdown = (tmp_path / "summary.md").read_text()
    # means over the 2 clips a scored (b scored none, so it does not narrow them); the centre error over the
    # finite one; fps over the same 2 clips
    assert "Means over the 2 clips every tracker scored (1 of 3 clips left out: c2 (a: unscored)):" in markdown
    assert "| a | 2 of 3 | 0.300 | 0.750 | 10.0 | 3.0 |" in markdown
    assert "| b | 0 of 1 |  |  |  |  |" in markdown
    assert "| c0 | 0.200 (0.50) | failed |" in markdown and "| c2 (not in the means) | no score |  |" in markdown
    assert "- b / c0: ValueError: bad" in markdown
    assert (tmp_path / "errors.csv").read_text().splitlines() == ["tracker,clip,error", "b,c0,ValueError: bad"]
    assert_png(tmp_path / "success.png")
    means = results.tracker_means(rows)
    assert torch.allclose(means["a"]["success"], success * 0.6) and means["b"]["success"] is None


def test_resolve_tracker_errors_are_saltorch_errors():
    with pytest.raises(SaltorchError, match="unknown tracker 'Saltorch'"):
        resolve_tracker("Saltorch")


# -- a user's tracker, pkg.module:Class (tests/helpers.py) ----------------------------------------------------


def test_a_user_tracker_runs_from_the_command_line(clips, tmp_path, capsys):
    out = tmp_path / "out"
    code = main(["--clips", str(clips), "--trackers", "helpers:HoldFirstBox,helpers:ConstantVelocity,kcf",
                 "--out", str(out), "--quiet", *FAST])
    assert code == 0, capsys.readouterr().err
    truth = read_groundtruth(clips / "clip0" / "groundtruth_rect.txt")
    held = read_groundtruth(out / "helpers.HoldFirstBox" / "clip0.txt")
    assert held.shape == (15, 4) and np.allclose(held, truth[0], atol=1e-4)  # the first box on every frame
    moved = read_groundtruth(out / "helpers.ConstantVelocity" / "clip0.txt")  # built with the config: 1 px/frame
    assert np.allclose(moved[:, 0] - moved[0, 0], np.arange(15), atol=1e-4)
    lines = (out / "summary.csv").read_text().splitlines()
    assert sum(line.startswith("helpers.HoldFirstBox,clip") for line in lines) == 2
    assert "| helpers.HoldFirstBox | 2 of 2 |" in (out / "summary.md").read_text()


def test_a_user_tracker_gets_the_resolved_config_and_reruns_when_it_changes(clips, tmp_path):
    from helpers import ConstantVelocity, HoldFirstBox

    from saltorch.tracking.registry import build_tracker

    jobs = plan_jobs([clips / "clip0"], ["helpers:ConstantVelocity", "helpers:HoldFirstBox"], tmp_path,
                     overrides=["seed=7"])
    assert [j.tracker for j in jobs] == ["helpers.ConstantVelocity", "helpers.HoldFirstBox"]
    built = build_tracker(jobs[0].factory, jobs[0].config)
    assert isinstance(built, ConstantVelocity) and built.seed == 7
    assert isinstance(build_tracker(jobs[1].factory, jobs[1].config), HoldFirstBox)
    again = plan_jobs([clips / "clip0"], ["helpers:ConstantVelocity", "helpers:HoldFirstBox"], tmp_path,
                      overrides=["seed=8"])
    # a config-taking tracker's result depends on the config; one built without it only on the working size
    assert again[0].fingerprint != jobs[0].fingerprint and again[1].fingerprint == jobs[1].fingerprint


def test_a_user_tracker_without_a_start_box_is_not_run(tmp_path):
    write_clip(tmp_path / "clips" / "bare", groundtruth=False)
    (row,) = evaluate_trackers(tmp_path / "clips", "helpers:HoldFirstBox", tmp_path / "out", progress=False)
    assert row.status == SKIPPED and "no ground-truth box on frame 1" in row.note


@pytest.mark.parametrize("name, message", [
    ("nosuch.module:X", "--trackers: nosuch.module:X: cannot import nosuch.module (No module named 'nosuch')"),
    ("os:path", "--trackers: os:path: is a module, not a tracker class"),
    ("helpers:Missing", "--trackers: helpers:Missing: helpers has no attribute Missing"),
    ("helpers:NoStep", "--trackers: helpers:NoStep: has no step method (a tracker has init(frame, box=None) and "
                       "step(frame), see saltorch.tracking.protocol.Tracker)"),
    (":Class", "--trackers: ':Class': a user's tracker is named pkg.module:Class"),
])
def test_a_bad_user_tracker_is_one_line_and_exit_2(clips, tmp_path, capsys, name, message):
    out = tmp_path / "out"
    assert main(["--clips", str(clips), "--trackers", f"kcf,{name}", "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err == f"saltorch: error: {message}\n"
    assert not out.exists(), "a bad tracker must stop the run before anything is written"


def test_a_user_tracker_in_a_fresh_process(clips, tmp_path):
    """``python -m saltorch.evaluate --trackers pkg.module:Class``, the module found on PYTHONPATH."""
    import os
    import subprocess
    from pathlib import Path

    out = tmp_path / "out"
    environment = {**os.environ, "PYTHONPATH": str(Path(__file__).parent)}
    completed = subprocess.run(
        [sys.executable, "-m", "saltorch.evaluate", "--clips", str(clips), "--trackers", "helpers:HoldFirstBox",
         "--out", str(out), "--quiet", "--max-frames", "4"], capture_output=True, text=True, timeout=120,
        env=environment,
    )
    assert completed.returncode == 0, completed.stderr
    assert read_groundtruth(out / "helpers.HoldFirstBox" / "clip1.txt").shape == (4, 4)
    bad = subprocess.run(
        [sys.executable, "-m", "saltorch.evaluate", "--clips", str(clips), "--trackers", "helpers:NoStep",
         "--out", str(out)], capture_output=True, text=True, timeout=120, env=environment,
    )
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "has no step method" in bad.stderr


def test_start_shift_moves_every_trackers_start_and_only_the_start(clips, tmp_path):
    """data.start_shift (original pixels) moves the first box of saltorch and of a tracker built without the
    config alike; the ground truth they are scored against is not moved."""
    out = tmp_path / "out"
    rows = evaluate_trackers(clips / "clip0", "saltorch,helpers:HoldFirstBox", out,
                             overrides=[*FAST, "data.max_side=48", "data.start_shift=[3,-2]"], progress=False)
    truth = read_groundtruth(clips / "clip0" / "groundtruth_rect.txt")
    for name in ("saltorch", "helpers.HoldFirstBox"):
        boxes = read_groundtruth(out / name / "clip0.txt")
        assert np.allclose(boxes[0], truth[0] + [3, -2, 0, 0], atol=1e-3), name
    held = read_groundtruth(out / "helpers.HoldFirstBox" / "clip0.txt")
    assert rows[1].auc == pytest.approx(evaluate(torch.from_numpy(held), torch.from_numpy(truth), [0.1] * 15)["auc"])
    plain = plan_jobs([clips / "clip0"], ["helpers:HoldFirstBox"], tmp_path / "o")
    shifted = plan_jobs([clips / "clip0"], ["helpers:HoldFirstBox"], tmp_path / "o", overrides=["data.start_shift=[0.5,0.5]"])
    assert plain[0].fingerprint != shifted[0].fingerprint


def test_start_shift_must_be_two_numbers(clips, tmp_path, capsys):
    assert main(["--clips", str(clips), "--trackers", "kcf", "--out", str(tmp_path / "o"), "--quiet",
                 "data.start_shift=[1]"]) == 2
    assert "data.start_shift: got [1.0], allowed: 2 numbers (x, y)" in capsys.readouterr().err
