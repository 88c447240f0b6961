"""Tests of saltorch.data.clips: folder, glob and video clips, open_clip, and the real shared clips."""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from saltorch.data.clips import FolderClip, GlobClip, VideoClip, natural_sort_key, open_clip
from saltorch.data.groundtruth import read_groundtruth
from saltorch.errors import ClipError
from saltorch.evaluation.experiment import SHARED_DATA



# -- helpers ---------------------------------------------------------------------------------------------
def frame_color(index: int) -> tuple[int, int, int]:
    """A distinct RGB colour per frame index, so frame order and channel order can both be checked."""
    return (10 * index + 5, 200 - 7 * index, 3 * index)


def write_rgb(path: Path, rgb: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    assert cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))


def solid(height: int, width: int, rgb: tuple[int, int, int]) -> np.ndarray:
    frame = np.empty((height, width, 3), dtype=np.uint8)
    frame[:] = rgb
    return frame


def make_folder(
    root: Path, num_frames: int = 3, size: tuple[int, int] = (24, 32), subfolder: str = "img", names=None
) -> Path:
    """A folder of solid PNG frames, frame i coloured :func:`frame_color` (i), lossless."""
    names = names or [f"{i + 1:04d}.png" for i in range(num_frames)]
    for index, name in enumerate(names):
        write_rgb(root / subfolder / name, solid(*size, frame_color(index)))
    return root


def expected_tensor(index: int) -> torch.Tensor:
    return torch.tensor(frame_color(index), dtype=torch.float32) / 255


# -- natural order ---------------------------------------------------------------------------------------
def test_natural_sort_key_orders_numbers_by_value():
    names = ["10.jpg", "2.jpg", "1.jpg", "frame_100.png", "frame_9.png", "a.png"]
    assert sorted(names, key=natural_sort_key) == ["1.jpg", "2.jpg", "10.jpg", "a.png", "frame_9.png", "frame_100.png"]


# -- FolderClip ------------------------------------------------------------------------------------------
def test_folder_clip_rgb_values_and_order(tmp_path):
    make_folder(tmp_path / "seq", num_frames=3)
    clip = FolderClip(tmp_path / "seq")
    assert clip.name == "seq"
    assert len(clip) == 3
    assert clip.native_size == (24, 32)
    assert clip.frame_size == (24, 32)
    assert clip.groundtruth is None
    assert not clip.has_masks and clip.mask(0) is None
    frames = clip.batch()
    assert frames.shape == (3, 3, 24, 32) and frames.dtype == torch.float32
    for index in range(3):
        torch.testing.assert_close(frames[index, :, 5, 7], expected_tensor(index), rtol=0, atol=0)
        assert (frames[index] == frames[index, :, :1, :1]).all()  # solid: every pixel the same


def test_folder_clip_pure_red_is_channel_zero(tmp_path):
    write_rgb(tmp_path / "red" / "img" / "0001.png", solid(8, 8, (255, 0, 0)))
    frame = FolderClip(tmp_path / "red").frame(0)
    assert (frame[0] == 1).all()
    assert (frame[1:] == 0).all()


def test_folder_clip_natural_numeric_order(tmp_path):
    # Frame i is written under a name whose plain string order differs from its numeric order.
    make_folder(tmp_path / "seq", names=["1.png", "2.png", "10.png", "11.png"])
    frames = FolderClip(tmp_path / "seq").batch()
    for index in range(4):
        torch.testing.assert_close(frames[index, :, 0, 0], expected_tensor(index), rtol=0, atol=0)


def test_folder_clip_images_directly_in_folder_and_other_files_ignored(tmp_path):
    make_folder(tmp_path / "flat", num_frames=2, subfolder="")
    (tmp_path / "flat" / "notes.txt").write_text("not a frame")
    (tmp_path / "flat" / "frame.bmp").mkdir()  # a folder with an image extension is no frame either
    (tmp_path / "flat" / "._0001.png").write_bytes(b"macOS resource fork")  # hidden: skipped
    clip = FolderClip(tmp_path / "flat")
    assert len(clip) == 2
    torch.testing.assert_close(clip.frame(1)[:, 0, 0], expected_tensor(1), rtol=0, atol=0)


