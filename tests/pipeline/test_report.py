"""report.html as a new user reads it: the experiment in words (trained on which buildings, tested
one-shot on which unseen world, what "perturbed" changed), every detector's plot of every pair
under word headings, every ensemble member's training curve, figures never shrunk past reading
(measured in a real Chromium), and the way into `drivelog review` for the same dataset, whose
eval view (`--eval`) shows each result's p over time and the repeat run's frames."""

from __future__ import annotations

import json
import os
import re
import shutil
from pathlib import Path
from typing import TYPE_CHECKING
from urllib.parse import unquote

import pytest
from typer.testing import CliRunner

from cli.app import app
from drivelog.io.images import decode_bgr
from drivelog.pipeline.report import MIN_SCALE, REVIEW_ADDRESS
from drivelog.review.api import ReviewApi
from drivelog.review.server import ReviewConfig, start_in_thread
from tests.pipeline.conftest import TINY_TOML
from tests.review.chromium import Browser, find_chromium

if TYPE_CHECKING:
    from collections.abc import Iterator

CHROMIUM = find_chromium()
needs_chromium = pytest.mark.skipif(
    CHROMIUM is None,
    reason="no headless Chromium (apt-get install -y chromium, or set DRIVELOG_CHROMIUM)",
)
# the tiny pipeline, grown: the training courses over 2 buildings, an ensemble of 2, and a
# perturbed test set (the repeat runs in dim light, the camera turned 4 degrees)
PERTURBED = """
[simulate.perturbed]
role = "test"
world = "lab"
courses = 1
runs = 2
seed = 4
sections = [4, 4]
image_width = 168
image_height = 94
perturb = { lighting = "dim", yaw_offset_deg = 4.0, from_run = 1 }
"""


