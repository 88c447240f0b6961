"""Fitted tracker parameters against the paper's, a grid's and a random search's, k-fold over clips.

    python experiments/learn_weights.py --clips DIR --out DIR [--folds K] [--folds-file FILE] [--seeds S]
                                        [--max-frames N] [--train-frames N] [--steps K] [--patience P]
                                        [--batch-clips B] [--lr LR] [--alpha A] [--loss iou|center]
                                        [--grid-step G] [--random R] [--seed SEED] [--workers W] [--threads N]
                                        [--learn-map [--map-lr LR] [--map-only] [--saliency-images DIR]]
                                        [--config YAML] [key.sub=value ...]

The clips under ``--clips`` (default ../shared/data/tracking) are dealt into ``--folds`` folds by ``--seed``
(or read from ``--folds-file``, or from ``OUT/folds.json`` when a run is resumed), written to ``folds.json``.
Every clip is held out once; for its fold, four parameter sets are chosen on the other folds' clips only:

* ``paper``: the config's values (the paper's 0.3 / 0.45 / 0.25 and gains with the defaults);
* ``grid_best``: the fusion weights of a simplex grid (``--grid-step``) with the best mean success AUC on the
  training clips;
* ``random``: the best of ``--random`` random settings of everything the twin fits (fusion weights, the four
  gains, the motion noise: :func:`saltorch.evaluation.crossval.random_points`), chosen the same way;
* ``learned``: :class:`saltorch.tracking.learning.LearnableTracker` (the plain tracker's differentiable twin) fitted by
  Adam on the first ``--train-frames`` frames of the training clips, ``--batch-clips`` of them a step, with a
  fifth of the training clips kept aside for validation: the parameters of the lowest validation loss are kept,
  and training stops after ``--patience`` steps without a better one (or ``--steps``).

With ``--learn-map`` (and a config with a learned map, ``fusion.learned``: ``configs/learned_saliency.yaml``) the
twin trains the map's network too, through the tracker: the network's map of each window's frames enters the
loss in place of the cached one. Each fold's network is saved (``folds/<k>/learned_map.pt``), its held-out
tracks use it, and every fold's map is scored in the field's metrics (max F, S-measure, MAE, weighted F:
:mod:`saltorch.evaluation.saliency_metrics`) on salient-object images it never saw (``--saliency-images``,
default ../shared/data/saliency/ECSSD; ``saliency.csv``) beside the start and the hand-made fusion. With
``--map-only`` the tracker's parameters keep the config's values and only the network trains, so the
``learned`` row differs from ``paper`` by the network alone (``configs/ablations/learned_alone.yaml``: the map is the
only static one).

Each row is then scored on the held-out clips with the plain tracker
(:class:`saltorch.tracking.tracker.SalientTracker`), whole clips (``--max-frames`` caps them), ``--seeds``
particle-filter seeds each (a clip's score: the mean over seeds). The grid and the random search are scored with seed 0
on every clip once; a fold's choice reads only its training clips' scores.

Every plain-tracker run uses the config with ``tracker.init=groundtruth``, ``fusion.weighting=fixed`` and
``fusion.selection=static`` (what the twin models), then the ``key.sub=value`` overrides given here.

Out (``--out``), each file written atomically:

* ``folds.json``; ``table.csv`` (rows ``paper``, ``grid_best``, ``random``, ``learned``; columns ``auc_mean``,
  ``auc_low``, ``auc_high`` (a 95 % percentile bootstrap over clips), ``precision_mean``, ``folds``, ``seeds``);
  ``table.md`` (the table, the paired differences between rows with their intervals, and what each fold chose);
  ``per_clip.csv``;
* ``learned.yaml``: a config overlay of the twin fitted on every clip (the same validation and stopping), which
  ``python -m saltorch.run learned.yaml`` and ``saltorch.evaluate`` take as it is; ``folds/<k>/learned.yaml``:
  each fold's;
* ``training.csv`` and ``training_curves.png``: training and validation loss per step, per fold;
* ``grid.csv``, ``random.csv``: each setting's mean AUC over all clips (for reading, not for choosing).

Finished work survives an interruption: the per-clip maps and frame tables are cached under ``OUT/cache``
(several GB on whole clips; delete it when done), each training state is saved after every step, and every
plain track's scores are kept in ``scores.json`` under a key of its settings, so a rerun redoes only what is
missing or changed.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import multiprocessing
import statistics
import sys
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import torch
import yaml
from tqdm import tqdm

from saltorch.config import load_config, overrides_tree
from saltorch.data import open_clip
from saltorch.errors import SaltorchError
from saltorch.evaluation.crossval import (
    bootstrap_interval,
    cache_paths,
    make_folds,
    prepare_clip,
    random_points,
    read_folds,
    run_job,
    settings_key,
    write_folds,
)
from saltorch.evaluation.experiment import (
    ECSSD,
    TRACKING_CLIPS,
    add_arguments,
    at_least,
    command,
    set_threads,
    threads_per_worker,
)
from saltorch.evaluation.jobs import find_clips
from saltorch.evaluation.sweep import simplex_grid
from saltorch.evaluation.viz import plt
from saltorch.outputs import write_text
from saltorch.tracking.learning import LOSSES, LearnableTracker

ROWS = ("paper", "grid_best", "random", "learned")
# what the differentiable twin models, forced on every plain-tracker run before the user's overrides
TWIN_OVERRIDES = ["fusion.weighting=fixed", "fusion.selection=static"]
RUN_ONLY = ["output.video=false", "output.plots=false", "tracker.init=groundtruth"]
ALL = "all"  # the name of the fit on every clip (learned.yaml)


def _init_worker(threads: int) -> None:
    set_threads(threads)


def run_jobs(function, jobs: list[dict], workers: int, threads: int, desc: str, done) -> None:
    """Run ``function`` on every job, ``workers`` processes (1: here), calling ``done(job, result)`` in this
    process as each ends (so finished work is saved at once)."""
    if not jobs:
        return
    bar = tqdm(total=len(jobs), desc=desc, unit="job")
    if workers == 1:
        for job in jobs:
            done(job, function(job))
            bar.update()
        bar.close()
        return
    executor = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"),
                                   initializer=_init_worker, initargs=(threads,))
    try:
        futures = {executor.submit(function, job): job for job in jobs}
        for future in as_completed(futures):
            done(futures[future], future.result())
            bar.update()
    except BaseException:
        # an interrupted run must not wait minutes for a fit in flight: its saved steps are kept anyway
        for process in list(getattr(executor, "_processes", {}).values()):
            process.terminate()
        executor.shutdown(wait=False, cancel_futures=True)
        raise
    finally:
        bar.close()
    executor.shutdown()


class Scores:
    """Plain tracks' scores by a key of everything that made them, saved after each one (``scores.json``)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.scores = json.loads(path.read_text()) if path.exists() else {}

    def save(self) -> None:
        write_text(self.path, json.dumps(self.scores, indent=1) + "\n")


