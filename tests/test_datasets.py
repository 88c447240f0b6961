"""Dataset layouts (issue 13, item 14): OTB, GOT-10k, LaSOT, VOT and TrackingNet sequences and roots detected
wherever a clip folder or a dataset root is given, their boxes (1-based or 0-based, polygons, absence flags) read
right, and a folder of no layout named in one line."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from saltorch.data import FolderClip, detect_layout, find_sequences, open_clip
from saltorch.data.datasets import LAYOUTS
from saltorch.errors import ClipError
from saltorch.evaluate import main as evaluate_main
from saltorch.evaluation.jobs import SCORED, find_clips
from saltorch.evaluation.metrics import evaluate
from saltorch.evaluation.runner import evaluate_trackers
from saltorch.run import main as run_main

REPO = Path(__file__).resolve().parents[1]
DEFAULT = str(REPO / "configs" / "default.yaml")
NAN = [math.nan] * 4


def write_frames(folder: Path, names: list[str]) -> None:
    """32x24 JPEG frames: a red 10x8 block moving one pixel right per frame on grey."""
    folder.mkdir(parents=True, exist_ok=True)
    for i, name in enumerate(names):
        image = np.full((24, 32, 3), 90, np.uint8)
        image[3:11, 2 + i : 12 + i] = (30, 40, 220)
        cv2.imwrite(str(folder / name), image)


def numbered(count: int, digits: int = 8, start: int = 1) -> list[str]:
    return [f"{i:0{digits}d}.jpg" for i in range(start, start + count)]


@pytest.fixture(scope="module")
def datasets(tmp_path_factory) -> dict[str, Path]:
    """One tiny dataset root per layout, 4 frames a sequence, and the boxes each must read to (0-based)."""
    root = tmp_path_factory.mktemp("datasets")
    # OTB: img/0001.jpg, groundtruth_rect.txt 1-based, 0,0,0,0 absent
    otb = root / "otb" / "Walk"
    write_frames(otb / "img", numbered(4, 4))
    (otb / "groundtruth_rect.txt").write_text("3,4,10,8\n4,4,10,8\n0,0,0,0\n6\t4\t10\t8\n")
    # GOT-10k: frames in the folder, groundtruth.txt 1-based, absence.label (frame 3 absent, its box ignored)
    got = root / "got10k" / "val" / "GOT-10k_Val_000001"
    write_frames(got, numbered(4))
    (got / "groundtruth.txt").write_text("3,4,10,8\n4,4,10,8\n5,4,0,8\n6,4,10,8\n")
    (got / "absence.label").write_text("0\n0\n1\n0\n")
    (got / "cover.label").write_text("8\n8\n0\n8\n")
    (got / "meta_info.ini").write_text("[METAINFO]\nobject_class: block\n")
    (got.parent / "list.txt").write_text("GOT-10k_Val_000001\n")
    # LaSOT: <class>/<class>-<n>/img, full_occlusion.txt and out_of_view.txt (frames 3 and 4 absent)
    for name in ("airplane/airplane-1", "cat/cat-2"):
        lasot = root / "lasot" / name
        write_frames(lasot / "img", numbered(4))
        (lasot / "groundtruth.txt").write_text("3,4,10,8\n4,4,10,8\n5,4,10,8\n6,4,10,8\n")
        (lasot / "full_occlusion.txt").write_text("0,0,1,0\n")
        (lasot / "out_of_view.txt").write_text("0,0,0,1\n")
        (lasot / "nlp.txt").write_text("a red block\n")
    # VOT: color/ frames, a rectangle, a polygon, NaN and zero rows (0-based); and one with frames in the folder
    vot = root / "vot" / "ball"
    write_frames(vot / "color", numbered(4))
    (vot / "groundtruth.txt").write_text("3,4,10,8\n4.5,4,14.5,4,14.5,12,4.5,12\nnan,nan,nan,nan\n0,0,0,0\n")
    (vot / "sequence").write_text("channels.color=color/%08d.jpg\nformat=default\nfps=30\nname=ball\n")
    flat = root / "vot" / "hand"
    write_frames(flat, numbered(4))
    (flat / "groundtruth.txt").write_text("".join(f"{3 + i},4,{13 + i},4,{13 + i},12,{3 + i},12\n" for i in range(4)))
    (root / "vot" / "list.txt").write_text("ball\nhand\n")
    # TrackingNet: <split>/frames/<seq>/0.jpg ..., <split>/anno/<seq>.txt (0-based)
    for split, seq in (("TRAIN_0", "a1b2"), ("TRAIN_1", "c3d4")):
        write_frames(root / "trackingnet" / split / "frames" / seq, [f"{i}.jpg" for i in range(4)])
        (root / "trackingnet" / split / "anno").mkdir(parents=True)
        (root / "trackingnet" / split / "anno" / f"{seq}.txt").write_text(
            "3,4,10,8\n4,4,10,8\n5,4,10,8\n6,4,10,8\n")
    return {"root": root, "otb": otb, "got10k": got, "lasot": root / "lasot" / "airplane" / "airplane-1", "vot": vot,
            "vot_flat": flat, "trackingnet": root / "trackingnet" / "TRAIN_0" / "frames" / "a1b2"}


EXPECTED = {  # 0-based boxes, NaN rows absent
    "otb": [[2, 3, 10, 8], [3, 3, 10, 8], NAN, [5, 3, 10, 8]],
    "got10k": [[2, 3, 10, 8], [3, 3, 10, 8], NAN, [5, 3, 10, 8]],
    "lasot": [[2, 3, 10, 8], [3, 3, 10, 8], NAN, NAN],
    "vot": [[3, 4, 10, 8], [4.5, 4, 10, 8], NAN, NAN],
    "vot_flat": [[3 + i, 4, 10, 8] for i in range(4)],
    "trackingnet": [[3, 4, 10, 8], [4, 4, 10, 8], [5, 4, 10, 8], [6, 4, 10, 8]],
}


@pytest.mark.parametrize("name", list(EXPECTED))
def test_each_layout_is_detected_and_read(datasets, name):
    folder = datasets[name]
    layout = name.split("_")[0]
    assert detect_layout(folder).layout == layout
    clip = open_clip(folder)
    assert isinstance(clip, FolderClip) and clip.layout == layout and clip.name == folder.name
    assert len(clip) == 4 and clip.native_size == (24, 32)
    np.testing.assert_array_equal(clip.native_groundtruth.numpy(), np.array(EXPECTED[name], dtype=np.float64))
    assert clip.frame(0).shape == (3, 24, 32)
    red = [clip.frame(i)[0] * 255 for i in (0, 3)]  # the red block moved 1 px a frame: the frames, in order
    assert red[0][7, 2:12].mean() > 180 and red[0][7, 13:].mean() < 120 and red[1][7, 5:15].mean() > 180


def test_every_layout_is_tried_in_order():
    assert list(LAYOUTS) == ["trackingnet", "vot", "lasot", "got10k", "otb"]


@pytest.mark.parametrize("root, names", [
    ("otb", ["Walk"]),
    ("got10k/val", ["GOT-10k_Val_000001"]),
    ("lasot", ["airplane-1", "cat-2"]),
    ("vot", ["ball", "hand"]),
    ("trackingnet", ["a1b2", "c3d4"]),
    ("trackingnet/TRAIN_1", ["c3d4"]),
])
def test_each_dataset_root_gives_its_sequences(datasets, root, names):
    folder = datasets["root"] / root
    assert [p.name for p in find_sequences(folder)] == names
    assert [p.name for p in find_clips(folder)] == names  # evaluate --clips ROOT


def test_absent_frames_are_left_out_of_the_scores(datasets):
    clip = open_clip(datasets["lasot"])
    scores = evaluate(clip.native_groundtruth.nan_to_num(0.0), clip.native_groundtruth)
    assert scores["frames"] == 4 and scores["frames_scored"] == 2 and scores["auc"] == pytest.approx(20 / 21)


def test_evaluate_scores_every_layout_in_one_run(datasets, tmp_path, capsys):
    roots = ",".join(str(datasets["root"] / r) for r in ("otb", "got10k/val", "lasot", "vot", "trackingnet"))
    rows = evaluate_trackers(roots, "kcf", tmp_path / "out", progress=False)
    assert [row.clip for row in rows] == ["Walk", "GOT-10k_Val_000001", "airplane-1", "cat-2", "ball", "hand", "a1b2",
                                          "c3d4"]
    assert all(row.status == SCORED and row.auc > 0.3 for row in rows), [(r.clip, r.status, r.note) for r in rows]


def test_run_tracks_a_lasot_sequence_scoring_only_the_present_frames(datasets, tmp_path):
    out = tmp_path / "out"
    args = [DEFAULT, "--quiet", f"data.path={datasets['lasot']}", "tracker.init=groundtruth", "output.video=false",
            "output.plots=false", f"output.dir={out}", "output.name=run", "tracker.particles=30"]
    assert run_main(args) == 0
    import json

    metrics = json.loads((out / "run" / "metrics.json").read_text())
    assert metrics["frames"] == 4 and metrics["frames_scored"] == 2


# -- what is not a layout ---------------------------------------------------------------------------------------


def test_a_folder_of_no_layout_is_one_line_naming_it(tmp_path, capsys):
    folder = tmp_path / "notes"
    (folder / "sub").mkdir(parents=True)
    (folder / "readme.txt").write_text("no frames here\n")
    with pytest.raises(ClipError, match=rf"^no images in {folder} \(nor in its img/ or color/; .*\): it matches no "
                                        r"clip layout \(OTB .*TrackingNet"):
        open_clip(folder)
    assert run_main([DEFAULT, "--quiet", f"data.path={folder}", f"output.dir={tmp_path / 'out'}"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"no images in {folder}" in err
    assert evaluate_main(["--clips", str(folder), "--trackers", "kcf", "--out", str(tmp_path / "eval")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"--clips {folder}: no clip folders in it" in err


def test_a_dataset_root_given_as_a_clip_says_so(datasets):
    with pytest.raises(ClipError, match=r"lasot is a dataset root of 2 sequences, not a clip: give one of them \(e\.g\. "
                                        r".*airplane-1\)"):
        open_clip(datasets["root"] / "lasot")


@pytest.mark.parametrize("content, message", [
    ("1,2,3\n", r"groundtruth\.txt line 1: expected 4 numbers x,y,w,h or a polygon of 4 or more x,y corners, got 3"),
    ("m1,2,3,4\n", r"groundtruth\.txt line 1: a VOT mask annotation"),
    ("1,2,1,2,1,2,1,2\n", r"groundtruth\.txt line 1: the box has no area"),
])
def test_a_bad_vot_line_names_the_file_and_line(tmp_path, content, message):
    folder = tmp_path / "seq"
    write_frames(folder / "color", numbered(1))
    (folder / "groundtruth.txt").write_text(content)
    with pytest.raises(ClipError, match=message):
        open_clip(folder)


def test_bad_absence_flags_name_the_file(tmp_path):
    folder = tmp_path / "seq"
    write_frames(folder / "img", numbered(2))
    (folder / "groundtruth.txt").write_text("3,4,10,8\n4,4,10,8\n")
    (folder / "full_occlusion.txt").write_text("0,2\n")
    with pytest.raises(ClipError, match=r"full_occlusion\.txt line 1: value 2 is '2', allowed: 0 or 1"):
        open_clip(folder)
    (folder / "full_occlusion.txt").write_text("0,0,1\n")
    with pytest.raises(ClipError, match=r"groundtruth\.txt: 2 boxes, but the absence flags give 3 frames"):
        open_clip(folder)


def test_a_given_groundtruth_file_is_read_the_otb_way(datasets, tmp_path):
    truth = tmp_path / "gt.txt"
    truth.write_text("3,4,10,8\n" * 4)
    clip = open_clip(datasets["vot"], groundtruth=truth)  # 1-based, whatever the folder's layout
    assert torch.equal(clip.native_groundtruth[0], torch.tensor([2.0, 3.0, 10.0, 8.0], dtype=torch.float64))