def test_folder_clip_accepts_jpeg_and_bmp_extensions(tmp_path):
    names = ["0001.JPG", "0002.jpeg", "0003.bmp", "0004.png"]
    make_folder(tmp_path / "seq", names=names)
    clip = FolderClip(tmp_path / "seq")
    assert len(clip) == 4
    # bmp and png are lossless: exact values.
    torch.testing.assert_close(clip.frame(2)[:, 3, 3], expected_tensor(2), rtol=0, atol=0)


def test_folder_clip_reads_groundtruth_zero_based(tmp_path):
    make_folder(tmp_path / "seq", num_frames=3)
    (tmp_path / "seq" / "groundtruth_rect.txt").write_text("1,1,4,5\nNaN,NaN,NaN,NaN\n11,6,8,9\n")
    clip = FolderClip(tmp_path / "seq")
    truth = clip.groundtruth
    assert truth.dtype == torch.float32 and truth.shape == (3, 4)
    torch.testing.assert_close(truth[0], torch.tensor([0.0, 0.0, 4.0, 5.0]))
    assert torch.isnan(truth[1]).all()
    torch.testing.assert_close(truth[2], torch.tensor([10.0, 5.0, 8.0, 9.0]))


def test_folder_clip_groundtruth_file_choice(tmp_path):
    make_folder(tmp_path / "seq", num_frames=2)
    (tmp_path / "seq" / "groundtruth_rect.2.txt").write_text("3,3,2,2\n3,3,2,2\n")
    (tmp_path / "seq" / "groundtruth_rect.1.txt").write_text("2,2,2,2\n2,2,2,2\n")
    # Without groundtruth_rect.txt: the first groundtruth*.txt.
    assert FolderClip(tmp_path / "seq").groundtruth[0, 0] == 1
    # groundtruth_rect.txt wins when present.
    (tmp_path / "seq" / "groundtruth_rect.txt").write_text("1,1,2,2\n1,1,2,2\n")
    assert FolderClip(tmp_path / "seq").groundtruth[0, 0] == 0
    # An explicit file wins over both.
    other = tmp_path / "other.txt"
    other.write_text("5,5,2,2\n5,5,2,2\n")
    assert FolderClip(tmp_path / "seq", groundtruth=other).groundtruth[0, 0] == 4


def test_boxes_go_back_to_the_original_pixels_in_one_place(tmp_path):
    make_folder(tmp_path / "seq", num_frames=2, size=(33, 100))
    (tmp_path / "seq" / "groundtruth_rect.txt").write_text("11,4,20,10\n1.5,2,30,7\n")
    native = read_groundtruth(tmp_path / "seq" / "groundtruth_rect.txt")
    clip = FolderClip(tmp_path / "seq", max_side=50)  # factors 0.5 and 16 / 33
    assert clip.native_groundtruth.dtype == torch.float64
    assert torch.equal(clip.native_groundtruth, torch.from_numpy(native))  # the file's boxes, no round trip
    back = clip.to_native(clip.groundtruth)
    assert back.dtype == torch.float64 and back.shape == (2, 4)
    torch.testing.assert_close(back, torch.from_numpy(native), rtol=0, atol=1e-5)  # float32 working boxes
    per_object = clip.to_native(torch.ones(3, 2, 4))  # any leading shape, e.g. (T, K, 4)
    assert per_object[0, 0].tolist() == [2.0, 33 / 16, 2.0, 33 / 16]
    assert FolderClip(tmp_path / "seq").to_native(clip.groundtruth).dtype == torch.float64
    make_folder(tmp_path / "bare", num_frames=2)
    assert FolderClip(tmp_path / "bare").native_groundtruth is None


