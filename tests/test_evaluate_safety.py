"""The evaluation runner's output folder and faults (issue 13): one live run per --out, an unwritable --out
stops before the first job, SIGTERM ends every worker, a job time limit, tiny start boxes, clip lists, means
over common clips, per-attribute tables and saved results of other trackers."""

from __future__ import annotations

import errno
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

import saltorch.evaluation.jobs as jobs
import saltorch.evaluation.results as results
import saltorch.evaluation.runner as runner
from saltorch.data import read_groundtruth, write_groundtruth
from saltorch.errors import SaltorchError
from saltorch.evaluate import main
from saltorch.evaluation.jobs import FAILED, SCORED, SKIPPED
from saltorch.evaluation.runner import evaluate_trackers, output_lock
from test_evaluate import FAST, write_clip

TESTS = Path(__file__).resolve().parent


@pytest.fixture(scope="module")
def clips(tmp_path_factory):
    root = tmp_path_factory.mktemp("clips")
    write_clip(root / "clip0", "moving_object", seed=0, frames=6)
    write_clip(root / "clip1", "shape_scale_change", seed=1, frames=6)
    return root


def one_error_line(capsys) -> str:
    err = capsys.readouterr().err
    assert err.startswith("saltorch: error: ") and err.count("\n") == 1, err
    return err


# -- 1: two runs on one --out ---------------------------------------------------------------------------------


def test_a_second_live_run_on_the_same_out_stops(clips, tmp_path, capsys):
    out = tmp_path / "out"
    with output_lock(out):  # another run holds the folder
        code = main(["--clips", str(clips), "--trackers", "kcf", "--out", str(out), "--quiet"])
        err = one_error_line(capsys)
        assert code == 2 and f"--out {out}: another run (pid {os.getpid()}) is writing into it" in err
        assert not list(out.rglob("*.txt"))
    # once it is done, the folder is free again and no lock file is left behind
    assert main(["--clips", str(clips), "--trackers", "kcf", "--out", str(out), "--quiet"]) == 0
    assert not (out / runner.LOCK_NAME).exists()


def test_another_config_under_the_same_name_is_refused_not_mixed(clips, tmp_path, capsys):
    out = tmp_path / "out"
    args = ["--clips", str(clips), "--trackers", "saltorch", "--out", str(out), "--quiet", *FAST]
    assert main(args) == 0
    before = (out / "saltorch" / "clip0.txt").read_text()
    assert main([*args, "tracker.particles=31"]) == 2
    err = one_error_line(capsys)
    assert "saltorch/ holds results of another config or --max-frames of saltorch" in err and "--overwrite" in err
    assert (out / "saltorch" / "clip0.txt").read_text() == before  # nothing replaced, nothing mixed
    assert main([*args, "--max-frames", "3"]) == 2  # a shorter track is another result too
    capsys.readouterr()
    # a named config YAML is its own tracker: it goes beside, the first results stay
    config = tmp_path / "more_particles.yaml"
    config.write_text("tracker:\n  particles: 31\n")
    assert main(["--clips", str(clips), "--trackers", f"saltorch,{config}", "--out", str(out), "--quiet", *FAST]) == 0
    assert (out / "saltorch" / "clip0.txt").read_text() == before
    assert read_groundtruth(out / "more_particles" / "clip0.txt").shape == (6, 4)
    assert main([*args, "tracker.particles=31", "--overwrite"]) == 0  # asked to: replaced
    record = json.loads((out / "saltorch" / "clip0.json").read_text())
    assert record["threads"] == 2 and record["cpu_capability"] == torch.backends.cpu.get_cpu_capability()
    assert record["fingerprint"] == jobs.plan_jobs([clips / "clip0"], ["saltorch"], out,
                                                          overrides=[*FAST, "tracker.particles=31"])[0].fingerprint


# -- 7: an output location that cannot be written ---------------------------------------------------------------


