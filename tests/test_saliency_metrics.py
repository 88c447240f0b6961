"""The field's saliency metrics: cases worked by hand, and every figure against pysodmetrics itself (installed
without its dependencies, so that the contrib build of OpenCV stays the one imported)."""

import functools
import importlib.metadata
import importlib.util
import math
import sys
import types

import cv2
import numpy as np
import pytest

from saltorch.evaluation.experiment import ECSSD
from saltorch.evaluation.saliency_metrics import (
    SALIENCY_SCORES,
    SaliencyScores,
    adaptive_e_measure,
    adaptive_f_measure,
    e_measure_curve,
    f_measure_curve,
    normalized_map,
    s_measure,
    saliency_scores,
    weighted_f_measure,
)


@functools.cache
def load_reference():
    """pysodmetrics' ``sod_metrics`` module, loaded without its package ``__init__`` (which imports scikit-learn
    for a metric not used here); None where it is not installed."""
    found = importlib.util.find_spec("py_sod_metrics")
    if found is None:
        return None
    package = types.ModuleType("py_sod_metrics")
    package.__path__ = list(found.submodule_search_locations)
    previous = sys.modules.get("py_sod_metrics")
    sys.modules["py_sod_metrics"] = package
    try:
        for name in ("utils", "sod_metrics"):
            spec = importlib.util.spec_from_file_location(f"py_sod_metrics.{name}",
                                                          f"{package.__path__[0]}/{name}.py")
            module = importlib.util.module_from_spec(spec)
            sys.modules[spec.name] = module
            spec.loader.exec_module(module)
        return sys.modules["py_sod_metrics.sod_metrics"]
    finally:
        if previous is not None:
            sys.modules["py_sod_metrics"] = previous


def reference_results(pairs):
    """pysodmetrics' figures over ``(uint8 map, uint8 mask)`` pairs, named as :data:`SALIENCY_SCORES`."""
    metrics = load_reference()
    if metrics is None:
        pytest.skip("pysodmetrics is not installed (pip install --no-deps pysodmetrics==1.6.2)")
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # its Fmeasure class says FmeasureV2 will replace it
        f, e, s, w, mae = (metrics.Fmeasure(), metrics.Emeasure(), metrics.Smeasure(), metrics.WeightedFmeasure(),
                           metrics.MAE())
    for pred, gt in pairs:
        for metric in (f, e, s, w, mae):
            metric.step(pred=pred, gt=gt)
    fm, em = f.get_results()["fm"], e.get_results()["em"]
    return {"max_f": fm["curve"].max(), "mean_f": fm["curve"].mean(), "adaptive_f": fm["adp"],
            "mae": mae.get_results()["mae"], "s_measure": s.get_results()["sm"], "max_e": em["curve"].max(),
            "mean_e": em["curve"].mean(), "adaptive_e": em["adp"], "weighted_f": w.get_results()["wfm"]}


def synthetic_pairs(count=6, seed=0):
    """Blurred noisy blobs against disc masks, with a flat map, an empty mask and a full mask among them."""
    rng = np.random.default_rng(seed)
    pairs = []
    for index in range(count):
        height, width = rng.integers(20, 60, 2)
        yy, xx = np.mgrid[:height, :width]
        cy, cx, radius = rng.uniform(0.3, 0.7) * height, rng.uniform(0.3, 0.7) * width, rng.uniform(4, 12)
        gt = ((yy - cy) ** 2 + (xx - cx) ** 2 < radius ** 2).astype(np.uint8) * 255
        shifted = np.roll(gt, rng.integers(-4, 5, 2), axis=(0, 1)).astype(np.float64)
        pred = cv2.GaussianBlur(shifted, (0, 0), 3) * 0.7 + rng.uniform(0, 80, gt.shape)
        pairs.append((np.clip(pred, 0, 255).astype(np.uint8), gt))
    pairs.append((np.full((30, 40), 90, np.uint8), pairs[0][1][:30, :40].copy() if pairs[0][1].shape[0] >= 30
                  and pairs[0][1].shape[1] >= 40 else np.pad(pairs[0][1], 40)[:30, :40]))  # a flat map
    pairs.append((pairs[1][0], np.zeros_like(pairs[1][1])))  # no object
    pairs.append((pairs[2][0], np.full_like(pairs[2][1], 255)))  # the whole image is the object
    return pairs


def ours(pairs):
    scores = SaliencyScores()
    for pred, gt in pairs:
        scores.add(pred, gt)
    return scores.results()


def test_every_figure_equals_pysodmetrics_on_synthetic_maps():
    pairs = synthetic_pairs()
    expected = reference_results(pairs)
    got = ours(pairs)
    for name in SALIENCY_SCORES:
        assert got[name] == pytest.approx(expected[name], abs=1e-9), name


def test_every_figure_equals_pysodmetrics_on_ecssd():
    images = sorted((ECSSD / "images").glob("*.jpg"))[:6] if ECSSD.is_dir() else []
    if not images:
        pytest.skip(f"ECSSD is not at {ECSSD}")
    pairs = []
    for image in images:
        grey = cv2.imread(str(image), cv2.IMREAD_GRAYSCALE)
        mask = cv2.imread(str(ECSSD / "masks" / f"{image.stem}.png"), cv2.IMREAD_GRAYSCALE)
        pairs.append((cv2.GaussianBlur(grey, (0, 0), 5), mask))  # a poor map: every score away from its bounds
    expected = reference_results(pairs)
    got = ours(pairs)
    for name in SALIENCY_SCORES:
        assert got[name] == pytest.approx(expected[name], abs=1e-9), name


