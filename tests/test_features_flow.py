"""Pyramidal Lucas-Kanade (torch vs OpenCV on real clips, known synthetic motion), points and the dense field.

Accuracy figures are printed (``pytest -s``) as well as asserted.
"""

from __future__ import annotations


import cv2
import numpy as np
import pytest
import torch
import torch.nn.functional as F

from saltorch.evaluation.experiment import TRACKING_CLIPS
from saltorch.saliency.features.flow import (
    LucasKanade,
    MotionField,
    SplatFlow,
    grid_points,
    motion_field,
    opencv_pyramid,
    pyramidal_lucas_kanade,
    scharr_gradient,
    shi_tomasi_points,
    splat_flow,
    track_points,
)

TRACKING = TRACKING_CLIPS
CLIPS = ["David", "Woman", "Crossing", "MotorRolling"]


def read_gray(clip: str, frame: int) -> np.ndarray:
    path = TRACKING / clip / "img" / f"{frame:04d}.jpg"
    if not path.is_file():
        pytest.skip(f"{path} not found: the real-data flow tests need ../shared/data/tracking beside the repo")
    return cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)


def to_frames(*images: np.ndarray) -> torch.Tensor:
    return torch.stack([torch.from_numpy(np.asarray(image, dtype=np.float32)) for image in images]).unsqueeze(1)


def smooth_frame(clip: str = "Crossing") -> np.ndarray:
    """A real frame in [0, 1], float64, blurred so that sub-pixel shifts of it are well defined."""
    return cv2.GaussianBlur(read_gray(clip, 1).astype(np.float64) / 255.0, (0, 0), 1.5)


