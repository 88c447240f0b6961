"""Config sweeps: saltorch over a grid or a random sample of config values, scored on a set of clips.

    python -m saltorch.sweep SPEC.yaml --clips DIR --out DIR [--workers W] [--threads N] [--backend local|ray]
                             [--ray-address ADDR] [--max-frames N]

The spec (YAML)::

    base: ../default.yaml          # optional config the points start from (relative: to the spec's folder)
    overrides: [tracker.particles=50]   # optional, fixed for every point (a list, or a mapping key: value)
    mode: grid                     # grid | random
    samples: 20                    # random: the number of points
    seed: 0                        # random: the generator's seed
    parameters:                    # config key -> what it takes
      tracker.resample: [systematic, stratified]          # a list of values
      likelihood.object_gain: {low: 10, high: 80, num: 3, log: true}   # grid: num points; random: uniform
      fusion.weights: {simplex: 3, step: 0.05}            # grid: the simplex at that step; random: Dirichlet(1)
      # {simplex: 3, step: 0.15, around: [0.3, 0.45, 0.25], radius: 1}: grid, only the points within
      # radius steps of the centre (one step moves `step` from one weight to another)

A grid is the product of every parameter's values; a ``{low, high}`` range of two integers gives integers.
Every point is checked against the config schema (:func:`saltorch.config.load_config`) before anything runs.
Each point runs :mod:`saltorch.evaluate` with saltorch from the first ground-truth box into
``<out>/points/<id>/`` (so an interrupted sweep resumes: finished jobs are kept). Its score is the mean
success AUC over the clips (also the mean precision at 20 px). Out: ``sweep.csv`` (point, each swept value, a
column per component for vectors, auc, precision_20; best first), ``sweep.md``, ``sweep.png`` (the score
against each swept key) and ``best.yaml`` (the best point's full config as it was scored: ``tracker.init:
groundtruth``, and ``data.max_frames`` when ``--max-frames`` was given, so ``python -m saltorch.run best.yaml
data.path=CLIP`` reproduces the point's score on each clip).

Every point runs at its config's ``threads`` (the boxes depend on the count), whatever ``--workers``;
``--threads N`` is the fixed override ``threads=N`` of every point (so ``best.yaml`` holds it too).
"""

from __future__ import annotations

import csv
import io
import itertools
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from saltorch.config import dump_config, load_config
from saltorch.errors import ConfigError, SaltorchError
from saltorch.evaluation.experiment import at_least
from saltorch.evaluation.jobs import find_clips, plan_jobs
from saltorch.evaluation.runner import output_lock, run_job_groups
from saltorch.evaluation.viz import plot_sweep
from saltorch.outputs import write_text
from saltorch.tracking.registry import SALTORCH

__all__ = [
    "MAX_POINTS",
    "MODES",
    "SPEC_KEYS",
    "Parameter",
    "SweepRow",
    "SweepSpec",
    "check_points",
    "expand_points",
    "grid_values",
    "load_sweep_spec",
    "override_text",
    "parse_spec",
    "point_ids",
    "point_overrides",
    "run_sweep",
    "scored_overrides",
    "sample_value",
    "simplex_grid",
    "simplex_neighborhood",
    "sweep_csv",
    "sweep_markdown",
    "write_sweep",
]

MODES = ("grid", "random")
SPEC_KEYS = ("base", "overrides", "mode", "samples", "seed", "parameters")
MAX_POINTS = 10_000  # a grid larger than this is almost surely a typo (a tiny simplex step)


# -- the spec ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Parameter:
    """One swept config key. ``kind``: ``values`` (``values``), ``range`` (``low``, ``high``, grid ``num``,
    ``log``) or ``simplex`` (``parts``, grid ``step``, optional ``around`` and ``radius``)."""

    key: str
    kind: str
    values: tuple = ()
    low: float = 0.0
    high: float = 0.0
    num: int | None = None
    log: bool = False
    integer: bool = False
    parts: int = 0
    step: float | None = None
    around: tuple[float, ...] | None = None
    radius: int = 1


