"""Cross-validation over clips for fitted tracker parameters: folds, intervals, and the jobs of a k-fold run.

What a fitted parameter set is worth is its score on clips it never saw. This module holds the pieces
``experiments/learn_weights.py`` puts together, so that another search or learner can reuse them:

* folds over clip names (:func:`make_folds`), read back from a ``folds.json`` with every name checked
  (:func:`read_folds`);
* :func:`bootstrap_interval`: a percentile bootstrap over clips (the unit that varies most; frames of one
  clip are not independent), also for paired differences between two rows;
* :func:`random_points`: random search over what :class:`~saltorch.tracking.learning.LearnableTracker` fits (fusion
  weights on the simplex, gains and motion noise log-uniform around the config's), as config overrides;
* the per-clip caches and the jobs a process pool runs: :func:`prepare_clip` (the plain tracker's static
  maps of the whole clip, and the twin's frame tables of its first frames, on disk), :func:`score_track` (one
  plain track from the cached maps, scored) and :func:`train_fold` (the twin fitted on a fold's clips with
  early stopping on its validation clips, resumable).

Caches are ``torch.save`` files written atomically under a cache folder, named by the clip and a key of
everything that made them, so a changed setting never reads a stale file.
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from saltorch.config import load_config
from saltorch.errors import SaltorchError
from saltorch.evaluation.metrics import precision_at, success_auc
from saltorch.tracking.learning import LearnableTracker, clip_to_bounds, draw_noise, field_bounds, tracking_loss

__all__ = [
    "bootstrap_interval",
    "cache_paths",
    "make_folds",
    "prepare_clip",
    "random_points",
    "read_folds",
    "run_job",
    "score_track",
    "settings_key",
    "train_fold",
    "write_folds",
]

# frames per analysis call: bounds the feature operators' intermediate memory at 320 x 240
_ANALYSIS_CHUNK = 32


def settings_key(*parts) -> str:
    """A short stable key of JSON-serialisable ``parts`` (cache file names, score look-ups)."""
    return hashlib.sha1(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()[:16]


# -- folds ---------------------------------------------------------------------------------------------------
def make_folds(names: Sequence[str], count: int, seed: int = 0) -> list[list[str]]:
    """``count`` folds of the clip ``names``: shuffled by ``seed``, dealt in turn (sizes differ by at most
    one), each sorted.

    >>> make_folds(["a", "b", "c", "d", "e"], 2, seed=0)
    [['b', 'c', 'd'], ['a', 'e']]
    """
    names = list(names)
    if isinstance(count, bool) or not isinstance(count, int) or count < 2:
        raise ValueError(f"count: expected an integer >= 2, got {count!r}")
    if len(names) < count:
        raise ValueError(f"names: {len(names)} clips cannot fill {count} folds")
    if len(set(names)) != len(names):
        raise ValueError("names: a clip is named twice")
    order = np.random.default_rng(seed).permutation(len(names))
    return [sorted(names[i] for i in order[k::count]) for k in range(count)]


def write_folds(path: str | os.PathLike, folds: Sequence[Sequence[str]], seed: int | None = None) -> None:
    """Write ``folds`` as ``{"folds": [[names], ...], "seed": seed}`` to ``path`` (atomically)."""
    from saltorch.outputs import write_text

    write_text(path, json.dumps({"folds": [list(f) for f in folds], "seed": seed}, indent=1) + "\n")


def read_folds(path: str | os.PathLike, names: Sequence[str]) -> list[list[str]]:
    """The folds of a ``folds.json`` (:func:`write_folds`), each name checked against the clips ``names``.

    Raises:
        SaltorchError: naming ``path``: unreadable or not JSON, not ``{"folds": [[...], ...]}`` with at least
            two non-empty folds, a clip in two folds, or a name that is not one of ``names``.
    """
    path = Path(path)
    try:
        tree = json.loads(path.read_text())
    except (OSError, ValueError) as error:
        raise SaltorchError(f"{path}: cannot read the folds ({error})") from None
    folds = tree.get("folds") if isinstance(tree, dict) else None
    if (not isinstance(folds, list) or len(folds) < 2
            or not all(isinstance(f, list) and f and all(isinstance(n, str) for n in f) for f in folds)):
        raise SaltorchError(f"{path}: expected {{\"folds\": [[clip names], ...]}} with at least 2 non-empty folds")
    known, seen = set(names), set()
    for index, fold in enumerate(folds):
        for name in fold:
            if name not in known:
                raise SaltorchError(f"{path}: fold {index + 1} names {name!r}, which is not a clip under --clips")
            if name in seen:
                raise SaltorchError(f"{path}: {name!r} is in two folds")
            seen.add(name)
    return [list(fold) for fold in folds]


# -- intervals -----------------------------------------------------------------------------------------------
def bootstrap_interval(values: Sequence[float], level: float = 0.95, samples: int = 10000,
                       seed: int = 0) -> tuple[float, float]:
    """Percentile bootstrap interval of the mean of ``values`` (one per clip): resample the clips with
    replacement ``samples`` times, take the ``(1 - level) / 2`` and ``(1 + level) / 2`` quantiles of the
    resampled means. For a paired comparison pass the per-clip differences of two rows.

    >>> bootstrap_interval([0.5, 0.5, 0.5])
    (0.5, 0.5)
    """
    data = np.asarray(values, dtype=np.float64)
    if data.ndim != 1 or len(data) == 0 or not np.isfinite(data).all():
        raise ValueError(f"values: expected a non-empty list of finite numbers, got {list(values)}")
    if not 0.0 < level < 1.0:
        raise ValueError(f"level: expected a number in (0, 1), got {level}")
    draws = np.random.default_rng(seed).integers(0, len(data), size=(samples, len(data)))
    means = data[draws].mean(axis=1)
    low, high = np.quantile(means, [(1.0 - level) / 2.0, (1.0 + level) / 2.0])
    return float(low), float(high)


# -- random search -------------------------------------------------------------------------------------------
def random_points(config, count: int, seed: int = 0, gain_factor: float = 4.0,
                  noise_factor: float = 3.0) -> list[list[str]]:
    """``count`` random settings of what :class:`~saltorch.tracking.learning.LearnableTracker` fits, as override lists:
    fusion weights uniform on the simplex (a flat Dirichlet), each particle-weight gain log-uniform within
    ``gain_factor`` of ``config``'s and each motion-noise component log-uniform within ``noise_factor`` of it
    (drawn by :func:`saltorch.evaluation.sweep.sample_value`, as a random sweep draws); and the target-aware terms the
    twin fits for this config: the template gain and the model rates log-uniform within ``gain_factor``, the
    target-map mix uniform in (0, 1). Values are clipped into the config's bounds, so every list loads."""
    from saltorch.tracking.learning import LearnableTracker
    from saltorch.evaluation.sweep import Parameter, override_text, sample_value

    def around(key: str, value: float, factor: float) -> Parameter:
        return Parameter(key, "range", low=value / factor, high=value * factor, log=True)

    weights = Parameter("fusion.weights", "simplex", parts=len(config.fusion.weights))
    names = ("object_gain", "spatial_gain", "displacement_gain", "histogram_gain")
    # a term the config leaves out (gain 0) stays out: the twin does not learn it, and it is not drawn
    gains = [around(f"likelihood.{name}", getattr(config.likelihood, name), gain_factor)
             for name in names if getattr(config.likelihood, name) != 0]
    noise = [around("tracker.motion_noise", value, noise_factor) for value in config.tracker.motion_noise]
    noise_bounds = field_bounds(config, "tracker.motion_noise")
    paper = {"fusion.weights", "tracker.motion_noise", *(f"likelihood.{name}" for name in names)}
    # drawn after the paper's terms, so a config without target-aware terms draws what it always drew
    beyond = [Parameter(key, "range", low=0.0, high=1.0) if key == "fusion.target.mix" else around(key, value, gain_factor)
              for key, value in LearnableTracker(config).learned_values().items() if key not in paper]
    rng = np.random.default_rng(seed)
    points = []
    for _ in range(count):
        lines = [override_text(weights.key, sample_value(weights, rng))]
        lines += [override_text(p.key, clip_to_bounds(sample_value(p, rng), *field_bounds(config, p.key)))
                  for p in gains]
        lines.append(override_text("tracker.motion_noise",  # a component the config's walk leaves still stays 0
                                   [0.0 if value == 0 else clip_to_bounds(sample_value(p, rng), *noise_bounds)
                                    for value, p in zip(config.tracker.motion_noise, noise)]))
        lines += [override_text(p.key, clip_to_bounds(sample_value(p, rng), *field_bounds(config, p.key)))
                  for p in beyond]
        points.append(lines)
    return points


