"""A tiny but complete pipeline: one simulated training course, one test course, a few steps."""

from __future__ import annotations

from pathlib import Path

import pytest

TINY_TOML = """
[pipeline]
out = "{out}"
jobs = 1

[simulate.train]
role = "train"
world = "office"
courses = 1
runs = 2
seed = 3
sections = [4, 4]
image_width = 168
image_height = 94

[simulate.test]
role = "test"
world = "lab"
courses = 1
runs = 2
seed = 4
sections = [4, 4]
image_width = 168
image_height = 94

[pairs]
augment = ["mirror", "near-neg"]

[train]
epochs = 1
max_steps = 4
val_batches = 4

[baselines]
seqslam = true
naive = true
naive_train = {{ epochs = 1, max_steps = 2, val_batches = 2 }}
"""


@pytest.fixture
def tiny_config(tmp_path: Path) -> Path:
    """A `drivelog run` TOML file writing into ``tmp_path / "out"``."""
    path = tmp_path / "tiny.toml"
    path.write_text(TINY_TOML.format(out=(tmp_path / "out").as_posix()))
    return path
