"""Threads (issue 13, item 12): --threads on every CLI reaching torch and OpenCV, the config's threads for a
saltorch tracker (recorded with the result), max(1, cores // workers) for the comparison trackers, a warning
when the workers oversubscribe the cores, and the live source's maps computed a frame ahead."""

from __future__ import annotations

import json

import cv2
import pytest
import torch

import saltorch.evaluation.experiment as experiment
from saltorch.config import load_config
from saltorch.evaluate import main as evaluate_main
from saltorch.evaluation.experiment import threads_per_worker
from saltorch.evaluation.jobs import SCORED, plan_jobs
from saltorch.evaluation.runner import evaluate_trackers, oversubscription, with_threads
from saltorch.run import main as run_main
from saltorch.tracking.protocol import TrackStep
from test_evaluate import FAST, write_clip
from test_run import DEFAULT, TRUTH, moving_frames, write_video


class ThreadProbe:
    """A user's tracker (no config) whose every box is ``(0, 0, torch threads, OpenCV threads)``: what the job
    really ran at, written into its result file, also from a worker process."""

    def init(self, frame, box=None):
        return self.step(frame)

    def step(self, frame):
        return TrackStep(torch.tensor([0.0, 0.0, torch.get_num_threads(), cv2.getNumThreads()]), 1.0, "tracking")


@pytest.fixture(autouse=True)
def keep_thread_counts():
    """The counts are process-wide: every test leaves them as it found them."""
    torch_threads, cv2_threads = torch.get_num_threads(), cv2.getNumThreads()
    yield
    torch.set_num_threads(torch_threads)
    cv2.setNumThreads(cv2_threads)


@pytest.fixture(scope="module")
def clips(tmp_path_factory):
    root = tmp_path_factory.mktemp("clips")
    write_clip(root / "clip0", "moving_object", seed=0, frames=4)
    write_clip(root / "clip1", "moving_object", seed=1, frames=4)
    return root


def test_threads_per_worker_fills_the_cores_without_oversubscribing():
    assert [threads_per_worker(w, 2) for w in (1, 2, 3)] == [2, 1, 1]
    assert [threads_per_worker(w, 16) for w in (1, 2, 3, 4, 16, 32)] == [16, 8, 5, 4, 1, 1]
    assert threads_per_worker(1) == experiment.available_cores() >= 1


# -- saltorch.run ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize("threads", [1, 3])
def test_run_threads_reach_torch_opencv_and_the_recorded_config(tmp_path, threads):
    torch.set_num_threads(2), cv2.setNumThreads(2)
    args = [DEFAULT, "--quiet", "data.synthetic.frames=3", "output.video=false", "output.plots=false",
            f"output.dir={tmp_path}", "output.name=run", "--threads", str(threads)]
    assert run_main(args) == 0
    assert torch.get_num_threads() == threads and cv2.getNumThreads() == threads
    assert load_config(tmp_path / "run" / "config.yaml").threads == threads


def test_run_without_threads_uses_the_configs_count(tmp_path):
    torch.set_num_threads(1), cv2.setNumThreads(1)
    args = [DEFAULT, "--quiet", "data.synthetic.frames=3", "output.video=false", "output.plots=false",
            f"output.dir={tmp_path}", "output.name=run", "threads=3"]  # the config key, as an override
    assert run_main(args) == 0
    assert torch.get_num_threads() == 3 and cv2.getNumThreads() == 3
    assert load_config(tmp_path / "run" / "config.yaml").threads == 3


def test_run_threads_wins_over_the_override(tmp_path):
    args = [DEFAULT, "--quiet", "data.synthetic.frames=3", "output.video=false", "output.plots=false",
            f"output.dir={tmp_path}", "output.name=run", "threads=3", "--threads", "1"]
    assert run_main(args) == 0
    assert load_config(tmp_path / "run" / "config.yaml").threads == 1


@pytest.mark.parametrize("main", [run_main, evaluate_main])
def test_a_bad_threads_is_one_line_and_exit_2(tmp_path, capsys, clips, main):
    args = ([DEFAULT, "--quiet", f"output.dir={tmp_path}"] if main is run_main else
            ["--clips", str(clips), "--trackers", "kcf", "--out", str(tmp_path / "out")])
    assert main(args + ["--threads", "0"]) == 2
    err = capsys.readouterr().err
    assert err == "saltorch: error: --threads: got 0, allowed: an integer >= 1\n"


@pytest.mark.parametrize("overrides", [["tracker.batch_frames=4"], ["tracker.batch_frames=1"],
                                       ["tracker.batch_frames=4", "fusion.target.mix=1", "template.scales=3"]])
