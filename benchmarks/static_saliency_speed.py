"""Speed of the static saliency model: each feature map, the fusion and the detection, per frame.

    python benchmarks/static_saliency_speed.py [--threads N]

Medians of torch.utils.benchmark's blocked_autorange, in milliseconds per frame, on a real ECSSD image
(resized) when ../shared/data is there, else a synthetic frame. Accuracy against speed for the
center-surround histogram and the colour distribution: benchmarks/center_surround_tradeoff.py and
benchmarks/distribution_choices.py.
"""

from __future__ import annotations

import platform

import cv2
import torch
from torch.utils.benchmark import Timer

from saltorch.config import Config
from saltorch.data import SyntheticClip
from saltorch.evaluation.experiment import ECSSD
from saltorch.saliency.detection import detect_salient_object
from saltorch.saliency.fusion import StaticSaliency, fuse_maps
from interleaved import parse_threads  # benchmarks/interleaved.py, beside this script

SHARED = ECSSD / "images"
FEATURES = ("contrast", "center_surround", "distribution_segmentation", "distribution_gmm")


def frame_of(height: int, width: int) -> torch.Tensor:
    images = sorted(SHARED.glob("*.jpg")) if SHARED.is_dir() else []
    if images:
        image = cv2.cvtColor(cv2.imread(str(images[1])), cv2.COLOR_BGR2RGB)
        image = cv2.resize(image, (width, height), interpolation=cv2.INTER_AREA)
        return torch.from_numpy(image).permute(2, 0, 1).float().div(255)
    return SyntheticClip("moving_object", frames=2, size=(height, width)).frame(0)


def median_ms(function, *args) -> float:
    return Timer("function(*args)", globals={"function": function, "args": args}).blocked_autorange(min_run_time=1.0).median * 1000


def main() -> None:
    threads = parse_threads(__doc__.splitlines()[0])
    print(f"# {platform.machine()}, {threads} torch threads, torch {torch.__version__}, defaults of saltorch.config")
    config = Config()
    model = StaticSaliency(config.features, list(FEATURES), [1.0] * len(FEATURES))
    fusion = StaticSaliency(config.features, config.fusion.features, config.fusion.weights)
    print("\n| stage | 320x240 b1 | 320x240 b8 | 640x480 b1 | 640x480 b8 |\n|---|---|---|---|---|")
    rows: dict[str, list[float]] = {}
    for height, width in [(240, 320), (480, 640)]:
        for batch in (1, 8):
            frames = frame_of(height, width)[None].repeat(batch, 1, 1, 1)
            maps = {name: model.operators[name](frames) for name in FEATURES}
            for name in FEATURES:
                rows.setdefault(name, []).append(median_ms(model.operators[name], frames) / batch)
            stack = torch.cat([maps["contrast"], maps["center_surround"], maps["distribution_segmentation"]], 1)
            weights = torch.tensor(config.fusion.weights)
            rows.setdefault("all three static maps (default set)", []).append(median_ms(fusion.feature_maps, frames) / batch)
            rows.setdefault("fusion (eq. 10, fixed weights)", []).append(median_ms(fuse_maps, stack, weights) / batch)
            for solver in ("min_cut", "mean_field"):
                rows.setdefault(f"detection: CRF {solver} + box", []).append(
                    median_ms(detect_salient_object, stack, frames, config.fusion.weights, solver) / batch
                )
    for name, values in rows.items():
        print(f"| {name} | " + " | ".join(f"{v:.1f}" for v in values) + " |")


if __name__ == "__main__":
    main()
