"""The README's walkthrough screenshots (label -> review -> correct -> label again), taken in a
real headless Chromium over a freshly simulated and labelled dataset::

    .venv/bin/python -m tests.review.screenshots docs/images [--pipeline OUT]

``--pipeline OUT``: a `drivelog run` output folder; adds the eval view of `drivelog review
OUT/dataset --eval OUT/eval` (a click on a perturbed repeat run's trace) and the top of
``OUT/report.html``. Each PNG is the page's viewport, reduced to 256 colours (small files).
Every step waits for the page's state, never for a time.
"""

from __future__ import annotations

import argparse
import base64
import io
import json
import sys
import tempfile
from pathlib import Path

from PIL import Image
from typer.testing import CliRunner

from cli.app import app
from drivelog.review.api import ReviewApi
from drivelog.review.server import ReviewConfig, start_in_thread
from tests.review.chromium import Browser, find_chromium

COURSE = "office-c00"
WIDTH, HEIGHT = 1280, 860
runner = CliRunner()


def _cli(*args: str) -> str:
    result = runner.invoke(app, list(args))
    if result.exit_code not in {0, 3}:
        raise SystemExit(f"drivelog {' '.join(args)} failed: {result.output.strip()}")
    return result.output


def _save(browser: Browser, path: Path, *, top: bool = True) -> None:
    """The viewport as a 256-colour PNG (``top``: scrolled to the top first)."""
    if top:
        browser.evaluate("window.scrollTo(0, 0)")
    data = base64.b64decode(browser.call("Page.captureScreenshot", {"format": "png"})["data"])
    image = Image.open(io.BytesIO(data)).convert("RGB")
    image.quantize(colors=256, method=Image.Quantize.MEDIANCUT).save(path, optimize=True)
    print(f"{path} ({path.stat().st_size // 1024} KB)")


def walkthrough(browser: Browser, root: Path, images: Path) -> None:
    """Label, review a run, move a section end, save, label again: one screenshot a step."""
    common = ["--preset", "small-car", "--courses", "1", "--runs", "3", "--seed", "2"]
    _cli("simulate", "-o", str(root / "drives"), *common, "-q", "-j", "1")
    _cli("label", str(root / "drives"), "-o", str(root / "dataset"), "-q")
    server, url = start_in_thread(root / "dataset", ReviewConfig(port=0))
    try:
        browser.goto(f"{url}#{COURSE}/r1")
        browser.wait_for(
            "document.querySelectorAll('#sections-table tbody tr').length > 2"
            " && document.getElementById('frame-image').complete"
            " && document.getElementById('frame-image').naturalWidth > 0",
            "run r1 with its sections and a frame",
        )
        browser.click("#sections-table tbody tr:nth-child(2)")  # section 1, cursor on its end
        stop = browser.evaluate("current().sections[1].stop_frame")
        browser.wait_for(f"state.selected === 1 && state.frame === {stop - 1}", "section 1")
        _save(browser, images / "review-1-browse.png")
        for _ in range(5):  # the end wandered with the driver's hand: 5 frames earlier
            browser.press("ArrowLeft", "ArrowLeft", 37)
        browser.wait_for(f"state.frame === {stop - 6}", "the cursor 5 frames back")
        browser.click("#move-end")
        browser.wait_for(
            f"current().sections[1].stop_frame === {stop - 5}"
            " && document.getElementById('status').className === 'dirty'",
            "the end moved, not saved yet",
        )
        _save(browser, images / "review-2-correct.png")
        browser.click("#save")
        browser.wait_for(
            "document.getElementById('status').textContent.startsWith('saved')", "saved"
        )
        print(_cli("label", str(root / "drives"), "-o", str(root / "dataset"), "-q").strip())
        browser.evaluate("window.beforeReload = true")  # gone once the new document is up
        browser.call("Page.reload")
        browser.wait_for(
            "!window.beforeReload && state.run && state.run.run_id === 'r1'"
            " && document.querySelectorAll('#sections-table tbody tr').length > 2"
            f" && current().sections[1].stop_frame === {stop - 5}"
            " && document.getElementById('courses').textContent.includes('corrected')",
            "the page again after `drivelog label`, r1 corrected",
        )
        browser.click("#sections-table tbody tr:nth-child(2)")
        browser.wait_for(f"state.selected === 1 && state.frame === {stop - 6}", "section 1")
        _save(browser, images / "review-3-label-again.png")
    finally:
        server.shutdown()
        server.server_close()


def eval_view(browser: Browser, out: Path, images: Path) -> None:
    """`drivelog review OUT/dataset --eval OUT/eval` on a perturbed SeqSLAM result, clicked."""
    server, url = start_in_thread(out / "dataset", ReviewConfig(port=0, eval_dir=out / "eval"))
    try:
        listed = ReviewApi(out / "dataset", eval_dir=out / "eval").list_eval()["results"]
        wanted = next(
            (r["id"] for r in listed if r["set"] == "perturbed" and r["detector"] == "seqslam"),
            listed[0]["id"],
        )
        browser.goto(f"{url.rstrip('/')}/#eval={wanted}")
        browser.wait_for(
            f"state.eval && state.eval.id === {json.dumps(wanted)}", "the eval result shown"
        )
        box = browser.evaluate(
            "(() => { const c = document.getElementById('eval-trace');"
            " const s = state.eval.sections.find(s => s.missed) || state.eval.sections[0];"
            " document.getElementById('eval').scrollIntoView();"
            " const r = c.getBoundingClientRect();"
            " const f = Math.floor((s.start + s.buffer_start) / 2);"
            " return [r.x + (f + 0.5) / state.eval.predictions.length * r.width,"
            " r.y + r.height / 2]; })()"
        )
        for kind in ("mousePressed", "mouseReleased"):
            browser.call(
                "Input.dispatchMouseEvent",
                {"type": kind, "x": box[0], "y": box[1], "button": "left", "clickCount": 1},
            )
        browser.wait_for(
            "!document.getElementById('eval-view').hidden"
            " && document.getElementById('eval-frame').complete"
            " && document.getElementById('eval-frame').naturalWidth > 0",
            "the repeat run's frame under the cursor",
        )
        browser.evaluate("window.scrollTo(0, document.getElementById('eval').offsetTop - 8)")
        _save(browser, images / "review-4-eval.png", top=False)
    finally:
        server.shutdown()
        server.server_close()
    browser.goto((out / "report.html").as_uri())
    browser.wait_for(
        "document.readyState === 'complete'"
        " && [...document.images].every(i => i.complete && i.naturalWidth > 0)",
        "the report with its figures",
    )
    _save(browser, images / "report-top.png")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("images", type=Path, help="folder the PNGs go to (docs/images)")
    parser.add_argument("--pipeline", type=Path, help="a `drivelog run` output folder")
    args = parser.parse_args(argv)
    chromium = find_chromium()
    if chromium is None:
        print("no chromium: apt-get install -y chromium (or set DRIVELOG_CHROMIUM)")
        return 1
    args.images.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="walkthrough-") as tmp:
        root = Path(tmp)
        with Browser(chromium, root / "profile", width=WIDTH, height=HEIGHT) as browser:
            walkthrough(browser, root / "my-car", args.images)
            if args.pipeline is not None:
                eval_view(browser, args.pipeline.resolve(), args.images)
            if browser.console_errors:
                print(f"the page threw: {browser.console_errors}")
                return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
