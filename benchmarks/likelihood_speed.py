"""Speed of the particle likelihood (eqs. 12-16): integral images per frame, then scoring 100 to 10,000 particles.

    OMP_NUM_THREADS=1 python benchmarks/likelihood_speed.py [--threads 1] [--min-run-time 0.5]

One 320x240 frame (David frame 2 with its frame-1 box as the previous box, or a synthetic frame when
../shared/data is absent); the saliency map stands in for the fused map (the likelihood's cost does not depend
on what it holds). Prints medians (torch.utils.benchmark, blocked_autorange) in milliseconds:

* per frame, once: the integral images (F^2; Sobel or Canny edges; the colour integral histogram for several
  bins and strides) and what the default :class:`~saltorch.tracking.likelihood.BoxScorer` builds in all;
* the colour integral histogram (4^3 bins, stride 2) on a 640x360 dev clip's particle region (tlp_CarChase2
  frame 11, its true box grown by 0.75 of its sides each way, where target_aware's walk of 0.25 box sizes
  puts its particles): over all 64 bins and over the bins present (what the tracker builds);
* per frame, per particle count: each term alone, the whole score (``scorer(particles)``), and one filter
  step around it (resample, predict, score, update, estimate), then the step plus the per-frame build, with
  its ratio to the 100-particle figure (the team target: 10,000 particles under 3x what 100 cost, for the
  whole tracker step, which also holds the saliency maps: benchmarks/tracker_speed.py).
"""

from __future__ import annotations

import argparse
import platform

import cv2
import numpy as np
import torch
from torch.utils.benchmark import Timer

from saltorch.config import TrackerConfig
from saltorch.data import open_clip
from saltorch.evaluation.experiment import TRACKING_CLIPS
from saltorch.tracking.filter import ParticleFilter
from saltorch.tracking.likelihood import (
    BoxScorer,
    box_histograms,
    color_integral_histogram,
    compact_color_integral_histogram,
    edge_map,
    integral_image,
    object_description,
    spatial_coherence,
    temporal_coherence,
)

DATA = TRACKING_CLIPS / "David"


def clip() -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Two consecutive RGB frames ``(2, 3, 240, 320)`` in [0, 1] and the box ``(4,)`` on the first, 0-based."""
    if (DATA / "img" / "0001.jpg").is_file():
        images = [cv2.imread(str(DATA / "img" / f"{i:04d}.jpg"))[..., ::-1] for i in (1, 2)]
        scale = [(320 / image.shape[1], 240 / image.shape[0]) for image in images][0]
        images = [cv2.resize(np.ascontiguousarray(image), (320, 240), interpolation=cv2.INTER_AREA) for image in images]
        first_line = (DATA / "groundtruth_rect.txt").read_text().split("\n")[0].replace("\t", ",")
        x, y, w, h = (float(v) for v in first_line.split(","))
        box = torch.tensor([(x - 1) * scale[0], (y - 1) * scale[1], w * scale[0], h * scale[1]])
        source = "David 0001-0002"
    else:
        rng = np.random.default_rng(0)
        base = cv2.GaussianBlur(rng.random((250, 330, 3)).astype(np.float32), (0, 0), 3.0)
        base = (base - base.min()) / (base.max() - base.min())
        images = [(base[i : i + 240, i : i + 320] * 255).astype(np.uint8) for i in (0, 2)]
        box = torch.tensor([130.0, 80.0, 64.0, 78.0])
        source = "synthetic texture"
    frames = torch.stack([torch.from_numpy(np.ascontiguousarray(i)).permute(2, 0, 1).float() / 255 for i in images])
    return frames, box, source


def region_histograms(min_run_time: float) -> None:
    """The colour integral histogram on tlp_CarChase2's particle region, over all bins and the bins present."""
    folder = TRACKING_CLIPS / "tlp_CarChase2"
    if not folder.is_dir():
        print(f"\n(no {folder}: the 640x360 region's histograms are not measured)")
        return
    sequence = open_clip(str(folder), max_side=640)
    frame = sequence.frame(10)[None]
    x, y, w, h = sequence.groundtruth[10].tolist()
    height, width = frame.shape[-2:]
    left, top = max(0, int(x - 0.75 * w)), max(0, int(y - 0.75 * h))
    region = frame[..., top : min(height, int(y + 1.75 * h)), left : min(width, int(x + 1.75 * w))].contiguous()
    full = color_integral_histogram(region, 4, 2)
    compact, present = compact_color_integral_histogram(region, 4, 2)
    print(f"\n## the colour integral histogram on a 640x360 particle region\n\n"
          f"tlp_CarChase2 frame 11, region {region.shape[-1]}x{region.shape[-2]} px, 4^3 bins, stride 2\n\n"
          "| table | bins | MB | ms |\n|---|---|---|---|")
    for label, table, statement in (
        ("all the bins (color_integral_histogram)", full, "color_integral_histogram(region, 4, 2)"),
        ("the bins present (compact_color_integral_histogram)", compact, "compact_color_integral_histogram(region, 4, 2)"),
    ):
        ms = median_ms(statement, min_run_time, region=region, color_integral_histogram=color_integral_histogram,
                       compact_color_integral_histogram=compact_color_integral_histogram)
        print(f"| {label} | {table.shape[1]} | {table.numel() * 4 / 1e6:.1f} | {ms:.2f} |")