@dataclass(frozen=True)
class SweepSpec:
    """A parsed sweep spec (see the module docstring); ``base`` is resolved against the spec's folder."""

    parameters: tuple[Parameter, ...]
    mode: str = "grid"
    base: str | None = None
    overrides: tuple[str, ...] = ()
    samples: int | None = None
    seed: int = 0
    source: str = "spec"


def _number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _parse_parameter(key: str, value: Any, mode: str, where: str) -> Parameter:
    where = f"{where}parameters.{key}"
    if isinstance(value, (list, tuple)):
        if not value:
            raise ConfigError(f"{where}: got an empty list, allowed: a non-empty list of values")
        return Parameter(key, "values", values=tuple(value))
    if not isinstance(value, dict):
        raise ConfigError(
            f"{where}: got {value!r}, allowed: a list of values, {{low, high}} (with num for a grid) "
            f"or {{simplex, step}}"
        )
    if "simplex" in value:
        unknown = sorted(set(value) - {"simplex", "step", "around", "radius"})
        if unknown:
            raise ConfigError(f"{where}.{unknown[0]}: unknown key, allowed keys here: around, radius, simplex, step")
        parts = value["simplex"]
        if isinstance(parts, bool) or not isinstance(parts, int) or parts < 2:
            raise ConfigError(f"{where}.simplex: got {parts!r}, allowed: the number of weights, an integer >= 2")
        step = value.get("step")
        if mode == "grid":
            if not _number(step) or not 0 < step <= 1:
                raise ConfigError(f"{where}.step: got {step!r}, allowed: a number in (0, 1] (required in a grid)")
        around, radius = value.get("around"), value.get("radius", 1)
        if around is not None:
            if mode != "grid":
                raise ConfigError(f"{where}.around: applies to mode grid only (random draws from the whole simplex)")
            if (not isinstance(around, (list, tuple)) or len(around) != parts
                    or not all(_number(a) and a >= 0 for a in around) or abs(sum(around) - 1) > 1e-6):
                raise ConfigError(f"{where}.around: got {around!r}, allowed: {parts} non-negative numbers summing to 1")
            if isinstance(radius, bool) or not isinstance(radius, int) or not 1 <= radius <= 20:
                raise ConfigError(f"{where}.radius: got {radius!r}, allowed: an integer in [1, 20] (steps from around)")
            if (2 * radius + 1) ** parts > 10**6:
                raise ConfigError(f"{where}.radius: got {radius} for {parts} weights, "
                                  "allowed: (2 radius + 1)^simplex <= 10^6")
        elif mode == "grid" and abs(round(1 / step) * step - 1) > 1e-9:
            raise ConfigError(f"{where}.step: got {step!r}, "
                              "allowed: 1 / n for an integer n (0.5, 0.25, 0.1, 0.05, ...)")
        return Parameter(key, "simplex", parts=parts, step=step,
                         around=None if around is None else tuple(float(a) for a in around), radius=radius)
    if "low" in value or "high" in value:
        unknown = sorted(set(value) - {"low", "high", "num", "log"})
        if unknown:
            raise ConfigError(f"{where}.{unknown[0]}: unknown key, allowed keys here: high, log, low, num")
        low, high, log = value.get("low"), value.get("high"), value.get("log", False)
        if not _number(low) or not _number(high) or low > high:
            raise ConfigError(f"{where}: got low={low!r}, high={high!r}, allowed: two numbers with low <= high")
        if not isinstance(log, bool) or (log and low <= 0):
            raise ConfigError(f"{where}.log: got {log!r} with low={low!r}, "
                              "allowed: true or false, true only for low > 0")
        num = value.get("num")
        if mode == "grid" and (isinstance(num, bool) or not isinstance(num, int) or num < 1):
            raise ConfigError(f"{where}.num: got {num!r}, allowed: an integer >= 1 (required in a grid)")
        integer = isinstance(low, int) and isinstance(high, int)
        return Parameter(key, "range", low=low, high=high, num=num, log=log, integer=integer)
    raise ConfigError(
        f"{where}: got {value!r}, allowed: a list of values, {{low, high}} (with num for a grid) or {{simplex, step}}"
    )


