"""The got10k toolkit runs saltorch through :class:`saltorch.integrations.got10k.SaltorchTracker`: its AO is
saltorch's own IoU of the same boxes, and the adapter's boxes are ``saltorch.run``'s on the same clip."""

import json
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest
import torch
from PIL import Image

pytest.importorskip("got10k", reason="the got10k toolkit is an optional extra: pip install 'saltorch[got10k]'")

from got10k.experiments import ExperimentGOT10k  # noqa: E402
from got10k.trackers import Tracker  # noqa: E402

from saltorch.boxes import iou  # noqa: E402
from saltorch.config import Config  # noqa: E402
from saltorch.data import SyntheticClip  # noqa: E402
from saltorch.data.groundtruth import read_groundtruth  # noqa: E402
from saltorch.errors import ConfigError  # noqa: E402
from saltorch.evaluation.experiment import TRACKING_CLIPS  # noqa: E402
from saltorch.integrations.got10k import SaltorchTracker  # noqa: E402
from saltorch.run import main as run_main  # noqa: E402
from saltorch.tracking.protocol import BadStartBox  # noqa: E402
from saltorch.tracking.tracker import SalientTracker  # noqa: E402

CLIPS = {"Couple": 30, "vot_ball1": 25}  # dev clips and the frames of each that the val folder holds


def make_got10k_val(root, clips=CLIPS):
    """A GOT-10k ``val`` split of the first frames of dev clips, in the layout the toolkit reads: ``list.txt``,
    and per sequence the frames, ``groundtruth.txt`` (the clip's boxes as written, 1-based), ``meta_info.ini``
    (with the ``resolution`` the toolkit bounds boxes by), ``cover.label``, ``absence.label``,
    ``cut_by_image.label``."""
    val = root / "val"
    val.mkdir(parents=True)
    for name, frames in clips.items():
        source = TRACKING_CLIPS / name
        sequence = val / name
        sequence.mkdir()
        for index, image in enumerate(sorted((source / "img").glob("*.jpg"))[:frames]):
            (sequence / f"{index + 1:08d}.jpg").symlink_to(image)
        lines = (source / "groundtruth_rect.txt").read_text().split()[:frames]
        (sequence / "groundtruth.txt").write_text("".join(line.replace("\t", ",") + "\n" for line in lines))
        with Image.open(sequence / "00000001.jpg") as image:
            width, height = image.size
        (sequence / "meta_info.ini").write_text(
            f"[METAINFO]\nurl: none\nbegin_time: 0\nend_time: 0\nobject_class: object\nmotion_class: none\n"
            f"major_class: none\nroot_class: object\nmotion_adverb: none\nresolution: ({width}, {height})\n")
        (sequence / "cover.label").write_text("8\n" * frames)
        (sequence / "absence.label").write_text("0\n" * frames)
        (sequence / "cut_by_image.label").write_text("0\n" * frames)
    (val / "list.txt").write_text("".join(f"{name}\n" for name in clips))
    return root


def bounded(boxes, width, height):
    """Boxes clipped to the image as GOT-10k's protocol scores them (the toolkit's ``rect_iou(bound=...)``)."""
    out = boxes.copy()
    out[:, 0] = np.clip(out[:, 0], 0, width)
    out[:, 1] = np.clip(out[:, 1], 0, height)
    out[:, 2] = np.clip(out[:, 2], 0, width - out[:, 0])
    out[:, 3] = np.clip(out[:, 3], 0, height - out[:, 1])
    return out


@pytest.fixture(scope="module")
def toolkit_run(tmp_path_factory):
    if not TRACKING_CLIPS.is_dir():
        pytest.skip(f"the dev clips are not at {TRACKING_CLIPS}")
    root = make_got10k_val(tmp_path_factory.mktemp("got10k"))
    experiment = ExperimentGOT10k(str(root), subset="val", result_dir=str(root / "results"),
                                  report_dir=str(root / "reports"))
    tracker = SaltorchTracker("target_aware")
    experiment.run(tracker)
    performance = experiment.report([tracker.name])
    return root, tracker, performance