def median_ms(stmt: str, min_run_time: float, **globals_) -> float:
    return Timer(stmt, globals=globals_).blocked_autorange(min_run_time=min_run_time).median * 1000


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    parser.add_argument("--min-run-time", type=float, default=0.5, help="seconds per measurement")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    t = args.min_run_time
    frames, box, source = clip()
    frame, previous_frame = frames[1:], frames[:1]
    _, _, height, width = frame.shape
    ys, xs = torch.meshgrid(torch.arange(height).float(), torch.arange(width).float(), indexing="ij")
    cx, cy = box[0] + box[2] / 2, box[1] + box[3] / 2
    saliency = torch.exp(-(((xs - cx) / box[2]) ** 2 + ((ys - cy) / box[3]) ** 2) * 2).view(1, 1, height, width)
    previous_box = box.view(1, 4)
    previous = BoxScorer(saliency, previous_frame)
    previous_histogram = previous.histograms(previous_box.view(1, 1, 4))[:, 0]
    print(f"# {platform.processor() or platform.machine()}, {args.threads} torch threads, torch {torch.__version__}, "
          f"{width}x{height} ({source}), box {[round(v, 1) for v in box.tolist()]}")

    print("\n## once per frame\n\n| integral image | MB | ms |\n|---|---|---|")
    ms = median_ms("integral_image(saliency * saliency)", t, integral_image=integral_image, saliency=saliency)
    print(f"| F^2 (float64) | {integral_image(saliency).numel() * 8 / 1e6:.1f} | {ms:.2f} |")
    megabytes = integral_image(saliency).numel() * 8 / 1e6
    for method in ("sobel", "canny"):
        ms = median_ms(f"integral_image(edge_map(frame, '{method}'))", t, integral_image=integral_image,
                       edge_map=edge_map, frame=frame)
        print(f"| {method.capitalize()} edges + integral (float64) | {megabytes:.1f} | {ms:.2f} |")
    for bins in (4, 6, 8):
        for stride in (1, 2, 4):
            if bins == 8 and stride == 1:
                continue  # 158 MB: not a candidate
            built = color_integral_histogram(frame, bins, stride)
            ms = median_ms("color_integral_histogram(frame, bins, stride)", t, frame=frame, bins=bins, stride=stride,
                           color_integral_histogram=color_integral_histogram)
            label = f"colour histogram {bins}^3 = {bins ** 3} bins, stride {stride}"
            print(f"| {label} | {built.numel() * 4 / 1e6:.1f} | {ms:.2f} |")
    arguments = dict(previous_box=previous_box, previous_histogram=previous_histogram)
    build = median_ms("BoxScorer(saliency, frame, **arguments)", t, BoxScorer=BoxScorer, saliency=saliency,
                      frame=frame, arguments=arguments)
    print(f"| all of BoxScorer's defaults (the default config: F^2, Sobel, 4^3 bins at stride 2) | | {build:.2f} |")

    region_histograms(t)

    scorer = BoxScorer(saliency, frame, **arguments)
    print("\n## per frame, scoring N particles (ms)\n")
    print("| N | F (eq. 12) | Sc (eq. 13) | histograms | Tc (eq. 14) | score, all terms | filter step | step + build | "
          "ratio to N = 100 |\n|---|---|---|---|---|---|---|---|---|")
    first = None
    for n in (100, 1000, 10000):
        generator = torch.Generator().manual_seed(0)
        spread = box[[2, 3, 2, 3]] * torch.tensor([0.08, 0.08, 0.02, 0.02])
        particles = box + torch.randn(1, n, 4, generator=generator) * spread
        hists = scorer.histograms(particles)
        f_ms = median_ms("object_description(s.object_integral, p)", t, object_description=object_description,
                         s=scorer, p=particles)
        sc_ms = median_ms("spatial_coherence(s.edge_integral, p)", t, spatial_coherence=spatial_coherence,
                          s=scorer, p=particles)
        h_ms = median_ms("s.histograms(p)", t, s=scorer, p=particles)
        tc_ms = median_ms("temporal_coherence(p, b, h, ph, c.displacement_gain, c.histogram_gain)", t,
                          temporal_coherence=temporal_coherence, p=particles, b=previous_box, h=hists,
                          ph=previous_histogram, c=scorer.config)
        all_ms = median_ms("s(p)", t, s=scorer, p=particles)
        pf = ParticleFilter(previous_box, (height, width), TrackerConfig(particles=n),
                            generator=torch.Generator().manual_seed(0))
        step_ms = median_ms("pf.step(s)", t, pf=pf, s=scorer)
        total = step_ms + build
        first = first or total
        cells = [f_ms, sc_ms, h_ms, tc_ms, all_ms, step_ms, total, total / first]
        print(f"| {n} | " + " | ".join(f"{c:.2f}" for c in cells) + " |")


if __name__ == "__main__":
    main()