def check_clips(folders: list[Path]) -> None:
    """Every clip has a ground-truth file with a box on frame 1 (the tracks start there, and are scored)."""
    for folder in folders:
        truth = open_clip(str(folder)).groundtruth
        if truth is None:
            raise SaltorchError(f"--clips: {folder} has no ground truth (groundtruth_rect.txt): it cannot be scored")
        if not torch.isfinite(truth[0]).all():
            raise SaltorchError(f"--clips: {folder}: no ground-truth box on frame 1 to start from")


def choose_folds(args, names: list[str]) -> list[list[str]]:
    saved = args.out / "folds.json"
    if args.folds_file is not None:
        folds = read_folds(args.folds_file, names)
    elif saved.exists():
        folds = read_folds(saved, names)
        if len(folds) != args.folds:
            raise SaltorchError(f"{saved}: holds {len(folds)} folds, --folds is {args.folds} (another --out, or "
                                f"--folds-file {saved})")
    else:
        if len(names) < args.folds:
            raise SaltorchError(f"--clips: found {len(names)} clips in {args.clips}, fewer than --folds {args.folds}")
        folds = make_folds(names, args.folds, args.seed)
    write_folds(saved, folds, args.seed)
    return folds


def overlay_yaml(config_source, overrides: list[str], comment: str) -> str:
    """A config overlay of ``overrides`` (over ``config_source`` when given, as ``base:``)."""
    tree = {"base": str(Path(config_source).resolve())} if config_source is not None else {}
    overrides_tree(overrides, tree)
    return "".join(f"# {line}\n" for line in comment.splitlines()) + yaml.safe_dump(tree, sort_keys=False)