# -- caches --------------------------------------------------------------------------------------------------
def _save(value, path: Path) -> None:
    temporary = path.with_name(f".{path.name}.partial")
    torch.save(value, temporary)
    os.replace(temporary, path)


def cache_paths(cache: Path, clip: str, key: str) -> tuple[Path, Path]:
    """``(maps file, window file)`` of one clip under the cache folder."""
    return cache / f"{clip}.{key}.maps.pt", cache / f"{clip}.{key}.window.pt"


def prepare_clip(job: dict) -> dict:
    """Build one clip's caches (a pool job): the plain tracker's static maps of the clip's first
    ``max_frames`` frames (all: None) and, for the twin, the maps and frame tables of its first
    ``train_frames``. ``job``: ``folder``, ``cache``, ``key``, ``config`` (source), ``overrides``,
    ``max_frames``, ``train_frames``. Returns ``{"clip", "frames"}``; a clip already cached is not redone."""
    from saltorch.data import open_clip
    from saltorch.tracking.tracker import SalientTracker

    folder, cache = Path(job["folder"]), Path(job["cache"])
    maps_path, window_path = cache_paths(cache, folder.name, job["key"])
    if maps_path.exists() and window_path.exists():
        return {"clip": folder.name, "frames": torch.load(maps_path, weights_only=True)["truth"].shape[0]}
    config = load_config(job["config"], job["overrides"])
    clip = open_clip(str(folder), max_side=config.data.max_side)
    if job["max_frames"] is not None and job["max_frames"] < len(clip):
        clip = clip.slice(0, job["max_frames"])
    frames = clip.batch()
    analyzer = SalientTracker(config)
    torch.set_num_threads(config.threads)  # the maps, like the boxes, are the tracker's at its thread count
    parts = []
    with torch.no_grad():
        for start in range(0, len(frames), _ANALYSIS_CHUNK):
            previous = frames[start - 1] if start else None
            parts.append(analyzer.analyze(frames[start:start + _ANALYSIS_CHUNK], previous))
    static = torch.cat([part.static for part in parts])
    sx, sy = clip.scale
    truth = clip.groundtruth.double()
    # the motion maps are not kept: with fusion.selection=static they are zeros on every frame
    _save({"static": static, "selection": torch.cat([part.selection for part in parts]),
           "change": torch.cat([part.change for part in parts]), "truth": truth, "scale": [sx, sy, sx, sy],
           "learned_checkpoint": config.fusion.learned.checkpoint}, maps_path)
    window = min(job["train_frames"], len(frames))
    twin = LearnableTracker(config)
    edges, histograms = twin.frame_tables(frames[:window])
    # the fused map's square for any weights, so a step needs no integral image (the net's map, when it trains,
    # is made in the step and takes the plain path)
    _save({"maps": static[:window].clone(), "frames": frames[:window].clone(), "truth": truth[:window],
           "edges": edges, "histograms": histograms, "map_tables": twin.map_tables(static[:window])}, window_path)
    return {"clip": folder.name, "frames": len(frames)}