def test_the_live_source_tracks_as_the_batch_run_of_its_video(tmp_path, overrides):
    """A video given as a live source is read ahead in batches of tracker.batch_frames and mapped as the batch
    run maps the same video (10 frames: batches of 4, 4 and 2; of 1; and the on-demand maps of a target-aware
    tracker): the same boxes, bit for bit. The plain stream (maps one frame at a time) rounds differently."""
    from saltorch.data import open_clip
    from saltorch.data.stream import CameraStream
    from saltorch.run import _start_box, _stream_steps
    from saltorch.tracking.tracker import SalientTracker

    video = write_video(tmp_path / "live.avi", moving_frames(10))
    config = load_config(DEFAULT, ["data.max_side=64", *overrides])
    stream = CameraStream(str(video), max_side=64)
    start = _start_box([float(v) for v in TRUTH[0].split(",")], stream.native_size, stream.scale)
    live = [step.box for step, _, _ in _stream_steps(SalientTracker(config), stream, start)]
    batched = SalientTracker(config).run(open_clip(str(video), max_side=64), start).boxes
    plain, tracker = [], SalientTracker(config)
    for index, frame in enumerate(CameraStream(str(video), max_side=64)):
        plain.append((tracker.init(frame, start) if index == 0 else tracker.step(frame)).box)
    assert len(live) == len(batched) == len(plain) == 10
    assert torch.equal(torch.stack(live), batched)
    assert torch.allclose(torch.stack(live), torch.stack(plain), atol=1e-3)


def test_a_live_run_stopped_early_stops_reading_its_source(tmp_path):
    import threading

    from saltorch.data.stream import CameraStream
    from saltorch.run import _stream_steps
    from saltorch.tracking.tracker import SalientTracker

    video = write_video(tmp_path / "live.avi", moving_frames(40))
    config = load_config(DEFAULT, ["data.max_side=64", "tracker.batch_frames=4"])
    steps = _stream_steps(SalientTracker(config), CameraStream(str(video), max_side=64), None)
    natives = [next(steps)[2] for _ in range(3)]  # a consumer that stops (Ctrl-C, the window closed)
    assert [native.shape for native in natives] == [(96, 128, 3)] * 3
    steps.close()
    assert not any(thread.name == "source" for thread in threading.enumerate())


# -- saltorch.evaluate -------------------------------------------------------------------------------------------


def records(out, tracker):
    return {path.stem: json.loads(path.read_text()) for path in (out / tracker).glob("*.json")}


@pytest.mark.parametrize("workers, backend, cores, expected", [
    (1, "local", 4, 4), (2, "local", 4, 2), (3, "local", 4, 1), (2, "local", 2, 1), (1, "local", 16, 16),
    (4, "ray", 16, 1)])
def test_the_default_threads_of_a_comparison_tracker_per_worker_count(tmp_path, monkeypatch, clips, workers, backend,
                                                                      cores, expected):
    monkeypatch.setattr(experiment, "available_cores", lambda: cores)
    jobs = plan_jobs([clips / "clip0"], ["kcf", "test_threads:ThreadProbe", "saltorch"], tmp_path)
    assert [job.threads for job in jobs] == [None] * 3
    assert [job.thread_count for job in with_threads(jobs, workers, backend)] == [expected, expected, 2]
    given = with_threads(plan_jobs([clips / "clip0"], ["kcf", "saltorch"], tmp_path, threads=5), workers, backend)
    assert [job.thread_count for job in given] == [5, 5]  # --threads wins


@pytest.mark.parametrize("workers, expected", [(1, 4), (2, 2)])
def test_evaluate_records_what_each_job_ran_at(tmp_path, monkeypatch, clips, workers, expected):
    monkeypatch.setattr(experiment, "available_cores", lambda: 4)
    out = tmp_path / "out"
    rows = evaluate_trackers(clips, "test_threads:ThreadProbe", out, workers=workers, progress=False)
    for clip in ("clip0", "clip1"):  # what the job ran at (in a worker process when workers > 1)
        boxes = (out / "test_threads.ThreadProbe" / f"{clip}.txt").read_text().splitlines()
        assert boxes[0] == f"1,1,{expected},{expected}"
        assert records(out, "test_threads.ThreadProbe")[clip]["threads"] == expected
    assert [row.threads for row in rows] == [expected, expected]