def _mean(values) -> float:
    return statistics.fmean(values)


@command("finished work is kept in the --out folder, the same command goes on")
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_arguments(parser, clips=TRACKING_CLIPS, out=True, max_frames=None, workers=2, threads=True,
                  config="config YAML (default: defaults)", overrides="config overrides")
    parser.add_argument("--folds", type=int, default=3)
    parser.add_argument("--folds-file", type=Path, default=None)
    parser.add_argument("--seeds", type=int, default=3, help="particle-filter seeds per held-out track")
    parser.add_argument("--train-frames", type=int, default=100)
    parser.add_argument("--max-side", type=int, default=None, help="long side of the frames (default: the config's)")
    parser.add_argument("--steps", type=int, default=60)
    parser.add_argument("--patience", type=int, default=10)
    parser.add_argument("--batch-clips", type=int, default=4)
    parser.add_argument("--lr", type=float, default=0.05)
    parser.add_argument("--alpha", type=float, default=0.5)
    parser.add_argument("--loss", choices=LOSSES, default="iou")
    parser.add_argument("--grid-step", type=float, default=0.25)
    parser.add_argument("--random", type=int, default=16, help="random-search settings")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--learn-map", action="store_true",
                        help="train the config's learned saliency map (fusion.learned) through the tracker too")
    parser.add_argument("--map-lr", type=float, default=1e-3, help="the learned map's Adam learning rate")
    parser.add_argument("--map-only", action="store_true",
                        help="with --learn-map: train the network alone, the tracker's parameters kept")
    parser.add_argument("--saliency-images", type=Path, default=ECSSD,
                        help="with --learn-map: salient-object images (images/, masks/) to score each fold's map on")
    args = parser.parse_intermixed_args(argv)
    at_least(args.folds, 2, "--folds")
    at_least(args.seeds, 1, "--seeds")
    at_least(args.train_frames, 2, "--train-frames")
    at_least(args.max_frames, 2, "--max-frames")
    at_least(args.steps, 0, "--steps")
    at_least(args.patience, 1, "--patience")
    at_least(args.batch_clips, 1, "--batch-clips")
    at_least(args.random, 1, "--random")
    at_least(args.workers, 1, "--workers")
    at_least(args.max_side, 16, "--max-side")
    if args.lr <= 0 or args.map_lr <= 0:
        raise SaltorchError(f"--lr, --map-lr: got {args.lr}, {args.map_lr}, allowed: numbers > 0")
    if not 0.0 < args.grid_step <= 1.0 or abs(1 / args.grid_step - round(1 / args.grid_step)) > 1e-9:
        raise SaltorchError(f"--grid-step: got {args.grid_step}, allowed: 1 / n for an integer n >= 1")
    threads = args.threads if args.threads is not None else threads_per_worker(args.workers)
    set_threads(threads)
    base = [*TWIN_OVERRIDES, *([f"data.max_side={args.max_side}"] if args.max_side else []), *args.overrides]
    # the plain tracker's boxes depend on its thread count (config.threads), so its runs name it
    run_base = [*base, *RUN_ONLY, f"threads={threads}"]
    config = load_config(args.config, run_base)
    if config.fusion.selection != "static" or config.fusion.weighting != "fixed":
        raise SaltorchError("fusion.selection / fusion.weighting: allowed here: 'static' / 'fixed' (what the twin "
                            "fits; motion frames would give it no static maps)")
    if args.learn_map and config.fusion.learned.module is None:
        raise SaltorchError("--learn-map: the config names no learned map (fusion.learned.module); try --config "
                            "configs/learned_saliency.yaml")
    if args.map_only and not args.learn_map:
        raise SaltorchError("--map-only: allowed only with --learn-map (it trains the network alone)")
    try:
        LearnableTracker.from_config(config, alpha=args.alpha)
    except ValueError as error:  # the twin learns in log space: a gain or noise of 0 cannot be fitted
        raise SaltorchError(f"--alpha or the config: {error}") from None

    folders = find_clips(args.clips)
    check_clips(folders)
    by_name = {folder.name: folder for folder in folders}
    args.out.mkdir(parents=True, exist_ok=True)
    folds = choose_folds(args, sorted(by_name))
    used = sorted(name for fold in folds for name in fold)
    cache = args.out / "cache"
    cache.mkdir(exist_ok=True)
    cache_key = settings_key(str(args.config), run_base, args.max_frames, args.train_frames)

    # 1. maps and frame tables, once per clip
    run_jobs(prepare_clip, [{"folder": str(by_name[n]), "cache": str(cache), "key": cache_key, "config": args.config,
                             "overrides": run_base, "max_frames": args.max_frames,
                             "train_frames": args.train_frames} for n in used],
             args.workers, threads, "maps", lambda job, result: None)

    # 2. the twin on each fold (and on every clip), the grid and the random search on every clip
    count = len(config.fusion.weights)
    # no hand-made map (the learned one alone, configs/ablations/learned_alone.yaml): the grid is the config's point
    grid = [[f"fusion.weights={point}"] for point in simplex_grid(count, args.grid_step)] if count else [[]]
    randoms = random_points(config, args.random, args.seed)
    scores = Scores(args.out / "scores.json")

    def score_job(clip: str, overrides: list[str], seed: int) -> dict:
        every = [*run_base, *overrides, f"seed={seed}"]
        return {"kind": "score", "folder": str(by_name[clip]), "cache": str(cache), "key": cache_key,
                "config": args.config, "overrides": every, "max_frames": args.max_frames,
                "score_key": settings_key(str(args.config), every, clip, args.max_frames)}

    def window(clip: str) -> str:
        return str(cache_paths(cache, clip, cache_key)[1])

    def training_job(name: str, clips: list[str]) -> dict:
        order = torch.randperm(len(clips), generator=torch.Generator().manual_seed(args.seed)).tolist()
        held = max(1, round(len(clips) / 5))
        validation = sorted(clips[i] for i in order[:held])
        fit = sorted(clips[i] for i in order[held:])
        if not fit:
            raise SaltorchError(f"--folds: fold {name} leaves {len(clips)} training clip, need at least 2 "
                                "(to fit and to validate)")
        folder = args.out / "folds" / name
        folder.mkdir(parents=True, exist_ok=True)
        return {"kind": "train", "name": name, "fit": [window(c) for c in fit],
                "validation": [window(c) for c in validation], "fit_clips": fit, "validation_clips": validation,
                "config": args.config, "overrides": [*base, *RUN_ONLY], "alpha": args.alpha, "lr": args.lr,
                "steps": args.steps, "patience": args.patience, "batch_clips": args.batch_clips,
                "loss": args.loss, "seed": args.seed, "state": str(folder / "training.pt"),
                "map_checkpoint": str((folder / "learned_map.pt").resolve()) if args.learn_map else None,
                "map_lr": args.map_lr, "map_only": args.map_only}

    names = [str(k + 1) for k in range(len(folds))]
    training_clips = {name: sorted(set(used) - set(fold)) for name, fold in zip(names, folds)}
    training_clips[ALL] = used
    trained: dict[str, dict] = {}
    jobs = [training_job(name, clips) for name, clips in training_clips.items()]
    searched = [*grid, *randoms]
    # by clip: a worker keeps its last clip's frames and maps, so a run of one clip's jobs reads them once
    jobs += [j for c in used for j in (score_job(c, point, 0) for point in searched)
             if j["score_key"] not in scores.scores]

    def finished(job, result):
        if job["kind"] == "train":
            trained[job["name"]] = {**result, "fit_clips": job["fit_clips"],
                                    "validation_clips": job["validation_clips"]}
        else:
            scores.scores[job["score_key"]] = result
            scores.save()

    run_jobs(run_job, jobs, args.workers, threads, "training and search", finished)

    def score(clip: str, overrides: list[str], seed: int = 0) -> dict:
        return scores.scores[score_job(clip, overrides, seed)["score_key"]]

    def best_on(points: list[list[str]], clips: list[str]) -> int:
        means = [_mean(score(c, p)["auc"] for c in clips) for p in points]
        return max(range(len(points)), key=lambda i: means[i])

    # 3. each fold's rows on its held-out clips, every seed
    chosen: dict[str, dict[str, list[str]]] = {}
    for name, fold in zip(names, folds):
        train = training_clips[name]
        chosen[name] = {"paper": [], "grid_best": grid[best_on(grid, train)],
                        "random": randoms[best_on(randoms, train)],
                        "learned": trained[name]["overrides"]}
    jobs = [score_job(clip, chosen[name][row], seed) for name, fold in zip(names, folds) for clip in fold
            for row in ROWS for seed in range(args.seeds)]
    jobs = [j for j in dict((j["score_key"], j) for j in jobs).values() if j["score_key"] not in scores.scores]
    run_jobs(run_job, jobs, args.workers, threads, "held-out", finished)

    write_outputs(args, folds, names, chosen, trained, score, grid, randoms, used, base)
    if args.learn_map:
        write_saliency_scores(args, base, trained, [*names, ALL])
    return 0


