"""--show on a live run (issue 13, item 16): one line and exit 2 where no window can open (the headless OpenCV, no
display, no live source); a window of each frame and its boxes where one can, q ending the run."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

import saltorch.run as run
from saltorch.evaluation.viz import PREDICTION_COLOR
from test_run import DEFAULT, TRUTH, moving_frames, write_video


def args(tmp_path, *extra):
    video = write_video(tmp_path / "live.avi", moving_frames(6))
    return [DEFAULT, "--quiet", "--source", str(video), "--init-box", TRUTH[0], "data.max_side=64",
            "output.video=false", "output.plots=false", f"output.dir={tmp_path / 'out'}", *extra]


def one_error_line(capsys) -> str:
    err = capsys.readouterr().err
    assert err.startswith("saltorch: error: --show: ") and err.count("\n") == 1, err
    return err


def test_this_opencv_is_the_headless_build():
    # the project installs opencv-contrib-python-headless: no window back end, so --show says so
    assert "NONE" in [line.split(":", 1)[1].strip() for line in cv2.getBuildInformation().splitlines()
                      if line.strip().startswith("GUI:")]
    assert run.display_problem().startswith("--show: this OpenCV has no window support (GUI: NONE")


def test_show_without_window_support_is_one_line_and_exit_2(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(cv2, "getBuildInformation", lambda: "  Video I/O:\n  GUI:                           NONE\n")
    assert run.main(args(tmp_path, "--show")) == 2
    assert "this OpenCV has no window support" in one_error_line(capsys)
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())  # before any frame


def test_show_without_a_display_is_one_line(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(cv2, "getBuildInformation", lambda: "  GUI:                           GTK3\n")
    monkeypatch.setattr(run.sys, "platform", "linux")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert run.main(args(tmp_path, "--show")) == 2
    assert "no display to open a window on (neither DISPLAY nor WAYLAND_DISPLAY is set)" in one_error_line(capsys)


def test_show_needs_a_live_source(tmp_path, capsys):
    assert run.main([DEFAULT, "--quiet", "--show", "data.synthetic.frames=3", f"output.dir={tmp_path}"]) == 2
    assert "--show: shows a live run (--source)" in one_error_line(capsys)


def test_the_window_shows_each_frame_with_its_box_and_q_ends_the_run(tmp_path, monkeypatch):
    shown, keys = [], iter([-1, -1, ord("q")])
    monkeypatch.setattr(run, "display_problem", lambda: None)
    monkeypatch.setattr(cv2, "imshow", lambda name, image: shown.append(image.copy()))
    monkeypatch.setattr(cv2, "waitKey", lambda delay: next(keys))
    closed = []
    monkeypatch.setattr(cv2, "destroyWindow", lambda name: closed.append(name))
    assert run.main(args(tmp_path, "--show")) == 0
    boxes = np.loadtxt(tmp_path / "out" / "default-stream-live" / "boxes.txt", delimiter=",")
    assert boxes.shape == (3, 4)  # q after the third frame: the run ends there, keeping what was tracked
    assert len(shown) == 3 and closed == [run._Window.NAME]
    assert all(image.shape == (96, 128, 3) for image in shown)  # the original frames, not the 64 px working ones
    x, y = int(round(boxes[0][0] - 1)), int(round(boxes[0][1] - 1))  # the box's top-left corner, 0-based
    assert tuple(shown[0][y + 10, x]) == PREDICTION_COLOR[::-1]  # its left edge, in BGR
