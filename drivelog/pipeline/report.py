"""`report.html` and `report.json`: one page that says what the pipeline did and how well.

The page is self-contained (figures embedded as PNG data URIs), so it can be mailed or attached
to an issue. It holds: what the experiment is, the results tables, the drives, one run's section
split (and the `drivelog review` line that opens every run's), a pair contact sheet, the training
curve (every ensemble member's), and every detector's one-shot prediction plot of every pair.
Both files are byte-identical for the same inputs (no timestamps; wall-clock times are printed,
not written).
"""

from __future__ import annotations

import base64
import html
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any
from urllib.parse import quote

from drivelog import __version__
from drivelog.io.atomic import atomic_open, write_json_atomic
from drivelog.pipeline.stages import DATASET_DIR, EVAL_DIR, StageContext
from drivelog.review.server import DEFAULT_HOST, DEFAULT_PORT

if TYPE_CHECKING:
    from collections.abc import Sequence

REPORT_DIR = "report"
REPORT_HTML = "report.html"
REPORT_JSON = "report.json"
MIN_SCALE = 0.75  # no figure is shown smaller than this (its text would be past reading)
REVIEW_ADDRESS = f"http://{DEFAULT_HOST}:{DEFAULT_PORT}/"  # `drivelog review` with no options

_CSS = """
body { font-family: -apple-system, 'Segoe UI', Roboto, sans-serif; margin: 2em auto;
       max-width: 1240px; color: #222; line-height: 1.45; padding: 0 1em; }
h1 { margin-bottom: 0.2em; } h2 { border-bottom: 1px solid #ddd; padding-bottom: 0.2em;
       margin-top: 1.8em; }
table { border-collapse: collapse; margin: 0.8em 0; font-size: 0.92em; }
th, td { border: 1px solid #ccc; padding: 0.3em 0.6em; text-align: right; }
th { background: #f3f3f3; } td:first-child, th:first-child { text-align: left; }
td.pass { background: #e3f4e1; } td.fail { background: #fbe3e1; }
div.figure { overflow-x: auto; margin: 0.5em 0; }
div.figure img { display: block; width: 100%; height: auto; outline: 1px solid #eee;
              outline-offset: -1px; }
h4 { margin-bottom: 0.2em; } p.caption { margin: 0.8em 0 0 0; }
.note { color: #666; font-size: 0.9em; } code { background: #f5f5f5; padding: 0 0.25em; }
"""


def _png_size(data: bytes) -> tuple[int, int] | None:
    """A PNG's (width, height) from its IHDR chunk; None for anything else."""
    if len(data) < 24 or data[:8] != b"\x89PNG\r\n\x1a\n" or data[12:16] != b"IHDR":
        return None
    return int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")


def _image(path: Path, alt: str) -> str:
    """A PNG embedded at page width, but never below MIN_SCALE of its own size: a wider plot
    (a long run's p over time) keeps its text readable and scrolls sideways instead."""
    if not path.is_file():
        return f'<p class="note">({html.escape(alt)}: not drawn)</p>'
    raw = path.read_bytes()
    data = base64.b64encode(raw).decode()
    size = _png_size(raw)
    style = ""
    if size is not None:
        width = size[0]
        style = f' style="max-width:{width}px;min-width:{math.ceil(width * MIN_SCALE)}px"'
    return (
        f'<div class="figure"><img alt="{html.escape(alt)}"{style} '
        f'src="data:image/png;base64,{data}"></div>'
    )


def _cell(value: Any) -> str:
    if isinstance(value, float):
        return "-" if math.isnan(value) else f"{value:.3f}"
    return html.escape(str(value))


