"""The figure of a one-shot test, after the paper's "CNN-LSTM one-shot test".

``p_i`` over the repeat run's frames; each section's test buffer ``B_j`` and end ``E_j`` shaded; a
line at every section end; the metric's first trigger of each section and the closed-loop task
switches marked; failed sections' bodies tinted red. Rendered with matplotlib's Agg backend.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from drivelog.io.atomic import atomic_path

if TYPE_CHECKING:
    from drivelog.evaluate.one_shot import EvalResult

_BUFFER_COLOUR = "#fde2b8"
_END_COLOUR = "#b9e4c0"
_FAIL_COLOUR = "#f6c1c1"
_TIMING_COLOUR = {"on time": "#1b7837", "early": "#c51b7d", "late": "#e08214"}


def plot_one_shot(result: EvalResult, path: Path, *, title: str | None = None) -> Path:
    """Draw ``result`` to a PNG at ``path`` (written atomically) and return the path."""
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from matplotlib.patches import Rectangle

    report = result.report
    n = result.predictions.shape[0]
    frames = np.arange(n)
    fig = Figure(figsize=(max(8.0, min(24.0, n / 40)), 3.6), dpi=110)  # no pyplot: no backend
    ax = fig.subplots()
    for section, figures in zip(result.sections, report.sections, strict=True):
        if figures.failure:
            ax.axvspan(section.start - 0.5, figures.buffer_start - 0.5, color=_FAIL_COLOUR)
        if figures.buffer_start < figures.end_start:
            ax.axvspan(figures.buffer_start - 0.5, figures.end_start - 0.5, color=_BUFFER_COLOUR)
        ax.axvspan(figures.end_start - 0.5, section.stop - 0.5, color=_END_COLOUR)
        ax.axvline(section.stop - 0.5, color="#555555", lw=0.8)
        mark = "ok" if figures.passed else ("FAIL" if figures.failure else "no trigger")
        ax.text(
            (section.start + section.stop) / 2,
            1.13,
            f"{section.direction}\n{figures.section_score:.2f} {mark}",
            ha="center",
            va="center",
            fontsize=7,
            color="#222222" if figures.passed else "#b2182b",
        )
        if figures.first_trigger_frame is not None:
            ax.plot(figures.first_trigger_frame, 1.03, "v", color="#2166ac", ms=5)
    for switch in result.closed_loop.switches:
        if switch.switch_frame is not None:
            colour = _TIMING_COLOUR.get(str(switch.timing), "#000000")
            ax.axvline(switch.switch_frame, color=colour, lw=1.2, ls="--")
    ax.axhline(report.config.threshold, color="#888888", lw=0.8, ls=":")
    ax.plot(frames, result.predictions, color="#08306b", lw=1.1)
    ax.set_xlim(-0.5, n - 0.5)
    ax.set_ylim(-0.05, 1.22)
    ax.set_yticks([0.0, 0.5, 1.0])
    ax.set_xlabel("repeat run frame")
    ax.set_ylabel("p (section end)")
    verdict = "every section passed" if report.passed else f"{report.n_penalised} penalised"
    ax.set_title(
        title
        or f"{result.detector}: {Path(result.teach).stem} -> {Path(result.repeat).stem}  "
        f"score {report.score:.3f} ({verdict})",
        fontsize=9,
        pad=22,
    )
    legend = [
        Rectangle((0, 0), 1, 1, color=_BUFFER_COLOUR, label="buffer B"),
        Rectangle((0, 0), 1, 1, color=_END_COLOUR, label="end E"),
        Line2D([], [], color="#2166ac", marker="v", ls="", label="first trigger"),
        *(
            Line2D([], [], color=colour, ls="--", label=f"switch {timing}")
            for timing, colour in _TIMING_COLOUR.items()
        ),
    ]
    ax.legend(handles=legend, loc="center left", bbox_to_anchor=(1.005, 0.5), fontsize=7)
    fig.tight_layout()
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", metadata={"Software": None})
    return path
