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
    folder = out / "synthetic-moving_object-s0"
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
    boxes = np.loadtxt(tmp_path / "Woman_0-12" / "boxes.txt", delimiter=",")
    truth = np.loadtxt(clip / "groundtruth_rect.txt", delimiter=",")[:12]
    assert np.allclose(boxes[0], truth[0], atol=1.0)
    metrics = json.loads((tmp_path / "Woman_0-12" / "metrics.json").read_text())
    assert metrics["frames"] == 12 and metrics["auc"] > 0.3


def test_rerun_replaces_the_result(tmp_path):
    args = [DEFAULT, "--quiet", f"output.dir={tmp_path}", "data.synthetic.frames=5", "output.video=false"]
    assert main(args) == 0 and main(args + ["tracker.particles=20"]) == 0
    assert [p.name for p in tmp_path.iterdir()] == ["synthetic-moving_object-s0"]
    assert load_config(tmp_path / "synthetic-moving_object-s0" / "config.yaml").tracker.particles == 20


def bad_cases(tmp: Path) -> dict[str, tuple[list[str], str]]:
    (tmp / "empty").mkdir()
    (tmp / "broken.mp4").write_text("not a video")
    return {
        "missing config": ([str(tmp / "nope.yaml")], r"nope\.yaml: config file does not exist"),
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


@pytest.mark.parametrize("case", ["missing config", "bad key", "bad value", "missing clip", "empty folder",
                                  "bad video", "line count", "malformed line", "box outside",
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
    metrics = json.loads((tmp_path / "synthetic-moving_object-s0" / "metrics.json").read_text())
    assert metrics["frames"] == 6 and metrics["auc"] is not None


def test_several_objects_write_one_track_per_id(tmp_path):
    code = main([DEFAULT, "--quiet", f"output.dir={tmp_path}", "data.synthetic.scenario=multi_object",
                 "data.synthetic.frames=8", "tracker.objects=2", "output.video=false", "output.plots=false"])
    assert code == 0
    folder = tmp_path / "synthetic-multi_object-s0"
    rows = (folder / "objects.csv").read_text().splitlines()
    assert rows[0] == "frame,object,x,y,w,h,score,phase" and len(rows) == 1 + 8 * 2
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
    folder = tmp_path / "out" / "stream-live"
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