def fourier_shift(image: np.ndarray, dx: float, dy: float) -> np.ndarray:
    """``out(x, y) = image(x - dx, y - dy)`` exactly (band-limited), on a mirrored copy to avoid wrap-around."""
    height, width = image.shape
    extended = np.pad(image, ((height // 2,) * 2, (width // 2,) * 2), mode="symmetric")
    ky = np.fft.fftfreq(extended.shape[0])[:, None]
    kx = np.fft.fftfreq(extended.shape[1])[None, :]
    shifted = np.fft.ifft2(np.fft.fft2(extended) * np.exp(-2j * np.pi * (kx * dx + ky * dy))).real
    return shifted[height // 2 : height // 2 + height, width // 2 : width // 2 + width]


def textured(height: int = 64, width: int = 80, shift: tuple[float, float] = (0.0, 0.0)) -> torch.Tensor:
    y, x = torch.meshgrid(torch.arange(height, dtype=torch.float64), torch.arange(width, dtype=torch.float64),
                          indexing="ij")  # fmt: skip
    x, y = x - shift[0], y - shift[1]
    image = 0.5 + 0.2 * torch.sin(x / 3.1) * torch.cos(y / 4.3) + 0.1 * torch.sin((x + 2 * y) / 5.7)
    return image.float().view(1, 1, height, width)


# ------------------------------------------------------------------------------------------ OpenCV building blocks


def test_pyramid_and_scharr_match_opencv_exactly():
    image = np.random.default_rng(0).integers(0, 256, (61, 83)).astype(np.float32)
    levels = opencv_pyramid(torch.from_numpy(image)[None, None], 3)
    reference = [image]
    for _ in range(3):
        reference.append(cv2.pyrDown(reference[-1]))
    for ours, theirs in zip(levels, reference):
        assert ours.shape[-2:] == theirs.shape
        np.testing.assert_allclose(ours[0, 0].numpy(), theirs, atol=1e-3)
    gradient = scharr_gradient(torch.from_numpy(image)[None, None])[0].numpy()
    np.testing.assert_allclose(gradient[0], cv2.Scharr(image, cv2.CV_32F, 1, 0), atol=1e-3)
    np.testing.assert_allclose(gradient[1], cv2.Scharr(image, cv2.CV_32F, 0, 1), atol=1e-3)


# ------------------------------------------------------------------------------------------ real clips vs OpenCV


@pytest.mark.parametrize("clip", CLIPS)
def test_torch_matches_opencv_on_real_frames(clip):
    pairs = [(1, 2), (30, 31)]
    prev = to_frames(*[read_gray(clip, a) for a, _ in pairs]) / 255.0
    next = to_frames(*[read_gray(clip, b) for _, b in pairs]) / 255.0
    points, valid = shi_tomasi_points(prev, max_points=500, quality=0.001)
    ours, ours_ok = track_points(prev, next, points, backend="torch")
    theirs, theirs_ok = track_points(prev, next, points, backend="opencv")
    both = ours_ok & theirs_ok & valid
    difference = (ours - theirs).norm(dim=-1)[both]
    median, p90 = difference.median().item(), difference.quantile(0.9).item()
    agreement = (ours_ok == theirs_ok)[valid].float().mean().item()
    print(f"\n{clip}: {int(both.sum())} points tracked by both of {int(valid.sum())}; torch vs OpenCV endpoint "
          f"difference median {median:.4f} px, p90 {p90:.4f} px; status agreement {agreement:.3f}")
    assert int(both.sum()) >= 0.7 * int(valid.sum()) and int(both.sum()) >= 100
    assert median < 0.1 and p90 < 0.5
    assert agreement > 0.95


def test_kornia_pyramid_also_matches_opencv():
    prev = to_frames(read_gray("Woman", 1)) / 255.0
    next = to_frames(read_gray("Woman", 2)) / 255.0
    points, valid = shi_tomasi_points(prev, max_points=300, quality=0.001)
    ours, ours_ok = pyramidal_lucas_kanade(prev, next, points, pyramid="kornia")
    theirs, theirs_ok = track_points(prev, next, points, backend="opencv")
    difference = (ours - theirs).norm(dim=-1)[ours_ok & theirs_ok & valid]
    print(f"\nkornia pyramid, Woman: median {difference.median():.4f} px, p90 {difference.quantile(0.9):.4f} px")
    assert difference.median() < 0.1 and difference.quantile(0.9) < 0.5


# ------------------------------------------------------------------------------------------ known motion


@pytest.mark.parametrize("shift", [(0.3, -0.7), (2.25, 1.5), (5.6, -3.2)])
def test_subpixel_shift_of_a_real_frame(shift):
    image = smooth_frame()
    prev = to_frames(image)
    next = to_frames(fourier_shift(image, *shift))
    points, valid = shi_tomasi_points(prev, max_points=300, quality=0.001, margin=30)
    tracked, status = pyramidal_lucas_kanade(prev, next, points)
    ok = status & valid
    error = (tracked - points - torch.tensor(shift)).norm(dim=-1)[ok]
    median, p90 = error.median().item(), error.quantile(0.9).item()
    print(f"\nshift {shift}: {int(ok.sum())} points, error median {median:.4f} px, p90 {p90:.4f} px")
    assert int(ok.sum()) >= 0.8 * int(valid.sum())
    assert median < 0.05 and p90 < 0.15


def test_zoom_about_the_center():
    image = smooth_frame()
    height, width = image.shape
    scale, cx, cy = 1.05, (width - 1) / 2, (height - 1) / 2
    warp = np.array([[scale, 0, (1 - scale) * cx], [0, scale, (1 - scale) * cy]])
    zoomed = cv2.warpAffine(image, warp, (width, height), flags=cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT101)
    prev, next = to_frames(image), to_frames(zoomed)
    points, valid = shi_tomasi_points(prev, max_points=300, quality=0.001, margin=30)
    offset = points - torch.tensor([cx, cy])
    expected = (scale - 1) * offset
    errors = {}
    for backend in ("torch", "opencv"):
        tracked, status = track_points(prev, next, points, backend=backend)
        ok = status & valid
        moved, rel = (tracked - points)[ok], offset[ok]
        fitted = 1 + float((moved * rel).sum() / (rel * rel).sum())
        errors[backend] = (moved - expected[ok]).norm(dim=-1)
        print(f"\nzoom 1.05, {backend}: {int(ok.sum())} points, fitted scale {fitted:.5f}, error median "
              f"{errors[backend].median():.4f} px, p90 {errors[backend].quantile(0.9):.4f} px")
        assert abs(fitted - scale) < 1e-3
    # a translational window averages a zoom over 21 px: OpenCV itself is off by ~0.3 px; torch must match it
    assert errors["torch"].median() < 0.35
    assert abs(errors["torch"].median() - errors["opencv"].median()) < 0.05


# ------------------------------------------------------------------------------------------ status and bad input


@pytest.mark.parametrize("backend", ["torch", "opencv"])
def test_status_false_outside_the_image_and_never_nan(backend):
    frames = textured()
    points = torch.tensor([[[40.0, 30.0], [-5.0, 30.0], [84.0, 30.0], [40.0, -1.0], [40.0, 64.5],
                            [float("nan"), 3.0], [1e9, 1e9]]])  # fmt: skip
    tracked, status = track_points(frames, textured(shift=(1.0, 0.5)), points, backend=backend)
    assert status.tolist() == [[True, False, False, False, False, False, False]]
    assert torch.isfinite(tracked).all()
    assert torch.allclose(tracked[0, 0], torch.tensor([41.0, 30.5]), atol=0.05)


@pytest.mark.parametrize("backend", ["torch", "opencv"])
def test_flat_image_tracks_nothing(backend):
    flat = torch.full((2, 1, 48, 64), 0.4)
    points = grid_points(48, 64, spacing=8, margin=4)
    tracked, status = track_points(flat, flat, points, backend=backend)
    assert not status.any() and torch.isfinite(tracked).all()
    field, _, _, status = motion_field(flat, flat, points="shi_tomasi", backend=backend)
    assert not status.any() and torch.equal(field, torch.zeros_like(field))


def test_point_leaving_the_image_fails():
    # everything moves 6 px right: a point 3 px from the right border would land outside
    prev, next = textured(), textured(shift=(6.0, 0.0))
    tracked, status = pyramidal_lucas_kanade(prev, next, torch.tensor([[[40.0, 30.0], [76.0, 30.0]]]))
    assert status.tolist() == [[True, False]] and torch.isfinite(tracked).all()


def test_bad_input_raises():
    frame = textured()
    points = torch.tensor([[[10.0, 10.0]]])
    with pytest.raises(ValueError, match="pair"):
        track_points(frame, None, points)
    with pytest.raises(ValueError, match="same shape"):
        track_points(frame, textured(64, 81), points)
    with pytest.raises(ValueError, match="grey"):
        track_points(frame.expand(1, 3, -1, -1), frame.expand(1, 3, -1, -1), points)
    with pytest.raises(ValueError, match="shape"):
        track_points(frame[0], frame[0], points)
    with pytest.raises(ValueError, match="NaN"):
        track_points(frame, torch.full_like(frame, float("nan")), points)
    with pytest.raises(ValueError, match="point sets"):
        track_points(frame, frame, points.expand(2, -1, -1))
    with pytest.raises(ValueError, match=r"\(x, y\)"):
        track_points(frame, frame, torch.zeros(1, 4, 3))
    with pytest.raises(ValueError, match="backend"):
        track_points(frame, frame, points, backend="cuda")
    with pytest.raises(ValueError, match="win_size"):
        track_points(frame, frame, points, win_size=1)
    with pytest.raises(ValueError, match="unknown"):
        track_points(frame, frame, points, backend="opencv", pyramid="kornia")


# ------------------------------------------------------------------------------------------ batching, dtype


def test_batch_equals_single_calls():
    prev = torch.cat([textured(), textured(shift=(0.5, 0.0)), textured(shift=(0.0, -1.0))])
    next = torch.cat([textured(shift=(1.3, -0.4)), textured(shift=(-2.0, 1.0)), textured(shift=(0.7, 3.1))])
    points = torch.stack([grid_points(64, 80, spacing=9, margin=6) + offset for offset in (0.0, 0.25, 0.5)])
    tracked, status = pyramidal_lucas_kanade(prev, next, points)
    for b in range(3):
        single, single_status = pyramidal_lucas_kanade(prev[b : b + 1], next[b : b + 1], points[b : b + 1])
        assert torch.equal(single_status[0], status[b])
        assert torch.allclose(single[0], tracked[b], atol=1e-4)
    assert status.float().mean() > 0.8


def test_float64_follows_the_input():
    prev, next = textured().double(), textured(shift=(1.25, -0.5)).double()
    tracked, status = pyramidal_lucas_kanade(prev, next, torch.tensor([[[40.0, 30.0]]]))
    assert tracked.dtype == torch.float64 and bool(status[0, 0])
    assert torch.allclose(tracked[0, 0], torch.tensor([41.25, 29.5], dtype=torch.float64), atol=0.02)


# ------------------------------------------------------------------------------------------ points


def test_grid_points_by_hand():
    grid = grid_points(10, 12, spacing=4, margin=1)
    assert grid.tolist() == [[1.0, 1.0], [5.0, 1.0], [9.0, 1.0], [1.0, 5.0], [5.0, 5.0], [9.0, 5.0]]
    with pytest.raises(ValueError):
        grid_points(10, 12, spacing=0)
    with pytest.raises(ValueError):
        grid_points(10, 12, spacing=2, margin=6)


def test_shi_tomasi_points():
    frames = torch.zeros(2, 1, 40, 40)
    frames[0, :, 10:30, 10:30] = 1.0  # four corners
    points, valid = shi_tomasi_points(frames, max_points=8, min_distance=4, margin=3)
    assert points.shape == (2, 8, 2) and valid.shape == (2, 8)
    assert valid[0].sum() == 4 and not valid[1].any()  # the flat frame has none
    assert valid[0, :4].all()  # valid points come first
    corners = points[0, valid[0]]
    for corner in ([10, 10], [29, 10], [10, 29], [29, 29]):
        assert (corners - torch.tensor(corner, dtype=torch.float32)).abs().max(-1).values.min() <= 1.5
    real = to_frames(read_gray("Woman", 1)) / 255.0
    points, valid = shi_tomasi_points(real, max_points=300, quality=0.001, min_distance=5, margin=12)
    kept = points[0, valid[0]]
    assert valid.sum() > 200
    assert kept.min() >= 12 and kept[:, 0].max() <= real.shape[-1] - 13 and kept[:, 1].max() <= real.shape[-2] - 13
    gaps = torch.cdist(kept, kept) + torch.eye(len(kept)) * 1e3
    assert gaps.min() >= 5


# ------------------------------------------------------------------------------------------ the dense field


def test_splat_single_point_by_hand():
    field = splat_flow(torch.tensor([[[20.0, 15.0]]]), torch.tensor([[[1.5, -2.0]]]), torch.tensor([[True]]),
                       (31, 41), sigma=3.0)  # fmt: skip
    assert field.shape == (1, 2, 31, 41)
    assert torch.allclose(field[0, :, 15, 20], torch.tensor([1.5, -2.0]))
    assert torch.allclose(field[0, :, 15, 24], torch.tensor([1.5, -2.0]))  # weight exp(-16/18) > 0.1: exact
    assert 0 < field[0, 0, 15, 28] < 1.5  # fading
    assert field[0, :, 15, 30:].abs().max() == 0 and field[0, :, :4].abs().max() == 0  # beyond 3 sigma
    # two points: their weighted mean in between
    two = splat_flow(torch.tensor([[[10.0, 10.0], [14.0, 10.0]]]), torch.tensor([[[1.0, 0.0], [3.0, 0.0]]]),
                     torch.tensor([[True, True]]), (21, 25), sigma=2.0)  # fmt: skip
    assert torch.allclose(two[0, 0, 10, 12], torch.tensor(2.0)) and two[0, 1].abs().max() == 0


def test_splat_invalid_and_empty_give_zero_without_nan():
    points = torch.tensor([[[5.0, 5.0], [float("nan"), 2.0], [-50.0, 3.0]]])
    moves = torch.tensor([[[1.0, 1.0], [float("nan"), 1.0], [4.0, 4.0]]])
    field = splat_flow(points, moves, torch.tensor([[False, True, True]]), (12, 12), sigma=2.0)
    assert torch.equal(field, torch.zeros_like(field))
    empty = splat_flow(torch.zeros(2, 0, 2), torch.zeros(2, 0, 2), torch.zeros(2, 0, dtype=torch.bool), (8, 9), 1.0)
    assert empty.shape == (2, 2, 8, 9) and torch.equal(empty, torch.zeros_like(empty))


def test_splat_gradcheck():
    points = torch.tensor([[[3.3, 4.6], [7.2, 2.5], [5.0, 6.0]]], dtype=torch.float64)
    moves = torch.randn(1, 3, 2, dtype=torch.float64, requires_grad=True)
    valid = torch.tensor([[True, True, False]])
    assert torch.autograd.gradcheck(lambda d: splat_flow(points, d, valid, (9, 11), sigma=1.5), (moves,))


def test_motion_field_of_a_translation():
    prev, next = textured(96, 128), textured(96, 128, shift=(2.0, -1.0))
    field, points, tracked, status = motion_field(prev, next, points="grid", spacing=8, margin=12, sigma=6.0)
    assert field.shape == (1, 2, 96, 128) and points.shape == tracked.shape and status.float().mean() > 0.9
    center = field[0, :, 30:66, 40:88]
    assert (center[0] - 2.0).abs().max() < 0.05 and (center[1] + 1.0).abs().max() < 0.05
    # the modules give the same
    module_field = MotionField(points="grid", sigma=6.0, spacing=8, margin=12)(prev, next)[0]
    assert torch.allclose(module_field, field)
    tracked_again, _ = LucasKanade()(prev, next, points)
    assert torch.allclose(tracked_again, tracked)
    assert torch.allclose(SplatFlow(sigma=6.0)(tracked, tracked - points, status, (96, 128)), field)


def test_max_filter_matches_max_pool_on_cpu_and_the_separable_path():
    from saltorch.saliency.features.flow import _max_filter

    images = torch.rand(3, 17, 23)
    images[0, 4, 5] = 5.0  # a lone peak spreads to its whole neighbourhood, clipped at the border
    for size in (3, 5, 9):
        expected = F.max_pool2d(images.unsqueeze(1), size, stride=1, padding=size // 2).squeeze(1)
        assert torch.equal(_max_filter(images, size), expected)  # OpenCV's dilation
        assert torch.equal(_max_filter(images.double(), size), expected.double())  # the torch path