def _table(headers: Sequence[str], rows: Sequence[Sequence[Any]], classes: Any = None) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in headers)
    body = []
    for k, row in enumerate(rows):
        cells = []
        for j, value in enumerate(row):
            cls = classes(k, j, value) if classes else ""
            attr = f' class="{cls}"' if cls else ""
            cells.append(f"<td{attr}>{_cell(value)}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    return f"<table><tr>{head}</tr>{''.join(body)}</table>"


def _score_class(_row: int, column: int, value: Any) -> str:
    if column == 0 or not isinstance(value, float) or math.isnan(value):
        return ""
    return "pass" if value >= 0.5 else "fail"


def _figures(ctx: StageContext) -> dict[str, Path]:
    """Draw the report's own figures (a section split, a contact sheet) under OUT/report/."""
    from drivelog.label.plots import plot_run
    from drivelog.pairs import render_contact_sheet

    out = ctx.out / REPORT_DIR
    out.mkdir(parents=True, exist_ok=True)
    figures: dict[str, Path] = {}
    train_runs = [
        r for f in ctx.records["drives"]["fleets"] if f["role"] == "train" for r in f["runs"]
    ]
    if train_runs:
        figures["split"] = plot_run(
            ctx.out / train_runs[0]["path"],
            out / "section-split.png",
            dataset=ctx.out / DATASET_DIR,
        )
    sheet = render_contact_sheet(ctx.out / DATASET_DIR, out / "pairs.png", positives=3, negatives=3)
    figures["pairs"] = Path(getattr(sheet, "path", out / "pairs.png"))
    return figures


def report_data(ctx: StageContext) -> dict[str, Any]:
    """Everything the report shows, as JSON."""
    records = ctx.records
    return {
        "format": "drivelog-report",
        "format_version": 1,
        "drivelog_version": __version__,
        "config": {stage: ctx.config.stage_config(stage) for stage in records},
        "stages": records,
        "warnings": list(ctx.warnings),
    }


_LIGHT = {  # Perturbations.lighting in words (drivelog.simulate.config.Lighting)
    "dim": "dim light (55 % of it, twice the sensor noise)",
    "bright": "bright light (145 %, highlights clipped)",
    "warm": "warm tungsten-like light (85 %)",
    "flicker": "flickering light (up to 30 % darker from frame to frame)",
}


def _perturbation_words(perturb: Any) -> str:
    """A simulated fleet's perturbations in words; "" for none."""
    changes = []
    lighting = str(getattr(perturb, "lighting", "normal"))
    if lighting != "normal":
        changes.append(_LIGHT.get(lighting, f"{lighting} light"))
    yaw = float(getattr(perturb, "yaw_offset_deg", 0.0))
    if yaw:
        side = "left" if yaw > 0 else "right"
        changes.append(f"the camera turned {abs(yaw):g}° to the {side}")
    speed = float(getattr(perturb, "speed_scale", 1.0))
    if speed != 1.0:
        changes.append(f"driven at {speed:g}x the speed")
    distractors = int(getattr(perturb, "distractors", 0))
    if distractors:
        changes.append(f"{distractors} moving objects near the route")
    if not changes:
        return ""
    first = int(getattr(perturb, "from_run", 0))
    if first == 0:
        runs = "every run"
    elif first == 1:
        runs = "the runs from r1 on (r0, the taught run, unchanged)"
    else:
        runs = f"the runs from r{first} on (r0 to r{first - 1} unchanged)"
    return f"{runs} with {', '.join(changes)}"


def _fleet_plans(ctx: StageContext) -> dict[str, Any]:
    """The simulated fleets' configs by name (none for recorded drives)."""
    return {plan.name: plan.config for plan in getattr(ctx.config, "fleets", ())}


def _fleet_words(ctx: StageContext, fleet: dict[str, Any]) -> str:
    """One fleet in words: ``24 courses of the office world, spread over 8 buildings ...``."""
    runs = fleet["runs"]
    courses = len({r.get("course", Path(r["path"]).parent.name) for r in runs})
    per = f"{len(runs)} runs" if courses == 0 else f"{len(runs) // max(courses, 1)} runs each"
    plan = _fleet_plans(ctx).get(fleet["name"])
    if plan is None:
        return f"{len(runs)} recorded runs ({fleet['name']})"
    words = f"{courses} course{'s' if courses != 1 else ''} of the simulated {plan.world} world"
    buildings = min(int(getattr(plan, "buildings", 1)), courses)  # course k: building k mod B
    if buildings > 1:
        words += (
            f", spread over {buildings} buildings of its kind (the {plan.world} itself and "
            f"{buildings - 1} other{'s' if buildings > 2 else ''} laid out and painted anew)"
        )
    words += f", {per}"
    perturbed = _perturbation_words(getattr(plan, "perturb", None))
    return f"{words}; {perturbed}" if perturbed else words


def _set_heading(ctx: StageContext, name: str) -> str:
    """A test set's heading (its name in words) and a line of what it drives."""
    fleet = next((f for f in _drive_fleets(ctx) if f["name"] == name), None)
    heading = f"<h3>Test set “{html.escape(_set_title(name))}”</h3>"
    if fleet is None:
        return heading
    return f'{heading}\n<p class="note">{html.escape(_fleet_words(ctx, fleet))}.</p>'


def _eval_sets(ctx: StageContext) -> list[tuple[str, dict[str, Any]]]:
    """The eval's test sets in the order their fleets were given (clean before perturbed)."""
    sets: dict[str, dict[str, Any]] = ctx.records.get("eval", {}).get("sets", {})
    order = [f["name"] for f in _drive_fleets(ctx)]
    return sorted(sets.items(), key=lambda kv: order.index(kv[0]) if kv[0] in order else len(order))


def _drive_fleets(ctx: StageContext) -> list[dict[str, Any]]:
    fleets: list[dict[str, Any]] = ctx.records.get("drives", {}).get("fleets", [])
    return fleets


def _detector_title(detector: str) -> str:
    """A detector's name in words: ``ensemble(3x mcn-lstm)`` -> ``Ensemble of 3 MCN-LSTM
    models (the mean of their p)``, ``seqslam`` -> ``SeqSLAM baseline``."""
    if detector == "seqslam":
        return "SeqSLAM baseline (image differences along the taught path)"
    if detector.startswith("naive"):
        return "Naive classifier baseline (is this frame window a section end, no reference)"
    if detector.startswith("ensemble(") and detector.endswith(")"):
        count, _, model = detector[len("ensemble(") : -1].partition("x ")
        if count.isdigit():
            return f"Ensemble of {count} {model.upper()} models (the mean of their p)"
    if detector.startswith("mcn"):
        return f"{detector.upper()} model"
    return detector


def _pair_short(pair: str) -> str:
    """A pair as a table header: ``lab-c00:r0->r1`` -> ``lab-c00: r0 → r1``."""
    return pair.replace(":", ": ", 1).replace("->", " → ")


def _results_html(ctx: StageContext) -> str:
    parts = []
    for name, data in _eval_sets(ctx):
        pairs = data["pairs"]
        rows = [
            [s["detector"], *[s.get(p, math.nan) for p in pairs], s["mean"], s["passed"]]
            for s in data["summary"]
        ]
        parts.append(_set_heading(ctx, name))
        headers = ["detector", *(_pair_short(p) for p in pairs), "mean", "pairs passed"]
        parts.append(_table(headers, rows, _score_class))
        detail = [
            [
                r["detector"],
                _pair_short(r["pair"]),
                r["score"],
                "yes" if r["passed"] else "no",
                f"{r['sections_passed']}/{r['sections']}",
                f"{r['switches_on_time']}/{r['sections']}",
            ]
            for r in data["rows"]
        ]
        parts.append(
            _table(
                ["detector", "pair", "score", "passed", "sections passed", "switches on time"],
                detail,
            )
        )
    return "\n".join(parts)


def _plot_file(text: str) -> str:
    """The file name `drivelog eval` gives a detector's or a pair's plot (eval_table's rule)."""
    text = text.replace("->", "_to_")
    safe = "".join(c if c.isalnum() or c in "._+-" else "_" for c in text)
    return safe.strip("._") or "x"


def _set_title(name: str) -> str:
    """A test set's name in words: ``lab-perturbed`` -> ``lab, perturbed``."""
    return name.replace("-", ", ").replace("_", " ")


def _pair_title(pair: str) -> str:
    """A (teach, repeat) pair in words: ``lab-c00:r0->r1`` -> ``course lab-c00: taught on r0,
    repeated as r1``."""
    course, _, runs = pair.rpartition(":")
    teach, arrow, repeat = runs.partition("->")
    if not arrow:
        return pair
    words = f"taught on {teach}, repeated as {repeat}"
    return f"course {course}: {words}" if course else words


def _review_link(result_id: str) -> str:
    """A link to one eval result in a running `drivelog review ... --eval` (default address)."""
    address = f"{REVIEW_ADDRESS}#eval={quote(result_id, safe='/')}"
    return f'<a href="{html.escape(address)}">open in drivelog review</a>'


def _prediction_plots(ctx: StageContext) -> str:
    """Every detector's plot of every pair, grouped by test set and detector, under words."""
    parts = [
        (
            '<p class="note">Each plot is one repeat run: p (the detector\'s probability that '
            "the car is at the end of the current section) over its frames, each section's end "
            "green and the buffer before it orange. A section passes when p stays under 0.5 in "
            "its body (no more than 5 frames in a row at or over it) and rises over 0.5 for 5 "
            "frames in a row in its buffer or end (the trigger); a red band is a section that "
            "failed (docs/spec.md §8). The links open the same result in <code>drivelog "
            "review</code> (started as above, on its default address), where a click on the trace "
            "shows the repeat run's frame there.</p>"
        )
    ]
    for name, data in _eval_sets(ctx):
        runs = ctx.out / EVAL_DIR / name / "runs"
        parts.append(_set_heading(ctx, name))
        by_detector: dict[str, list[str]] = {}
        for row in data["rows"]:
            by_detector.setdefault(row["detector"], []).append(row["pair"])
        for detector, pairs in by_detector.items():
            parts.append(f"<h4>{html.escape(_detector_title(detector))}</h4>")
            for pair in pairs:
                png = runs / _plot_file(detector) / f"{_plot_file(pair)}.png"
                title = f"{detector}, {_pair_title(pair)}"
                result = f"{name}/runs/{_plot_file(detector)}/{_plot_file(pair)}"
                parts.append(
                    f'<p class="caption note">{html.escape(_pair_title(pair))} · '
                    f"{_review_link(result)}</p>"
                )
                parts.append(_image(png, title))
    return "\n".join(parts)


def _experiment_html(ctx: StageContext) -> str:
    """What the experiment is: trained on which drives, tested one-shot on which, in words."""
    fleets = _drive_fleets(ctx)
    train = [f for f in fleets if f["role"] == "train"]
    tests = [f for f in fleets if f["role"] != "train"]
    plans = _fleet_plans(ctx)
    train_worlds = {plans[f["name"]].world for f in train if f["name"] in plans}
    items = [
        f"<li><b>Trained on</b> {html.escape(_fleet_words(ctx, f))}: labelled, paired and "
        "used to train every detector (the SeqSLAM baseline only calibrates its threshold "
        "there).</li>"
        for f in train
    ]
    for fleet in tests:
        plan = plans.get(fleet["name"])
        if plan is not None and plan.world not in train_worlds:
            seen = f"the {plan.world} world was never seen in training"
        elif plan is not None:
            seen = f"the {plan.world} world is also the training world: not held out"
        else:
            seen = "recordings kept out of training"
        items.append(
            f"<li><b>Tested one-shot</b> on test set “{html.escape(_set_title(fleet['name']))}”: "
            f"{html.escape(_fleet_words(ctx, fleet))} ({html.escape(seen)}).</li>"
        )
    if not tests:
        items.append("<li>No test drives: the training courses were scored (not held out).</li>")
    perturbed = [
        f["name"]
        for f in tests
        if _perturbation_words(getattr(plans.get(f["name"]), "perturb", None))
    ]
    explain = (
        "<p><b>One-shot</b>: for each pair the detector is shown one run of a course once (the "
        "taught run) and must then recognise, in another run of the same course (the "
        "repeat), the end of every section as the car reaches it; nothing of the course was "
        "in its training. "
    )
    if perturbed:
        names = ", ".join(f"“{_set_title(n)}”" for n in perturbed)
        explain += (
            f"<b>Perturbed</b> ({html.escape(names)}): the same courses driven again with the "
            "repeat runs changed as listed above, so the detector must recognise places "
            "under conditions other than those it was taught in. "
        )
    explain += "</p>"
    return f"<ul>{''.join(items)}</ul>{explain}"


def _curves_html(ctx: StageContext, train: dict[str, Any]) -> str:
    """The training curve, or every ensemble member's."""
    members = train.get("members") or []
    if not members:
        return _image(ctx.out / train.get("curve", "-"), "MCN training curve")
    parts = []
    for k, member in enumerate(members):
        curve = Path(member["checkpoint"]).parent / "training-curve.png"
        auroc = member.get("val_auroc")
        scored = "" if auroc is None else f", validation AUROC {float(auroc):.3f}"
        parts.append(
            f'<p class="caption note">Member {k + 1} of {len(members)}: seed '
            f"{member.get('seed', '?')}, {member.get('steps', 0)} steps{scored}</p>"
        )
        parts.append(_image(ctx.out / curve, f"ensemble member {k} training curve"))
    return "\n".join(parts)


def render_html(ctx: StageContext, figures: dict[str, Path]) -> str:
    records = ctx.records
    drives = records.get("drives", {}).get("fleets", [])
    drive_rows = [
        [
            f["name"],
            f["role"],
            f.get("world", "-"),
            len({r.get("course", Path(r["path"]).parent.name) for r in f["runs"]}),
            len(f["runs"]),
            sum(r["frames"] for r in f["runs"]),
        ]
        for f in drives
    ]
    pairs = records.get("pairs", {})
    train = records.get("train", {})
    baselines = records.get("baselines", {})
    label = records.get("label", {})
    body = [
        "<h1>drivelog report</h1>",
        (
            f'<p class="note">drivelog {html.escape(__version__)}; output folder '
            f"<code>{html.escape(str(ctx.out))}</code>. Scores are the paper's one-shot metric "
            "(docs/spec.md §8): a score of 0.5 or more means every section passed.</p>"
        ),
        "<h2>The experiment</h2>",
        _experiment_html(ctx),
        "<h2>Results</h2>",
        _results_html(ctx),
        "<h2>Drives</h2>",
        _table(["fleet", "role", "world", "courses", "runs", "frames"], drive_rows),
        "<h2>Sections</h2>",
        (
            f"<p>{label.get('sections', 0)} sections over {len(label.get('runs', []))} "
            "training runs (docs/spec.md §2: turns are runs beyond ±25 that peak beyond ±90; the "
            "end is a section's last 15 frames, the training buffer the 10 before).</p>"
        ),
        _image(figures.get("split", Path()), "section split of one run"),
        (
            "<p>To see every run's sections over its frames and correct them, and each "
            "detector's p over time on each repeat run, run <code>drivelog review "
            f"{html.escape(str(ctx.out / DATASET_DIR))} --eval "
            f"{html.escape(str(ctx.out / EVAL_DIR))}</code> and open "
            f'<a href="{REVIEW_ADDRESS}">{REVIEW_ADDRESS}</a> (a page on this machine; '
            "Ctrl-C stops it; corrections are saved in the dataset and applied by the next "
            "<code>drivelog label</code>).</p>"
        ),
        "<h2>Training pairs</h2>",
        _table(
            ["pairs", "train", "val", "positive", "negative", "near-negative", "batches"],
            [
                [
                    pairs.get("pairs", 0),
                    pairs.get("train_pairs", 0),
                    pairs.get("val_pairs", 0),
                    pairs.get("positives", 0),
                    pairs.get("negatives", 0),
                    pairs.get("near_negatives", 0),
                    pairs.get("batches", 0),
                ]
            ],
        ),
        _image(figures.get("pairs", Path()), "pair contact sheet"),
        "<h2>Training</h2>",
        (
            f"<p>{html.escape(str(train.get('name', '')))}: {train.get('steps', 0)} steps "
            f"({html.escape(str(train.get('stopped', '')))}), extractor in "
            f"{html.escape(str(train.get('precision', '')))}.</p>"
        ),
        _curves_html(ctx, train),
    ]
    if "naive" in baselines:
        body.append(f"<p>naive classifier baseline: {baselines['naive']['steps']} steps.</p>")
        body.append(_image(ctx.out / baselines["naive"]["curve"], "naive classifier curve"))
    if "seqslam" in baselines:
        body.append(
            f"<p>SeqSLAM baseline: threshold {baselines['seqslam']['threshold']:.4f}, "
            "calibrated on the training courses only.</p>"
        )
    body += ["<h2>One-shot predictions</h2>", _prediction_plots(ctx)]
    if ctx.warnings:
        items = "".join(f"<li>{html.escape(w)}</li>" for w in ctx.warnings)
        body += ["<h2>Warnings</h2>", f"<ul>{items}</ul>"]
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>drivelog report</title><style>{_CSS}</style></head><body>\n"
        + "\n".join(body)
        + "\n</body></html>\n"
    )


def write_report(ctx: StageContext) -> list[Path]:
    """Write OUT/report.html and OUT/report.json (atomically); returns their paths."""
    figures = _figures(ctx)
    html_path = ctx.out / REPORT_HTML
    json_path = ctx.out / REPORT_JSON
    with atomic_open(html_path, "w") as handle:
        handle.write(render_html(ctx, figures))
    write_json_atomic(json_path, report_data(ctx))
    return [html_path, json_path]