def test_folder_clip_max_side_scales_frames_and_boxes_exactly(tmp_path):
    # 100 x 33 capped at 50: 50 x 16 (round(16.5) = 16), so the two factors differ.
    make_folder(tmp_path / "seq", num_frames=2, size=(33, 100))
    (tmp_path / "seq" / "groundtruth_rect.txt").write_text("11,4,20,10\n1.5,2,30,7\n")
    native = read_groundtruth(tmp_path / "seq" / "groundtruth_rect.txt")
    clip = FolderClip(tmp_path / "seq", max_side=50)
    assert clip.native_size == (33, 100)
    assert clip.frame_size == (16, 50)
    sx, sy = clip.scale
    assert (sx, sy) == (0.5, 16 / 33)
    expected = torch.from_numpy((native * np.array([sx, sy, sx, sy])).astype(np.float32))
    torch.testing.assert_close(clip.groundtruth, expected, rtol=0, atol=0)
    torch.testing.assert_close(clip.groundtruth[0], torch.tensor([5.0, 3 * 16 / 33, 10.0, 10 * 16 / 33]))
    frames = clip.batch()
    assert frames.shape == (2, 3, 16, 50)
    # Area resizing of a solid frame keeps its colour.
    torch.testing.assert_close(frames[1, :, 8, 25], expected_tensor(1), rtol=0, atol=1 / 255)


def test_folder_clip_streaming_equals_batch(tmp_path):
    make_folder(tmp_path / "seq", num_frames=5)
    clip = FolderClip(tmp_path / "seq", max_side=16)
    whole = clip.batch()
    torch.testing.assert_close(torch.stack(list(clip.frames())), whole, rtol=0, atol=0)
    torch.testing.assert_close(torch.cat(list(clip.batches(2))), whole, rtol=0, atol=0)
    torch.testing.assert_close(clip.batch(1, 4), whole[1:4], rtol=0, atol=0)
    torch.testing.assert_close(clip.frame(4), whole[4], rtol=0, atol=0)


def test_folder_clip_decodes_lazily_and_names_bad_frames(tmp_path):
    make_folder(tmp_path / "seq", num_frames=4)
    broken = tmp_path / "seq" / "img" / "0003.png"
    broken.write_bytes(b"not a png")
    clip = FolderClip(tmp_path / "seq")  # only the first frame is decoded at construction
    assert len(clip) == 4
    torch.testing.assert_close(clip.batch(0, 2)[1, :, 0, 0], expected_tensor(1), rtol=0, atol=0)
    with pytest.raises(ClipError, match=r"0003\.png: image does not decode"):
        clip.batch()


def test_folder_clip_frame_of_other_size_is_named(tmp_path):
    make_folder(tmp_path / "seq", num_frames=3)
    write_rgb(tmp_path / "seq" / "img" / "0002.png", solid(10, 10, (1, 2, 3)))
    clip = FolderClip(tmp_path / "seq")
    with pytest.raises(ClipError, match=r"0002\.png: frame is 10x10, but the clip's first frame 0001\.png is 32x24"):
        clip.batch()


def test_folder_clip_first_frame_that_does_not_decode(tmp_path):
    (tmp_path / "seq" / "img").mkdir(parents=True)
    (tmp_path / "seq" / "img" / "0001.jpg").write_bytes(b"")
    with pytest.raises(ClipError, match=r"0001\.jpg: image does not decode"):
        FolderClip(tmp_path / "seq")


def test_folder_clip_groundtruth_line_count_must_match(tmp_path):
    make_folder(tmp_path / "seq", num_frames=3)
    (tmp_path / "seq" / "groundtruth_rect.txt").write_text("1,1,2,2\n" * 4)
    with pytest.raises(ClipError, match=r"groundtruth_rect\.txt: 4 boxes for 3 frames"):
        FolderClip(tmp_path / "seq")


