"""The public API: ``import saltorch`` names the entry points, and every module says what it exports."""

import importlib
import inspect
import pkgutil
import subprocess
import sys

import pytest

import saltorch

MODULES = sorted(
    info.name for info in pkgutil.walk_packages(saltorch.__path__, prefix="saltorch.") if not info.name.endswith("__main__")
)

# what a researcher reaches from ``import saltorch``, with the module that owns each name
ENTRY_POINTS = {
    "SalientTracker": "saltorch.tracking.tracker",
    "load_config": "saltorch.config",
    "Config": "saltorch.config",
    "load_clip": "saltorch.data",
    "open_clip": "saltorch.data.clips",
    "SyntheticClip": "saltorch.data.synthetic",
    "StaticSaliency": "saltorch.saliency.fusion",
    "MotionSaliency": "saltorch.saliency.fusion",
    "BoxScorer": "saltorch.tracking.likelihood",
    "ParticleFilter": "saltorch.tracking.filter",
    "LearnableTracker": "saltorch.tracking.learning",
    "iou": "saltorch.boxes",
    "center_error": "saltorch.boxes",
    "success_curve": "saltorch.evaluation.metrics",
    "success_auc": "saltorch.evaluation.metrics",
    "precision_curve": "saltorch.evaluation.metrics",
    "precision_at": "saltorch.evaluation.metrics",
    "TrackStep": "saltorch.tracking.protocol",
    "TrackResult": "saltorch.tracking.protocol",
}


def test_every_exported_name_resolves():
    assert len(saltorch.__all__) == len(set(saltorch.__all__))
    for name in saltorch.__all__:
        assert getattr(saltorch, name) is not None, name


@pytest.mark.parametrize("name", sorted(ENTRY_POINTS))
def test_entry_point_is_the_owning_modules_object(name):
    assert name in saltorch.__all__ and name in dir(saltorch)
    value = getattr(saltorch, name)
    assert value is getattr(importlib.import_module(ENTRY_POINTS[name]), name)
    assert inspect.getmodule(value).__name__ == ENTRY_POINTS[name]


def test_unknown_name_is_an_attribute_error():
    with pytest.raises(AttributeError, match="no_such_thing"):
        saltorch.no_such_thing  # noqa: B018
    assert not hasattr(saltorch, "no_such_thing")


def test_star_import_gives_every_entry_point():
    namespace: dict = {}
    exec("from saltorch import *", namespace)
    assert set(ENTRY_POINTS) <= set(namespace)
    assert namespace["SalientTracker"] is saltorch.SalientTracker


def test_import_saltorch_is_light():
    """The entry points load on first use: a bare ``import saltorch`` pulls in neither torch nor a stage."""
    code = "import sys, saltorch; print(sorted(m for m in sys.modules if m == 'torch' or m.startswith('saltorch.')))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_modules_are_found():
    assert {"saltorch.tracking.tracker", "saltorch.saliency.features.flow", "saltorch.data.clips",
            "saltorch.evaluation.metrics"} <= set(MODULES)


@pytest.mark.parametrize("module_name", MODULES)
def test_module_declares_all_and_every_name_exists(module_name):
    module = importlib.import_module(module_name)
    assert hasattr(module, "__all__"), f"{module_name} has no __all__"
    names = list(module.__all__)
    assert len(names) == len(set(names)), f"{module_name}.__all__ repeats a name"
    missing = [name for name in names if not hasattr(module, name)]
    assert not missing, f"{module_name}.__all__ names what it lacks: {missing}"