def write_outputs(args, folds, names, chosen, trained, score, grid, randoms, used, base) -> None:
    out = args.out
    per_clip = {row: {} for row in ROWS}
    lines = ["row,fold,clip,auc,precision_20," + ",".join(f"auc_seed{s}" for s in range(args.seeds))]
    for name, fold in zip(names, folds):
        for row in ROWS:
            for clip in fold:
                runs = [score(clip, chosen[name][row], seed) for seed in range(args.seeds)]
                auc, precision = _mean(r["auc"] for r in runs), _mean(r["precision_20"] for r in runs)
                per_clip[row][clip] = (auc, precision)
                lines.append(f"{row},{name},{clip},{auc:.4f},{precision:.4f}," +
                             ",".join(f"{r['auc']:.4f}" for r in runs))
    write_text(out / "per_clip.csv", "\n".join(lines) + "\n")
    clips = sorted(per_clip["paper"])
    table = {}
    for row in ROWS:
        aucs = [per_clip[row][c][0] for c in clips]
        low, high = bootstrap_interval(aucs, seed=args.seed)
        table[row] = (_mean(aucs), low, high, _mean(per_clip[row][c][1] for c in clips))
    text = io.StringIO()
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow(["row", "auc_mean", "auc_low", "auc_high", "precision_mean", "folds", "seeds"])
    for row, (mean, low, high, precision) in table.items():
        writer.writerow([row, f"{mean:.4f}", f"{low:.4f}", f"{high:.4f}", f"{precision:.4f}", len(folds), args.seeds])
    write_text(out / "table.csv", text.getvalue())

    comment = (f"saltorch.tracking.learning.LearnableTracker fitted on {len(used)} clips' "
               f"first {args.train_frames} frames "
               f"(experiments/learn_weights.py, seed {args.seed}); the fusion weights act on every frame "
               "(fusion.weighting: fixed), as they were fitted")
    final = trained[ALL]
    write_text(out / "learned.yaml", overlay_yaml(args.config, [*base, *final["overrides"]], comment))
    training = ["fold,step,train_loss,validation_loss"]
    for name in [*names, ALL]:
        result = trained[name]
        write_text(out / "folds" / name / "learned.yaml",
                   overlay_yaml(args.config, [*base, *result["overrides"]], f"fitted on fold {name}'s training clips"))
        for e in result["log"]:
            train_loss = "" if e["train_loss"] is None else f"{e['train_loss']:.5f}"
            training.append(f"{name},{e['step']},{train_loss},{e['validation_loss']:.5f}")
    write_text(out / "training.csv", "\n".join(training) + "\n")
    plot_curves(out / "training_curves.png", trained, [*names, ALL], args.loss)
    for file, points in (("grid.csv", grid), ("random.csv", randoms)):
        rows = ["overrides,auc_all_clips"] + [
            '"' + " ".join(p) + '",' + f"{_mean(score(c, p)['auc'] for c in used):.4f}" for p in points]
        write_text(out / file, "\n".join(rows) + "\n")

    markdown = [f"{len(clips)} clips in {len(folds)} folds (folds.json), each held out once; whole clips"
                + (f" (first {args.max_frames} frames)" if args.max_frames else "")
                + f", {args.seeds} seeds each; interval: 95 % bootstrap over clips.", "",
                "| row | mean AUC | 95 % interval | mean precision@20 |", "|---|---|---|---|"]
    markdown += [f"| {row} | {m:.3f} | {lo:.3f} - {hi:.3f} | {p:.3f} |" for row, (m, lo, hi, p) in table.items()]
    markdown += ["", "Paired differences in mean AUC (per clip, the same clips), 95 % bootstrap interval:", "",
                 "| comparison | mean difference | 95 % interval | the interval says |", "|---|---|---|---|"]
    for first, second in (("learned", "paper"), ("learned", "grid_best"), ("learned", "random"),
                          ("grid_best", "paper"), ("random", "paper")):
        differences = [per_clip[first][c][0] - per_clip[second][c][0] for c in clips]
        low, high = bootstrap_interval(differences, seed=args.seed)
        verdict = (f"{first} ahead" if low > 0 else f"{second} ahead" if high < 0 else "no difference shown")
        markdown.append(f"| {first} - {second} | {_mean(differences):+.3f} | {low:+.3f} - {high:+.3f} | {verdict} |")
    markdown += ["", "What each fold chose (on its training clips):", ""]
    for name, fold in zip(names, folds):
        result = trained[name]
        markdown.append(f"- fold {name} (held out: {', '.join(fold)}): grid {' '.join(chosen[name]['grid_best'])}; "
                        f"random {' '.join(chosen[name]['random'])}; learned (best step {result['best_step']} of "
                        f"{len(result['log']) - 1}, validation loss {result['best_loss']:.3f}) "
                        f"{describe(result['values'])}")
    write_text(out / "table.md", "\n".join(markdown) + "\n")
    print("\n".join(markdown))


