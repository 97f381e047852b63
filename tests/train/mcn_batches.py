"""In-memory `PairBatch`es for the MCN's tests: a learnable task at a tiny image size.

Each section of a synthetic course has its own look at its end (a fixed random image, plus a
little noise per frame and a drift along the section end); body frames are other random images.
A positive pairs a reference window from the section end with a test window from the same section
end (another run: other noise); a negative pairs it with a test window from the body. The MCN must
learn "the test window looks like the reference window".
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drivelog.io.shards import PairBatch
from drivelog.model.config import MCNConfig

WINDOW = 10
END = 15


def tiny_config(**overrides: object) -> MCNConfig:
    """A small MCN (3x16x24 frames, 8 filters, 2 layers, 8-d embedding) for fast tests."""
    base: dict[str, object] = {
        "channels": 3,
        "height": 16,
        "width": 24,
        "filters": 8,
        "layers": 2,
        "embedding": 8,
        "hidden": 6,
        "dense_units": (8,),
        "transformer_dim": 8,
        "transformer_heads": 2,
    }
    base.update(overrides)
    return MCNConfig(**base)  # type: ignore[arg-type]


@dataclass
class SyntheticPairs:
    """A `PairSource` of synthetic section batches (see the module docstring)."""

    sections: int = 4
    batches_per_section: int = 3
    channels: int = 3
    height: int = 16
    width: int = 24
    body: int = 30
    runs: int = 2
    seed: int = 0
    courses: int = 1

    def _run_frames(self, course: int, section: int, run: int) -> np.ndarray:
        """uint8 [body + END, C, H, W]: body frames, then the section end."""
        shape = (self.channels, self.height, self.width)
        look = np.random.default_rng((self.seed, course, section)).integers(40, 216, shape)
        rng = np.random.default_rng((self.seed, course, section, run, 1))
        body = rng.integers(0, 256, (self.body, *shape))
        drift = np.linspace(-10, 10, END)[:, None, None, None]
        end = look[None] + drift + rng.normal(0, 6, (END, *shape))
        return np.clip(np.concatenate([body, end]), 0, 255).astype(np.uint8)

    def batches(self, *, seed: int) -> list[PairBatch]:
        rng = np.random.default_rng((self.seed, seed))
        out: list[PairBatch] = []
        batch_id = 0
        for course in range(self.courses):
            for section in range(self.sections):
                runs = [self._run_frames(course, section, r) for r in range(self.runs)]
                for _ in range(self.batches_per_section):
                    out.append(self._batch(rng, runs, course, section, batch_id))
                    batch_id += 1
        order = rng.permutation(len(out))
        return [out[k] for k in order]

    def _batch(
        self,
        rng: np.random.Generator,
        runs: list[np.ndarray],
        course: int,
        section: int,
        batch_id: int,
    ) -> PairBatch:
        end0 = self.body
        windows_ref, windows_test, labels = [], [], []
        for k in range(8):
            ref_run = int(rng.integers(self.runs))
            ref_start = end0 + int(rng.integers(END - WINDOW + 1))
            test_run = int(rng.integers(self.runs))
            if k % 3 == 0:  # a third positives, as in the paper
                test_start = end0 + int(rng.integers(END - WINDOW + 1))
                labels.append(1.0)
            else:
                test_start = int(rng.integers(self.body - WINDOW + 1))
                labels.append(0.0)
            windows_ref.append([(ref_run, ref_start + i) for i in range(WINDOW)])
            windows_test.append([(test_run, test_start + i) for i in range(WINDOW)])
        keys = sorted({key for w in windows_ref + windows_test for key in w})
        row = {key: i for i, key in enumerate(keys)}
        frames = np.stack([runs[r][f] for r, f in keys])
        return PairBatch(
            frames=frames,
            ref_index=np.array([[row[k] for k in w] for w in windows_ref], dtype=np.int64),
            test_index=np.array([[row[k] for k in w] for w in windows_test], dtype=np.int64),
            label=np.array(labels, dtype=np.float32),
            pair_id=np.arange(batch_id * 8, batch_id * 8 + 8, dtype=np.int64),
            batch_id=batch_id,
            course_id=f"course-{course}",
            section_index=section,
        )