def test_the_dataset_max_f_is_of_the_mean_curve_not_the_mean_of_each_images_best():
    gt = np.zeros((10, 10), bool)
    gt[:, :5] = True
    high = np.where(gt, 1.0, np.tile(np.linspace(0, 0.8, 10), (10, 1)))  # perfect above 0.8 only
    low = np.where(gt, 0.2, 0.0)
    low[0, 9] = 1.0  # one bright background pixel: perfect at thresholds up to 0.2 only
    scores = SaliencyScores()
    best = [scores.add(pred, gt)["f_curve"].max() for pred in (high, low)]
    assert min(best) > 0.98  # (the bright pixel is above every threshold: precision 50/51 for the second)
    results = scores.results()
    assert results["max_f"] < 0.9  # the two maps peak at different thresholds
    assert results["max_f"] == pytest.approx(np.max(np.mean([s["f_curve"] for s in scores.images], axis=0)))


def test_worked_by_hand():
    gt = np.zeros((8, 8), bool)
    gt[2:6, 2:6] = True
    perfect = gt.astype(np.float64)
    scores = saliency_scores(perfect, gt)
    assert scores["f_curve"].max() == pytest.approx(1.0) and scores["mae"] == 0
    assert scores["s_measure"] == pytest.approx(1.0) and scores["e_curve"].max() == pytest.approx(1.0, abs=1e-12 + 1 / 63)
    assert scores["weighted_f"] == pytest.approx(1.0) and scores["adaptive_f"] == pytest.approx(1.0)
    # E-measure of a perfect binary map: every pixel aligned (1), summed over 64 pixels, over 64 - 1
    assert e_measure_curve(*normalized_map(perfect, gt))[0] == pytest.approx(64 / 63)
    # half the object found, nothing else: precision 1, recall 1/2, F = 1.3 * 0.5 / (0.3 + 0.5)
    half = np.zeros((8, 8))
    half[2:6, 2:4] = 1
    pred, truth = normalized_map(half, gt)
    assert f_measure_curve(pred, truth).max() == pytest.approx(1.3 * 0.5 / 0.8)
    assert adaptive_f_measure(pred, truth) == pytest.approx(1.3 * 0.5 / 0.8)
    inverted = 1 - perfect
    assert s_measure(*normalized_map(inverted, gt)) == pytest.approx(0.0, abs=1e-12)
    assert weighted_f_measure(*normalized_map(inverted, gt)) < 0.1 < weighted_f_measure(pred, truth)
    # no object: S-measure is 1 - mean of the map, weighted F is 0
    empty = np.zeros((8, 8), bool)
    pred, truth = normalized_map(np.full((8, 8), 0.25), empty)
    assert s_measure(pred, truth) == pytest.approx(1 - 64 / 255) and weighted_f_measure(pred, truth) == 0  # 8 bits
    assert adaptive_e_measure(pred, truth) == pytest.approx(64 / 63)  # below twice its mean: none salient, rightly


def test_a_float_map_is_scored_as_the_png_it_is_saved_as():
    rng = np.random.default_rng(1)
    gt = rng.random((20, 30)) > 0.6
    value = rng.random((20, 30))
    png = np.round(value * 255).astype(np.uint8)
    a, b = saliency_scores(value, gt), saliency_scores(png, gt.astype(np.uint8) * 255)
    for name in ("adaptive_f", "mae", "s_measure", "weighted_f"):
        assert a[name] == b[name]
    np.testing.assert_array_equal(a["f_curve"], b["f_curve"])


@pytest.mark.parametrize("saliency, mask, message", [
    (np.zeros((4, 5)), np.zeros((5, 4), bool), "expected the same"),
    (np.zeros((0, 0)), np.zeros((0, 0), bool), "empty"),
    (np.full((3, 3), 1.5), np.zeros((3, 3), bool), "in \\[0, 1\\]"),
    (np.full((3, 3), math.nan), np.zeros((3, 3), bool), "finite"),
])
def test_bad_maps_are_one_clear_error(saliency, mask, message):
    with pytest.raises(ValueError, match=message):
        normalized_map(saliency, mask)


def test_scoring_saliency_leaves_the_contrib_opencv_the_one_imported():
    """pysodmetrics asks for opencv-python-headless, which would shadow the contrib build (and CSRT); it is
    installed without its dependencies, and saltorch does not import it."""
    installed = {dist.metadata["Name"].lower() for dist in importlib.metadata.distributions()}
    assert "opencv-contrib-python-headless" in installed
    assert not {"opencv-python", "opencv-python-headless"} & installed
    assert hasattr(cv2, "TrackerCSRT") and hasattr(cv2, "ximgproc")
    assert "py_sod_metrics" not in sys.modules or "saltorch" not in sys.modules["py_sod_metrics"].__name__
