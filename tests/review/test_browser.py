"""End to end in a real headless Chromium: browse a run, move one section end, save, label again.

Skipped where no Chromium is installed (Debian: ``apt-get install -y chromium``; or point
``DRIVELOG_CHROMIUM`` at one). Screenshots go to ``$DRIVELOG_SCREENSHOTS`` when it is set.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pandas as pd
import pytest

from drivelog.contracts.dataset import SECTIONS_PATH
from drivelog.contracts.overrides import OVERRIDES_PATH
from tests.review.chromium import Browser, find_chromium
from tests.review.conftest import label

CHROMIUM = find_chromium()
pytestmark = pytest.mark.skipif(
    CHROMIUM is None,
    reason="no headless Chromium (apt-get install -y chromium, or set DRIVELOG_CHROMIUM)",
)
COURSE = "office-c00"
STEPS_BACK = 5


def _shots(tmp_path: Path) -> Path:
    folder = Path(os.environ.get("DRIVELOG_SCREENSHOTS", tmp_path))
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def test_move_a_section_end_in_the_browser_save_and_label_applies_it(
    served: str, workspace: Path, tmp_path: Path
) -> None:
    assert CHROMIUM is not None
    shots = _shots(tmp_path)
    with Browser(CHROMIUM, tmp_path / "profile") as browser:
        browser.goto(f"{served}#{COURSE}/r1")
        browser.wait_for(
            "document.querySelectorAll('#sections-table tbody tr').length > 2"
            " && document.getElementById('frame-image').complete"
            " && document.getElementById('frame-image').naturalWidth > 0",
            "run r1 shown with its sections and a frame",
        )
        title = browser.evaluate("document.getElementById('run-title').textContent")
        assert f"course {COURSE} · run r1" in title
        grid = browser.evaluate("document.getElementById('course-grid').textContent")
        assert "r0" in grid
        assert "r2" in grid
        assert "disagrees" not in grid
        browser.screenshot(shots / "review-browse.png")

        sections = browser.evaluate("current().sections")
        old_stop = sections[1]["stop_frame"]
        browser.click("#sections-table tbody tr:nth-child(2)")  # section 1; cursor on its end
        browser.wait_for(f"state.selected === 1 && state.frame === {old_stop - 1}", "section 1")
        for _ in range(STEPS_BACK):
            browser.press("ArrowLeft", "ArrowLeft", 37)
        browser.wait_for(f"state.frame === {old_stop - 1 - STEPS_BACK}", "cursor moved back")
        browser.click("#move-end")
        new_stop = old_stop - STEPS_BACK
        browser.wait_for(
            f"current().sections[1].stop_frame === {new_stop}"
            " && document.getElementById('status').className === 'dirty'",
            "the end moved, unsaved",
        )
        browser.screenshot(shots / "review-moved.png")

        browser.click("#save")
        status = browser.wait_for(
            "document.getElementById('status').textContent.startsWith('saved')"
            " && document.getElementById('status').textContent",
            "saved",
        )
        assert OVERRIDES_PATH in status
        browser.screenshot(shots / "review-saved.png")

        # a correction that cannot be made says why in the page and changes nothing
        last = len(sections) - 1
        browser.click(f"#sections-table tbody tr:nth-child({last + 1})")
        browser.wait_for(f"state.selected === {last}", "the last section selected")
        browser.click("#move-end")
        error = browser.wait_for(
            "document.getElementById('status').className === 'error'"
            " && document.getElementById('status').textContent",
            "an error line",
        )
        assert "no boundary after it" in error
        assert browser.console_errors == []

    saved = json.loads((workspace / "ds" / OVERRIDES_PATH).read_text())
    [run] = saved["runs"]
    assert (run["run_id"], run["edits"][0]["op"]) == ("r1", "move_end")
    label(workspace / "drives", workspace / "ds")
    table = pd.read_parquet(workspace / "ds" / SECTIONS_PATH)
    mine = table[table.run_id == "r1"].sort_values("section_index")
    assert int(mine.stop_frame.iloc[1]) == new_stop
    assert int(mine.start_frame.iloc[2]) == new_stop
    assert int(mine.end_start_frame.iloc[1]) == max(int(mine.start_frame.iloc[1]), new_stop - 15)


def test_the_pairs_of_a_section_are_shown_with_their_windows(
    paired_served: str, tmp_path: Path
) -> None:
    assert CHROMIUM is not None
    with Browser(CHROMIUM, tmp_path / "profile") as browser:
        browser.goto(f"{paired_served}#{COURSE}/r1")
        browser.wait_for("document.querySelectorAll('#sections-table tbody tr').length > 2", "r1")
        browser.click("#sections-table tbody tr:nth-child(3)")  # section 2: every kind of pair
        browser.wait_for(
            "state.pairs && state.pairs.section === 2"
            " && document.querySelectorAll('#pairs-list img').length > 0"
            " && [...document.querySelectorAll('#pairs-list img')]"
            ".every(i => i.complete && i.naturalWidth > 0)",
            "section 2's pairs with their images",
        )
        captions = browser.evaluate(
            "[...document.querySelectorAll('#pairs-list .caption')].map(c => c.textContent)"
        )
        for kind in ("positive", "negative", "near-negative"):
            assert any(c.startswith(kind) for c in captions), captions
        widths = browser.evaluate(
            "[...document.querySelectorAll('#pairs-list img')].map(i => i.naturalWidth)"
        )
        assert set(widths) == {10 * 84 + 9}  # ten model-size frames, 1-pixel gaps
        summary = browser.evaluate("document.getElementById('pairs-summary').textContent")
        assert "involve run r1" in summary
        assert f"{COURSE}+mirror" in summary
        browser.screenshot(_shots(tmp_path) / "review-pairs.png")
        other = next(c for c in captions if "test r1 " not in c)  # a test window elsewhere
        test_run = other.split(" test ")[1].split()[0]
        index = captions.index(other) + 1
        browser.click(f"#pairs-list .pair:nth-child({index}) .caption")
        browser.wait_for(f"state.run.run_id === {json.dumps(test_run)}", "its test run opened")
        assert browser.console_errors == []


def test_an_unknown_run_and_a_malformed_overrides_file_are_said_in_the_page(
    served: str, workspace: Path, tmp_path: Path
) -> None:
    assert CHROMIUM is not None
    with Browser(CHROMIUM, tmp_path / "profile") as browser:
        browser.goto(f"{served}#{COURSE}/r9")
        error = browser.wait_for(
            "document.getElementById('status').className === 'error'"
            " && document.getElementById('status').textContent",
            "an error line for the unknown run",
        )
        assert 'no run "r9"' in error
        path = workspace / "ds" / OVERRIDES_PATH
        path.write_text('{"format": "drivelog-overrides", "runs": 3}')
        browser.load(f"{served}#{COURSE}/r0")
        error = browser.wait_for(
            "document.getElementById('status').className === 'error'"
            " && document.getElementById('status').textContent.includes('overrides')"
            " && document.getElementById('status').textContent",
            "an error line for the malformed file",
        )
        assert str(path.resolve()) in error
        assert path.read_text() == '{"format": "drivelog-overrides", "runs": 3}'