_LOADED: dict = {}  # a worker's last clip: jobs come sorted by clip, so one clip's maps serve its run of jobs


def _load_clip(folder: Path, maps_path: Path, max_side, max_frames):
    from saltorch.data import open_clip

    if _LOADED.get("path") != maps_path:
        _LOADED.clear()
        saved = torch.load(maps_path, weights_only=True)
        clip = open_clip(str(folder), max_side=max_side)
        if max_frames is not None and max_frames < len(clip):
            clip = clip.slice(0, max_frames)
        _LOADED.update(path=maps_path, frames=clip.batch(), **saved)
    return _LOADED


def _with_learned_map(data: dict, tracker, checkpoint) -> torch.Tensor:
    """The cached static maps with their last (learned) channel made again by ``tracker``'s learned map (a
    network fitted since the cache was built), kept for the worker's next job of this clip and checkpoint."""
    key = ("learned", checkpoint)
    if key not in data:
        torch.set_num_threads(tracker.config.threads)
        with torch.no_grad():
            learned = torch.cat([tracker.static.learned_feature(chunk) for chunk in data["frames"].split(_ANALYSIS_CHUNK)])
        data[key] = torch.cat([data["static"][:, :-1], learned], dim=1)
    return data[key]


def score_track(job: dict) -> dict:
    """One plain-tracker track on a cached clip, scored (a pool job): ``job`` has ``folder``, ``cache``,
    ``key`` (of the cache), ``config`` (source) and ``overrides`` (the base and the row's, ``seed=`` among
    them), ``max_frames``. Returns ``{"auc", "precision_20"}`` in the clip's original pixels."""
    from saltorch.tracking.tracker import FrameSaliency, SalientTracker

    folder = Path(job["folder"])
    config = load_config(job["config"], job["overrides"])
    maps_path, _ = cache_paths(Path(job["cache"]), folder.name, job["key"])
    data = _load_clip(folder, maps_path, config.data.max_side, job["max_frames"])
    frames, static, truth = data["frames"], data["static"], data["truth"]
    tracker = SalientTracker(config)
    learned = config.fusion.learned
    if learned.module is not None and learned.checkpoint != data["learned_checkpoint"]:
        static = _with_learned_map(data, tracker, learned.checkpoint)
    motion = torch.zeros(1, len(tracker.motion.names), *static.shape[-2:])
    selection, change = data["selection"], data["change"]

    def analysis(index: int) -> FrameSaliency:
        return FrameSaliency(static[index:index + 1], motion, selection[index:index + 1], change[index:index + 1])

    boxes = [tracker.init(frames[0], truth[0], analysis=analysis(0)).box]
    for index in range(1, len(frames)):
        boxes.append(tracker.step(frames[index], analysis=analysis(index)).box)
    scale = torch.tensor(data["scale"], dtype=torch.float64)
    boxes, truth = torch.stack(boxes).double() / scale, truth / scale
    return {"auc": success_auc(boxes, truth), "precision_20": precision_at(boxes, truth, 20.0)}


