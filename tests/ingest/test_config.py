"""IngestConfig: strict from_dict, round trip, mapping files, the calibration flag."""

from __future__ import annotations

from pathlib import Path

import pytest

from drivelog.contracts.drive_log import SteeringCalibration
from drivelog.errors import IngestError
from drivelog.ingest.config import (
    IngestConfig,
    TopicMapping,
    load_mapping_file,
    parse_calibration,
)

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "mapping.toml"


def test_round_trips_through_a_dict() -> None:
    config = IngestConfig(
        mapping=TopicMapping(left="/l", steering="/rc", steering_field="data"),
        calibration=SteeringCalibration(1000, 1500, 2000),
        split_gap_s=5,
        fps=30,
    )
    assert IngestConfig.from_dict(config.to_dict()) == config
    assert IngestConfig.from_dict({}) == IngestConfig()


def test_unknown_keys_are_errors_naming_them() -> None:
    with pytest.raises(
        IngestError,
        match=r"ingest: unknown key\(s\) fsp, split_gap; valid keys are format, mapping,",
    ):
        IngestConfig.from_dict({"fsp": 30, "split_gap": 2})
    with pytest.raises(
        IngestError, match=r"ingest.mapping: unknown key\(s\) lefft; valid keys are left, right,"
    ):
        IngestConfig.from_dict({"mapping": {"lefft": "/x"}})
    with pytest.raises(
        IngestError,
        match=r"calibration: unknown key\(s\) raw_middle; valid keys are raw_left, raw_center",
    ):
        IngestConfig.from_dict({"calibration": {"raw_left": -1, "raw_middle": 0, "raw_right": 1}})


def test_wrong_types_and_values_are_errors() -> None:
    with pytest.raises(IngestError, match=r"ingest.fps = 'fast' must be int or float"):
        IngestConfig.from_dict({"fps": "fast"})
    with pytest.raises(IngestError, match=r"ingest.drop_center = 1 must be bool"):
        IngestConfig.from_dict({"drop_center": 1})
    with pytest.raises(IngestError, match=r"ingest.jpeg_quality = True must be int"):
        IngestConfig.from_dict({"jpeg_quality": True})
    with pytest.raises(IngestError, match=r"format 'bagfile' is not one of auto, mcap"):
        IngestConfig(format="bagfile")
    with pytest.raises(IngestError, match=r"jpeg_quality 0 must lie in 1..100"):
        IngestConfig(jpeg_quality=0)
    with pytest.raises(IngestError, match=r"split_gap_s -1.0 must be a finite number >= 0"):
        IngestConfig(split_gap_s=-1.0)
    with pytest.raises(IngestError, match=r"centre must lie strictly between"):
        IngestConfig.from_dict({"calibration": {"raw_left": 0, "raw_center": 0, "raw_right": 1}})


def test_calibration_flag() -> None:
    assert parse_calibration("1000, 1500,2000") == SteeringCalibration(1000, 1500, 2000)
    assert parse_calibration("1,0,-1") == SteeringCalibration(1, 0, -1)
    with pytest.raises(IngestError, match=r"expected three numbers LEFT,CENTER,RIGHT"):
        parse_calibration("1000,2000")
    with pytest.raises(IngestError, match=r"expected three numbers"):
        parse_calibration("a,b,c")
    with pytest.raises(IngestError, match=r"centre must lie strictly between"):
        parse_calibration("0,5,1")


def test_the_example_mapping_file_loads(tmp_path: Path) -> None:
    loaded = load_mapping_file(EXAMPLE)
    assert loaded.mapping.left
    assert loaded.mapping.steering
    assert loaded.calibration is not None
    bad = tmp_path / "bad.toml"
    bad.write_text('left = "/l"\nsteer = "/s"\n')
    with pytest.raises(
        IngestError, match=r"bad.toml: unknown key\(s\) steer; valid keys are left,"
    ):
        load_mapping_file(bad)
    bad.write_text("left = \n")
    with pytest.raises(IngestError, match=r"bad.toml: not valid TOML"):
        load_mapping_file(bad)
    with pytest.raises(
        IngestError, match=r"missing.toml: cannot read the mapping file.*examples/mapping.toml"
    ):
        load_mapping_file(tmp_path / "missing.toml")


def test_flags_override_the_mapping_file() -> None:
    base = TopicMapping(left="/a", right="/b", steering="/s")
    assert base.merged(TopicMapping(left="/c")) == TopicMapping(
        left="/c", right="/b", steering="/s"
    )
