"""Pinned tracks: the boxes of the default config (and of the attention paths) must not move by one bit.

Refactors of the tracker, the particle score or the attention policy keep every method's results exactly;
these pins were recorded before such a refactor and catch any change to the numbers. When a change is *meant*
to move the tracks (a new default, a fixed bug), regenerate them and say so in the commit:

    python tests/test_pinned_tracks.py          # rewrites tests/data/pinned_tracks.json

Cases: the default config on the first frames of every dev clip under ``../shared/data/tracking`` (skipped
where the data is absent), and synthetic clips that take the attention paths (a loss and a re-detection,
``attention.shift: filter``, several objects) and the other score forms and estimators.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest
import torch

from saltorch.experiment import TRACKING_CLIPS
from saltorch.config import load_config
from saltorch.data import load_clip
from saltorch.tracker import SalientTracker

PINS = Path(__file__).resolve().parent / "data" / "pinned_tracks.json"
TRACKING = TRACKING_CLIPS
CLIP_FRAMES = 30  # of each dev clip: every phase of the default config's start, 21 clips in about a minute

SYNTHETIC = {
    "attention_shift": ["data.synthetic.scenario=attention_shift"],
    "attention_shift_filter": ["data.synthetic.scenario=attention_shift", "attention.shift=filter"],
    "multi_object": ["data.synthetic.scenario=multi_object", "tracker.objects=2", "data.synthetic.frames=40"],
    "moving_object_product": [
        "likelihood.form=product", "tracker.estimate=best", "tracker.resample=residual", "tracker.ess_fraction=0.5",
        "data.synthetic.frames=30",
    ],
    "camera_pan_groundtruth": [
        "data.synthetic.scenario=camera_pan", "tracker.init=groundtruth", "likelihood.edges=canny",
        "detection.solver=mean_field", "data.synthetic.frames=30",
    ],
}


def dev_clips() -> list[str]:
    return sorted(p.name for p in TRACKING.iterdir() if (p / "groundtruth_rect.txt").is_file()) if TRACKING.is_dir() else []


def case_overrides(name: str) -> list[str]:
    if name in SYNTHETIC:
        return SYNTHETIC[name]
    return [f"data.path={TRACKING / name}", f"data.max_frames={CLIP_FRAMES}"]


def track(overrides: list[str]) -> dict:
    config = load_config(None, overrides)
    result = SalientTracker(config).run(load_clip(config.data, config.seed))
    return {
        # float.hex: exact, so a change in the last bit shows
        "boxes": [[float(v).hex() for v in box] for box in result.object_boxes.reshape(len(result.phases), -1).tolist()],
        "phases": [list(p) for p in result.object_phases],
        "events": [[e["frame"], e["event"], e["object"]] for e in result.events],
    }


def _pins() -> dict:
    if not PINS.is_file():
        pytest.fail(f"{PINS} is missing: run python tests/test_pinned_tracks.py")
    return json.loads(PINS.read_text())


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(SYNTHETIC))
def test_synthetic_tracks_are_pinned(name):
    assert track(case_overrides(name)) == _pins()[name]


@pytest.mark.slow
@pytest.mark.parametrize("name", dev_clips() or ["(no dev clips)"])
def test_default_config_tracks_on_dev_clips_are_pinned(name):
    if not dev_clips():
        pytest.skip("../shared/data/tracking not found: the dev-clip pins need the shared data beside the repo")
    pins = _pins()
    assert name in pins, f"no pin for {name}: run python tests/test_pinned_tracks.py"
    assert track(case_overrides(name)) == pins[name]


if __name__ == "__main__":
    names = sorted(SYNTHETIC) + dev_clips()
    pins = {}
    for name in names:
        pins[name] = track(case_overrides(name))
        print(name, len(pins[name]["phases"]), "frames", file=sys.stderr)
    PINS.parent.mkdir(exist_ok=True)
    PINS.write_text(json.dumps(pins, indent=0) + "\n")
