"""The tables and plots of an evaluation: ``summary.csv`` and ``summary.md`` (means over the clips every tracker
scored, and the per-clip table), ``errors.csv``, the per-attribute tables and the OTB success and precision
plots, made from a run's :class:`~saltorch.evaluation.jobs.Row` s.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Sequence
from pathlib import Path

import torch

from saltorch.evaluation.jobs import FAILED, SCORED, SKIPPED, UNSCORED, Row
from saltorch.evaluation.viz import plot_precision_comparison, plot_success_comparison
from saltorch.outputs import write_text

__all__ = [
    "SUMMARY_COLUMNS",
    "errors_csv",
    "summarise",
    "summary_csv",
    "summary_markdown",
    "tracker_means",
]

SUMMARY_COLUMNS = ("tracker", "clip", "auc", "precision_20", "center_error", "fps")
# -- tables and plots -------------------------------------------------------------------------------------


def _cell(value: float | None, digits: int) -> str:
    if value is None:
        return ""
    return "inf" if math.isinf(value) else f"{value:.{digits}f}"


def _clips(count: int) -> str:
    return f"{count} clip" if count == 1 else f"{count} clips"


def _mean(values) -> float | None:
    values = [v for v in values if v is not None and math.isfinite(v)]
    return sum(values) / len(values) if values else None


def summary_csv(rows: Sequence[Row]) -> str:
    """``tracker,clip,auc,precision_20,center_error,fps``, one line per row, empty cells for no score."""
    stream = io.StringIO()
    writer = csv.writer(stream, lineterminator="\n")
    writer.writerow(SUMMARY_COLUMNS)
    for row in rows:
        writer.writerow([row.tracker, row.clip, _cell(row.auc, 6), _cell(row.precision_20, 6),
                         _cell(row.center_error, 3), _cell(row.fps, 3)])
    return stream.getvalue()


def common_clips(rows: Sequence[Row]) -> list[str]:
    """The clips every tracker scored, in first-seen order: the clips the means are over, so that every
    tracker's mean is over the same clips. A tracker that scored no clip at all (every job failed or was not
    run) does not narrow them; it has no mean.

    >>> rows = [Row("a", "c0"), Row("a", "c1"), Row("b", "c0"), Row("b", "c1", status=SKIPPED),
    ...         Row("c", "c0", status=FAILED)]
    >>> common_clips(rows)
    ['c0']
    """
    trackers = [name for name in dict.fromkeys(row.tracker for row in rows)
                if any(row.tracker == name and row.scored for row in rows)]
    scored = {(row.tracker, row.clip) for row in rows if row.scored}
    return [clip for clip in dict.fromkeys(row.clip for row in rows)
            if trackers and all((name, clip) in scored for name in trackers)]


def tracker_means(rows: Sequence[Row], clips: Sequence[str] | None = None) -> dict[str, dict]:
    """Per tracker (in first-seen order): ``clips`` (its rows), ``scored`` (the clips it scored), ``common``
    (the clips the means are over: ``clips``, default :func:`common_clips`) and the mean of each score over
    those, with the mean success and precision curves (``None`` when there are none), and ``threads``, the
    thread counts those rows were tracked at (sorted; a resumed run may hold several)."""
    common = set(common_clips(rows) if clips is None else clips)
    means = {}
    for name in dict.fromkeys(row.tracker for row in rows):
        mine = [row for row in rows if row.tracker == name]
        scored = [row for row in mine if row.status == SCORED]
        over = [row for row in scored if row.clip in common]
        means[name] = {
            "clips": len(mine),
            "scored": len(scored),
            "common": len(over),
            "auc": _mean(r.auc for r in over),
            "precision_20": _mean(r.precision_20 for r in over),
            "center_error": _mean(r.center_error for r in over),
            "fps": _mean(r.fps for r in over),
            "threads": sorted({r.threads for r in over if r.threads is not None}),
            "success": torch.stack([r.success for r in over]).mean(0) if over else None,
            "precision": torch.stack([r.precision for r in over]).mean(0) if over else None,
        }
    return means


def left_out_of_means(rows: Sequence[Row]) -> dict[str, str]:
    """Clip -> why it is not in the means (which tracker did not score it, and how), for the clips outside
    :func:`common_clips`."""
    common = set(common_clips(rows))
    why: dict[str, list[str]] = {}
    for row in rows:
        if row.clip not in common:
            why.setdefault(row.clip, [])
            if not row.scored:
                why[row.clip].append(f"{row.tracker}: {row.status}")
    return {clip: ", ".join(reasons) or "scored by some trackers only" for clip, reasons in why.items()}


def summary_markdown(rows: Sequence[Row]) -> str:
    """Means per tracker, the per-clip table (success AUC and precision at 20 px) and a note per row that has
    one (no score possible, failed)."""
    means = tracker_means(rows)
    clips = list(dict.fromkeys(row.clip for row in rows))
    common = common_clips(rows)
    left_out = left_out_of_means(rows)
    lines = [
        f"Means over the {_clips(len(common))} every tracker scored"
        + (f" ({len(left_out)} of {len(clips)} clips left out: {'; '.join(f'{c} ({w})' for c, w in left_out.items())})"
           if left_out else "") + ":",
        "",
        f"| tracker | clips scored | mean AUC ({_clips(len(common))}) | mean precision@20 | mean centre error (px) "
        "| mean fps | threads |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, m in means.items():
        lines.append(f"| {name} | {m['scored']} of {m['clips']} | {_cell(m['auc'], 3)} | {_cell(m['precision_20'], 3)} "
                     f"| {_cell(m['center_error'], 1)} | {_cell(m['fps'], 1)} | {', '.join(map(str, m['threads']))} |")
    lines += ["", "Per clip, success AUC (precision at 20 px):", "",
              "| clip | " + " | ".join(means) + " |", "|---|" + "---|" * len(means)]
    by_key = {(row.tracker, row.clip): row for row in rows}
    for clip in clips:
        cells = []
        for name in means:
            row = by_key.get((name, clip))
            if row is None:
                cells.append("")
            elif row.status == SCORED:
                cells.append(f"{row.auc:.3f} ({row.precision_20:.2f})")
            else:
                cells.append({UNSCORED: "no score", SKIPPED: "not run", FAILED: "failed"}[row.status])
        lines.append(f"| {clip}{'' if clip in common else ' (not in the means)'} | " + " | ".join(cells) + " |")
    notes = [row for row in rows if row.note]
    if notes:
        lines += ["", "Notes:", ""] + [f"- {row.tracker} / {row.clip}: {row.note}" for row in notes]
    return "\n".join(lines) + "\n"


def errors_csv(rows: Sequence[Row]) -> str:
    stream = io.StringIO()
    writer = csv.writer(stream, lineterminator="\n")
    writer.writerow(("tracker", "clip", "error"))
    for row in rows:
        if row.status == FAILED:
            writer.writerow((row.tracker, row.clip, row.note))
    return stream.getvalue()


def attribute_table(rows: Sequence[Row], attributes: dict[str, Sequence[str]]) -> list[dict]:
    """Per attribute (sorted), over the clips of :func:`common_clips` that have it: ``attribute``, ``clips``
    (their names) and ``means`` (:func:`tracker_means` over them). Attributes of no common clip are left out."""
    common = common_clips(rows)
    names = sorted({a for clip in common for a in attributes.get(clip, ())})
    table = []
    for name in names:
        clips = [clip for clip in common if name in attributes.get(clip, ())]
        table.append({"attribute": name, "clips": clips, "means": tracker_means(rows, clips)})
    return table


def attributes_csv(table: Sequence[dict]) -> str:
    """``attribute,clips,tracker,auc,precision_20``, one line per attribute and tracker."""
    stream = io.StringIO()
    writer = csv.writer(stream, lineterminator="\n")
    writer.writerow(("attribute", "clips", "tracker", "auc", "precision_20"))
    for entry in table:
        for tracker, m in entry["means"].items():
            writer.writerow((entry["attribute"], len(entry["clips"]), tracker, _cell(m["auc"], 6),
                             _cell(m["precision_20"], 6)))
    return stream.getvalue()


def attributes_markdown(table: Sequence[dict]) -> str:
    """Mean success AUC per attribute (a line each, with its clip count) and tracker (a column each)."""
    trackers = list(table[0]["means"]) if table else []
    lines = ["Mean success AUC per OTB attribute, over the clips every tracker scored that have it:", "",
             "| attribute | clips | " + " | ".join(trackers) + " |", "|---|---|" + "---|" * len(trackers)]
    for entry in table:
        cells = [_cell(entry["means"][t]["auc"], 3) for t in trackers]
        lines.append(f"| {entry['attribute']} | {len(entry['clips'])} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def summarise(rows: Sequence[Row], out: str | Path, plots: bool = True,
              attributes: dict[str, Sequence[str]] | None = None) -> None:
    """Write ``summary.csv``, ``summary.md``, ``errors.csv`` (header only when nothing failed) and, with
    ``plots``, ``success.png`` and ``precision.png`` (per tracker, the mean curve over :func:`common_clips`,
    their count in the title). With ``attributes`` (clip -> OTB attributes, see :func:`clip_attributes`) where
    a common clip has one: ``attributes.csv``, ``attributes.md`` and (``plots``) ``attributes.png``, the OTB
    per-attribute success plots."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_text(out / "summary.csv", summary_csv(rows))
    write_text(out / "summary.md", summary_markdown(rows))
    write_text(out / "errors.csv", errors_csv(rows))
    count = len(common_clips(rows))
    if plots:
        means = tracker_means(rows)
        plot_success_comparison(out / "success.png", {n: m["success"] for n, m in means.items() if m["common"]},
                                title=f"Success plots of OPE ({_clips(count)})")
        plot_precision_comparison(out / "precision.png", {n: m["precision"] for n, m in means.items() if m["common"]},
                                  title=f"Precision plots of OPE ({_clips(count)})")
    table = attribute_table(rows, attributes or {})
    if table:
        write_text(out / "attributes.csv", attributes_csv(table))
        write_text(out / "attributes.md", attributes_markdown(table))
        if plots:
            plot_attribute_success(out / "attributes.png", table)


