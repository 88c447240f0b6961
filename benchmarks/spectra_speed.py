"""Speed of the template's transforms (``template.transform``): torch's FFT against the DFT's matrices.

    python benchmarks/spectra_speed.py [--threads 1]

The windowed features' half spectra (39 channels: fhog_cn) of 1 window (a frame's response, its update) and of
5 (target_aware's scale search), and a response's inverse (one channel, irfft2 and fftshift), on cell grids of
the sizes the template makes: 35x41 (tlp_CarChase2's, a prime side), 37x37, 36x40 (``smooth_grid``'s sides,
where the FFT is fastest) and 50x30. Medians of torch.utils.benchmark's blocked_autorange, in milliseconds,
with the largest difference from torch's float64 FFT over the largest coefficient.
"""

from __future__ import annotations

import platform

import torch
from torch.utils.benchmark import Timer

from saltorch.tracking.spectra import TRANSFORMS
from interleaved import parse_threads  # benchmarks/interleaved.py, beside this script

GRIDS = [(35, 41), (37, 37), (36, 40), (50, 30)]
CHANNELS = 39


def median_ms(function, *args) -> float:
    return Timer("function(*args)", globals={"function": function, "args": args}).blocked_autorange(min_run_time=0.5).median * 1000


def main() -> None:
    threads = parse_threads(__doc__.splitlines()[0])
    print(f"# {platform.machine()}, {threads} torch threads, torch {torch.__version__}, float32, {CHANNELS} channels")
    print("\n| grid | windows | fft (ms) | matrix (ms) | fft / matrix | fft's error | matrix's error |")
    print("|---|---|---|---|---|---|---|")
    generator = torch.Generator().manual_seed(0)
    with torch.inference_mode():
        for grid in GRIDS:
            for windows in (1, 5):
                x = torch.randn(windows, CHANNELS, *grid, generator=generator)
                reference = torch.fft.rfft2(x.double())
                scale = float(reference.abs().max())
                times, errors = {}, {}
                for name, transform in TRANSFORMS.items():
                    times[name] = median_ms(transform.forward, x)
                    errors[name] = float((transform.forward(x) - reference).abs().max()) / scale
                print(f"| {grid[0]}x{grid[1]} | {windows} | {times['fft']:.3f} | {times['matrix']:.3f} | "
                      f"{times['fft'] / times['matrix']:.2f} | {errors['fft']:.1e} | {errors['matrix']:.1e} |")
        print("\n| grid | responses | inverse fft (ms) | inverse matrix (ms) | fft / matrix |\n|---|---|---|---|---|")
        for grid in GRIDS:
            for windows in (1, 5):
                spectrum = torch.fft.rfft2(torch.randn(windows, 1, *grid, generator=generator))
                times = {name: median_ms(transform.inverse_shifted, spectrum, grid) for name, transform in TRANSFORMS.items()}
                print(f"| {grid[0]}x{grid[1]} | {windows} | {times['fft']:.3f} | {times['matrix']:.3f} | "
                      f"{times['fft'] / times['matrix']:.2f} |")


if __name__ == "__main__":
    main()
