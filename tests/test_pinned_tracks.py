"""Pinned tracks: the boxes of the default config (and of the attention paths) must not move by one bit.

Refactors of the tracker, the particle score or the attention policy keep every method's results exactly;
these pins were recorded before such a refactor and catch any change to the numbers. When a change is *meant*
to move the tracks (a new default, a fixed bug), regenerate them and say so in the commit:

    python tests/test_pinned_tracks.py          # rewrites tests/data/pinned_tracks.json

The last bits of float32 results depend on the machine (its CPU's kernels and the installed libraries'
versions; a particle filter's resampling turns one bit into a different track within frames), so the file
keeps one set of pins per environment they were recorded in, and a track passes when it equals one of them
exactly. On a new kind of machine, record its set from a commit whose tracks are known good (one whose CI
passed on the recorded machines): ``python tests/test_pinned_tracks.py --add`` (regenerating without
``--add`` keeps this machine's set alone: a change meant to move the tracks can only be recorded where it runs).

Cases: the default config on the first frames of every dev clip under ``../shared/data/tracking`` (skipped
where the data is absent), and synthetic clips that take the attention paths (a loss and a re-detection,
``attention.shift: filter``, several objects) and the other score forms and estimators.
"""

from __future__ import annotations

import json
import platform
import sys
from pathlib import Path

import pytest
import torch

from saltorch.config import load_config
from saltorch.data import load_clip
from saltorch.evaluation.experiment import TRACKING_CLIPS
from saltorch.tracking.tracker import SalientTracker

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


def environment() -> str:
    """What the last bits of a track depend on: the CPU (and the kernels torch picks for it) and the versions."""
    import cv2
    import kornia
    import numpy

    model = platform.processor() or platform.machine()
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.is_file():
        names = [line.split(":", 1)[1].strip() for line in cpuinfo.read_text().splitlines()
                 if line.startswith("model name")]
        model = names[0] if names else model
    return (f"{model} ({torch.backends.cpu.get_cpu_capability()}), torch {torch.__version__}, "
            f"kornia {kornia.__version__}, numpy {numpy.__version__}, OpenCV {cv2.__version__}")


def _pin_sets() -> list[dict]:
    """``[{"environment": str, "pins": {case: track}}, ...]``"""
    if not PINS.is_file():
        pytest.fail(f"{PINS} is missing: run python tests/test_pinned_tracks.py")
    return json.loads(PINS.read_text())["sets"]


def assert_pinned(name: str) -> None:
    sets = _pin_sets()
    recorded = [pins["pins"][name] for pins in sets if name in pins["pins"]]
    assert recorded, f"no pin for {name}: run python tests/test_pinned_tracks.py"
    tracked = track(case_overrides(name))
    if not any(tracked == pins for pins in recorded):
        first = next((i for i, box in enumerate(tracked["boxes"])
                      if all(i >= len(pins["boxes"]) or box != pins["boxes"][i] for pins in recorded)), None)
        where = "in its phases or events" if first is None else f"in its boxes from frame {first + 1} on"
        pytest.fail(f"{name}: the track here ({environment()}) equals none of the pins recorded in "
                    f"{len(sets)} environment(s) ({'; '.join(pins['environment'] for pins in sets)}): it differs "
                    f"{where}. A change to the numbers, or a new kind of machine: see this file's docstring",
                    pytrace=False)


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(SYNTHETIC))
def test_synthetic_tracks_are_pinned(name):
    assert_pinned(name)


@pytest.mark.slow
@pytest.mark.parametrize("name", dev_clips() or ["(no dev clips)"])
def test_default_config_tracks_on_dev_clips_are_pinned(name):
    if not dev_clips():
        pytest.skip("../shared/data/tracking not found: the dev-clip pins need the shared data beside the repo")
    assert_pinned(name)


if __name__ == "__main__":
    here = environment()
    sets = json.loads(PINS.read_text())["sets"] if "--add" in sys.argv[1:] and PINS.is_file() else []
    pins = {}
    for name in sorted(SYNTHETIC) + dev_clips():
        pins[name] = track(case_overrides(name))
        print(name, len(pins[name]["phases"]), "frames", file=sys.stderr)
    sets = [pins_set for pins_set in sets if pins_set["environment"] != here] + [{"environment": here, "pins": pins}]
    PINS.parent.mkdir(exist_ok=True)
    PINS.write_text(json.dumps({"sets": sets}, indent=0) + "\n")