def test_out_under_a_regular_file_is_one_line(clips, tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("a file, not a folder\n")
    assert main(["--clips", str(clips), "--trackers", "kcf", "--out", str(blocker / "out"), "--quiet"]) == 2
    assert f"--out {blocker / 'out'}: cannot create it" in one_error_line(capsys)


def test_a_summary_path_that_cannot_be_written_stops_before_the_first_job(clips, tmp_path, capsys, monkeypatch):
    out = tmp_path / "out"
    (out / "summary.csv").mkdir(parents=True)  # fails for root too: a folder is where the summary file goes
    calls = []
    monkeypatch.setattr(jobs, "track", lambda job, clip: calls.append(job) or 1 / 0)
    assert main(["--clips", str(clips), "--trackers", "kcf", "--out", str(out), "--quiet"]) == 2
    assert "summary.csv is there and is not a file" in one_error_line(capsys)
    assert calls == []


def test_a_tracker_folder_that_is_a_file_stops_before_the_first_job(clips, tmp_path, capsys, monkeypatch):
    out = tmp_path / "out"
    out.mkdir()
    (out / "kcf").write_text("not a folder\n")
    calls = []
    monkeypatch.setattr(jobs, "track", lambda job, clip: calls.append(job) or 1 / 0)
    assert main(["--clips", str(clips), "--trackers", "camshift,kcf", "--out", str(out), "--quiet"]) == 2
    assert f"--out {out}: cannot write into {out / 'kcf'}" in one_error_line(capsys)
    assert calls == [] and not (out / "camshift").exists() or not list((out / "camshift").iterdir())


def test_a_full_disk_stops_before_the_first_job(clips, tmp_path, capsys, monkeypatch):
    def full(descriptor):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(os, "fsync", full)  # what a full disk answers to the lock's write
    out = tmp_path / "out"
    assert main(["--clips", str(clips), "--trackers", "kcf", "--out", str(out), "--quiet"]) == 2
    assert f"--out {out}: cannot write there (No space left on device)" in one_error_line(capsys)
    assert not list(out.rglob("*.txt")) and not (out / runner.LOCK_NAME).exists()


# -- 8: SIGTERM on --workers 2 ---------------------------------------------------------------------------------


def _children(pid: int) -> set[int]:
    children = set()
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                children.add(int(entry.name))
    return children


def _running(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads processes from /proc")
def test_sigterm_ends_every_worker_keeps_finished_jobs_and_no_partial(tmp_path):
    root = tmp_path / "clips"
    for k in range(6):
        write_clip(root / f"c{k}", seed=k, frames=8)
    out = tmp_path / "out"
    environment = {**os.environ, "PYTHONPATH": str(TESTS)}
    process = subprocess.Popen(
        [sys.executable, "-m", "saltorch.evaluate", "--clips", str(root), "--trackers", "helpers:SlowHold",
         "--out", str(out), "--workers", "2", "--quiet"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True, env=environment)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not list((out / "helpers.SlowHold").glob("*.json")):
            time.sleep(0.1)
        assert list((out / "helpers.SlowHold").glob("*.json")), "no job finished in time"
        workers = _children(process.pid)
        assert len(workers) >= 2
        process.send_signal(signal.SIGTERM)
        _, err = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 143 and "saltorch: terminated (SIGTERM); finished jobs are kept" in err, err
    time.sleep(1.0)
    assert not [pid for pid in workers if _running(pid)], "a worker outlived the run"
    finished = sorted(p.stem for p in (out / "helpers.SlowHold").glob("*.json"))
    assert finished and len(finished) < 6
    for name in finished:  # what finished is whole
        assert read_groundtruth(out / "helpers.SlowHold" / f"{name}.txt").shape == (8, 4)
    snapshot = {p: p.stat().st_mtime_ns for p in out.rglob("*")}
    time.sleep(1.5)  # nothing goes on writing
    assert {p: p.stat().st_mtime_ns for p in out.rglob("*")} == snapshot
    assert not list(out.rglob("*.partial*")) and not (out / runner.LOCK_NAME).exists()
    # and the same command resumes: only the others run
    rows = evaluate_trackers(root, "helpers:SlowHold", out, progress=False)
    assert sum(not r.ran for r in rows) == len(finished) and all(r.status == SCORED for r in rows)


# -- 10: a job time limit and boxes too small for a tracker --------------------------------------------------------


def test_a_job_over_its_time_limit_is_recorded_and_the_run_goes_on(clips, tmp_path, capsys):
    out = tmp_path / "out"
    code = main(["--clips", str(clips / "clip0"), "--trackers", "helpers:Hangs,kcf", "--out", str(out), "--quiet",
                 "--job-timeout", "20"])
    assert code == 1
    assert "helpers.Hangs/clip0 (timed out after 20 s (--job-timeout): stopped)" in capsys.readouterr().err
    assert "timed out after 20 s" in (out / "helpers.Hangs" / "clip0.error.txt").read_text()
    lines = (out / "summary.csv").read_text().splitlines()
    assert "helpers.Hangs,clip0,,,," in lines and any(line.startswith("kcf,clip0,0.") for line in lines)
    assert not list(out.rglob("*.partial*"))


@pytest.mark.parametrize("value", ["0", "-1", "nan"])
def test_a_bad_job_timeout_is_one_line(clips, tmp_path, capsys, value):
    out = tmp_path / "out"
    assert main(["--clips", str(clips), "--trackers", "kcf", "--out", str(out), "--job-timeout", value]) == 2
    assert "--job-timeout: got" in one_error_line(capsys) and not out.exists()


def test_a_start_box_under_a_trackers_minimum_is_skipped_with_the_reason(tmp_path, capsys):
    from helpers import write_square_clips

    root = write_square_clips(tmp_path / "clips", [((0, 0, 255), 10, 20), ((0, 255, 0), 10, 20)], frames=5,
                              size=(60, 80), side=3, speed=1)
    big = root / "clip1" / "groundtruth_rect.txt"  # clip1: a 12 px box, above MIL's minimum
    big.write_text("".join(f"{10 + i},{16},12,12\n" for i in range(5)))
    out = tmp_path / "out"
    assert main(["--clips", str(root), "--trackers", "mil,kcf", "--out", str(out), "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert ("skipped mil/clip0: start box 3.0x3.0 px at the working size (data.max_side=320) is under mil's "
            "minimum of 8 px a side: not run") in printed
    rows = {tuple(line.split(",")[:2]): line for line in (out / "summary.csv").read_text().splitlines()[1:]}
    assert rows["mil", "clip0"] == "mil,clip0,,,,"
    assert rows["kcf", "clip0"].split(",")[2] and rows["mil", "clip1"].split(",")[2]  # KCF runs on 3 px
    assert "mil / clip0: start box 3.0x3.0 px" in (out / "summary.md").read_text()


# -- 14: --clips A,B and --clip-list ----------------------------------------------------------------------------


def test_clips_takes_several_folders_and_clip_folders(clips, tmp_path):
    other = tmp_path / "more"
    write_clip(other / "clip2", seed=2, frames=6)
    rows = evaluate_trackers(f"{clips / 'clip1'},{other}", "kcf", tmp_path / "out", progress=False)
    assert [r.clip for r in rows] == ["clip1", "clip2"]
    write_clip(tmp_path / "elsewhere" / "clip1", seed=9, frames=3)
    with pytest.raises(SaltorchError, match="two clips are named 'clip1'"):
        jobs.find_clips(f"{clips},{tmp_path / 'elsewhere' / 'clip1'}")


def test_clip_list_file(clips, tmp_path, capsys):
    listing = tmp_path / "lists" / "mine.txt"
    listing.parent.mkdir()
    write_clip(tmp_path / "lists" / "near", seed=3, frames=6)
    listing.write_text(f"# my clips\nnear\n\n{clips / 'clip1'}\n")
    out = tmp_path / "out"
    assert main(["--clip-list", str(listing), "--trackers", "kcf", "--out", str(out), "--quiet"]) == 0
    assert [line.split(",")[1] for line in (out / "summary.csv").read_text().splitlines()[1:]] == ["near", "clip1"]
    listing.write_text("near\nnowhere\n")
    assert main(["--clip-list", str(listing), "--trackers", "kcf", "--out", str(out), "--quiet"]) == 2
    assert f"--clip-list {listing}: line 2: nowhere is not a clip folder" in one_error_line(capsys)
    assert main(["--clip-list", str(tmp_path / "none.txt"), "--trackers", "kcf", "--out", str(out)]) == 2
    assert "does not exist" in one_error_line(capsys)
    assert main(["--clip-list", str(listing), "--clips", str(clips), "--trackers", "kcf", "--out", str(out)]) == 2
    assert "--clips or --clip-list: give one of them" in one_error_line(capsys)
    assert main(["--trackers", "kcf", "--out", str(out)]) == 2
    assert "--clips or --clip-list" in one_error_line(capsys)


# -- 4: means over the clips every tracker scored --------------------------------------------------------------


def test_means_are_over_the_clips_every_tracker_scored(tmp_path):
    root = tmp_path / "clips"
    write_clip(root / "a", seed=0, frames=6)
    write_clip(root / "b", seed=1, frames=6)
    truth = read_groundtruth(root / "b" / "groundtruth_rect.txt")
    truth[0] = np.nan  # no first box: saltorch starts from its own detection and is scored; KCF cannot start
    write_groundtruth(root / "b" / "groundtruth_rect.txt", truth - 1)
    out = tmp_path / "out"
    rows = evaluate_trackers(root, "saltorch,kcf", out, overrides=FAST, progress=False)
    by = {(r.tracker, r.clip): r for r in rows}
    assert by["saltorch", "b"].status == SCORED and by["kcf", "b"].status == SKIPPED
    means = results.tracker_means(rows)
    assert means["saltorch"]["auc"] == pytest.approx(by["saltorch", "a"].auc)  # b is not in saltorch's mean
    assert means["saltorch"]["common"] == means["kcf"]["common"] == 1
    markdown = (out / "summary.md").read_text()
    assert "Means over the 1 clip every tracker scored (1 of 2 clips left out: b (kcf: skipped)):" in markdown
    assert f"| saltorch | 2 of 2 | {by['saltorch', 'a'].auc:.3f} |" in markdown and "mean AUC (1 clip)" in markdown
    assert "| b (not in the means) |" in markdown


def test_plot_titles_give_the_clip_count(tmp_path, monkeypatch):
    import torch

    titles = []
    monkeypatch.setattr(results, "plot_success_comparison", lambda path, curves, title: titles.append(title))
    monkeypatch.setattr(results, "plot_precision_comparison", lambda path, curves, title: titles.append(title))
    success, precision = torch.ones(21, dtype=torch.float64), torch.ones(51, dtype=torch.float64)
    rows = [jobs.Row("a", c, auc=1.0, precision_20=1.0, success=success, precision=precision)
            for c in ("c0", "c1", "c2")] + [jobs.Row("b", "c0", auc=1.0, precision_20=1.0, success=success,
                                                            precision=precision),
                                            jobs.Row("b", "c1", status=FAILED, note="x")]
    results.summarise(rows, tmp_path)
    assert titles == ["Success plots of OPE (1 clip)", "Precision plots of OPE (1 clip)"]


# -- 15: per-attribute tables and plots, saved results of another tracker ------------------------------------------


def test_attributes_from_meta_json_and_saved_results(clips, tmp_path, capsys):
    root = tmp_path / "clips"
    for name, seed, attributes in (("x", 0, ["IV", "SV"]), ("y", 1, ["SV"]), ("z", 2, [])):
        write_clip(root / name, seed=seed, frames=6)
        (root / name / "meta.json").write_text(json.dumps({"name": name, "attributes": attributes}))
    saved = tmp_path / "saved"  # another tracker's results: the true boxes, 1-based OTB text, on x and y
    saved.mkdir()
    for name in ("x", "y", "z"):
        (saved / f"{name}.txt").write_text((root / name / "groundtruth_rect.txt").read_text())
    out = tmp_path / "out"
    assert main(["--clips", str(root), "--trackers", "kcf", "--results", f"perfect={saved}", "--out", str(out),
                 "--quiet"]) == 0
    import torch

    from saltorch.evaluation.metrics import evaluate

    def perfect(name):  # the scores of boxes equal to the truth (success at threshold 1 is 0, so AUC < 1)
        truth = torch.from_numpy(read_groundtruth(root / name / "groundtruth_rect.txt"))
        return evaluate(truth, truth)["auc"]

    lines = (out / "summary.csv").read_text().splitlines()
    assert f"perfect,x,{perfect('x'):.6f},1.000000,0.000," in lines and f"perfect,z,{perfect('z'):.6f},1.000000,0.000," in lines
    table = (out / "attributes.csv").read_text().splitlines()
    assert table[0] == "attribute,clips,tracker,auc,precision_20"
    assert f"IV,1,perfect,{perfect('x'):.6f},1.000000" in table
    assert f"SV,2,perfect,{(perfect('x') + perfect('y')) / 2:.6f},1.000000" in table
    assert [line.split(",")[:3] for line in table[1:]] == [["IV", "1", "kcf"], ["IV", "1", "perfect"],
                                                           ["SV", "2", "kcf"], ["SV", "2", "perfect"]]
    assert "| SV | 2 |" in (out / "attributes.md").read_text()
    assert (out / "attributes.png").read_bytes()[:4] == b"\x89PNG"
    # a missing result file is listed apart; a wrong --results is one line
    (saved / "z.txt").unlink()
    assert main(["--clips", str(root), "--trackers", "kcf", "--results", f"perfect={saved}", "--out", str(out),
                 "--quiet"]) == 0
    assert "perfect / z: no result file" in (out / "summary.md").read_text()
    capsys.readouterr()
    assert main(["--clips", str(root), "--trackers", "kcf", "--results", "kcf=" + str(saved), "--out", str(out)]) == 2
    assert "--results: 'kcf' names another tracker" in one_error_line(capsys)
    assert main(["--clips", str(root), "--trackers", "kcf", "--results", str(saved), "--out", str(out)]) == 2
    assert "--results: got" in one_error_line(capsys)


def test_the_shared_clips_carry_otb_attributes():
    from saltorch.evaluation.experiment import TRACKING_CLIPS

    if not TRACKING_CLIPS.is_dir():
        pytest.skip("no shared data")
    attributes = runner.clip_attributes(jobs.find_clips(TRACKING_CLIPS))
    assert attributes["Car4"] == ["IV", "SV"]
