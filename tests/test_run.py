"""The main job end to end: outputs written, and every bad input a clear one-line error with exit 2."""

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from saltorch.config import load_config
from saltorch.run import main

REPO = Path(__file__).resolve().parents[1]
DEFAULT = str(REPO / "configs" / "default.yaml")
OUTPUTS = {"boxes.txt", "track.csv", "fusion.csv", "events.json", "metrics.json", "config.yaml", "overlay.mp4", "curves.png"}


def make_folder(root: Path, frames: int = 4, lines: list[str] | None = None) -> Path:
    (root / "img").mkdir(parents=True)
    for i in range(frames):
        image = np.full((48, 64, 3), 60, np.uint8)
        cv2.rectangle(image, (20 + i, 15), (35 + i, 30), (30, 40, 230), -1)
        cv2.imwrite(str(root / "img" / f"{i + 1:04d}.jpg"), image)
    lines = lines if lines is not None else [f"{21 + i},16,16,16" for i in range(frames)]
    (root / "groundtruth_rect.txt").write_text("\n".join(lines) + "\n")
    return root


def test_cli_end_to_end_on_the_synthetic_clip(tmp_path):
    out = tmp_path / "results"
    completed = subprocess.run(
        [sys.executable, "-m", "saltorch.run", DEFAULT, f"output.dir={out}", "data.synthetic.frames=30"],
        capture_output=True, text=True, cwd=tmp_path, timeout=300,
    )
    assert completed.returncode == 0, completed.stderr
    folder = out / "default-synthetic-moving_object-s0"  # <config file stem>-<clip name>
    assert {p.name for p in folder.iterdir()} == OUTPUTS
    assert "AUC" in completed.stdout and str(folder) in completed.stdout
    metrics = json.loads((folder / "metrics.json").read_text())
    assert {"auc", "precision_20", "center_error", "fps", "frames"} <= set(metrics)
    assert metrics["frames"] == 30 and metrics["auc"] > 0.6 and metrics["fps"] > 0
    boxes = np.loadtxt(folder / "boxes.txt", delimiter=",")
    assert boxes.shape == (30, 4)
    assert load_config(folder / "config.yaml").data.synthetic.frames == 30
    fusion = (folder / "fusion.csv").read_text().splitlines()
    assert fusion[0].startswith("frame,feature_set,") and len(fusion) == 31
    assert fusion[2].split(",")[1] == "motion"  # still camera: the motion set, with its weights logged
    video = cv2.VideoCapture(str(folder / "overlay.mp4"))
    assert video.isOpened() and int(video.get(cv2.CAP_PROP_FRAME_COUNT)) == 30
    assert cv2.imread(str(folder / "curves.png")) is not None


def test_real_clip_boxes_are_in_original_pixels(tmp_path, shared_data):
    # Woman is 352x288: max_side 176 halves it; boxes.txt must be back in the original 1-based pixels
    clip = shared_data / "tracking" / "Woman"
    code = main([DEFAULT, "--quiet", f"output.dir={tmp_path}", f"data.path={clip}", "data.max_frames=12",
                 "tracker.init=groundtruth",
                 "data.max_side=176", "output.video=false"])
    assert code == 0
    boxes = np.loadtxt(tmp_path / "default-Woman_0-12" / "boxes.txt", delimiter=",")
    truth = np.loadtxt(clip / "groundtruth_rect.txt", delimiter=",")[:12]
    assert np.allclose(boxes[0], truth[0], atol=1.0)
    metrics = json.loads((tmp_path / "default-Woman_0-12" / "metrics.json").read_text())
    assert metrics["frames"] == 12 and metrics["auc"] > 0.3