def test_folder_clip_box_outside_frame(tmp_path):
    make_folder(tmp_path / "seq", num_frames=3)  # 32 x 24
    (tmp_path / "seq" / "groundtruth_rect.txt").write_text("1,1,2,2\n30,20,10,10\n40,1,2,2\n")
    with pytest.raises(ClipError, match=r"groundtruth_rect\.txt line 3: .*outside the 32x24 frame"):
        FolderClip(tmp_path / "seq")


def test_folder_clip_malformed_groundtruth_propagates(tmp_path):
    make_folder(tmp_path / "seq", num_frames=2)
    (tmp_path / "seq" / "groundtruth_rect.txt").write_text("1,1,2,2\n1;1;2;2\n")
    with pytest.raises(ClipError, match=r"groundtruth_rect\.txt line 2: expected 4 numbers"):
        FolderClip(tmp_path / "seq")


def test_folder_clip_missing_explicit_groundtruth(tmp_path):
    make_folder(tmp_path / "seq", num_frames=2)
    with pytest.raises(ClipError, match=r"absent\.txt: ground-truth file does not exist"):
        FolderClip(tmp_path / "seq", groundtruth=tmp_path / "absent.txt")


def test_folder_clip_masks(tmp_path):
    make_folder(tmp_path / "seq", num_frames=2, size=(20, 40))
    (tmp_path / "seq" / "masks").mkdir()
    for index in range(2):
        mask = np.zeros((20, 40), dtype=np.uint8)
        mask[2 + index : 10, 4:30] = 255
        assert cv2.imwrite(str(tmp_path / "seq" / "masks" / f"{index + 1:04d}.png"), mask)
    clip = FolderClip(tmp_path / "seq")
    assert clip.has_masks
    mask = clip.mask(1)
    assert mask.dtype == torch.bool and mask.shape == (1, 20, 40)
    expected = torch.zeros(1, 20, 40, dtype=torch.bool)
    expected[0, 3:10, 4:30] = True
    assert torch.equal(mask, expected)
    # Resized with the frames: 40 x 20 -> 20 x 10, nearest neighbour.
    small = FolderClip(tmp_path / "seq", max_side=20).mask(0)
    assert small.shape == (1, 10, 20)
    assert small[0, 3, 5] and not small[0, 0, 0] and not small[0, 9, 19]


@pytest.fixture
def masks_folder(tmp_path) -> Path:
    (tmp_path / "seq" / "masks").mkdir(parents=True)
    return make_folder(tmp_path / "seq", num_frames=2, size=(20, 40))


def test_folder_clip_mask_of_wrong_size_is_named(masks_folder):
    cv2.imwrite(str(masks_folder / "masks" / "0001.png"), np.zeros((10, 10), dtype=np.uint8))
    clip = FolderClip(masks_folder)
    with pytest.raises(ClipError, match=r"0001\.png: mask is 10x10, but the frames are 40x20"):
        clip.mask(0)


def test_folder_clip_missing_mask_is_named(masks_folder):
    cv2.imwrite(str(masks_folder / "masks" / "0001.png"), np.zeros((20, 40), dtype=np.uint8))
    clip = FolderClip(masks_folder)
    assert not clip.mask(0).any()
    with pytest.raises(ClipError, match=r"masks: no mask for frame 1 \(0002\.png\)"):
        clip.mask(1)


def test_folder_clip_empty_and_missing_folders(tmp_path):
    (tmp_path / "empty" / "img").mkdir(parents=True)
    with pytest.raises(ClipError, match=r"no images in .*empty"):
        FolderClip(tmp_path / "empty")
    with pytest.raises(ClipError, match=r"nowhere does not exist"):
        FolderClip(tmp_path / "nowhere")