def parse_spec(tree: Any, source: str = "spec", folder: str | Path | None = None) -> SweepSpec:
    """A :class:`SweepSpec` from the spec's YAML mapping; ``folder`` resolves a relative ``base``.

    Raises:
        ConfigError: a key or value that is not allowed, the message starting with ``source`` and naming it.
    """
    where = f"{source}: "
    if not isinstance(tree, dict):
        raise ConfigError(f"{where}expected a mapping of keys at the top level ({', '.join(SPEC_KEYS)})")
    unknown = sorted(set(tree) - set(SPEC_KEYS))
    if unknown:
        raise ConfigError(f"{where}{unknown[0]}: unknown key, allowed keys here: {', '.join(SPEC_KEYS)}")
    mode = tree.get("mode", "grid")
    if mode not in MODES:
        raise ConfigError(f"{where}mode: got {mode!r}, allowed: one of {', '.join(MODES)}")
    samples = tree.get("samples")
    if mode == "random" and (isinstance(samples, bool) or not isinstance(samples, int) or samples < 1):
        raise ConfigError(f"{where}samples: got {samples!r}, allowed: an integer >= 1 (required in mode random)")
    if mode == "grid" and samples is not None:
        raise ConfigError(f"{where}samples: applies to mode random only")
    seed = tree.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"{where}seed: got {seed!r}, allowed: an integer >= 0")
    base = tree.get("base")
    if base is not None:
        if not isinstance(base, str) or not base:
            raise ConfigError(f"{where}base: got {base!r}, allowed: the path of a config YAML")
        path = Path(base).expanduser()
        if not path.is_absolute() and folder is not None:
            path = Path(folder) / path
        base = str(path)
    overrides = tree.get("overrides") or []
    if isinstance(overrides, dict):
        overrides = [override_text(k, v) for k, v in overrides.items()]
    if not isinstance(overrides, list) or not all(isinstance(o, str) for o in overrides):
        raise ConfigError(f"{where}overrides: got {overrides!r}, allowed: a list of key.sub=value or a mapping")
    parameters = tree.get("parameters")
    if not isinstance(parameters, dict) or not parameters:
        raise ConfigError(f"{where}parameters: got {parameters!r}, allowed: a mapping of config keys to values")
    return SweepSpec(
        parameters=tuple(_parse_parameter(str(k), v, mode, where) for k, v in parameters.items()),
        mode=mode, base=base, overrides=tuple(overrides), samples=samples, seed=seed, source=source,
    )


def load_sweep_spec(path: str | Path) -> SweepSpec:
    """Read and parse a sweep spec file (see :func:`parse_spec`)."""
    path = Path(path)
    try:
        tree = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{path}: sweep spec does not exist") from None
    except OSError as error:
        raise ConfigError(f"{path}: cannot read the sweep spec ({error.strerror})") from None
    except yaml.YAMLError as error:
        raise ConfigError(f"{path}: not valid YAML ({getattr(error, 'problem', error)})") from None
    return parse_spec(tree, str(path), path.parent)


# -- points -----------------------------------------------------------------------------------------------


def _tidy(value: float) -> float:
    # 0.15 * 2 is 0.30000000000000004: tables and config files should say 0.3
    return float(f"{value:.10g}")


def simplex_grid(parts: int, step: float) -> list[list[float]]:
    """Every weight vector of ``parts`` non-negative multiples of ``step`` summing to 1, in lexicographic
    order of the multiples (``C(1 / step + parts - 1, parts - 1)`` vectors)."""
    total = round(1 / step)
    points = []
    for counts in itertools.product(range(total + 1), repeat=parts - 1):
        if sum(counts) <= total:
            points.append([_tidy(c * step) for c in (*counts, total - sum(counts))])
    return points


def simplex_neighborhood(around: Sequence[float], step: float, radius: int = 1) -> list[list[float]]:
    """``around`` and the weight vectors reached from it by moving ``step`` from one weight to another at most
    ``radius`` times (on the simplex, every weight >= 0); ``around`` first, then in lexicographic order of the
    moves."""
    parts = len(around)
    points = [[_tidy(a) for a in around]]
    for moves in itertools.product(range(-radius, radius + 1), repeat=parts):
        if sum(moves) != 0 or not any(moves) or sum(abs(m) for m in moves) > 2 * radius:
            continue
        point = [a + m * step for a, m in zip(around, moves)]
        if min(point) >= -1e-9:
            points.append([_tidy(max(v, 0.0)) for v in point])
    return points