# -- training ------------------------------------------------------------------------------------------------
class _Window:
    """One clip's training window from the cache: maps, frame tables, ground truth."""

    def __init__(self, path: Path) -> None:
        # memory-mapped: a fold's windows are many GB at 320 x 240, and the particles' look-ups read few pages
        saved = torch.load(path, weights_only=True, mmap=True)
        self.maps, self.truth, self.frames = saved["maps"], saved["truth"], saved["frames"]
        self.tables = (saved["edges"], saved["histograms"])
        self.map_tables = saved.get("map_tables")  # None in a cache written before they were kept

    def loss(self, twin: LearnableTracker, draws, kind: str, learned_map: torch.nn.Module | None = None) -> torch.Tensor:
        """The clip loss of ``twin``'s track; with ``learned_map`` its map of the frames (in the graph) replaces
        the cached last channel, so the loss reaches the network."""
        maps, map_tables = self.maps, self.map_tables
        if learned_map is not None:
            maps, map_tables = torch.cat([maps[:, :-1], learned_map(self.frames).to(maps.dtype)], dim=1), None
        boxes = twin(maps, self.frames, self.truth[0], draws=draws, tables=self.tables, map_tables=map_tables)
        return tracking_loss(boxes, self.truth, kind)


def _draws(window: _Window, twin: LearnableTracker, seed: int):
    return draw_noise(len(window.truth), twin.num_particles, torch.Generator().manual_seed(seed),
                      walk_draws=twin.config.tracker.walk_draws)


