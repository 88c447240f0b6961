"""Speed of the template's transforms (``template.transform``): torch's FFT, the DFT's matrices, each side its own.

    python benchmarks/spectra_speed.py [--threads 1]

The windowed features' half spectra (39 channels: fhog_cn) of 1 window (a frame's response, its update) and of
5 (target_aware's scale search), and a response's inverse (one channel, irfft2 and fftshift), on cell grids of
the sizes the template makes: 35x41 (tlp_CarChase2's, a prime side), 37x37, 36x40 (``smooth_grid``'s sides,
where the FFT is fastest), 50x30, and 47x30 and 38x34 (one side friendly to the FFT, and none, for
``by_side``). Medians of torch.utils.benchmark's blocked_autorange, in milliseconds, with the largest difference
from torch's float64 FFT over the largest coefficient.
"""

from __future__ import annotations

import platform

import torch
from torch.utils.benchmark import Timer

from saltorch.tracking.spectra import TRANSFORMS
from interleaved import parse_threads  # benchmarks/interleaved.py, beside this script

GRIDS = [(35, 41), (37, 37), (36, 40), (50, 30), (47, 30), (38, 34)]
CHANNELS = 39


def median_ms(function, *args) -> float:
    return Timer("function(*args)", globals={"function": function, "args": args}).blocked_autorange(min_run_time=0.5).median * 1000


def main() -> None:
    threads = parse_threads(__doc__.splitlines()[0])
    print(f"# {platform.machine()}, {threads} torch threads, torch {torch.__version__}, float32, {CHANNELS} channels")
    names = list(TRANSFORMS)
    others = [name for name in names if name != "fft"]
    print("\n| grid | windows | " + " | ".join(f"{name} (ms)" for name in names) + " | "
          + " | ".join(f"fft / {name}" for name in others) + " | " + " | ".join(f"{name}'s error" for name in names) + " |")
    print("|---" * (2 + len(names) + len(others) + len(names)) + "|")
    generator = torch.Generator().manual_seed(0)
    with torch.inference_mode():
        for grid in GRIDS:
            for windows in (1, 5):
                x = torch.randn(windows, CHANNELS, *grid, generator=generator)
                reference = torch.fft.rfft2(x.double())
                scale = float(reference.abs().max())
                times = {name: median_ms(transform.forward, x) for name, transform in TRANSFORMS.items()}
                errors = {name: float((transform.forward(x) - reference).abs().max()) / scale
                          for name, transform in TRANSFORMS.items()}
                print(f"| {grid[0]}x{grid[1]} | {windows} | " + " | ".join(f"{times[name]:.3f}" for name in names)
                      + " | " + " | ".join(f"{times['fft'] / times[name]:.2f}" for name in others) + " | "
                      + " | ".join(f"{errors[name]:.1e}" for name in names) + " |")
        print("\n| grid | responses | " + " | ".join(f"inverse {name} (ms)" for name in names) + " | "
              + " | ".join(f"fft / {name}" for name in others) + " |")
        print("|---" * (2 + len(names) + len(others)) + "|")
        for grid in GRIDS:
            for windows in (1, 5):
                spectrum = torch.fft.rfft2(torch.randn(windows, 1, *grid, generator=generator))
                times = {name: median_ms(transform.inverse_shifted, spectrum, grid) for name, transform in TRANSFORMS.items()}
                print(f"| {grid[0]}x{grid[1]} | {windows} | " + " | ".join(f"{times[name]:.3f}" for name in names)
                      + " | " + " | ".join(f"{times['fft'] / times[name]:.2f}" for name in others) + " |")


if __name__ == "__main__":
    main()