def grid_values(parameter: Parameter) -> list:
    """The values a parameter takes in a grid."""
    if parameter.kind == "values":
        return list(parameter.values)
    if parameter.kind == "simplex":
        if parameter.around is not None:
            return simplex_neighborhood(parameter.around, parameter.step, parameter.radius)
        return simplex_grid(parameter.parts, parameter.step)
    space = np.geomspace if parameter.log else np.linspace
    values = [_tidy(v) for v in space(parameter.low, parameter.high, parameter.num)]
    if parameter.integer:
        values = list(dict.fromkeys(int(round(v)) for v in values))
    return values


def _grid_size(parameter: Parameter) -> int:
    """How many values :func:`grid_values` gives, without listing a huge simplex."""
    if parameter.kind == "simplex" and parameter.around is None:
        return math.comb(round(1 / parameter.step) + parameter.parts - 1, parameter.parts - 1)
    return len(grid_values(parameter))


def sample_value(parameter: Parameter, rng: np.random.Generator):
    """One random value of a parameter: a list item uniformly, a range uniformly (log-uniformly with ``log``),
    a simplex from Dirichlet(1) (uniform on the simplex)."""
    if parameter.kind == "values":
        return parameter.values[int(rng.integers(len(parameter.values)))]
    if parameter.kind == "simplex":
        return [float(f"{v:.6g}") for v in rng.dirichlet(np.ones(parameter.parts))]
    if parameter.log:
        value = math.exp(rng.uniform(math.log(parameter.low), math.log(parameter.high)))
    else:
        value = rng.uniform(parameter.low, parameter.high)
    return int(round(value)) if parameter.integer else float(f"{value:.6g}")


def expand_points(spec: SweepSpec) -> list[dict[str, Any]]:
    """The sweep's points, each a mapping config key -> value in the order of ``spec.parameters``: the grid's
    product (the first parameter varying slowest) or ``spec.samples`` draws from ``spec.seed``."""
    if spec.mode == "random":
        rng = np.random.default_rng(spec.seed)
        return [{p.key: sample_value(p, rng) for p in spec.parameters} for _ in range(spec.samples)]
    sizes = [_grid_size(p) for p in spec.parameters]
    count = math.prod(sizes)
    if count > MAX_POINTS:
        named = " x ".join(f"{n} ({p.key})" for n, p in zip(sizes, spec.parameters))
        raise ConfigError(f"{spec.source}: parameters: the grid has {count} points ({named}), "
                          f"allowed: at most {MAX_POINTS}")
    axes = [grid_values(p) for p in spec.parameters]
    return [dict(zip((p.key for p in spec.parameters), combination)) for combination in itertools.product(*axes)]


def override_text(key: str, value: Any) -> str:
    """``key=value`` as :func:`saltorch.config.parse_override` reads it back to ``value``."""
    return f"{key}={value}" if isinstance(value, str) else f"{key}={json.dumps(value)}"


def point_overrides(spec: SweepSpec, point: dict[str, Any]) -> list[str]:
    """The fixed overrides of the spec, then the point's values."""
    return [*spec.overrides, *(override_text(k, v) for k, v in point.items())]


def check_points(spec: SweepSpec, points: Sequence[dict[str, Any]]) -> None:
    """Load every point's config, so an unknown key or a bad value stops the sweep before anything runs.

    Raises:
        ConfigError: ``<spec>: <config>: <key>: ...`` for the first point that does not load.
    """
    for point in points:
        try:
            load_config(spec.base, point_overrides(spec, point))
        except ConfigError as error:
            text = str(error)
            if spec.base is None:  # load_config names its source "config" when there is no file
                text = text.removeprefix("config: ")
            raise ConfigError(f"{spec.source}: {text}") from None


