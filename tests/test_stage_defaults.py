"""One owner per setting: every stage built with no arguments runs what configs/default.yaml runs, and the
config's choices, the YAML's documented options and the registries name the same things."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import pytest
import torch

from saltorch.config import Config, load_config, registry_names
from saltorch.data import SyntheticClip
from saltorch.errors import ConfigError
from saltorch.saliency.detection import SalientObjectDetector
from saltorch.saliency.fusion import MotionSaliency, StaticSaliency
from saltorch.tracking.attention import ObjectAttention, Redetect
from saltorch.tracking.filter import ParticleFilter
from saltorch.tracking.learning import LearnableTracker
from saltorch.tracking.likelihood import BoxScorer, RegionScorer

DEFAULT_YAML = Path(__file__).resolve().parents[1] / "configs" / "default.yaml"


@pytest.fixture(scope="module")
def default() -> Config:
    return load_config(DEFAULT_YAML)


@pytest.fixture(scope="module")
def frames() -> torch.Tensor:
    return SyntheticClip("moving_object", seed=1, frames=2).batch()


def test_the_config_defaults_are_default_yaml(default):
    assert default == Config()


def test_static_saliency(default, frames):
    bare, built = StaticSaliency(), StaticSaliency.from_config(default)
    assert bare.names == built.names and torch.equal(bare.weights, built.weights)
    assert torch.equal(bare.feature_maps(frames[:1]), built.feature_maps(frames[:1]))


def test_motion_saliency(default, frames):
    bare, built = MotionSaliency(), MotionSaliency.from_config(default)
    assert bare.flow == default.flow and bare.motion == default.features.motion and bare.names == built.names
    assert torch.equal(bare(frames[:1], frames[1:])[0], built(frames[:1], frames[1:])[0])


def test_particle_score(default, frames):
    saliency = frames[1:, :1]
    previous = torch.tensor([[100.0, 80.0, 40.0, 30.0]])
    histogram = BoxScorer(saliency, frames[:1]).histograms(previous.view(1, 1, 4))[:, 0]
    particles = previous.view(1, 1, 4) + torch.randn(1, 30, 4, generator=torch.Generator().manual_seed(0))
    bare = BoxScorer(saliency, frames[1:], previous_box=previous, previous_histogram=histogram)
    built = BoxScorer(saliency, frames[1:], default.likelihood, previous_box=previous, previous_histogram=histogram)
    assert bare.config == default.likelihood and torch.equal(bare(particles), built(particles))
    region = RegionScorer(saliency, frames[1:], previous_box=previous[0], previous_histogram=histogram)
    assert region.config == default.likelihood
    assert torch.allclose(region(particles), built(particles), atol=1e-6)


def test_particle_filter(default):
    box, size = torch.tensor([[40.0, 30.0, 20.0, 16.0]]), (120, 160)
    bare = ParticleFilter(box, size, generator=torch.Generator().manual_seed(2))
    built = ParticleFilter.from_config(default, box, size, torch.Generator().manual_seed(2))
    assert torch.equal(bare.particles, built.particles) and bare.num_particles == default.tracker.particles
    assert bare.resampler is built.resampler and bare.estimator is built.estimator
    assert bare.ess_fraction == default.tracker.ess_fraction and bare.min_size == default.tracker.min_size


def test_detection(default, frames):
    bare, built = SalientObjectDetector(), SalientObjectDetector.from_config(default)
    assert bare.config == default.detection and bare.single_component == built.single_component
    maps = StaticSaliency().feature_maps(frames[:1])
    assert torch.equal(bare(maps, frames[:1], [0.3, 0.45, 0.25])[1], built(maps, frames[:1], [0.3, 0.45, 0.25])[1])


def test_attention_policy(default):
    attention = ObjectAttention(0, new_filter=None)
    assert isinstance(attention.policy, Redetect) and default.attention.shift == "redetect"
    assert attention.settings == default.attention and attention.target is None  # the paper: no target map


def test_differentiable_twin(default):
    bare, built = LearnableTracker(), LearnableTracker.from_config(default)
    assert bare.config == default
    for (name, value), (_, other) in zip(bare.named_parameters(), built.named_parameters()):
        assert torch.equal(value, other), name
    assert bare.num_particles == default.tracker.particles and bare.likelihood == default.likelihood


def _registry_fields(section, prefix=""):
    for item in dataclasses.fields(section):
        value = getattr(section, item.name)
        if dataclasses.is_dataclass(value):
            yield from _registry_fields(value, f"{prefix}{item.name}.")
        elif "registry" in item.metadata:
            yield prefix + item.name, item.metadata["registry"]


def test_default_yaml_documents_the_registries_choices():
    # a key whose value is picked from a registry lists exactly the registry's names in its comment
    # (`resample: systematic  # systematic | multinomial | ...`); the lists of features are its own keys
    lines = DEFAULT_YAML.read_text().splitlines()
    checked = 0
    for key, registry in _registry_fields(Config()):
        leaf = key.rsplit(".", 1)[-1]
        for line in lines:
            match = re.match(rf"\s*{leaf}:\s*\S+\s*#\s*(.*)", line)
            if match and "|" in match.group(1):
                documented = {re.match(r"\s*(\w+)", part).group(1) for part in match.group(1).split("|")}
                assert documented == set(registry_names(registry)), key
                checked += 1
    assert checked >= 5  # resample, estimate, form, edges, shift, solver, band_unit, displacement_scale


def test_every_registry_name_is_accepted_and_others_are_not():
    for key, registry in _registry_fields(Config()):
        is_list = isinstance(_get(Config(), key), list)
        if not is_list:
            for name in registry_names(registry):
                assert _get(load_config(None, [f"{key}={name}"]), key) == name
        with pytest.raises(ConfigError, match=f"{key}: got"):
            load_config(None, [f"{key}=[no_such_name]" if is_list else f"{key}=no_such_name"])


def _get(config, key):
    for part in key.split("."):
        config = getattr(config, part)
    return config