def write_saliency_scores(args, base: list[str], trained: dict, names: list[str]) -> None:
    """The field's figures (:data:`~saltorch.evaluation.saliency_metrics.SALIENCY_SCORES`) on salient-object
    images of the hand-made fused map (the default config's), the learned map the folds started from and each
    fold's learned map, as :class:`saltorch.evaluation.saliency.SaliencyEvaluator` makes them (at the config's
    frame size): ``saliency.csv`` and a table in ``table.md``. The images are those the starting map did not
    train on where its checkpoint has a record beside it (``<checkpoint>.json`` with ``heldout``), else every
    image under ``--saliency-images``."""
    from saltorch.data.saliency import SaliencySet, read_pair
    from saltorch.evaluation.saliency import SaliencyEvaluator
    from saltorch.evaluation.saliency_metrics import SALIENCY_SCORES, SaliencyScores
    from saltorch.saliency.fusion import checkpoint_path

    folder = args.saliency_images
    if not (folder / "images").is_dir():
        print(f"saltorch: no salient-object images under {folder}; the learned maps are not scored on them")
        return
    config = load_config(args.config, base)
    start = config.fusion.learned.checkpoint
    pairs = list(SaliencySet(folder / "images", folder / "masks"))
    record = Path(str(checkpoint_path(start))).with_suffix(".json") if start is not None else None
    held = json.loads(record.read_text()).get("heldout") if record is not None and record.exists() else None
    if held is not None:  # a record that names no held-out images (DUTS-TR's net: ECSSD is all held out)
        held = set(held)
        pairs = [pair for pair in pairs if pair.name in held]
    learned = config.fusion.learned.name
    # the hand-made row is the default config's fusion: the config's own may have no hand-made map
    rows = {"hand-made fused (the default config)": (None, "fused", base),
            "start (the config's network)": (args.config, learned, base)}
    rows.update({f"fold {name}": (args.config, learned, [*base, *(o for o in trained[name]["overrides"]
                                                                  if o.startswith("fusion.learned.checkpoint="))])
                 for name in names})
    results = {}
    for label, (source, map_name, overrides) in rows.items():
        evaluator = SaliencyEvaluator(load_config(source, overrides), config.data.max_side, ["fused"])
        scores = SaliencyScores()
        for pair in tqdm(pairs, desc=f"saliency: {label}", unit="image", leave=False):
            image, mask = read_pair(pair)
            maps, _, _ = evaluator(image)
            scores.add(maps[map_name], mask)
        results[label] = scores.results()
    header = ["map", "images", *SALIENCY_SCORES]
    write_text(args.out / "saliency.csv", ",".join(header) + "\n" + "".join(
        f'"{label}",{len(pairs)},' + ",".join(f"{figures[k]:.4f}" for k in SALIENCY_SCORES) + "\n"
        for label, figures in results.items()))
    shown = ("max_f", "s_measure", "mae", "weighted_f", "max_e")
    lines = ["", f"On {len(pairs)} salient-object images ({folder.name}) the starting map did not train on "
             "(the field's metrics, saltorch.evaluation.saliency_metrics):", "",
             "| map | " + " | ".join(shown) + " |", "|---" * (len(shown) + 1) + "|"]
    lines += [f"| {label} | " + " | ".join(f"{figures[k]:.3f}" for k in shown) + " |"
              for label, figures in results.items()]
    write_text(args.out / "table.md", (args.out / "table.md").read_text() + "\n".join(lines) + "\n")
    print("\n".join(lines))