def point_ids(count: int) -> list[str]:
    width = max(3, len(str(count - 1)))
    return [f"p{index:0{width}d}" for index in range(count)]


# -- running ----------------------------------------------------------------------------------------------


@dataclass
class SweepRow:
    """One point: its ``point`` id, ``values`` (key -> value), ``overrides``, the mean ``auc`` and
    ``precision_20`` over its ``clips`` scored clips (None when a job failed or no clip could be scored), and a
    ``note`` saying why not."""

    point: str
    values: dict[str, Any]
    overrides: list[str]
    auc: float | None = None
    precision_20: float | None = None
    clips: int = 0
    note: str = ""
    failed: list[str] = field(default_factory=list)


def run_sweep(
    spec: SweepSpec,
    clips_dir: str | Path,
    out: str | Path,
    workers: int = 1,
    backend: str = "local",
    max_frames: int | None = None,
    ray_address: str | None = None,
    progress: bool = True,
    threads: int | None = None,
) -> list[SweepRow]:
    """Evaluate every point of ``spec`` on the clips under ``clips_dir``, all points' jobs in one pool, and
    write the sweep's outputs (see the module docstring); ``threads`` (``--threads``) is the fixed override
    ``threads=N`` of every point, after the spec's own.

    Returns:
        The rows, best first (points without a score last, in id order).

    Raises:
        SaltorchError: a bad spec, key, value or folder, before anything runs.
    """
    at_least(threads, 1, "--threads")
    if threads is not None:
        spec = replace(spec, overrides=(*spec.overrides, f"threads={threads}"))
    points = expand_points(spec)
    check_points(spec, points)
    folders = find_clips(clips_dir)
    out = Path(out)
    with output_lock(out):  # one live sweep per --out
        return _sweep_points(spec, points, folders, out, workers, backend, max_frames, ray_address, progress)


def _sweep_points(spec, points, folders, out, workers, backend, max_frames, ray_address, progress) -> list[SweepRow]:
    try:
        (out / "points").mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise SaltorchError(f"--out {out}: cannot create it ({error.strerror})") from None
    ids = point_ids(len(points))
    folders_of = {point_id: out / "points" / point_id for point_id in ids}
    groups = {point_id: plan_jobs(folders, [SALTORCH], folders_of[point_id], spec.base, point_overrides(spec, point),
                                  max_frames) for point_id, point in zip(ids, points)}
    for point_id, point in zip(ids, points):
        folders_of[point_id].mkdir(parents=True, exist_ok=True)
        write_text(folders_of[point_id] / "point.yaml",
                   yaml.safe_dump({"point": point_id, "values": point}, sort_keys=False))
    # all points' jobs in one pool
    rows_of = run_job_groups(groups, workers, backend, ray_address, progress, summaries=folders_of, plots=False)
    rows = []
    for point_id, point in zip(ids, points):
        mine = rows_of[point_id]
        row = SweepRow(point_id, point, point_overrides(spec, point))
        scored = [r for r in mine if r.scored]
        row.failed = [f"{point_id}/{r.clip} ({r.note})" for r in mine if r.failed]
        if row.failed:
            row.note = f"{len(row.failed)} job(s) failed: no score"
        elif not scored:
            row.note = "no clip with ground truth: no score"
        else:
            row.auc = sum(r.auc for r in scored) / len(scored)
            row.precision_20 = sum(r.precision_20 for r in scored) / len(scored)
            row.clips = len(scored)
        rows.append(row)
    rows.sort(key=lambda r: (r.auc is None, -(r.auc or 0.0), r.point))
    write_sweep(rows, spec, out, max_frames=max_frames)
    return rows


# -- outputs ----------------------------------------------------------------------------------------------


def _columns(spec: SweepSpec, rows: Sequence[SweepRow]) -> list[tuple[str, str, int | None]]:
    """``(header, key, component)`` per table column of swept values: one per component for vectors."""
    columns = []
    for parameter in spec.parameters:
        values = [row.values[parameter.key] for row in rows]
        if values and all(isinstance(v, (list, tuple)) for v in values):
            width = max(len(v) for v in values)
            columns += [(f"{parameter.key}[{i}]", parameter.key, i) for i in range(width)]
        else:
            columns.append((parameter.key, parameter.key, None))
    return columns