# -- GlobClip --------------------------------------------------------------------------------------------
def test_glob_clip(tmp_path):
    make_folder(tmp_path / "walk", names=["f1.png", "f2.png", "f10.png"], subfolder="")
    (tmp_path / "walk" / "f3.txt").write_text("not an image")
    clip = GlobClip(str(tmp_path / "walk" / "f*"))
    assert clip.name == "walk"
    assert len(clip) == 3
    frames = clip.batch()
    for index in range(3):
        torch.testing.assert_close(frames[index, :, 0, 0], expected_tensor(index), rtol=0, atol=0)


def test_glob_clip_in_otb_img_folder_is_named_after_the_sequence(tmp_path):
    make_folder(tmp_path / "Couple", num_frames=2)
    truth = tmp_path / "gt.txt"
    truth.write_text("2,3,4,5\n2,3,4,5\n")
    clip = GlobClip(str(tmp_path / "Couple" / "img" / "*.png"), groundtruth=truth)
    assert clip.name == "Couple"
    torch.testing.assert_close(clip.groundtruth[0], torch.tensor([1.0, 2.0, 4.0, 5.0]))


def test_glob_clip_without_match_names_pattern(tmp_path):
    with pytest.raises(ClipError, match=r"nothing-\*\.png' matches no images"):
        GlobClip(str(tmp_path / "nothing-*.png"))


def test_glob_clip_line_count_must_match(tmp_path):
    make_folder(tmp_path / "seq", num_frames=2)
    truth = tmp_path / "gt.txt"
    truth.write_text("1,1,2,2\n")
    with pytest.raises(ClipError, match=r"gt\.txt: 1 box for 2 frames \(only the first frame's, as in a test split"):
        GlobClip(str(tmp_path / "seq" / "img" / "*.png"), groundtruth=truth)
    truth.write_text("1,1,2,2\n" * 3)
    with pytest.raises(ClipError, match=r"gt\.txt: 3 boxes for 2 frames"):
        GlobClip(str(tmp_path / "seq" / "img" / "*.png"), groundtruth=truth)


# -- VideoClip -------------------------------------------------------------------------------------------
VIDEO_SIZE = (48, 64)  # (H, W), multiples of 16 so the encoder does not pad
RED, BLUE = (220, 20, 20), (20, 20, 220)


@pytest.fixture
def video(tmp_path) -> Path:
    """12 frames at 10 fps: 6 red then 6 blue, mpeg-4 in mp4."""
    path = tmp_path / "drive.mp4"
    height, width = VIDEO_SIZE
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 10.0, (width, height))
    assert writer.isOpened(), "this OpenCV build cannot write mp4v"
    for index in range(12):
        writer.write(cv2.cvtColor(solid(height, width, RED if index < 6 else BLUE), cv2.COLOR_RGB2BGR))
    writer.release()
    return path


def test_video_clip_count_size_fps_and_color(video):
    clip = VideoClip(video)
    assert clip.name == "drive"
    assert len(clip) == 12
    assert clip.native_size == VIDEO_SIZE
    assert clip.fps == pytest.approx(10.0)
    frames = clip.batch()
    assert frames.shape == (12, 3, *VIDEO_SIZE)
    # Lossy compression: colours only approximately, but clearly red first and blue later (RGB order).
    center = frames[:, :, 24, 32]
    torch.testing.assert_close(center[0], torch.tensor(RED) / 255, rtol=0, atol=0.08)
    torch.testing.assert_close(center[11], torch.tensor(BLUE) / 255, rtol=0, atol=0.08)
    assert (center[:5, 0] > 0.7).all() and (center[:5, 2] < 0.3).all()
    assert (center[7:, 2] > 0.7).all() and (center[7:, 0] < 0.3).all()