def describe(values: dict) -> str:
    """The twin's values, short: ``weights [0.33, 0.42, 0.25], object_gain 44, ...``."""
    def short(value) -> str:
        return "[" + ", ".join(f"{v:.3g}" for v in value) + "]" if isinstance(value, list) else f"{value:.3g}"

    return ", ".join(f"{key.split('.')[-1]} {short(value)}" for key, value in values.items())


def plot_curves(path: Path, trained: dict, names: list[str], loss: str) -> None:
    figure, axis = plt.subplots(figsize=(7, 4))
    for index, name in enumerate(names):
        log = trained[name]["log"]
        colour = f"C{index}"
        steps = [e["step"] for e in log if e["train_loss"] is not None]
        axis.plot(steps, [e["train_loss"] for e in log if e["train_loss"] is not None], color=colour, alpha=0.4,
                  label=f"fold {name}: training batch")
        axis.plot([e["step"] for e in log], [e["validation_loss"] for e in log], color=colour,
                  label=f"fold {name}: validation")
        axis.axvline(trained[name]["best_step"], color=colour, linestyle=":", linewidth=1)
    axis.set_xlabel("Adam step")
    axis.set_ylabel("1 - IoU" if loss == "iou" else "centre error (px)")
    axis.set_title("LearnableTracker: clip loss per fold (dotted: the step kept)")
    axis.grid(alpha=0.3)
    axis.legend(fontsize=7, ncol=2)
    figure.tight_layout()
    temporary = path.with_name(f".{path.stem}.partial.png")
    figure.savefig(temporary, dpi=100)
    plt.close(figure)
    temporary.replace(path)


if __name__ == "__main__":
    sys.exit(main())