def _value(row: SweepRow, key: str, component: int | None):
    value = row.values[key]
    if component is None:
        return value
    return value[component] if component < len(value) else ""


def sweep_csv(spec: SweepSpec, rows: Sequence[SweepRow]) -> str:
    """``point,<swept values>,auc,precision_20``, one line per row in the given order."""
    columns = _columns(spec, rows)
    stream = io.StringIO()
    writer = csv.writer(stream, lineterminator="\n")
    writer.writerow(["point", *(c[0] for c in columns), "auc", "precision_20"])
    for row in rows:
        cells = ["" if v is None else v for v in (_value(row, key, i) for _, key, i in columns)]
        writer.writerow([row.point, *cells,
                         "" if row.auc is None else f"{row.auc:.6f}",
                         "" if row.precision_20 is None else f"{row.precision_20:.6f}"])
    return stream.getvalue()


def sweep_markdown(spec: SweepSpec, rows: Sequence[SweepRow]) -> str:
    columns = _columns(spec, rows)
    base = spec.base or "the defaults"
    fixed = f", fixed {' '.join(spec.overrides)}" if spec.overrides else ""
    clips = max((r.clips for r in rows), default=0)
    lines = [f"Sweep {spec.source} ({spec.mode}, {len(rows)} points) over {base}{fixed}; score: mean success AUC "
             f"over {clips} clips (tracker.init=groundtruth).", "",
             "| point | " + " | ".join(c[0] for c in columns) + " | mean AUC | mean precision@20 |",
             "|---|" + "---|" * (len(columns) + 2)]
    for rank, row in enumerate(rows):
        cells = [str(_value(row, key, i)) for _, key, i in columns]
        auc = "" if row.auc is None else f"{row.auc:.3f}"
        precision = "" if row.precision_20 is None else f"{row.precision_20:.3f}"
        if rank == 0 and row.auc is not None:
            auc = f"**{auc}**"
        lines.append(f"| {row.point} | " + " | ".join(cells) + f" | {auc} | {precision} |")
    notes = [row for row in rows if row.note]
    if notes:
        lines += ["", "Notes:", ""] + [f"- {row.point}: {row.note}" for row in notes]
    return "\n".join(lines) + "\n"


def scored_overrides(overrides: Sequence[str], max_frames: int | None = None) -> list[str]:
    """A point's overrides and what the sweep scored it with: from the first ground-truth box, on the first
    ``max_frames`` frames (a config run this way gets the point's score).

    >>> scored_overrides(["tracker.particles=50"], 30)
    ['tracker.particles=50', 'tracker.init=groundtruth', 'data.max_frames=30']
    """
    return [*overrides, "tracker.init=groundtruth", *([] if max_frames is None else [f"data.max_frames={max_frames}"])]


def write_sweep(rows: Sequence[SweepRow], spec: SweepSpec, out: str | Path, max_frames: int | None = None) -> None:
    """``sweep.csv``, ``sweep.md``, ``sweep.png`` and (when a point has a score) ``best.yaml``, the best point's
    config as it was scored (:func:`scored_overrides`)."""
    out = Path(out)
    write_text(out / "sweep.csv", sweep_csv(spec, rows))
    write_text(out / "sweep.md", sweep_markdown(spec, rows))
    plot_sweep(
        out / "sweep.png",
        {p.key: [row.values[p.key] for row in rows] for p in spec.parameters},
        [row.auc for row in rows],
        log_keys=[p.key for p in spec.parameters if p.log],
    )
    best = rows[0] if rows and rows[0].auc is not None else None
    if best is not None:
        scored = scored_overrides(best.overrides, max_frames)
        config = load_config(spec.base, scored)
        header = (f"# best point {best.point} of the sweep {spec.source}: mean success AUC {best.auc:.4f}, "
                  f"precision@20 {best.precision_20:.4f} over {best.clips} clips, scored from the first "
                  f"ground-truth box\n# {' '.join(scored)}\n")
        write_text(out / "best.yaml", header + dump_config(config))


