"""Streaming section-end detection: frames/s on ONE thread at batch 1, against recomputing all 20.

    .venv/bin/python bench/stream.py [--quick] [--checkpoint CKPT]

The vehicle's loop (docs/spec.md §7): for each new camera frame, the probability that the last 10
frames are the end of the current section. The naive way runs the extractor on all 20 images (10
reference, 10 live) for every frame; `StreamingDetector` embeds the reference once per section and
each live frame once, keeping the last 10 embeddings. Same model, same frames, same process. The
vehicle runs at 15 fps; the target is >= 300. The last row adds the JPEG decode of both eyes at 1/8
in the DCT.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def main() -> None:
    from bench._timing import frame_rate

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", type=Path, help="a trained checkpoint (default: untrained)")
    parser.add_argument("--frames", type=int, default=300, help="frames per timed pass")
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args()

    import torch

    from drivelog.evaluate.stream import StreamingDetector
    from drivelog.io.images import encode_jpeg, frame_to_model_size
    from drivelog.model.config import MCNConfig
    from drivelog.model.mcn import MCN, build_model

    torch.set_num_threads(1)
    n = 60 if args.quick else args.frames

    def fresh() -> MCN:
        if args.checkpoint is None:
            return build_model(MCNConfig(), seed=0).eval()
        from drivelog.model.checkpoint import load_checkpoint, restore_model

        return restore_model(load_checkpoint(args.checkpoint))

    config = fresh().config
    rng = np.random.default_rng(0)
    shape = (n + 10, config.channels, config.height, config.width)
    frames = rng.integers(0, 256, shape, dtype=np.uint8)
    reference = frames[:10]

    rows: list[tuple[str, float]] = []
    naive = fresh()
    ref_t = torch.from_numpy(reference)[None]
    live_t = torch.from_numpy(frames)

    def recompute(i: int) -> float:
        with torch.inference_mode():
            window = live_t[i : i + 10][None]
            return float(torch.sigmoid(naive(ref_t, window))[0])

    rows.append(("recompute all 20 images (eager, NCHW)", frame_rate(recompute, max(20, n // 10))))

    variants = [
        ("cached embeddings (eager, NCHW)", {"channels_last": False}),
        ("+ channels_last (StreamingDetector default)", {"channels_last": True}),
        ("+ TorchScript trace + freeze (deprecated in torch 2.13)", {"trace": True}),
    ]
    for name, options in variants:
        detector = StreamingDetector(fresh(), **options)  # type: ignore[arg-type]
        detector.set_reference(reference)

        def push(i: int, detector: StreamingDetector = detector) -> float | None:
            return detector.push(frames[10 + i % n])

        rows.append((name, frame_rate(push, n)))

    # an ensemble of 3 (`drivelog train --members 3`): each member embeds every frame once
    from drivelog.model.ensemble import EnsembleScorer
    from drivelog.model.mcn_scorer import MCNScorer

    members = []
    for _ in range(3):
        member = fresh()
        member.use_channels_last()
        members.append(MCNScorer(member))
    ensemble = StreamingDetector(EnsembleScorer(members))
    ensemble.set_reference(reference)

    def push_ensemble(i: int) -> float | None:
        return ensemble.push(frames[10 + i % n])

    rows.append(
        ("ensemble of 3 members (EnsembleScorer, numpy path)", frame_rate(push_ensemble, n))
    )

    # the whole loop of the vehicle: decode both JPEG eyes at 1/8, then push
    import cv2

    def camera_image() -> np.ndarray:  # smooth structure, like a real scene (noise decodes slower)
        coarse = rng.integers(0, 256, (24, 42, 3), dtype=np.uint8)
        return cv2.resize(coarse, (672, 376), interpolation=cv2.INTER_CUBIC)

    eyes = [
        [encode_jpeg(camera_image(), 85) for _ in range(config.channels // 3)]
        for _ in range(min(n, 60))
    ]
    detector = StreamingDetector(fresh())
    detector.set_reference(reference)

    def decode_and_push(i: int) -> float | None:
        frame = frame_to_model_size(eyes[i % len(eyes)], config.height, config.width)
        return detector.push(frame)

    rows.append(("default + JPEG decode of both eyes (1/8 DCT)", frame_rate(decode_and_push, n)))

    base = rows[0][1]
    print(f"\nstreaming, 1 thread, batch 1, model {config.name}")
    print(f"{'variant':<58} {'frames/s':>9} {'x recompute':>12}")
    for name, rate in rows:
        print(f"{name:<58} {rate:>9.1f} {rate / base:>12.1f}")


if __name__ == "__main__":
    main()