def train_fold(job: dict) -> dict:
    """Fit :class:`~saltorch.tracking.learning.LearnableTracker` on a fold's clips (a pool job), resumably.

    Each Adam step takes the mean loss of ``batch_clips`` windows drawn from the ``fit`` clips (fresh noise);
    before each step, and after the last, the loss on the ``validation`` clips (fixed noise) is measured, and
    the parameters of the lowest validation loss are kept. Training stops after ``steps`` steps or when
    ``patience`` steps pass without a better validation loss. The state is saved after every step to
    ``state`` (resumed when its fingerprint matches).

    With ``map_checkpoint`` (a path) the config's learned saliency map (``fusion.learned``, its checkpoint the
    start) is trained too, through the tracker, at learning rate ``map_lr``: its map of each window's frames
    replaces the cached one in the loss. Its best weights are saved to ``map_checkpoint``, which the returned
    overrides name. The network stays in eval mode: its batch norms keep the statistics it was trained with,
    since a window is one clip's frames, too alike to give a batch's statistics. With ``map_only`` the
    tracker's parameters stay the config's and only the network trains (what the map alone changes).

    ``job``: ``fit``, ``validation`` (lists of window files), ``config``, ``overrides``, ``alpha``, ``lr``,
    ``steps``, ``patience``, ``batch_clips``, ``loss``, ``seed``, ``state``; optional ``map_checkpoint``,
    ``map_lr``, ``map_only``. Returns ``{"log": [...], "best_step", "best_loss", "values", "overrides"}``.
    """
    from saltorch.saliency.fusion import load_learned_map

    config = load_config(job["config"], job["overrides"])
    twin = LearnableTracker.from_config(config, alpha=job["alpha"])
    map_only = bool(job.get("map_checkpoint") and job.get("map_only"))
    groups = [] if map_only else [{"params": twin.parameters(), "lr": job["lr"]}]
    net = None
    if job.get("map_checkpoint"):
        net = load_learned_map(config.fusion.learned)  # in eval mode (see above)
        groups.append({"params": net.parameters(), "lr": job["map_lr"]})
    optimizer = torch.optim.Adam(groups)
    fit = [_Window(Path(p)) for p in job["fit"]]
    validation = [_Window(Path(p)) for p in job["validation"]]
    fixed = [_draws(w, twin, job["seed"] + 7919 + k) for k, w in enumerate(validation)]
    state_path = Path(job["state"])
    # the windows by file name (clip and cache key), so a moved or copied --out folder resumes
    fingerprint = settings_key(job["config"], job["overrides"], [Path(p).name for p in job["fit"]],
                               [Path(p).name for p in job["validation"]], job["alpha"],
                               job["lr"], job["batch_clips"], job["loss"], job["seed"],
                               *([job["map_lr"]] if net is not None else []), *(["map_only"] if map_only else []))

    def snapshot() -> dict:
        return {"model": copy.deepcopy(twin.state_dict()),
                **({"map": copy.deepcopy(net.state_dict())} if net is not None else {})}

    def save() -> None:
        _save({"fingerprint": fingerprint, **snapshot(), "optimiser": optimizer.state_dict(), "log": log,
               "best": best}, state_path)

    log: list[dict] = []
    best = {"step": 0, "loss": math.inf, **snapshot()}
    if state_path.exists():
        saved = torch.load(state_path, weights_only=True)
        if saved["fingerprint"] == fingerprint:
            twin.load_state_dict(saved["model"])
            if net is not None:
                net.load_state_dict(saved["map"])
            optimizer.load_state_dict(saved["optimiser"])
            log, best = saved["log"], saved["best"]

    def finished(step: int) -> bool:
        return step >= job["steps"] or step - best["step"] >= job["patience"]

    while True:
        if log and log[-1]["train_loss"] is None:  # an earlier run stopped here: done, unless asked for more
            if finished(log[-1]["step"]):
                break
            log.pop()
        step = len(log)
        with torch.no_grad():
            held = sum(w.loss(twin, d, job["loss"], net).item() for w, d in zip(validation, fixed)) / len(validation)
        if held < best["loss"]:
            best = {"step": step, "loss": held, **snapshot()}
        if finished(step):
            log.append({"step": step, "train_loss": None, "validation_loss": held})
            save()
            break
        generator = torch.Generator().manual_seed(job["seed"] * 100003 + step)
        chosen = torch.randperm(len(fit), generator=generator)[: job["batch_clips"]].tolist()
        optimizer.zero_grad()
        losses = []
        for index in chosen:
            draws = draw_noise(len(fit[index].truth), twin.num_particles, generator,
                               walk_draws=twin.config.tracker.walk_draws)
            loss = fit[index].loss(twin, draws, job["loss"], net) / len(chosen)
            loss.backward()  # one window's graph in memory at a time
            losses.append(loss.item() * len(chosen))
        optimizer.step()
        log.append({"step": step, "train_loss": sum(losses) / len(losses), "validation_loss": held})
        save()
    twin.load_state_dict(best["model"])
    overrides = twin.config_overrides(config)
    if net is not None:
        net.load_state_dict(best["map"])
        _save(net.state_dict(), Path(job["map_checkpoint"]))
        overrides.append(f"fusion.learned.checkpoint={job['map_checkpoint']}")
    return {"log": log, "best_step": best["step"], "best_loss": best["loss"], "values": twin.learned_values(),
            "overrides": overrides}


def run_job(job: dict) -> dict:
    """A pool's one entry point: :func:`train_fold` for ``job["kind"] == "train"``, else :func:`score_track`."""
    return train_fold(job) if job["kind"] == "train" else score_track(job)