def test_video_clip_ranges_in_any_order_match_the_whole(video):
    clip = VideoClip(video)
    whole = clip.batch()
    # Forward continuation, a jump back (reopens), a jump ahead, single frames, and batches.
    for start, stop in [(3, 5), (5, 9), (0, 2), (10, 12), (4, 4)]:
        torch.testing.assert_close(clip.batch(start, stop), whole[start:stop], rtol=0, atol=0)
    torch.testing.assert_close(clip.frame(7), whole[7], rtol=0, atol=0)
    torch.testing.assert_close(clip.frame(2), whole[2], rtol=0, atol=0)
    torch.testing.assert_close(torch.cat(list(clip.batches(5))), whole, rtol=0, atol=0)
    torch.testing.assert_close(torch.stack(list(clip.frames())), whole, rtol=0, atol=0)
    # Two interleaved streams do not disturb each other.
    first, second = clip.frames(0, 6), clip.frames(6, 12)
    for index in range(6):
        torch.testing.assert_close(next(first), whole[index], rtol=0, atol=0)
        torch.testing.assert_close(next(second), whole[6 + index], rtol=0, atol=0)
    clip.close()
    torch.testing.assert_close(clip.frame(11), whole[11], rtol=0, atol=0)


def test_video_clip_pickles_and_resizes(video, tmp_path):
    truth = tmp_path / "drive.txt"
    truth.write_text("".join(f"{i + 1},2,10,20\n" for i in range(12)))
    clip = VideoClip(video, max_side=32, groundtruth=truth)
    clip.frame(0)  # leaves a capture open, which must not go into the pickle
    copy = pickle.loads(pickle.dumps(clip))
    assert len(copy) == 12 and copy.frame_size == (24, 32)
    torch.testing.assert_close(copy.batch(), clip.batch(), rtol=0, atol=0)
    torch.testing.assert_close(clip.groundtruth[3], torch.tensor([1.5, 0.5, 5.0, 10.0]))


def test_video_clip_line_count_must_match(video, tmp_path):
    truth = tmp_path / "drive.txt"
    truth.write_text("1,1,2,2\n" * 14)
    with pytest.raises(ClipError, match=r"drive\.txt: 14 boxes for 12 frames"):
        VideoClip(video, groundtruth=truth)


def test_video_clip_that_does_not_decode(tmp_path):
    fake = tmp_path / "x.mp4"
    fake.write_text("this is not a video\n")
    with pytest.raises(ClipError, match=r"x\.mp4: video does not decode"):
        VideoClip(fake)
    with pytest.raises(ClipError, match=r"missing\.mp4 does not exist"):
        VideoClip(tmp_path / "missing.mp4")


# -- open_clip -------------------------------------------------------------------------------------------
def test_open_clip_dispatch(tmp_path, video):
    make_folder(tmp_path / "seq", num_frames=2)
    assert type(open_clip(str(tmp_path / "seq"))) is FolderClip
    assert type(open_clip(tmp_path / "seq")) is FolderClip
    assert type(open_clip(str(tmp_path / "seq" / "img" / "*.png"))) is GlobClip
    assert type(open_clip(str(tmp_path / "seq" / "img" / "000[12].png"))) is GlobClip
    assert type(open_clip(str(video))) is VideoClip
    clip = open_clip(str(tmp_path / "seq"), max_side=16)
    assert clip.frame_size == (12, 16)


def test_open_clip_prefers_an_existing_path_over_a_pattern(tmp_path):
    make_folder(tmp_path / "seq[1]", num_frames=2)
    clip = open_clip(str(tmp_path / "seq[1]"))
    assert type(clip) is FolderClip and clip.name == "seq[1]"


def test_open_clip_passes_groundtruth(tmp_path, video):
    truth = tmp_path / "drive.txt"
    truth.write_text("1,1,2,2\n" * 12)
    assert open_clip(str(video), groundtruth=str(truth)).groundtruth.shape == (12, 4)


