"""`drivelog ingest` twice on the same recordings: the same drive logs and receipts, byte for byte
(the MCAP metadata holds no wall-clock figure and no path of the output folder)."""

from __future__ import annotations

from pathlib import Path

from typer.testing import CliRunner

from cli.app import app
from tests.determinism import assert_same_outputs
from tests.ingest import recordings as rec


def test_ingest_twice_writes_the_same_bytes(tmp_path: Path) -> None:
    folder = tmp_path / "recordings" / "office"
    folder.mkdir(parents=True)
    sources = [rec.make_mcap_foxglove(folder / "a.mcap", n=20), rec.make_hdf5(folder / "b.h5")]
    runner = CliRunner()
    for out in ("out-1", "out-2"):
        args = ["ingest", *map(str, sources), "-o", str(tmp_path / out), "-q"]
        result = runner.invoke(app, [*args, "--calibration=-1,0,1"])
        assert result.exit_code == 0, result.output
    files = assert_same_outputs(tmp_path / "out-1", tmp_path / "out-2")
    assert {"office/a.mcap", "office/b.mcap"} <= set(files)