def test_a_finished_result_is_refused_unless_overwrite(tmp_path, capsys):
    args = [DEFAULT, "--quiet", f"output.dir={tmp_path}", "data.synthetic.frames=5", "output.video=false"]
    folder = tmp_path / "default-synthetic-moving_object-s0"
    assert main(args) == 0
    capsys.readouterr()
    assert main(args + ["tracker.particles=20"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"saltorch: error: {folder}: a finished result is there;"), err
    assert "--overwrite" in err
    assert load_config(folder / "config.yaml").tracker.particles != 20  # the finished one is untouched
    assert main(args + ["tracker.particles=20", "--overwrite"]) == 0
    assert [p.name for p in tmp_path.iterdir()] == [folder.name]
    assert load_config(folder / "config.yaml").tracker.particles == 20


def test_two_configs_on_one_clip_write_two_folders(tmp_path):
    args = ["--quiet", f"output.dir={tmp_path}", "data.synthetic.frames=4", "output.video=false", "output.plots=false"]
    assert main([DEFAULT] + args) == 0
    assert main([str(REPO / "configs" / "fixed_weights.yaml")] + args) == 0
    assert main([DEFAULT] + args + ["output.name=mine"]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "default-synthetic-moving_object-s0", "fixed_weights-synthetic-moving_object-s0", "mine"]
    assert load_config(tmp_path / "fixed_weights-synthetic-moving_object-s0" / "config.yaml").fusion.weighting == "fixed"


def test_output_name_must_be_a_folder_name(tmp_path, capsys):
    assert main([DEFAULT, "--quiet", f"output.dir={tmp_path}", "output.name=../x"]) == 2
    assert capsys.readouterr().err.startswith("saltorch: error: output.name: got '../x', allowed: a folder name")


def bad_cases(tmp: Path) -> dict[str, tuple[list[str], str]]:
    (tmp / "empty").mkdir()
    (tmp / "broken.mp4").write_text("not a video")
    return {
        "missing config": ([str(tmp / "nope.yaml")], r"nope\.yaml: config file does not exist"),
        "unknown config name": (["target_awar"], r"target_awar: neither a config file nor a named config; known names: "
                                                 r"default, .*target_aware"),
        "bad key": ([DEFAULT, "tracker.partcles=3"], r"tracker\.partcles: unknown key"),
        "bad value": ([DEFAULT, "tracker.particles=0"], r"tracker\.particles: got 0, allowed: an integer in"),
        "missing clip": ([DEFAULT, f"data.path={tmp / 'nowhere'}"], r"nowhere.* does not exist"),
        "empty folder": ([DEFAULT, f"data.path={tmp / 'empty'}"], r"no images in .*empty"),
        "bad video": ([DEFAULT, f"data.path={tmp / 'broken.mp4'}"], r"broken\.mp4.*(does not decode|cannot)"),
        "line count": ([DEFAULT, f"data.path={make_folder(tmp / 'short', lines=['1,1,5,5'] * 3)}"],
                       r"groundtruth_rect\.txt: 3 boxes for 4 frames"),
        "malformed line": ([DEFAULT, f"data.path={make_folder(tmp / 'bad', lines=['1,1,5,5', '1,x,5,5', '1,1,5,5', '1,1,5,5'])}"],
                           r"groundtruth_rect\.txt line 2"),
        "box outside": ([DEFAULT, f"data.path={make_folder(tmp / 'out', lines=['1,1,5,5', '500,500,5,5', '1,1,5,5', '1,1,5,5'])}"],
                        r"groundtruth_rect\.txt line 2"),
        "no ground truth for init": ([DEFAULT, f"data.path={tmp / 'short' / 'img' / '*.jpg'}", "tracker.init=groundtruth"],
                                     r"tracker\.init: got 'groundtruth'"),
    }


@pytest.mark.parametrize("case", ["missing config", "unknown config name", "bad key", "bad value", "missing clip",
                                  "empty folder", "bad video", "line count", "malformed line", "box outside",
                                  "no ground truth for init"])
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, case):
    out = tmp_path / "results"
    args, message = bad_cases(tmp_path)[case]
    assert main(args + [f"output.dir={out}"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("saltorch: error: ") and err.count("\n") == 1, err
    assert "Traceback" not in err
    import re

    assert re.search(message, err), err
    assert not out.exists() or not any(out.iterdir()), "a failed run left files behind"


def test_cli_error_has_no_traceback(tmp_path):
    completed = subprocess.run(
        [sys.executable, "-m", "saltorch.run", DEFAULT, "tracker.init=sideways"],
        capture_output=True, text=True, cwd=tmp_path, timeout=120,
    )
    assert completed.returncode == 2
    assert completed.stderr.strip().splitlines() == [
        f"saltorch: error: {DEFAULT}: tracker.init: got 'sideways', allowed: one of 'groundtruth', 'saliency'"
    ]


def test_failure_while_writing_leaves_no_result(tmp_path, monkeypatch):
    import saltorch.run as run

    def explode(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(run, "plot_curves", explode)
    with pytest.raises(OSError):
        main([DEFAULT, "--quiet", f"output.dir={tmp_path}", "data.synthetic.frames=4", "output.video=false"])
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("variant", ["static_only", "motion_only", "no_spatial_coherence", "no_temporal_coherence",
                                     "fixed_weights", "gmm_distribution"])
def test_ablation_configs_run(tmp_path, variant):
    config = str(REPO / "configs" / f"{variant}.yaml")
    assert main([config, "--quiet", f"output.dir={tmp_path}", "data.synthetic.frames=6", "output.video=false"]) == 0
    metrics = json.loads((tmp_path / f"{variant}-synthetic-moving_object-s0" / "metrics.json").read_text())
    assert metrics["frames"] == 6 and metrics["auc"] is not None


def test_several_objects_write_one_track_per_id(tmp_path):
    code = main([DEFAULT, "--quiet", f"output.dir={tmp_path}", "data.synthetic.scenario=multi_object",
                 "data.synthetic.frames=8", "tracker.objects=2", "output.video=false", "output.plots=false"])
    assert code == 0
    folder = tmp_path / "default-synthetic-multi_object-s0"
    rows = (folder / "objects.csv").read_text().splitlines()
    assert rows[0] == "frame,object,x_1based,y_1based,w,h,score,phase" and len(rows) == 1 + 8 * 2
    assert {r.split(",")[1] for r in rows[1:]} == {"0", "1"}
    first = np.loadtxt(folder / "object_0.txt", delimiter=",")
    assert np.array_equal(first, np.loadtxt(folder / "boxes.txt", delimiter=","))  # object 0 is the primary track
    second = np.loadtxt(folder / "object_1.txt", delimiter=",")
    assert first.shape == second.shape == (8, 4) and not np.allclose(first, second)
    events = json.loads((folder / "events.json").read_text())
    assert [(e["frame"], e["event"], e["object"]) for e in events[:2]] == [(1, "established", 0), (1, "established", 1)]


def test_live_source_is_tracked_frame_by_frame(tmp_path):
    # any source OpenCV's VideoCapture reads stands in for a webcam: a video file given to --source
    video = tmp_path / "live.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (64, 48))
    for i in range(6):
        image = np.full((48, 64, 3), 60, np.uint8)
        cv2.rectangle(image, (20 + i, 15), (35 + i, 30), (30, 40, 230), -1)
        writer.write(image)
    writer.release()
    code = main([DEFAULT, "--quiet", "--source", str(video), f"output.dir={tmp_path / 'out'}", "output.plots=false"])
    assert code == 0
    folder = tmp_path / "out" / "default-stream-live"
    assert {"boxes.txt", "track.csv", "events.json", "input.mp4", "overlay.mp4", "metrics.json"} <= {p.name for p in folder.iterdir()}
    boxes = np.loadtxt(folder / "boxes.txt", delimiter=",")
    assert boxes.shape == (6, 4) and np.isfinite(boxes).all()
    assert json.loads((folder / "metrics.json").read_text())["auc"] is None  # a live source has no ground truth


def test_a_webcam_that_is_not_there_is_one_line_and_exit_2(tmp_path, capsys):
    code = main([DEFAULT, "--quiet", "--source", "57", f"output.dir={tmp_path}"])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("saltorch: error: webcam 57: cannot be opened")
    assert not any(tmp_path.iterdir())  # nothing half-written


# -- every file in original pixels, one convention (issue 13, item 2) ----------------------------------------


def moving_frames(count: int = 6, size: tuple[int, int] = (96, 128)) -> list[np.ndarray]:
    """BGR frames of a red square moving right on grey; its box on frame i is (41 + 2i, 31, 32, 32), 1-based."""
    frames = []
    for i in range(count):
        image = np.full((*size, 3), 60, np.uint8)
        cv2.rectangle(image, (40 + 2 * i, 30), (71 + 2 * i, 61), (30, 40, 230), -1)
        frames.append(image)
    return frames


TRUTH = [f"{41 + 2 * i},31,32,32" for i in range(6)]


def write_video(path: Path, frames: list[np.ndarray]) -> Path:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, frames[0].shape[1::-1])
    for frame in frames:
        writer.write(frame)
    writer.release()
    return path


def clip_of_kind(root: Path, kind: str) -> list[str]:
    """The overrides that make ``data.path`` a 128x96 clip of the given kind with a ground truth."""
    (root / "gt.txt").write_text("\n".join(TRUTH) + "\n")
    if kind == "video":
        return [f"data.path={write_video(root / 'clip.avi', moving_frames())}", f"data.groundtruth={root / 'gt.txt'}"]
    (root / "seq" / "img").mkdir(parents=True)
    for i, frame in enumerate(moving_frames()):
        cv2.imwrite(str(root / "seq" / "img" / f"{i + 1:04d}.png"), frame)
    if kind == "folder":
        (root / "seq" / "groundtruth_rect.txt").write_text("\n".join(TRUTH) + "\n")
        return [f"data.path={root / 'seq'}"]
    return [f"data.path={root / 'seq' / 'img' / '*.png'}", f"data.groundtruth={root / 'gt.txt'}"]


def check_original_pixels(folder: Path) -> None:
    """boxes.txt, track.csv and events.json agree, 1-based in the 128x96 frames, and start on the truth."""
    truth = np.array([[float(v) for v in line.split(",")] for line in TRUTH])
    boxes = np.loadtxt(folder / "boxes.txt", delimiter=",")
    assert boxes.shape == (6, 4)
    assert np.allclose(boxes[0], truth[0], atol=1.0), boxes[0]  # not the 64x48 working frames' half
    rows = (folder / "track.csv").read_text().splitlines()
    assert rows[0] == "frame,x_1based,y_1based,w,h,score,phase,frame_status"
    table = np.array([[float(v) for v in row.split(",")[1:5]] for row in rows[1:]])
    assert np.allclose(table, boxes, atol=0.01)
    established = json.loads((folder / "events.json").read_text())[0]
    assert established["event"] == "established" and established["frame"] == 1
    assert np.allclose(established["box"], boxes[0], atol=0.01)


@pytest.mark.parametrize("kind", ["folder", "video", "glob"])
def test_every_file_is_in_original_1_based_pixels(tmp_path, kind):
    args = clip_of_kind(tmp_path, kind) + ["tracker.init=groundtruth", "data.max_side=64", "output.video=false",
                                           "output.plots=false", f"output.dir={tmp_path / 'out'}", "output.name=run"]
    assert main([DEFAULT, "--quiet"] + args) == 0
    check_original_pixels(tmp_path / "out" / "run")


def test_a_live_source_writes_original_pixels_and_starts_from_init_box(tmp_path, capsys):
    video = write_video(tmp_path / "live.avi", moving_frames())
    args = [DEFAULT, "--quiet", "--source", str(video), "--init-box", TRUTH[0], "data.max_side=64",
            "output.plots=false", f"output.dir={tmp_path / 'out'}"]
    assert main(args) == 0
    folder = tmp_path / "out" / "default-stream-live"
    check_original_pixels(folder)
    replay = cv2.VideoCapture(str(folder / "input.mp4"))  # kept as read: the original size
    assert (replay.get(cv2.CAP_PROP_FRAME_WIDTH), replay.get(cv2.CAP_PROP_FRAME_HEIGHT)) == (128, 96)
    assert "warning" not in capsys.readouterr().err


def test_a_live_source_warns_of_the_ground_truth_it_ignores(tmp_path, capsys):
    video = write_video(tmp_path / "live.avi", moving_frames(3))
    args = [DEFAULT, "--quiet", "--source", str(video), "tracker.init=groundtruth", "data.groundtruth=gt.txt",
            "output.video=false", "output.plots=false", f"output.dir={tmp_path}"]
    assert main(args) == 0
    err = capsys.readouterr().err.splitlines()
    assert err == [
        "saltorch: warning: --source has no ground truth: tracker.init=groundtruth is ignored and the track starts "
        "from the detection; give --init-box x,y,w,h to start from a box",
        "saltorch: warning: --source: data.groundtruth=gt.txt is ignored (a live source is not scored)",
    ]


@pytest.mark.parametrize("box, message", [("1,2,3", r"--init-box: got '1,2,3', allowed: x,y,w,h"),
                                          ("10,10,0,5", r"--init-box: the start box x,y,w,h = 10,10,0,5 .* has zero area"),
                                          ("10,10,5,1", r"--init-box: .* is 5x1 px inside the 128x96 frame"),
                                          ("500,10,5,5", r"--init-box: the start box x,y,w,h = 500,10,5,5 "
                                                         r"\(1-based original pixels\) lies outside the 128x96 frame")])
def test_a_bad_init_box_is_one_line_and_exit_2(tmp_path, capsys, box, message):
    import re

    video = write_video(tmp_path / "live.avi", moving_frames(2))
    assert main([DEFAULT, "--quiet", "--source", str(video), f"--init-box={box}", f"output.dir={tmp_path / 'o'}"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and re.search(message, err), err
    assert not any((tmp_path / "o").glob("*")) if (tmp_path / "o").exists() else True


# -- no ground truth, no curves (item 3) ---------------------------------------------------------------------


def test_without_ground_truth_no_curves_but_a_timeline(tmp_path):
    clip_of_kind(tmp_path, "glob")
    args = [DEFAULT, "--quiet", f"data.path={tmp_path / 'seq' / 'img' / '*.png'}", "tracker.init=saliency",
            "output.video=false", f"output.dir={tmp_path / 'out'}", "output.name=run"]
    assert main(args) == 0
    folder = tmp_path / "out" / "run"
    assert json.loads((folder / "metrics.json").read_text())["auc"] is None
    assert not (folder / "curves.png").exists()  # it drew empty curves labelled AUC 0.000
    assert cv2.imread(str(folder / "timeline.png")) is not None


# -- faults: the output location, SIGTERM, two live runs (items 1, 7, 8) -------------------------------------


def test_a_read_only_output_location_is_refused_before_the_first_frame(tmp_path, capsys, monkeypatch):
    import os

    import saltorch.run as run

    def no_frame(*args, **kwargs):
        raise AssertionError("tracked before checking the output location")

    monkeypatch.setattr(run.SalientTracker, "run", no_frame)
    # /proc refuses new files even to root (tests run as root here, where chmod blocks nothing)
    locations = ["/proc"] if Path("/proc/self").is_dir() else []
    if os.geteuid() != 0:
        locked = tmp_path / "locked"
        locked.mkdir()
        locked.chmod(0o555)
        locations.append(str(locked))
    if not locations:
        pytest.skip("no read-only location: not Linux, and running as root")
    for location in locations:
        assert main([DEFAULT, "--quiet", f"output.dir={location}"]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith(f"saltorch: error: output.dir: cannot write to {location} ("), err


def test_a_full_output_location_is_refused_before_the_first_frame(tmp_path, capsys, monkeypatch):
    import collections

    import saltorch.run as run

    monkeypatch.setattr(run.SalientTracker, "run", lambda *a, **k: pytest.fail("tracked before checking the space"))
    usage = collections.namedtuple("usage", "total used free")
    monkeypatch.setattr(run.shutil, "disk_usage", lambda path: usage(10**9, 10**9 - 2**20, 2**20))
    assert main([DEFAULT, "--quiet", f"output.dir={tmp_path}"]) == 2
    err = capsys.readouterr().err
    assert err == f"saltorch: error: output.dir: {tmp_path} has 1.0 MiB free; a result needs 16 MiB\n"
    assert list(tmp_path.iterdir()) == []


def test_a_full_disk_while_writing_is_one_line_and_keeps_nothing(tmp_path, capsys, monkeypatch):
    import errno
    import os

    import saltorch.run as run

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(run, "plot_curves", full)
    assert main([DEFAULT, "--quiet", f"output.dir={tmp_path}", "data.synthetic.frames=3", "output.video=false"]) == 2
    assert capsys.readouterr().err.startswith(f"saltorch: error: output.dir: writing the results to {tmp_path} failed")
    assert list(tmp_path.iterdir()) == []


def start_long_run(out: Path) -> tuple[subprocess.Popen, Path]:
    """A run of a long synthetic clip in a subprocess, returned once it is tracking (its staging folder exists)."""
    import time

    process = subprocess.Popen(
        [sys.executable, "-m", "saltorch.run", DEFAULT, "--quiet", f"output.dir={out}", "data.synthetic.frames=2000",
         "output.video=false"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=out.parent,
    )
    deadline = time.monotonic() + 120
    while not list(out.glob(".*.partial-*")):
        if process.poll() is not None or time.monotonic() > deadline:
            process.kill()
            pytest.fail(f"the run did not start: {process.communicate()}")
        time.sleep(0.1)
    return process, out / "default-synthetic-moving_object-s0"


def test_sigterm_ends_the_run_cleanly_and_leaves_nothing(tmp_path):
    import signal

    out = tmp_path / "out"
    process, _ = start_long_run(out)
    process.send_signal(signal.SIGTERM)
    _, err = process.communicate(timeout=120)
    assert process.returncode == 143, err
    assert err.strip().splitlines() == ["saltorch: terminated (SIGTERM); no result was written"]
    assert list(out.iterdir()) == []  # no hidden .partial staging folder, no lock file


def test_a_second_live_run_into_the_same_folder_stops(tmp_path, capsys):
    import signal

    out = tmp_path / "out"
    process, folder = start_long_run(out)
    try:
        code = main([DEFAULT, "--quiet", f"output.dir={out}", "data.synthetic.frames=3", "tracker.particles=20"])
    finally:
        process.send_signal(signal.SIGTERM)
        process.communicate(timeout=120)
    assert code == 2
    err = capsys.readouterr().err
    assert err == f"saltorch: error: {folder}: another run is writing this result folder now; wait for it, or set output.name\n"
    assert not folder.exists()


# -- bad frames (item 9) -------------------------------------------------------------------------------------


def clip_with_a_bad_frame(root: Path) -> Path:
    frames = moving_frames()
    (root / "img").mkdir(parents=True)
    for i, frame in enumerate(frames):
        cv2.imwrite(str(root / "img" / f"{i + 1:04d}.png"), frame)
    (root / "img" / "0003.png").write_bytes(b"not a png")
    (root / "groundtruth_rect.txt").write_text("\n".join(TRUTH) + "\n")
    return root


def test_a_bad_frame_stops_by_default_naming_it(tmp_path, capsys):
    clip = clip_with_a_bad_frame(tmp_path / "seq")
    assert main([DEFAULT, "--quiet", f"data.path={clip}", f"output.dir={tmp_path / 'out'}"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "0003.png: image does not decode (frame 3 of seq;" in err, err
    assert list((tmp_path / "out").iterdir()) == []


@pytest.mark.parametrize("policy", ["hold", "skip"])
def test_a_bad_frame_is_held_or_skipped_and_marked(tmp_path, policy):
    clip = clip_with_a_bad_frame(tmp_path / "seq")
    args = [DEFAULT, "--quiet", f"data.path={clip}", f"data.on_bad_frame={policy}", "tracker.init=groundtruth",
            f"output.dir={tmp_path / 'out'}", "output.name=run", "--save-maps"]
    assert main(args) == 0
    folder = tmp_path / "out" / "run"
    maps = sorted(p.name for p in (folder / "maps").iterdir())  # named by the clip's frame, skipped or not
    assert maps == [f"{i:04d}.png" for i in (1, 2, 3, 4, 5, 6) if policy == "hold" or i != 3]
    rows = [row.split(",") for row in (folder / "track.csv").read_text().splitlines()[1:]]
    assert [row[-1] for row in rows] == ["ok", "ok", "held" if policy == "hold" else "skipped", "ok", "ok", "ok"]
    boxes = np.loadtxt(folder / "boxes.txt", delimiter=",")
    assert boxes.shape == (6, 4)  # one line per frame either way
    fusion = (folder / "fusion.csv").read_text().splitlines()
    assert len(fusion) == 7
    if policy == "skip":
        assert np.array_equal(boxes[2], boxes[1]) and rows[2][5] == "nan" and fusion[3].split(",")[1] == "skipped"
    video = cv2.VideoCapture(str(folder / "overlay.mp4"))
    assert int(video.get(cv2.CAP_PROP_FRAME_COUNT)) == (6 if policy == "hold" else 5)  # the frames tracked
    assert json.loads((folder / "metrics.json").read_text())["frames"] == 6


# -- maps and the README (items 16, 17) ----------------------------------------------------------------------


def test_save_maps_writes_each_fused_map_and_keeps_the_track(tmp_path):
    args = [DEFAULT, "--quiet", f"output.dir={tmp_path}", "data.synthetic.frames=6", "data.max_side=160",
            "output.video=false", "output.plots=false"]
    assert main(args + ["output.name=plain"]) == 0
    assert main(args + ["output.name=maps", "--save-maps"]) == 0
    plain, with_maps = tmp_path / "plain", tmp_path / "maps"
    assert (plain / "boxes.txt").read_text() == (with_maps / "boxes.txt").read_text()
    maps = sorted((with_maps / "maps").iterdir())
    assert [p.name for p in maps] == [f"{i:04d}.png" for i in range(1, 7)]
    first = cv2.imread(str(maps[0]), cv2.IMREAD_UNCHANGED)
    assert first.shape == (240, 320) and first.dtype == np.uint8 and first.max() > first.min()  # original size


def test_readme_video_example_starts_from_its_ground_truth():
    lines = [line for line in (REPO / "README.md").read_text().splitlines()
             if line.startswith("python -m saltorch.run") and "data.groundtruth=" in line]
    assert lines and all("tracker.init=groundtruth" in line for line in lines), lines