@pytest.fixture(scope="module")
def out(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One small pipeline run (shared by this module's tests, which only read it)."""
    root = tmp_path_factory.mktemp("report")
    text = TINY_TOML.format(out=(root / "out").as_posix())
    text = text.replace("[train]\n", "[train]\nmembers = 2\n", 1)
    train = '[simulate.train]\nrole = "train"\nworld = "office"\ncourses = 1\n'
    assert train in text
    text = text.replace(train, train.replace("courses = 1", "courses = 2\nbuildings = 2"), 1)
    config = root / "tiny.toml"
    config.write_text(text + PERTURBED)
    result = CliRunner().invoke(app, ["run", str(config), "-q"])
    assert result.exit_code in (0, 3), result.output
    return root / "out"


def _rows(out: Path) -> dict[str, list[dict[str, object]]]:
    sets = json.loads((out / "report.json").read_text())["stages"]["eval"]["sets"]
    return {name: data["rows"] for name, data in sets.items()}


def _shots(tmp_path: Path) -> Path:
    folder = Path(os.environ.get("DRIVELOG_SCREENSHOTS", tmp_path))
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def test_the_report_says_what_the_experiment_is_in_words(out: Path) -> None:
    page = (out / "report.html").read_text()
    experiment = page.split("<h2>The experiment</h2>")[1].split("<h2>")[0]
    assert "2 courses of the simulated office world" in experiment
    assert "spread over 2 buildings of its kind" in experiment
    assert "the lab world was never seen in training" in experiment
    assert "“perturbed”" in experiment
    assert "dim light" in experiment
    assert "the camera turned 4° to the left" in experiment
    assert "the runs from r1 on (r0, the taught run, unchanged)" in experiment
    assert "<b>One-shot</b>" in experiment
    assert "<b>Perturbed</b>" in experiment
    # headings are words, not file names or slugs
    headings = re.findall(r"<h[1-4]>(.*?)</h[1-4]>", page)
    assert not [h for h in headings if "_to_" in h or "->" in h or re.search(r"\w_\w", h)]
    assert "_to_" not in re.sub(r'(src|href)="[^"]*"', "", page)
    assert "SeqSLAM baseline (image differences along the taught path)" in headings
    assert "Ensemble of 2 MCN-LSTM models (the mean of their p)" in headings
    assert "Test set “perturbed”" in headings
    assert "Test set “test”" in headings
    assert headings.index("Test set “test”") < headings.index("Test set “perturbed”")  # as given
    described = page.split("<h3>Test set “perturbed”</h3>")[1].split("</p>")[0]
    assert "1 course of the simulated lab world, 2 runs each; the runs from r1 on" in described


def test_every_detector_of_every_set_has_its_plots_and_every_member_its_curve(out: Path) -> None:
    page = (out / "report.html").read_text()
    rows = _rows(out)
    assert set(rows) == {"test", "perturbed"}
    for set_rows in rows.values():
        assert {r["detector"] for r in set_rows} == {
            "ensemble(2x mcn-lstm)",
            "naive-classifier",
            "seqslam",
        }
    plots = page.split("<h2>One-shot predictions</h2>")[1]
    for name, set_rows in rows.items():
        section = plots.split(f"<h3>Test set “{name}”</h3>")[1].split("<h3>")[0]
        for row in set_rows:  # one embedded plot per detector and pair
            alt = f'alt="{row["detector"]}, course {str(row["pair"]).split(":")[0]}'
            assert alt in section, (name, row["detector"])
    assert page.count('src="data:image/png;base64,') >= 6 + 2 + 1 + 2  # plots, curves, figures
    assert "not drawn" not in page
    for k in (1, 2):
        assert f"Member {k} of 2: seed {k - 1}," in page
    for k in (0, 1):
        assert f'alt="ensemble member {k} training curve"' in page


def test_the_report_links_into_drivelog_review_for_the_same_dataset(out: Path) -> None:
    page = (out / "report.html").read_text()
    assert f"drivelog review {out / 'dataset'} --eval {out / 'eval'}" in page
    assert f'<a href="{REVIEW_ADDRESS}">' in page
    links = [unquote(h) for h in re.findall(r'href="([^"]+#eval=[^"]+)"', page)]
    assert len(links) == sum(len(r) for r in _rows(out).values())
    # every link names a result the same eval folder has in `drivelog review --eval`
    api = ReviewApi(out / "dataset", eval_dir=out / "eval")
    listed = {r["id"] for r in api.handle("GET", "/api/eval").json["results"]}
    assert {link.split("#eval=")[1] for link in links} == listed


def test_review_eval_marks_false_alarms_and_misses_and_serves_the_repeat_frames(
    out: Path,
) -> None:
    api = ReviewApi(out / "dataset", eval_dir=out / "eval")
    listed = api.handle("GET", "/api/eval").json["results"]
    rows = _rows(out)
    assert {(r["detector"], r["set"]) for r in listed} == {
        (r["detector"], name) for name, set_rows in rows.items() for r in set_rows
    }
    seqslam = next(r for r in listed if r["set"] == "perturbed" and r["detector"] == "seqslam")
    shown = api.handle("GET", f"/api/eval/{seqslam['id']}").json
    assert shown["threshold"] == 0.5
    assert shown["repeat_run"] is None  # the test courses are not in the training dataset
    n = len(shown["predictions"])
    assert n == shown["sections"][-1]["stop"]
    for section in shown["sections"]:
        assert section["missed"] is (not section["trigger_success"])
        for start, stop in section["false_alarm_frames"]:
            assert section["start"] <= start < stop <= section["buffer_start"]
            assert all(shown["predictions"][f] >= 0.5 for f in range(start, stop))
    # the repeat run's frames, from the drive log the result names
    frame = api.handle("GET", f"/api/eval/{seqslam['id']}/frames/{n - 1}.jpg")
    assert frame.status == 200
    assert frame.content_type == "image/jpeg"
    assert decode_bgr(frame.body).shape == (94, 168, 3)
    beyond = api.handle("GET", f"/api/eval/{seqslam['id']}/frames/{n}.jpg")
    assert beyond.status == 404
    assert f"0..{n - 1}" in beyond.json["error"]
    assert api.handle("GET", f"/api/eval/{seqslam['id']}/frames/x.jpg").status == 400
    for bad in ("/api/eval/../../etc/passwd", "/api/eval/../../etc/passwd/frames/0.jpg"):
        assert api.handle("GET", bad).status in {400, 404}
    assert ReviewApi(out / "dataset").handle("GET", "/api/eval/x/frames/0.jpg").status == 404


@needs_chromium
def test_no_figure_of_the_report_is_shrunk_past_reading(out: Path, tmp_path: Path) -> None:
    assert CHROMIUM is not None
    with Browser(CHROMIUM, tmp_path / "profile", width=1280, height=2000) as browser:
        browser.goto((out / "report.html").as_uri())
        count = browser.wait_for(
            "document.readyState === 'complete' && [...document.images].length > 0"
            " && [...document.images].every(i => i.complete && i.naturalWidth > 0)"
            " && document.images.length",
            "the report with every figure decoded",
        )
        assert count >= 11
        sizes = browser.evaluate(
            "[...document.images].map(i => [i.alt, i.clientWidth, i.naturalWidth])"
        )
        for alt, shown, natural in sizes:
            assert shown >= MIN_SCALE * natural - 1, (alt, shown, natural)
            assert shown <= natural + 1, (alt, shown, natural)
        # a figure that fits at 3/4 of its size or more has no scrollbar of its own
        boxes = browser.evaluate(
            "[...document.querySelectorAll('div.figure')].map(d => [d.firstChild.alt,"
            " d.scrollWidth - d.clientWidth, d.firstChild.naturalWidth * 0.75 <= d.clientWidth])"
        )
        assert [b for b in boxes if b[2] and b[1] > 0] == []
        # the page itself never scrolls sideways: a wide figure scrolls in its own box
        overflow = browser.evaluate(
            "document.documentElement.scrollWidth - document.documentElement.clientWidth"
        )
        assert overflow <= 0
        browser.screenshot(_shots(tmp_path) / "report-top.png")
        assert browser.console_errors == []


@pytest.fixture
def eval_served(out: Path, tmp_path: Path) -> Iterator[str]:
    """`drivelog review` over a copy of the pipeline's dataset with its eval folder."""
    copy = tmp_path / "out"
    shutil.copytree(out / "dataset", copy / "dataset", symlinks=True)
    shutil.copytree(out / "drives", copy / "drives")
    shutil.copytree(out / "eval", copy / "eval")
    server, url = start_in_thread(copy / "dataset", ReviewConfig(port=0, eval_dir=out / "eval"))
    try:
        yield url
    finally:
        server.shutdown()
        server.server_close()


@needs_chromium
def test_a_report_link_opens_the_eval_view_and_a_click_shows_the_repeat_frame(
    out: Path, eval_served: str, tmp_path: Path
) -> None:
    assert CHROMIUM is not None
    page = (out / "report.html").read_text()
    link = next(
        h
        for h in re.findall(r'href="([^"]+#eval=[^"]+)"', page)
        if "perturbed" in h and "seqslam" in h
    )
    wanted = unquote(link.split("#eval=")[1])
    with Browser(CHROMIUM, tmp_path / "profile", width=1400, height=1400) as browser:
        browser.goto(link.replace(REVIEW_ADDRESS, eval_served.rstrip("/") + "/"))
        summary = browser.wait_for(
            "state.started"
            f" && document.getElementById('eval-result').value === {json.dumps(wanted)}"
            " && state.eval && state.eval.id === document.getElementById('eval-result').value"
            " && document.getElementById('eval-summary').textContent",
            "the linked eval result shown",
        )
        assert summary.startswith("score ")
        assert "missed sections" in summary
        assert "(the repeat run is not in this dataset)" in summary
        options = browser.evaluate("document.getElementById('eval-result').options.length")
        assert options == 6  # 3 detectors x 2 sets
        # a click on the trace at a frame of the second section shows that frame and says where
        section = browser.evaluate("state.eval.sections[1]")
        frame = (section["start"] + section["stop"]) // 2
        n = browser.evaluate("state.eval.predictions.length")
        clicked, caption = None, ""
        for _attempt in range(5):  # a layout still settling below the trace can move it
            box = browser.evaluate(
                "(() => { const c = document.getElementById('eval-trace');"
                " c.scrollIntoView({block: 'center'}); const r = c.getBoundingClientRect();"
                " return [r.x, r.y, r.width, r.height]; })()"
            )
            x = box[0] + (frame + 0.5) / n * box[2]
            for kind in ("mousePressed", "mouseReleased"):
                browser.call(
                    "Input.dispatchMouseEvent",
                    {"type": kind, "x": x, "y": box[1] + box[3] / 2, "button": "left",
                     "clickCount": 1},
                )  # fmt: skip
            caption = browser.wait_for(
                "!document.getElementById('eval-view').hidden"
                " && state.evalFrame !== null && state.evalFrame !== undefined"
                " && document.getElementById('eval-frame').complete"
                " && document.getElementById('eval-frame').naturalWidth > 0"
                " && document.getElementById('eval-caption').textContent.startsWith("
                "'frame ' + state.evalFrame + ' ')"
                " && document.getElementById('eval-caption').textContent",
                "the repeat run's frame under the cursor",
            )
            clicked = browser.evaluate("state.evalFrame")
            if abs(clicked - frame) <= 1:
                break
        assert clicked is not None
        assert abs(clicked - frame) <= 1
        assert caption.startswith(f"frame {clicked} of the repeat run: p ")
        assert f"section 1 ({section['direction']})" in caption
        assert browser.evaluate("document.getElementById('eval-frame').naturalWidth") == 168
        browser.evaluate("document.getElementById('eval').scrollIntoView()")
        data = browser.call("Page.captureScreenshot", {"format": "png"})["data"]
        import base64

        (_shots(tmp_path) / "review-eval.png").write_bytes(base64.b64decode(data))
        # an id the eval folder does not have is said in the page
        browser.load(f"{eval_served.rstrip('/')}/#eval=perturbed/runs/nobody/none")
        error = browser.wait_for(
            "document.getElementById('status').className === 'error'"
            " && document.getElementById('status').textContent.includes('nobody')"
            " && document.getElementById('status').textContent",
            "an error line for the unknown eval result",
        )
        assert "no eval result" in error
        assert browser.console_errors == []


@needs_chromium
def test_a_plot_too_wide_for_the_page_keeps_its_text_size_and_scrolls_in_its_box(
    tmp_path: Path,
) -> None:
    """A long run's p over time (up to 24 inches wide) is not squeezed to the page's width."""
    from PIL import Image

    from drivelog.pipeline.report import _CSS, _image

    wide = tmp_path / "wide.png"
    Image.new("RGB", (2400, 300), (200, 220, 240)).save(wide)
    narrow = tmp_path / "narrow.png"
    Image.new("RGB", (600, 300), (240, 220, 200)).save(narrow)
    page = tmp_path / "page.html"
    page.write_text(
        f"<!DOCTYPE html><html><head><style>{_CSS}</style></head><body>"
        f"{_image(wide, 'wide')}{_image(narrow, 'narrow')}</body></html>"
    )
    assert CHROMIUM is not None
    with Browser(CHROMIUM, tmp_path / "profile", width=1280, height=900) as browser:
        browser.goto(page.as_uri())
        browser.wait_for(
            "document.images.length === 2"
            " && [...document.images].every(i => i.complete && i.naturalWidth > 0)",
            "both figures decoded",
        )
        shown = browser.evaluate("[...document.images].map(i => i.clientWidth)")
        assert shown == [1800, 600]  # 3/4 of 2400 (not the page's ~1200), and 1:1
        scrolls = browser.evaluate(
            "[...document.querySelectorAll('div.figure')].map(d => d.scrollWidth > d.clientWidth)"
        )
        assert scrolls == [True, False]
        overflow = browser.evaluate(
            "document.documentElement.scrollWidth - document.documentElement.clientWidth"
        )
        assert overflow <= 0
