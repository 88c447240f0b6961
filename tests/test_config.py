from __future__ import annotations

from pathlib import Path

import pytest

from saltorch.config import CONFIGS, Config, config_path, dump_config, load_config, named_configs, parse_override
from saltorch.errors import ConfigError

REPO = Path(__file__).resolve().parents[1]
DEFAULT = REPO / "configs" / "default.yaml"


def test_default_yaml_equals_dataclass_defaults():
    assert load_config(DEFAULT) == Config()


def test_every_config_under_configs_loads():
    for path in sorted([*(REPO / "configs").glob("*.yaml"), *(REPO / "configs" / "ablations").glob("*.yaml")]):
        load_config(path)  # (configs/sweeps holds sweep files, not configs)


def test_every_shipped_config_has_a_name_and_loads_by_it(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # names work from any directory
    files = {p.resolve() for p in [*(REPO / "configs").glob("*.yaml"),
                                   *(REPO / "configs" / "ablations").glob("*.yaml")]}
    named = named_configs()
    assert {p.resolve() for p in named.values()} == files
    assert named["target_aware"] == CONFIGS / "target_aware.yaml" and "ablations/target_aware_hog" in named
    assert not any(name.startswith("sweeps/") for name in named)
    for name, path in named.items():
        assert load_config(name) == load_config(path), name
    assert load_config("target_aware", ["seed=4"]).seed == 4


def test_a_path_wins_over_a_name_and_an_unknown_name_lists_the_known(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "default").write_text("seed: 9\n")  # a file of that name, given as a path
    assert load_config("default").seed == 9
    assert config_path("target_aware") == CONFIGS / "target_aware.yaml"
    with pytest.raises(ConfigError) as error:
        load_config("target_awar")
    message = str(error.value)
    assert message.startswith("target_awar: neither a config file nor a named config; known names: default, ")
    assert "target_aware" in message and "\n" not in message
    with pytest.raises(ConfigError, match=r"^elsewhere/target_aware\.yaml: config file does not exist"):
        load_config("elsewhere/target_aware.yaml")  # a path is a path: no fallback to the name


def test_a_config_starts_from_its_base_and_sets_only_what_it_changes(tmp_path):
    (tmp_path / "sub").mkdir()
    (tmp_path / "base.yaml").write_text("tracker:\n  particles: 300\n  min_size: 6.0\nlikelihood: {object_gain: 7}\n")
    (tmp_path / "sub" / "middle.yaml").write_text("base: ../base.yaml\ntracker: {particles: 50}\n")
    (tmp_path / "sub" / "leaf.yaml").write_text("base: middle.yaml\nlikelihood: {spatial_gain: 3}\n")
    config = load_config(tmp_path / "sub" / "leaf.yaml", ["tracker.min_size=5"])
    assert config.tracker.particles == 50  # the middle file over the base
    assert config.likelihood.object_gain == 7.0 and config.likelihood.spatial_gain == 3.0  # sections merge
    assert config.tracker.min_size == 5.0  # overrides over every file
    expected = Config()
    expected.tracker.particles, expected.tracker.min_size = 50, 5.0
    expected.likelihood.object_gain, expected.likelihood.spatial_gain = 7.0, 3.0
    assert config == expected


def test_every_target_aware_ablation_changes_one_component_of_target_aware():
    # but target_aware_before, the config at cc4c758 (its later parts change five sections), run beside it
    target_aware = load_config(REPO / "configs" / "target_aware.yaml")
    for path in sorted((REPO / "configs" / "ablations").glob("target_aware_*.yaml")):
        ablation = load_config(path)
        changed = {section for section in ("data", "fusion", "likelihood", "tracker", "template", "attention")
                   if getattr(ablation, section) != getattr(target_aware, section)}
        if path.name == "target_aware_before.yaml":
            assert changed == {"data", "likelihood", "tracker", "template", "attention"}, changed
        else:
            assert len(changed) == 1, (path.name, changed)


@pytest.mark.parametrize("text, message", [
    ("base: missing.yaml\n", "missing.yaml: config file does not exist (the base of"),
    ("base: self.yaml\n", "base: self.yaml leads back to itself"),
    ("base: [a]\n", "base: got ['a'], allowed: the path of another config file"),
])
def test_a_bad_base_is_one_message_naming_the_file(tmp_path, text, message):
    path = tmp_path / "self.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=message.replace("[", "\\[").replace("]", "\\]").replace("(", "\\(")):
        load_config(path)


def test_overrides_are_typed():
    config = load_config(DEFAULT, ["tracker.particles=250", "fusion.weights=[2, 1, 1]", "data.max_side=null",
                                   "likelihood.object_gain=7", "output.video=false", "data.path=2024"])
    assert config.tracker.particles == 250
    assert config.fusion.weights == [2.0, 1.0, 1.0]
    assert config.data.max_side is None
    assert config.likelihood.object_gain == 7.0 and isinstance(config.likelihood.object_gain, float)
    assert config.output.video is False
    assert config.data.path == "2024"  # a string field keeps the text as written


def test_override_with_equals_in_value():
    assert parse_override("data.path=a=b.mp4") == ("data.path", "a=b.mp4")


def test_dump_round_trip(tmp_path):
    config = load_config(DEFAULT, ["tracker.particles=33", "features.contrast.color_space=lab"])
    path = tmp_path / "resolved.yaml"
    path.write_text(dump_config(config))
    assert load_config(path) == config


@pytest.mark.parametrize(
    "override, message",
    [
        ("tracker.particles=-3", r"tracker\.particles: got -3, allowed: an integer in \[1, 100000\]"),
        ("tracker.partcles=3", r"tracker\.partcles: unknown key, allowed keys here: .*particles"),
        ("tracker.init=foo", r"tracker\.init: got 'foo', allowed: one of 'groundtruth', 'saliency'"),
        ("tracker.particles=abc", r"tracker\.particles: got 'abc'"),
        ("tracker.particles=2.5", r"tracker\.particles: got 2\.5"),
        ("output.video=1", r"output\.video: got 1, allowed: true or false"),
        ("data.max_side=5", r"data\.max_side: got 5, allowed: an integer in \[16, 8192\] or null"),
        ("tracker.motion_noise=[0.1]", r"tracker\.motion_noise: got \[0\.1\], allowed: 4 numbers"),
        ("fusion.weights=[1, 2]", r"fusion\.weights: got 2 weights for 3 features"),
        ("fusion.features=[nope]", r"fusion\.features: got \['nope'\], allowed: a list of one of 'contrast'"),
        ("tracker=3", r"tracker: got 3, allowed: a mapping"),
        ("nokey=1", r"nokey: unknown key"),
        ("tracker.ess_fraction=1.5", r"tracker\.ess_fraction: got 1\.5, allowed: a number in \[0\.0, 1\.0\]"),
    ],
)
def test_bad_values_name_key_value_and_allowed(override, message):
    with pytest.raises(ConfigError, match=message) as raised:
        load_config(DEFAULT, [override])
    assert str(raised.value).startswith(str(DEFAULT))
    assert "\n" not in str(raised.value)


def test_override_without_equals_sign():
    with pytest.raises(ConfigError, match=r"override 'tracker\.particles': expected key\.sub=value"):
        load_config(DEFAULT, ["tracker.particles"])


def test_missing_and_malformed_files(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        load_config(tmp_path / "nope.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("tracker:\n  particles: [1,\n")
    with pytest.raises(ConfigError, match=r"bad\.yaml: line \d+ not valid YAML"):
        load_config(bad)
    scalar = tmp_path / "scalar.yaml"
    scalar.write_text("3\n")
    with pytest.raises(ConfigError, match="mapping"):
        load_config(scalar)


@pytest.mark.parametrize(
    "name, key, value",
    [
        ("static_only", "fusion.selection", "static"),
        ("motion_only", "fusion.selection", "motion"),
        ("no_spatial_coherence", "likelihood.spatial_gain", 0.0),
        ("no_temporal_coherence", "likelihood.histogram_gain", 0.0),
        ("fixed_weights", "fusion.weighting", "fixed"),
        ("gmm_distribution", "features.distribution.method", "gmm"),
    ],
)
def test_variant_configs_change_one_thing(name, key, value):
    import dataclasses

    variant = load_config(REPO / "configs" / f"{name}.yaml")
    node = variant
    for part in key.split("."):
        node = getattr(node, part)
    assert node == value

    def flat(config, prefix=""):
        out = {}
        for field in dataclasses.fields(config):
            item = getattr(config, field.name)
            out.update(flat(item, f"{prefix}{field.name}.") if dataclasses.is_dataclass(item) else {prefix + field.name: item})
        return out

    changed = {k for k, v in flat(variant).items() if flat(Config())[k] != v}
    assert changed and all(k.startswith(key.rsplit(".", 1)[0]) for k in changed), changed