def test_evaluate_threads_reaches_every_job_and_the_saltorch_config(tmp_path, monkeypatch, clips):
    monkeypatch.setattr(experiment, "available_cores", lambda: 4)
    out = tmp_path / "out"
    rows = evaluate_trackers(clips, "saltorch,test_threads:ThreadProbe", out, overrides=FAST, threads=3,
                             progress=False)
    assert all(row.status == SCORED and row.threads == 3 for row in rows if row.tracker == "saltorch")
    assert (out / "test_threads.ThreadProbe" / "clip0.txt").read_text().splitlines()[0] == "1,1,3,3"
    assert {record["threads"] for record in records(out, "saltorch").values()} == {3}
    assert "| saltorch | 2 of 2 |" in (out / "summary.md").read_text()
    assert [line for line in (out / "summary.md").read_text().splitlines() if line.startswith("| saltorch |")][0] \
        .endswith(" | 3 |")  # the threads column
    # --threads is the saltorch config's override threads=N: a config of its own (its boxes differ)
    jobs = plan_jobs([clips / "clip0"], ["saltorch"], out, overrides=FAST, threads=3)
    assert jobs[0].config.threads == 3 and jobs[0].thread_count == 3
    assert jobs[0].fingerprint != plan_jobs([clips / "clip0"], ["saltorch"], out, overrides=FAST)[0].fingerprint


def test_evaluate_saltorch_keeps_its_configs_threads_whatever_the_workers(tmp_path, monkeypatch, clips, capsys):
    monkeypatch.setattr(experiment, "available_cores", lambda: 2)
    out = tmp_path / "out"
    rows = evaluate_trackers(clips, "saltorch,kcf", out, overrides=FAST, workers=2, progress=False)
    by = {(row.tracker, row.clip): row for row in rows}
    assert by["saltorch", "clip0"].threads == 2 and by["kcf", "clip0"].threads == 1  # config's 2; 2 cores // 2
    err = capsys.readouterr().err
    assert err == ("saltorch: warning: 2 workers x 2 threads (saltorch's config says threads=2) = 4 threads on 2 "
                   "cores: the jobs will slow each other down (the boxes do not change); --workers 1 fits the "
                   "cores, or --threads 1 (for a saltorch config that is the override threads=N, a config of its "
                   "own whose boxes differ)\n")
    # the same boxes as one worker at the config's threads
    single = evaluate_trackers(clips, "saltorch", tmp_path / "single", overrides=FAST, progress=False)
    for clip in ("clip0", "clip1"):
        assert (out / "saltorch" / f"{clip}.txt").read_text() == (tmp_path / "single" / "saltorch" / f"{clip}.txt").read_text()
    assert single[0].threads == 2


def test_oversubscription_only_when_the_threads_exceed_the_cores(tmp_path, clips):
    jobs = plan_jobs([clips / "clip0", clips / "clip1"], ["saltorch"], tmp_path)  # threads 2 (the config's)
    assert oversubscription(jobs, 1, cores=2) is None and oversubscription(jobs, 2, cores=4) is None
    assert oversubscription(jobs, 2, cores=3).startswith("2 workers x 2 threads")
    assert oversubscription(jobs[:1], 2, cores=2) is None  # one job: one worker busy


# -- saltorch.sweep and saltorch.saliency_eval ---------------------------------------------------------------


def test_sweep_threads_is_every_points_override_and_in_best_yaml(tmp_path, clips):
    from saltorch.sweep import main as sweep_main

    spec = tmp_path / "spec.yaml"
    spec.write_text("overrides: [tracker.particles=30, flow.backend=opencv]\n"
                    "parameters:\n  tracker.resample: [systematic]\n")
    out = tmp_path / "out"
    assert sweep_main([str(spec), "--clips", str(clips), "--out", str(out), "--quiet", "--threads", "1"]) == 0
    assert load_config(out / "best.yaml").threads == 1
    point = next((out / "points").iterdir())
    assert {record["threads"] for record in records(point, "saltorch").values()} == {1}


def test_saliency_eval_threads_reach_torch_and_the_table(tmp_path, blob_images):
    from saltorch.saliency_eval import main as saliency_main

    images, masks = blob_images(tmp_path, count=1)
    torch.set_num_threads(2), cv2.setNumThreads(2)
    out = tmp_path / "out"
    assert saliency_main(["--images", str(images), "--masks", str(masks), "--out", str(out), "--quiet",
                          "--threads", "1"]) == 0
    assert torch.get_num_threads() == 1 and cv2.getNumThreads() == 1
    assert "long side 320, 1 threads)" in (out / "table.md").read_text().splitlines()[0]