def plot_attribute_success(path: str | Path, table: Sequence[dict]) -> None:
    """The OTB per-attribute success plots: a panel per attribute of :func:`attribute_table`, titled with it
    and its clip count, one mean success curve per tracker, the legend ranked by AUC."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from saltorch.evaluation.metrics import SUCCESS_THRESHOLDS
    from saltorch.evaluation.viz import save_figure

    columns = min(3, len(table))
    lines = math.ceil(len(table) / columns)
    figure, axes = plt.subplots(lines, columns, figsize=(4.2 * columns, 3.6 * lines), squeeze=False)
    trackers = list(table[0]["means"])
    for axis, entry in zip(axes.flat, table):
        curves = [(t, m["success"]) for t, m in entry["means"].items() if m["success"] is not None]
        for name, curve in sorted(curves, key=lambda item: -float(item[1].mean())):
            axis.plot(SUCCESS_THRESHOLDS.numpy(), curve.numpy(), lw=1.6, color=f"C{trackers.index(name) % 10}",
                      label=f"{name} [{float(curve.mean()):.3f}]")
        axis.set(title=f"{entry['attribute']} ({_clips(len(entry['clips']))})", xlabel="overlap threshold",
                 ylabel="success rate", xlim=(0, 1), ylim=(0, 1.02))
        axis.legend(fontsize=7, loc="lower left")
    for axis in list(axes.flat)[len(table):]:
        axis.axis("off")
    figure.tight_layout()
    save_figure(figure, Path(path), dpi=80)


