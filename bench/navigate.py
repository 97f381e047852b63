"""The whole navigator: frames/s on ONE CPU thread, JPEG to steering command, against a naive one.

    .venv/bin/python bench/navigate.py [--quick] [--drive-log RUN.mcap] [--model M] [--steer S]

Each frame of a real drive log (its stereo JPEGs, as the camera gave them) goes through
`drivelog.navigate.Navigator.step`: decode both eyes at model size (1/8 in the DCT), steer with
the active task's network, stream into the MCN (one new embedding a frame, the last 10 cached,
the reference embedded once per queue entry), count the trigger. The naive navigator does the same
but recomputes the MCN on all 20 images (10 reference, 10 live) every frame. Same models, same
frames, same process. The vehicle runs at 15 fps; the target is 10 times that (>= 150).

The trigger is set never to fire (a queue entry for the whole run), so every frame pays both
networks: a navigator that is done stops computing and would look faster than it is. The models
are the paper's shape (MCN: Conv-4 64 filters, LSTM(10); task networks: the default
`SteerModelConfig`) with untrained weights unless checkpoints are given: the cost does not depend
on the weights. Without --drive-log, a stereo 672x376 drive log is written with the test factory.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def main() -> None:
    from bench._timing import NEVER, bench_drive_log, frame_rate, navigator_arguments

    args = navigator_arguments(__doc__.splitlines()[0])

    import cv2
    import torch

    from drivelog.contracts.dataset import Direction
    from drivelog.evaluate.stream import StreamingDetector
    from drivelog.io.drive_log import DriveLogReader
    from drivelog.io.images import frame_to_model_size
    from drivelog.io.memory import Memory
    from drivelog.model.checkpoint import load_checkpoint, restore_model
    from drivelog.model.config import MCNConfig
    from drivelog.model.mcn import MCN, build_model
    from drivelog.navigate import Navigator, NavigatorConfig, SteerModelConfig, task_index
    from drivelog.navigate.steer_checkpoint import load_steer_model
    from drivelog.navigate.steer_model import SteerNet, build_steer_model

    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    n = 60 if args.quick else args.frames

    def mcn() -> MCN:
        if args.model is None:
            return build_model(MCNConfig(), seed=0).eval()
        return restore_model(load_checkpoint(args.model))

    def steer() -> SteerNet:
        if args.steer is None:
            return build_steer_model(SteerModelConfig(), seed=0).eval()
        return load_steer_model(args.steer)

    config = mcn().config
    height, width = config.height, config.width
    with tempfile.TemporaryDirectory() as folder:
        path = bench_drive_log(args, Path(folder))
        with DriveLogReader(path) as reader:
            camera = [(list(f.images), f.log_time_ns) for f in reader.iter_frames()]
            eye = f"{reader.meta.image_width}x{reader.meta.image_height}"
    decoded = np.stack([frame_to_model_size(images, height, width) for images, _ in camera])
    memory = Memory(
        frames=decoded[None, :10].copy(),
        directions=(Direction.STRAIGHT,),
        section_ranges=np.array([[0, 10]]),
        meta={"teach_path": str(path)},
    )
    period = 33_333_333
    frames = len(camera)

    rows: list[tuple[str, float]] = []

    # naive: decode, steer, MCN on all 20 images every frame
    naive_mcn, naive_steer = mcn().use_channels_last(), steer().use_channels_last()
    reference = torch.from_numpy(decoded[:10])[None]
    live: list[torch.Tensor] = []

    def naive(i: int) -> float:
        images, _ = camera[i % frames]
        frame = torch.from_numpy(frame_to_model_size(images, height, width))
        with torch.inference_mode():
            steering = naive_steer.steer_one(frame, task_index("straight"))
            live.append(frame)
            del live[:-10]
            if len(live) == 10:
                window = torch.stack(live)[None]
                float(torch.sigmoid(naive_mcn(reference, window))[0])
        return steering

    rows.append(
        ("naive: decode + steer + MCN on all 20 images", frame_rate(naive, max(20, n // 5)))
    )

    def navigator_rate(channels_last: bool) -> float:
        navigator = Navigator(
            memory,
            mcn(),
            steer(),
            config=NavigatorConfig(trigger_frames=NEVER, channels_last=channels_last),
        )
        clock = iter(range(10**12))

        def step(i: int) -> object:
            images, _ = camera[i % frames]
            return navigator.step(images, next(clock) * period)

        return frame_rate(step, n)

    rows.append(("Navigator, NCHW convolutions", navigator_rate(channels_last=False)))
    rows.append(("Navigator (default: channels-last)", navigator_rate(channels_last=True)))

    # where the time goes
    def decode(i: int) -> object:
        return frame_to_model_size(camera[i % frames][0], height, width)

    detector = StreamingDetector(mcn())
    detector.set_reference(decoded[:10])
    tasks = steer().use_channels_last()
    tensors = [torch.from_numpy(f) for f in decoded]

    def stream(i: int) -> object:
        return detector.push(decoded[i % frames])

    def steer_only(i: int) -> object:
        with torch.inference_mode():
            return tasks.steer_one(tensors[i % frames], 1)

    parts = [
        ("  part: JPEG decode of both eyes (1/8 DCT)", frame_rate(decode, n)),
        ("  part: MCN streaming (1 embedding + memory + LSTM)", frame_rate(stream, n)),
        ("  part: task network (one frame, one task)", frame_rate(steer_only, n)),
    ]

    base = rows[0][1]
    print(f"\nnavigator, 1 thread, {frames} stereo frames of {eye} from {path.name}")
    print(
        f"MCN {config.name}, task networks {steer().config.name} ({steer().config.filters} filters)"
    )
    print(f"{'variant':<56} {'frames/s':>9} {'x naive':>8} {'x 15 fps':>9}")
    for name, rate in rows:
        print(f"{name:<56} {rate:>9.1f} {rate / base:>8.1f} {rate / 15:>9.1f}")
    for name, rate in parts:
        print(f"{name:<56} {rate:>9.1f} {'':>8} {'':>9}")


if __name__ == "__main__":
    main()