@pytest.mark.slow
def test_toolkit_ao_is_saltorchs_iou_of_the_same_boxes(toolkit_run):
    root, tracker, performance = toolkit_run
    assert tracker.name == "target_aware"
    all_ious = []
    for name in CLIPS:
        sequence = root / "val" / name
        records = sorted((root / "results" / "GOT-10k" / "target_aware" / name).glob(f"{name}_[0-9]*.txt"))
        assert [r.name for r in records] == [f"{name}_001.txt"]  # deterministic: one repetition, not three
        boxes = np.loadtxt(records[0], delimiter=",")
        truth = np.loadtxt(sequence / "groundtruth.txt", delimiter=",")
        width, height = eval(sequence.joinpath("meta_info.ini").read_text().split("resolution: ")[1])
        ious = iou(torch.from_numpy(bounded(boxes[1:], width, height)),
                   torch.from_numpy(bounded(truth[1:], width, height))).numpy()
        all_ious.append(ious)
        assert performance["target_aware"]["seq_wise"][name]["ao"] == pytest.approx(ious.mean(), abs=1e-6)
        assert performance["target_aware"]["seq_wise"][name]["ao"] > 0.3  # it tracks, it does not sit still
    overall = np.concatenate(all_ious).mean()
    assert performance["target_aware"]["overall"]["ao"] == pytest.approx(overall, abs=1e-6)
    report = json.loads((root / "reports" / "GOT-10k" / "target_aware" / "performance.json").read_text())
    assert report["target_aware"]["overall"]["ao"] == pytest.approx(overall, abs=1e-6)


@pytest.mark.slow
def test_adapter_boxes_are_saltorch_runs_on_the_same_clip(toolkit_run, tmp_path):
    root, tracker, _ = toolkit_run
    name = "Couple"
    sequence = root / "val" / name
    frames = sorted(str(path) for path in sequence.glob("*.jpg"))
    truth = np.loadtxt(sequence / "groundtruth.txt", delimiter=",")
    boxes, _ = SaltorchTracker("target_aware").track(frames, truth[0])
    code = run_main(["target_aware", f"data.path={sequence}", "tracker.init=groundtruth", f"output.dir={tmp_path}",
                     "output.name=run", "output.video=false", "output.plots=false", "--quiet"])
    assert code == 0
    written = read_groundtruth(tmp_path / "run" / "boxes.txt") + np.array([1, 1, 0, 0])  # back to 1-based
    assert written.shape == boxes.shape
    # boxes.txt holds 6 significant digits; the adapter's boxes are the same track unrounded
    np.testing.assert_allclose(boxes, written, rtol=1e-5, atol=1e-3)
    assert np.abs(boxes[1:] - boxes[0]).max() > 5  # the box moves: the comparison is of a track


def test_adapter_is_built_from_a_name_a_path_or_a_config():
    from saltorch.config import named_configs

    by_path = SaltorchTracker(named_configs()["default"], ["seed=3"])
    assert by_path.name == "default" and by_path.config.seed == 3
    assert by_path.config.tracker.init == "groundtruth" and by_path.is_deterministic
    assert SaltorchTracker(Config(), name="mine").name == "mine"
    with pytest.raises(ConfigError, match="known names: default"):
        SaltorchTracker("no_such_config")


def test_adapter_boxes_come_back_in_the_images_pixels(monkeypatch):
    """A frame twice the working size: the start box is halved on the way in and doubled on the way out,
    with the 1-based origin taken off and put back."""
    rng = np.random.default_rng(0)
    frame = rng.integers(0, 60, (240, 320, 3), dtype=np.uint8)
    frame[101:161, 141:201] = (230, 40, 40)  # a red square: 1-based (142, 102), 60 x 60
    tracker = SaltorchTracker("default", ["data.max_side=160"])
    given = []
    init = tracker.tracker.init
    monkeypatch.setattr(tracker.tracker, "init", lambda frame, box: given.append((frame, box)) or init(frame, box))
    tracker.init(Image.fromarray(frame), [142, 102, 60, 60])
    (working_frame, start), = given
    assert working_frame.shape == (3, 120, 160)
    torch.testing.assert_close(start, torch.tensor([70.5, 50.5, 30.0, 30.0]))
    box = tracker.update(Image.fromarray(frame))
    assert box.shape == (4,) and box.dtype == np.float64
    assert abs(box[0] + box[2] / 2 - 172) < 8 and abs(box[1] + box[3] / 2 - 132) < 8  # the square's centre, 1-based
    with pytest.raises(ValueError, match="expected 320x240"):
        tracker.update(Image.fromarray(frame[:200]))


