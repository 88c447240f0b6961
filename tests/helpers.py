"""Helpers shared by the tests: loading an experiment script, tiny OTB clip folders, a camera zoom, and two user
trackers.

The trackers are what a researcher would write outside saltorch: plain classes that follow
:class:`saltorch.tracking.protocol.Tracker`, named on the command line as ``helpers:HoldFirstBox`` (this folder is on
the test session's ``sys.path``).
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import cv2
import numpy as np
import torch

from saltorch.tracking.protocol import StartBoxRequired, TrackStep

REPO = Path(__file__).resolve().parents[1]


def zoomed(frame: torch.Tensor, center: tuple[float, float], zoom: float) -> torch.Tensor:
    """The whole frame ``(1, C, H, W)`` magnified by ``zoom`` about ``center`` (a camera zoom: the target and its
    surround), by OpenCV's bilinear warp, the border replicated."""
    cx, cy = center
    # OpenCV's coordinates put pixel x's centre at x, ours at x + 0.5: the fixed point is centre - 0.5 there
    matrix = np.array([[zoom, 0, (1 - zoom) * (cx - 0.5)], [0, zoom, (1 - zoom) * (cy - 0.5)]])
    image = frame[0].permute(1, 2, 0).numpy()
    warped = cv2.warpAffine(image, matrix, (frame.shape[-1], frame.shape[-2]), flags=cv2.INTER_LINEAR,
                            borderMode=cv2.BORDER_REPLICATE)
    return torch.from_numpy(warped).permute(2, 0, 1)[None].contiguous()


def load_script(name: str):
    """``experiments/<name>.py`` as a module (its ``main`` can then be called with an argv list)."""
    spec = importlib.util.spec_from_file_location(name, REPO / "experiments" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # what a dataclass of the script looks itself up in
    spec.loader.exec_module(module)
    return module


def one_error_line(capsys) -> str:
    """What a script printed to stderr, checked to be one line in saltorch's form (``saltorch: error: ...``)."""
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("saltorch: error: "), lines
    return lines[0]


def write_boxes(path: Path, boxes) -> Path:
    """Write ``boxes`` (rows of ``x, y, w, h``) to ``path`` as an OTB box file (1-based pixels, one per line),
    its folders made."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("".join(",".join(f"{v:g}" for v in box) + "\n" for box in boxes))
    return path


def write_square_clips(root: Path, squares: list[tuple[tuple[int, int, int], int, int]], frames: int,
                       size: tuple[int, int], side: int, speed: int) -> Path:
    """One OTB folder ``clip<k>`` per ``(BGR colour, x0, y0)`` of ``squares``: a ``side`` px square moving
    ``speed`` px right per frame over blurred grey noise of ``size`` (H, W), PNG frames and 1-based boxes."""
    rng = np.random.default_rng(0)
    height, width = size
    for k, (color, x0, y0) in enumerate(squares):
        folder = root / f"clip{k}"
        (folder / "img").mkdir(parents=True)
        lines = []
        for i in range(frames):
            gray = cv2.GaussianBlur(rng.integers(90, 150, (height, width, 1)).astype(np.uint8), (0, 0), 2)
            image = np.repeat(gray[..., None], 3, axis=2)
            x, y = x0 + speed * i, y0
            image[y : y + side, x : x + side] = color
            cv2.imwrite(str(folder / "img" / f"{i + 1:04d}.png"), image)
            lines.append(f"{x + 1},{y + 1},{side},{side}")
        (folder / "groundtruth_rect.txt").write_text("\n".join(lines) + "\n")
    return root


class HoldFirstBox:
    """A user's tracker with ``init`` and ``step`` only: it reports its start box on every frame."""

    def init(self, frame: torch.Tensor, box: torch.Tensor | None = None) -> TrackStep:
        if box is None:
            raise StartBoxRequired("HoldFirstBox needs a start box")
        self.box = torch.as_tensor(box, dtype=torch.float32).clone()
        return TrackStep(self.box, 1.0, "tracking")

    def step(self, frame: torch.Tensor) -> TrackStep:
        return TrackStep(self.box, 1.0, "tracking")


class ConstantVelocity(HoldFirstBox):
    """A user's tracker built with the config (its first parameter is named ``config``): the box moves
    ``velocity`` px right per frame; ``config.seed`` is kept to show that it was given the resolved config."""

    def __init__(self, config, velocity: float = 1.0) -> None:
        self.seed, self.velocity = config.seed, velocity

    def step(self, frame: torch.Tensor) -> TrackStep:
        self.box = self.box + torch.tensor([self.velocity, 0.0, 0.0, 0.0])
        return TrackStep(self.box, 1.0, "tracking")


class NoStep:
    """Not a tracker: it has ``init`` but no ``step``."""

    def init(self, frame, box=None):
        return TrackStep(torch.zeros(4), 0.0, "tracking")


class SlowHold(HoldFirstBox):
    """A user's tracker that takes ``SLOW_SECONDS`` per frame (for time limits and signals)."""

    SLOW_SECONDS = 0.3

    def step(self, frame: torch.Tensor) -> TrackStep:
        import time

        time.sleep(self.SLOW_SECONDS)
        return TrackStep(self.box, 1.0, "tracking")


class Hangs(HoldFirstBox):
    """A user's tracker stuck in its first step, as OpenCV's MIL is on a tiny box (a C-level wait that no
    Python signal handler interrupts: only ending its process stops it)."""

    def step(self, frame: torch.Tensor) -> TrackStep:
        import threading

        threading.Event().wait()
        return TrackStep(self.box, 1.0, "tracking")
