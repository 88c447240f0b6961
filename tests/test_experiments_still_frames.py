"""experiments/still_frames.py: a tracker's box on a still or whole-pixel-moved frame, checked by hand."""

from __future__ import annotations

import numpy as np
import pytest

from helpers import load_script, one_error_line, write_square_clips


def test_moved_frame_rolls_the_frame_and_moves_the_truth_by_whole_pixels():
    script = load_script("still_frames")
    frame = np.zeros((5, 6, 3), dtype=np.uint8)
    frame[1, 4] = 255  # the marker at (x, y) = (4, 1)
    clip = script.MovedFrame(frame, np.array([3.0, 0.0, 2.0, 2.0]), (2, 1), 3)
    frames = list(clip._read(0, 3))
    # frame t: the marker at (4 + 2t, 1 + t), wrapping round: (4, 1), (0, 2), (2, 3)
    assert [tuple(int(v) for v in np.argwhere(f[..., 0])[0][::-1]) for f in frames] == [(4, 1), (0, 2), (2, 3)]
    assert clip.native_groundtruth.tolist() == [[3, 0, 2, 2], [5, 1, 2, 2], [7, 2, 2, 2]]
    assert len(clip) == 3 and clip.frame_size == (5, 6)


def test_centre_offsets_and_rms_by_hand():
    script = load_script("still_frames")
    truth = np.array([[0.0, 0.0, 4.0, 2.0]] * 3)
    track = np.array([[5.0, 5.0, 4.0, 2.0], [3.0, 4.0, 4.0, 2.0], [-1.0, 0.0, 2.0, 2.0]])
    offsets = script.centre_offsets(track, truth)  # the true centre (2, 1); the boxes' (7, 6), (5, 5), (0, 1)
    assert offsets.tolist() == [[5, 5], [3, 4], [-2, 0]]
    assert script.rms(offsets) == pytest.approx(np.sqrt((25 + 4) / 2))  # the first frame (the start) left out


@pytest.fixture
def clips(tmp_path):
    # a 16 px red square on grey noise; only its first frame is read
    return write_square_clips(tmp_path / "clips", [((40, 40, 200), 40, 30)], frames=2, size=(96, 128), side=16,
                              speed=0)


def test_more_particles_move_the_box_on_a_still_frame_less(clips, tmp_path, capsys):
    # the particle filter's Monte Carlo error falls as one over the root of the particles: 20 against 2000
    script = load_script("still_frames")
    out = tmp_path / "table.md"
    assert script.main(["--clips", str(clips), "--frames", "8", "--particles", "20,2000", "--out", str(out),
                        "threads=1"]) == 0
    table = capsys.readouterr().out
    assert table == out.read_text()
    row = next(line for line in table.splitlines() if line.startswith("| clip0 |"))
    few, many = (float(cell) for cell in row.split("|")[2:4])
    assert few > 0 and many < few / 2, table
    assert table.splitlines()[-1] == f"| **median** | **{few:.2f}** | **{many:.2f}** | |"


@pytest.mark.parametrize("arguments, message", [
    (["--step", "1.5,0"], "--step: expected two whole pixels x,y, got '1.5,0'"),
    (["--particles", "0"], "--particles: expected counts of at least 1, got '0'"),
])
def test_bad_option_values_get_argparses_line_and_exit_2(clips, capsys, arguments, message):
    script = load_script("still_frames")
    with pytest.raises(SystemExit) as exit_:
        script.main(["--clips", str(clips), *arguments])
    assert exit_.value.code == 2
    assert message in capsys.readouterr().err


@pytest.mark.parametrize("arguments, message", [
    (["--names", "nowhere"], "--names: no clip nowhere in"),
    (["--frames", "1"], "--frames: got 1, allowed: an integer >= 2"),
    (["tracker.particle=3"], "tracker.particle"),
])
def test_bad_input_is_named_in_one_line_and_exit_2(clips, capsys, arguments, message):
    script = load_script("still_frames")
    assert script.main(["--clips", str(clips), *arguments]) == 2
    assert message in one_error_line(capsys)
