"""saltorch.saliency.fusion: fixed-weight fusion, static saliency, motion features, selection,
saliency-ratio weights."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from saltorch.config import (
    FeaturesConfig,
    FlowConfig,
    MotionContrastConfig,
    MotionFeaturesConfig,
    MotionHistogramConfig,
)
from saltorch.data.synthetic import SyntheticClip
from saltorch.errors import ConfigError
from saltorch.saliency.features.color import to_color_space
from saltorch.saliency.features.contrast import multi_scale_contrast
from saltorch.saliency.features.utils import min_max_normalize
from saltorch.saliency.fusion import (
    BOTH,
    FEATURE_SETS,
    MOTION,
    MOTION_FEATURES,
    STATIC,
    MotionSaliency,
    StaticSaliency,
    adaptive_fuse,
    enlarge_boxes,
    frame_difference_motion,
    fuse_maps,
    relative_motion,
    saliency_ratio_weights,
    select_features,
)

# ------------------------------------------------------------------------------------------ fixed-weight fusion


def test_fuse_maps_hand_case_and_weight_normalization():
    maps = torch.zeros(1, 2, 2, 2)
    maps[0, 0] = torch.tensor([[1.0, 0.0], [0.0, 0.0]])
    maps[0, 1] = torch.tensor([[0.0, 1.0], [1.0, 0.0]])
    # 3 : 1 -> 0.75 f0 + 0.25 f1 = [[0.75, 0.25], [0.25, 0]], already spanning [0, 0.75]: normalised by 0.75
    fused = fuse_maps(maps, torch.tensor([3.0, 1.0]))
    assert torch.allclose(fused[0, 0], torch.tensor([[1.0, 1 / 3], [1 / 3, 0.0]]))
    assert torch.allclose(fused, fuse_maps(maps, torch.tensor([0.75, 0.25])))  # only the ratio matters
    per_frame = fuse_maps(maps.repeat(2, 1, 1, 1), torch.tensor([[3.0, 1.0], [0.0, 1.0]]))
    assert torch.allclose(per_frame[0], fused[0]) and torch.allclose(per_frame[1], maps[0, 1:])
    with pytest.raises(ValueError, match="non-negative"):
        fuse_maps(maps, torch.tensor([1.0, -1.0]))
    with pytest.raises(ValueError, match="weights"):
        fuse_maps(maps, torch.tensor([1.0, 1.0, 1.0]))


def test_static_saliency_contrast_only():
    image = torch.full((2, 3, 32, 40), 0.2)
    image[:, 0, 10:20, 12:24] = 0.9
    module = StaticSaliency(FeaturesConfig(), ["contrast"], [1.0])
    maps, fused = module(image)
    assert maps.shape == (2, 1, 32, 40) and fused.shape == (2, 1, 32, 40)
    settings = FeaturesConfig().contrast  # the default reads Lab with a 9x9 window
    expected = multi_scale_contrast(to_color_space(image, settings.color_space), settings.levels, settings.window)
    assert torch.allclose(maps, expected)
    assert torch.allclose(fused, min_max_normalize(maps))
    with pytest.raises(ValueError, match="unknown features"):
        StaticSaliency(FeaturesConfig(), ["colour"], [1.0])
    with pytest.raises(ValueError, match="RGB"):
        module(image[:, :1])


# ------------------------------------------------------------------------------------------ saliency-ratio weights


def _two_maps() -> torch.Tensor:
    maps = torch.zeros(1, 2, 10, 10, dtype=torch.float64)
    maps[0, 0, 3:5, 3:5] = 1.0  # 4 px of saliency inside the box ...
    maps[0, 0, 0, 0] = 1.0  # ... and one outside every enlarged box used here
    maps[0, 1] = 0.5  # flat: no preference for the box
    return maps


def test_saliency_ratio_weights_by_hand():
    maps, box = _two_maps(), torch.tensor([[2.0, 2.0, 4.0, 4.0]], dtype=torch.float64)
    # enlarge 1.5 about the centre (4, 4): 6 x 6 -> [1, 7) x [1, 7), 36 pixels
    assert enlarge_boxes(box, 1.5, (10, 10)).tolist() == [[1.0, 1.0, 6.0, 6.0]]
    sr0 = 4.0 / 1.0  # map 0: 4 inside, 1 outside
    sr1 = (36 * 0.5) / (64 * 0.5)  # map 1: 18 inside, 32 outside
    expected = torch.tensor([[sr0, sr1]], dtype=torch.float64) / (sr0 + sr1)
    weights = saliency_ratio_weights(maps, box, enlarge=1.5)
    assert torch.allclose(weights, expected) and weights.dtype == torch.float64
    # enlarge 1.25: 5 x 5 -> [1.5, 6.5): partial pixels count by area; map 1: 12.5 inside, 37.5 outside
    weights = saliency_ratio_weights(maps, box, enlarge=1.25)
    sr1 = 12.5 / 37.5
    assert torch.allclose(weights, torch.tensor([[4.0, sr1]], dtype=torch.float64) / (4.0 + sr1))


def test_saliency_ratio_weights_guards_and_batch():
    maps, box = _two_maps(), torch.tensor([[2.0, 2.0, 4.0, 4.0]], dtype=torch.float64)
    inside_only = maps.clone()
    inside_only[0, 0, 0, 0] = 0.0  # nothing outside: a large finite ratio, nearly all the weight
    weights = saliency_ratio_weights(inside_only, box)
    assert torch.isfinite(weights).all() and weights[0, 0] > 0.999
    empty = maps.clone()
    empty[0, 0] = 0.0  # an all-zero map gets weight 0
    assert saliency_ratio_weights(empty, box).tolist() == [[0.0, 1.0]]
    assert torch.allclose(saliency_ratio_weights(torch.zeros(1, 3, 10, 10), box), torch.full((1, 3), 1 / 3))  # uniform
    # a box over the frame's edge is clipped: (-2, -2, 6, 6) -> [0, 4) x [0, 4), 16 pixels
    clipped = saliency_ratio_weights(maps, torch.tensor([[-2.0, -2.0, 6.0, 6.0]]), enlarge=1.0)
    sr0 = 2.0 / 3.0  # map 0: pixels (0, 0) and (3, 3) inside, the patch's 3 others outside
    sr1 = (16 * 0.5) / (84 * 0.5)
    assert torch.allclose(clipped, torch.tensor([[sr0, sr1]], dtype=torch.float64) / (sr0 + sr1))
    # batched: each frame as if alone
    batch = torch.cat([maps, empty])
    boxes = torch.tensor([[2.0, 2.0, 4.0, 4.0], [0.0, 0.0, 5.0, 5.0]])
    together = saliency_ratio_weights(batch, boxes)
    assert torch.allclose(together[1:], saliency_ratio_weights(empty, boxes[1:]))
    assert torch.allclose(together[:1], saliency_ratio_weights(maps, boxes[:1]))
    nan_box, negative = torch.tensor([[float("nan")] * 4]), torch.tensor([[0, 0, -1.0, 2]])
    for bad in (torch.zeros(1, 1, 4), torch.zeros(4), nan_box, negative):
        with pytest.raises(ValueError, match="boxes"):
            saliency_ratio_weights(maps, bad)
    with pytest.raises(ValueError, match="enlarge"):
        saliency_ratio_weights(maps, box, enlarge=0.0)


def test_adaptive_fuse_fallbacks():
    maps = torch.cat([_two_maps(), _two_maps(), torch.zeros(1, 2, 10, 10, dtype=torch.float64)])
    boxes = torch.tensor([[2.0, 2.0, 4.0, 4.0], [float("nan")] * 4, [2.0, 2.0, 4.0, 4.0]])
    fused, weights = adaptive_fuse(maps, boxes, 1.5, fixed_weights=[0.3, 0.7])
    assert torch.allclose(weights[0], saliency_ratio_weights(maps[:1], boxes[:1])[0])
    assert torch.allclose(weights[1], torch.tensor([0.3, 0.7], dtype=torch.float64))  # no previous box
    assert torch.allclose(weights[2], torch.tensor([0.3, 0.7], dtype=torch.float64))  # every SR is 0
    assert torch.allclose(fused, fuse_maps(maps, weights))
    _, weights = adaptive_fuse(maps, None, fixed_weights=torch.tensor([1.0, 3.0]))  # detection: fixed
    assert torch.allclose(weights, torch.tensor([[0.25, 0.75]] * 3, dtype=torch.float64))
    _, weights = adaptive_fuse(maps, None)
    assert torch.allclose(weights, torch.full((3, 2), 0.5, dtype=torch.float64))
    with pytest.raises(ValueError, match="fixed_weights"):
        adaptive_fuse(maps, boxes, fixed_weights=[1.0, 1.0, 1.0])


def test_saliency_ratio_weights_gradcheck():
    torch.manual_seed(0)
    maps = torch.rand(2, 3, 8, 9, dtype=torch.float64, requires_grad=True)
    boxes = torch.tensor([[1.5, 2.0, 3.0, 4.0], [4.0, 1.0, 4.5, 3.0]], dtype=torch.float64)
    assert torch.autograd.gradcheck(lambda m: saliency_ratio_weights(m, boxes, 1.5), (maps,))


# ------------------------------------------------------------------------------------------ selection


def test_frame_difference_motion_by_hand_and_checks():
    prev = torch.zeros(2, 3, 40, 40)
    frames = prev.clone()
    frames[0, :, 15:25, 15:25] = 1.0  # the centre changes, the border band (4 px) does not
    frames[1, :, :2, :] = 1.0  # the top two rows change: 80 of the band's 576 pixels
    border, whole = frame_difference_motion(prev, frames, band=0.1, sigma=0.0)
    assert torch.allclose(border, torch.tensor([0.0, 80 / 576])) and torch.allclose(whole, torch.tensor([0.0625, 0.05]))
    gray_border, _ = frame_difference_motion(prev[:, :1], frames[:, :1], sigma=0.0)  # grey input works too
    assert torch.allclose(gray_border, border)
    smoothed, smoothed_whole = frame_difference_motion(prev, frames, sigma=2.0)
    # the blur (reach 6 px) keeps the sum away from the edges and does not carry the centre patch into the band
    assert smoothed[0] == 0 and smoothed[1] > 0 and torch.allclose(smoothed_whole[0], whole[0], atol=1e-4)
    with pytest.raises(ValueError, match="pair"):
        frame_difference_motion(prev)
    with pytest.raises(ValueError, match="same shape"):
        frame_difference_motion(prev, frames[..., :30])
    with pytest.raises(ValueError, match=r"\(B, C, H, W\)"):
        frame_difference_motion(prev[0], frames[0])
    with pytest.raises(ValueError, match="band"):
        frame_difference_motion(prev, frames, band=0.8)


def test_select_features_rule_and_forced_modes():
    border, whole = torch.tensor([0.0, 0.0, 0.02, 0.02]), torch.tensor([0.001, 0.0, 0.03, 0.0])
    assert select_features(border, whole, 0.003, 0.0001).tolist() == [MOTION, STATIC, STATIC, STATIC]
    for mode, code in (("static", STATIC), ("motion", MOTION), ("both", BOTH)):
        assert select_features(border, whole, mode=mode).tolist() == [code] * 4
        assert FEATURE_SETS[code] == mode
    with pytest.raises(ValueError, match="mode"):
        select_features(border, whole, mode="colour")
    with pytest.raises(ValueError, match="border, whole"):
        select_features(border, whole[:2])


def _selected(scenario: str, seed: int) -> torch.Tensor:
    video = SyntheticClip(scenario, seed=seed, frames=40).batch()
    return select_features(*frame_difference_motion(video[:-1], video[1:]))


def test_selection_still_camera_chooses_motion():
    codes = _selected("moving_object", seed=3)  # still camera, the object always moves
    assert (codes == MOTION).float().mean() >= 0.8


def test_selection_panning_camera_chooses_static():
    codes = _selected("camera_pan", seed=3)  # motion only at the slow start and end of the eased pan
    assert (codes == STATIC).float().mean() >= 0.6


# ------------------------------------------------------------------------------------------ motion features

# the torch Lucas-Kanade and a wide splat (sigma 8 px) on a small frame; the motion maps at full size
SMALL_FLOW = FlowConfig(max_points=300, margin=4, backend="torch", sigma=8.0)
SMALL = MotionFeaturesConfig(contrast=MotionContrastConfig(working_side=None))


def _moving_patch_pair(shift: int = 3) -> tuple[torch.Tensor, torch.Tensor, tuple[slice, slice]]:
    """A textured 96 x 128 background, still, and a textured 24 x 28 patch moved ``shift`` px to the right."""
    rng = np.random.default_rng(0)
    background = torch.from_numpy(rng.random((3, 24, 32))).float()
    background = torch.nn.functional.interpolate(background[None], size=(96, 128), mode="bicubic").clamp(0, 1)
    patch = torch.from_numpy(rng.random((3, 6, 7))).float()
    patch = torch.nn.functional.interpolate(patch[None], size=(24, 28), mode="bicubic").clamp(0, 1)
    prev, frames = background.clone(), background.clone()
    prev[..., 36:60, 40:68] = patch
    frames[..., 36:60, 40 + shift : 68 + shift] = patch
    return prev, frames, (slice(36, 60), slice(40 + shift, 68 + shift))


def test_motion_maps_highest_on_the_moving_patch():
    prev, frames, (rows, cols) = _moving_patch_pair()
    maps, field = MotionSaliency(SMALL_FLOW, SMALL)(prev, frames)
    assert maps.shape == (1, 3, 96, 128) and field.shape == (1, 2, 96, 128)
    # the splat (sigma 8) smooths the 3 px step over the patch's edges; far from the patch the field is still
    assert field[0, 0, rows, cols].median() > 1.5 and field[0, :, :10].abs().max() < 0.1
    inside = torch.zeros(96, 128, dtype=torch.bool)
    inside[rows, cols] = True
    for k, name in enumerate(MOTION_FEATURES):
        peak = divmod(int(maps[0, k].argmax()), 128)
        assert inside[peak], name
        assert maps[0, k][inside].mean() > 3 * maps[0, k][~inside].mean(), name
        assert 0.0 <= maps[0, k].min() and maps[0, k].max() <= 1.0


def test_still_pair_and_uniform_fields_give_zero_maps():
    prev, _, _ = _moving_patch_pair()
    maps, field = MotionSaliency(SMALL_FLOW, SMALL)(prev, prev)
    assert field.abs().max() == 0 and maps.abs().max() == 0
    still = MotionFeaturesConfig(min_relative_motion=0.0)  # no gate: the operators themselves
    pan = torch.full((2, 2, 48, 64), 3.0)
    pan[:, 1] = -1.5
    noisy_pan = pan + 0.05 * torch.randn(pan.shape, generator=torch.Generator().manual_seed(0))
    for name, builder in MOTION_FEATURES.items():
        assert builder(still)(torch.zeros(2, 2, 48, 64)).abs().max() == 0, name
        assert builder(still)(pan).abs().max() == 0, name
        raw = builder(still)(noisy_pan)  # noise normalised to [0, 1], but never NaN
        assert torch.isfinite(raw).all() and raw.min() >= 0 and raw.max() <= 1, name
        gated = builder(MotionFeaturesConfig())(noisy_pan)  # default gate: 0.15 px of relative motion is still
        assert gated.abs().max() == 0, name
    assert torch.allclose(relative_motion(pan), torch.zeros(2), atol=1e-5)


def test_motion_batch_mixes_still_and_moving_frames():
    prev, frames, _ = _moving_patch_pair()
    module = MotionSaliency(SMALL_FLOW, SMALL)
    single, field = module(prev, frames)
    maps, fields = module(torch.cat([prev, prev]), torch.cat([frames, prev]))  # frame 1 is still
    assert torch.allclose(fields[:1], field, atol=1e-5)
    assert torch.allclose(maps[:1], single, atol=1e-4) and maps[1].abs().max() == 0


def test_motion_saliency_backends_agree():
    prev, frames, _ = _moving_patch_pair()
    torch_maps, torch_field = MotionSaliency(SMALL_FLOW, SMALL)(prev, frames)
    cv_maps, cv_field = MotionSaliency(dataclasses.replace(SMALL_FLOW, backend="opencv"), SMALL)(prev, frames)
    assert (torch_field - cv_field).abs().mean() < 0.01  # measured: 1e-4 px
    assert (torch_maps - cv_maps).abs().mean() < 0.01  # measured: 1e-4


def test_motion_contrast_gradcheck():
    torch.manual_seed(0)
    field = (3.0 * torch.rand(1, 2, 12, 12, dtype=torch.float64)).requires_grad_()
    operator = MOTION_FEATURES["motion_contrast"](MotionFeaturesConfig(contrast=MotionContrastConfig(levels=2)))
    assert torch.autograd.gradcheck(operator, (field,))


def test_motion_input_checks():
    module = MotionSaliency(SMALL_FLOW, SMALL)
    prev, frames, _ = _moving_patch_pair()
    with pytest.raises(ValueError, match="pair"):
        module(prev)
    with pytest.raises(ValueError, match="same shape"):
        module(prev, frames[..., :64])
    with pytest.raises(ValueError, match=r"\(B, 3, H, W\)"):
        module(prev[:, :1], frames[:, :1])
    with pytest.raises(ValueError, match=r"\(B, 2, H, W\)"):
        MOTION_FEATURES["motion_distribution"](SMALL)(torch.zeros(1, 3, 8, 8))
    with pytest.raises(ValueError, match="NaN"):
        module.feature_maps(torch.full((1, 2, 8, 8), float("nan")))
    with pytest.raises(ValueError, match="names"):
        MotionSaliency(SMALL_FLOW, SMALL, names=["motion_colour"])
    # a section built in Python is checked as a config file is, naming the key
    with pytest.raises(ConfigError, match="features.motion.center_surround.bins: got 1"):
        MotionSaliency(motion=MotionFeaturesConfig(center_surround=MotionHistogramConfig(bins=1)))
    with pytest.raises(ConfigError, match="flow.backend: got 'cuda'"):
        MotionSaliency(FlowConfig(backend="cuda"))
    with pytest.raises(ConfigError, match="features.motion.contrast.window: got 4, allowed: an odd integer in"):
        MotionSaliency(SMALL_FLOW, MotionFeaturesConfig(contrast=MotionContrastConfig(window=4)))


# ------------------------------------------------------------------------------------------ learned map (fusion.learned)


def _learned(module, checkpoint=None, weight=0.5, name="learned"):
    from saltorch.config import LearnedMapConfig

    return LearnedMapConfig(module=module, checkpoint=checkpoint, weight=weight, name=name)


class _HalfMap(torch.nn.Module):
    """A map of 0.5 everywhere with one learnable scale: a learned map a test can check by hand."""

    def __init__(self) -> None:
        super().__init__()
        self.scale = torch.nn.Parameter(torch.tensor(0.5))

    def forward(self, frames: torch.Tensor) -> torch.Tensor:
        return self.scale * torch.ones_like(frames[:, :1])


def test_learned_map_joins_the_fusion_with_its_weight(tmp_path):
    torch.save({"scale": torch.tensor(0.75)}, tmp_path / "half.pt")
    module = StaticSaliency(FeaturesConfig(), ["contrast"], [1.0], learned=_learned(f"{__name__}:_HalfMap",
                                                                                    str(tmp_path / "half.pt")))
    assert module.names == ["contrast", "learned"] and module.weights.tolist() == [1.0, 0.5]
    assert not module.learned_map.training  # loaded in eval mode
    image = torch.full((2, 3, 24, 32), 0.2)
    image[:, 0, 8:16, 10:20] = 0.9
    maps, fused = module(image)
    contrast = StaticSaliency(FeaturesConfig(), ["contrast"], [1.0]).feature_maps(image)
    assert torch.allclose(maps[:, :1], contrast) and torch.equal(maps[:, 1:], torch.full((2, 1, 24, 32), 0.75))
    # weights 1 : 0.5 renormalised to 2/3 : 1/3; a constant map adds a constant, which the min-max removes
    assert torch.allclose(fused, fuse_maps(maps, torch.tensor([2 / 3, 1 / 3])))
    assert torch.allclose(fused, min_max_normalize(contrast), atol=1e-6)
    # the map is computed in the caller's grad mode: it can be trained through the fusion
    fuse_maps(module.feature_maps(image), module.weights)[..., :4, :4].sum().backward()
    assert module.learned_map.scale.grad is not None


@pytest.mark.parametrize(
    "path, message",
    [
        ("saltorch.saliency.models.TinySaliencyNet", "allowed: an import path 'package.module:Class'"),
        ("saltorch.nonexistent:Net", "cannot import 'saltorch.nonexistent'"),
        ("saltorch.saliency.models:Missing", "'saltorch.saliency.models' has no 'Missing'"),
        ("saltorch.saliency.fusion:fuse_maps", "is not a torch.nn.Module class"),
        ("torch.nn:Conv2d", r"cannot build torch.nn:Conv2d\(\) with no arguments"),
    ],
)
def test_learned_map_bad_import_paths(path, message):
    from saltorch.errors import ConfigError

    with pytest.raises(ConfigError, match=f"fusion.learned.module: .*{message}"):
        StaticSaliency(FeaturesConfig(), ["contrast"], [1.0], learned=_learned(path))


def test_learned_map_bad_checkpoints_and_outputs(tmp_path):
    from saltorch.errors import ConfigError

    with pytest.raises(ConfigError, match="fusion.learned.checkpoint: .*missing.pt: file does not exist"):
        StaticSaliency(FeaturesConfig(), ["contrast"], [1.0],
                       learned=_learned("saltorch.saliency.models:TinySaliencyNet", str(tmp_path / "missing.pt")))
    torch.save({"scale": torch.tensor(1.0)}, tmp_path / "other.pt")
    with pytest.raises(ConfigError,
                       match="fusion.learned.checkpoint: .*other.pt does not fit saltorch.saliency.models:Tiny"):
        StaticSaliency(FeaturesConfig(), ["contrast"], [1.0],
                       learned=_learned("saltorch.saliency.models:TinySaliencyNet", str(tmp_path / "other.pt")))
    (tmp_path / "junk.pt").write_text("not a checkpoint")
    with pytest.raises(ConfigError, match="fusion.learned.checkpoint: .*junk.pt: cannot read"):
        StaticSaliency(FeaturesConfig(), ["contrast"], [1.0],
                       learned=_learned("saltorch.saliency.models:TinySaliencyNet", str(tmp_path / "junk.pt")))
    with pytest.raises(ConfigError, match="fusion.learned.name"):
        StaticSaliency(FeaturesConfig(), ["contrast"], [1.0], learned=_learned("torch.nn:Identity", name="contrast"))
    identity = StaticSaliency(FeaturesConfig(), ["contrast"], [1.0], learned=_learned("torch.nn:Identity"))
    with pytest.raises(ConfigError, match=r"torch.nn:Identity returned \(1, 3, 16, 16\) .* expected \(B, 1, H, W\)"):
        identity.feature_maps(torch.rand(1, 3, 16, 16))


def test_learned_map_off_by_default():
    from saltorch.config import Config

    config = Config()
    assert config.fusion.learned.module is None
    module = StaticSaliency.from_config(config)
    assert module.learned_map is None and module.names == ["contrast", "center_surround", "distribution"]
    assert module.weights.tolist() == pytest.approx([0.3, 0.45, 0.25])


def test_checkpoint_paths_in_a_package_or_on_disk(tmp_path):
    from saltorch.saliency.fusion import checkpoint_path

    shipped = checkpoint_path("saltorch:checkpoints/tiny_saliency_ecssd.pt")
    assert shipped.is_file() and shipped.name == "tiny_saliency_ecssd.pt"
    for plain in ("results/saliency_cnn/checkpoint.pt", str(tmp_path / "net.pt"), "C:\\nets\\net.pt"):
        assert checkpoint_path(plain) == plain  # a path (a drive letter is not a package)
    with pytest.raises(ConfigError, match="fusion.learned.checkpoint: nopackage:net.pt: no package 'nopackage'"):
        checkpoint_path("nopackage:net.pt")