def _sequence_files(folder: Path, frames: int = 10) -> tuple[list[str], np.ndarray]:
    """A synthetic clip's frames written as PNG files (lossless: every reader decodes the same pixels), and its
    first box as the toolkit gives it (1-based)."""
    clip = SyntheticClip("moving_object", seed=3, frames=frames, size=(120, 160))
    files = []
    for index, frame in enumerate(clip.frames()):
        files.append(str(folder / f"{index + 1:08d}.png"))
        Image.fromarray((frame.permute(1, 2, 0).numpy() * 255).round().astype(np.uint8)).save(files[-1])
    return files, clip.groundtruth[0].numpy().astype(np.float64) + np.array([1, 1, 0, 0])


@pytest.mark.parametrize("config", ["target_aware", "default"])
def test_a_whole_sequence_gives_the_boxes_of_the_toolkits_own_loop(config, tmp_path, monkeypatch):
    # target_aware's maps are made on demand: its sequence is tracked by SalientTracker.run, its images read
    # ahead; default's goes through the toolkit's loop of init and update
    files, box = _sequence_files(tmp_path)
    overrides = ["data.max_side=80"]  # the images twice the frames' size: the boxes scaled both ways
    in_loop, loop_times = Tracker.track(SaltorchTracker(config, overrides), files, box)
    runs = []
    run = SalientTracker.run
    monkeypatch.setattr(SalientTracker, "run", lambda self, *args, **kwargs: runs.append(1) or run(self, *args, **kwargs))
    tracker = SaltorchTracker(config, overrides)
    called = time.perf_counter()
    boxes, times = tracker.track(files, box)
    wall = time.perf_counter() - called
    assert runs == ([1] if config == "target_aware" else [])
    np.testing.assert_array_equal(boxes, in_loop)
    assert boxes.dtype == np.float64 and np.array_equal(boxes[0], box)
    assert times.shape == loop_times.shape == (len(files),) and (times > 0).all() and times.sum() <= wall
    assert np.abs(boxes[1:, :2] - box[:2]).max() > 3  # the box moves: the comparison is of a track
    np.testing.assert_array_equal(tracker.update(Image.open(files[-1])), SaltorchTracker(config, overrides).track(
        [*files, files[-1]], box)[0][-1])  # and the tracker goes on from the sequence's last frame


def test_a_whole_sequence_with_an_image_of_another_size_names_it(tmp_path):
    files, box = _sequence_files(tmp_path, frames=4)
    Image.open(files[2]).resize((80, 60)).save(files[2])
    with pytest.raises(ValueError, match=r"00000003.png: image: expected 160x120 as the sequence's first image, got 80x60"):
        SaltorchTracker("target_aware").track(files, box)


def test_a_whole_sequence_from_a_start_box_off_the_images_names_the_sequence(tmp_path):
    folder = tmp_path / "Basketball" / "img"  # OTB's layout: the frames in the sequence's img/ folder
    folder.mkdir(parents=True)
    files, _ = _sequence_files(folder, frames=3)
    with pytest.raises(BadStartBox, match=r"the start box given for Basketball: .* lies outside the 160x120 frame"):
        SaltorchTracker("target_aware").track(files, [300, 200, 10, 10])


def test_the_extra_declares_what_the_toolkit_imports():
    project = tomllib.loads((Path(__file__).resolve().parents[1] / "pyproject.toml").read_text())["project"]
    extras = project["optional-dependencies"]
    assert {item.split(">")[0].split("=")[0] for item in extras["got10k"]} == {"got10k", "six"}
    assert set(extras["got10k"]) <= set(extras["test"])  # the test extra carries the toolkit: CI runs the above
