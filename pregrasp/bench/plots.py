"""Plots of a bench report like the paper's Fig. 5 (planning success: plans found and confirmed
in physics, ours vs the paper) and Fig. 6 (mean planning time per phase, ours vs the paper),
as PNG with matplotlib's Agg back-end."""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

PHASE_COLOURS = {"pregrasp": "#4c72b0", "grasp": "#dd8452", "trajectory": "#55a868"}


def _row_label(row: Mapping[str, Any]) -> str:
    name = "pre-grasp" if row["strategy"] == "pregrasp" else "direct"
    db = {"categories": "", "single_class": " 1-class", "misclassified": " miscl."}.get(row["variant"], row["variant"])
    return f"{row['label']}\n{name}{db}{' (ref)' if row['reference'] else ''}"


def _save(fig, path: Path) -> Path:
    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")
    fig.savefig(tmp, dpi=110, format="png")
    os.replace(tmp, path)
    return path


def plot_success(report: Mapping[str, Any], path: str | Path) -> Path:
    """Fig. 5: success rate per row — plans found, physics-confirmed, the paper's."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = report["rows"]
    fig, ax = plt.subplots(figsize=(max(6.0, 0.9 * len(rows) + 2), 4.2))
    width = 0.27
    xs = range(len(rows))
    found = [100 * (r["plan_rate"] or 0) for r in rows]
    confirmed = [100 * (r["physics_rate"] or 0) for r in rows]
    paper = [100 * r["paper"]["rate"] if r["paper"] else 0 for r in rows]
    ax.bar([x - width for x in xs], found, width, label="ours: plans found", color="#4c72b0")
    ax.bar(list(xs), confirmed, width, label="ours: confirmed in physics", color="#55a868")
    ax.bar([x + width for x in xs], paper, width, label="paper: plans found", color="#999999")
    ax.set_xticks(list(xs), [_row_label(r) for r in rows], fontsize=7)
    ax.set_ylabel("success (%)")
    ax.set_ylim(0, 105)
    ax.set_title(f"Table {report['table']}: planning success ({report['poses']} poses per object)")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    fig.tight_layout()
    try:
        return _save(fig, Path(path))
    finally:
        plt.close(fig)


def plot_times(report: Mapping[str, Any], path: str | Path) -> Path:
    """Fig. 6: mean planning time per phase, stacked, ours beside the paper's."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = report["rows"]
    fig, ax = plt.subplots(figsize=(max(6.0, 0.9 * len(rows) + 2), 4.2))
    width = 0.38
    for i, row in enumerate(rows):
        for offset, source, hatch in ((-width / 2, row["mean_s"], ""), (width / 2, (row["paper"] or {}).get("mean_s", {}), "//")):
            bottom = 0.0
            for phase, colour in PHASE_COLOURS.items():
                value = source.get(phase) or 0.0
                ax.bar(i + offset, value, width * 0.95, bottom=bottom, color=colour, hatch=hatch, edgecolor="white" if not hatch else "black",
                       linewidth=0.3)
                bottom += value
    handles = [plt.Rectangle((0, 0), 1, 1, color=c) for c in PHASE_COLOURS.values()]
    handles += [plt.Rectangle((0, 0), 1, 1, facecolor="white", edgecolor="black"),
                plt.Rectangle((0, 0), 1, 1, facecolor="white", edgecolor="black", hatch="//")]
    ax.legend(handles, ["pre-grasp", "grasp", "trajectory", "ours (left)", "paper (right)"], fontsize=7, loc="upper left",
              bbox_to_anchor=(1.0, 1.0))
    ax.set_xticks(range(len(rows)), [_row_label(r) for r in rows], fontsize=7)
    ax.set_ylabel("mean planning time (s)")
    ax.set_title(f"Table {report['table']}: planning time per phase")
    fig.tight_layout()
    try:
        return _save(fig, Path(path))
    finally:
        plt.close(fig)