def test_open_clip_errors(tmp_path):
    with pytest.raises(ClipError, match=r"nowhere does not exist"):
        open_clip(str(tmp_path / "nowhere"))
    with pytest.raises(ClipError, match=r"nowhere\.mp4 does not exist"):
        open_clip(str(tmp_path / "nowhere.mp4"))
    (tmp_path / "empty").mkdir()
    with pytest.raises(ClipError, match=r"no images in .*empty"):
        open_clip(str(tmp_path / "empty"))
    (tmp_path / "notes.txt").write_text("hello")
    with pytest.raises(ClipError, match=r"notes\.txt: cannot open a \.txt file as a clip; accepted .*\.mp4.*\.jpg"):
        open_clip(str(tmp_path / "notes.txt"))
    with pytest.raises(ClipError, match=r"matches no images"):
        open_clip(str(tmp_path / "*.png"))


# -- real clips under ../shared/data ---------------------------------------------------------------------
def real_clip_folders() -> list[Path]:
    folders = []
    for kind in ("tracking", "vos"):
        if (SHARED_DATA / kind).is_dir():
            folders += sorted(p for p in (SHARED_DATA / kind).iterdir() if (p / "meta.json").is_file())
    return folders


def require_shared_data() -> None:
    if not real_clip_folders():
        pytest.skip("../shared/data not found: real-clip tests need the shared data beside the repo")


@pytest.mark.parametrize(
    "folder",
    real_clip_folders() or [pytest.param(None, id="absent")],
    ids=lambda folder: f"{folder.parent.name}/{folder.name}" if isinstance(folder, Path) else "absent",
)
def test_real_clip(folder):
    require_shared_data()
    meta = json.loads((folder / "meta.json").read_text())
    clip = open_clip(str(folder))
    assert type(clip) is FolderClip
    assert clip.name == folder.name
    truth = clip.groundtruth
    lines = [line for line in (folder / "groundtruth_rect.txt").read_text().splitlines() if line.strip()]
    assert len(clip) == len(lines) == truth.shape[0] == meta["num_frames"]
    width, height = meta["frame_size"]
    assert clip.native_size == (height, width)
    # A few frames only (first, last): keeps the whole set fast.
    first, last = clip.frame(0), clip.frame(len(clip) - 1)
    assert first.shape == last.shape == (3, height, width)
    assert 0 <= first.min() and first.max() <= 1 and first.std() > 0.01  # a real picture, not a blank
    assert clip.has_masks == (folder.parent.name == "vos")
    if clip.has_masks:
        mask = clip.mask(0)
        assert mask.shape == (1, height, width) and mask.any()


def test_real_uav_car14_keeps_absent_rows():
    require_shared_data()
    truth = open_clip(str(SHARED_DATA / "tracking" / "uav_car14")).groundtruth
    absent = torch.isnan(truth).any(dim=1)
    assert int(absent.sum()) == 25
    assert torch.isnan(truth[absent]).all()  # absent rows are NaN in all four numbers
    assert not torch.isnan(truth[~absent]).any()


def test_real_couple_first_box_is_zero_based():
    require_shared_data()
    clip = open_clip(str(SHARED_DATA / "tracking" / "Couple"))
    assert clip.groundtruth[0].tolist() == [50.0, 46.0, 25.0, 62.0]  # file: 51,47,25,62


def test_real_couple_max_side_scales_boxes():
    require_shared_data()
    clip = open_clip(str(SHARED_DATA / "tracking" / "Couple"), max_side=160)  # 320 x 240 -> 160 x 120
    assert clip.frame_size == (120, 160)
    assert clip.frame(0).shape == (3, 120, 160)
    assert clip.groundtruth[0].tolist() == [25.0, 23.0, 12.5, 31.0]


def test_real_dog_mask_box_matches_groundtruth():
    require_shared_data()
    clip = open_clip(str(SHARED_DATA / "vos" / "dog"))
    mask = clip.mask(0)[0]
    rows, cols = torch.nonzero(mask, as_tuple=True)
    tight = torch.stack(
        [cols.min(), rows.min(), cols.max() - cols.min() + 1, rows.max() - rows.min() + 1]
    ).float()
    torch.testing.assert_close(tight, clip.groundtruth[0], rtol=0, atol=1.0)
