"""The vehicle runtime against the torch navigator: frames/s on ONE CPU thread, same drive.

    .venv/bin/python bench/runtime.py [--quick] [--drive-log RUN.mcap] [--model M] [--steer S]

Same models, same frames, same process, printed as runtime/torch.

The models (the paper's shape: MCN Conv-4 64 filters, LSTM(10); the default task networks,
untrained unless checkpoints are given: the cost does not depend on the weights) are exported with
`drivelog export onnx`; then every frame of a drive log goes through `Navigator.step` (torch) and
`RuntimeNavigator.step` (onnxruntime, no torch), both from the camera's JPEGs and from decoded
model-size frames (the model cost alone). The trigger never fires, so every frame pays both
networks. torch, OpenCV and onnxruntime each get one thread. Without --drive-log, a stereo
672x376 drive log is written with the test factory. The car needs 15-30 frames/s.
"""

from __future__ import annotations

import sys
import tempfile
from collections.abc import Callable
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
    from drivelog.export.onnx import export_onnx
    from drivelog.io.drive_log import DriveLogReader
    from drivelog.io.images import frame_to_model_size
    from drivelog.io.memory import Memory
    from drivelog.model.checkpoint import load_checkpoint, save_checkpoint
    from drivelog.model.config import MCNConfig
    from drivelog.model.mcn import build_model
    from drivelog.navigate import Navigator, NavigatorConfig, SteerModelConfig, SteerTrainConfig
    from drivelog.navigate.steer_checkpoint import save_steer_checkpoint
    from drivelog.navigate.steer_model import build_steer_model
    from drivelog.runtime import RuntimeNavigator
    from drivelog.train.config import TrainConfig

    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    n = 60 if args.quick else args.frames
    config = NavigatorConfig(trigger_frames=NEVER)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        model = args.model
        if model is None:
            mcn = MCNConfig()
            model = save_checkpoint(
                folder / "mcn.pt",
                model=build_model(mcn, seed=0),
                train_config=TrainConfig(model=mcn),
            )
        steer = args.steer
        if steer is None:
            sc = SteerModelConfig()
            steer = save_steer_checkpoint(
                folder / "steer.pt",
                model=build_steer_model(sc, seed=0),
                train_config=SteerTrainConfig(model=sc),
                task_means=[0.0, -0.5, 0.5],
                task_frames=[1, 1, 1],
            )
        shape = load_checkpoint(model).model_config
        height, width = shape.height, shape.width
        path = bench_drive_log(args, folder)
        with DriveLogReader(path) as reader:
            camera = [list(f.images) for f in reader.iter_frames()]
            eye = f"{reader.meta.image_width}x{reader.meta.image_height}"
        decoded = np.stack([frame_to_model_size(images, height, width) for images in camera])
        memory = Memory(
            frames=decoded[None, :10].copy(),
            directions=(Direction.STRAIGHT,),
            section_ranges=np.array([[0, 10]]),
            meta={"teach_path": str(path)},
        )
        exported = export_onnx(model, folder / "car", steer=steer)
        export, check = exported.out_dir, exported.manifest["check"]
        frames = len(camera)
        period = 33_333_333

        def rate(make: Callable[[], Navigator | RuntimeNavigator], jpeg: bool) -> float:
            navigator = make()
            clock = iter(range(1, 10**12))

            def step(i: int) -> object:
                frame = camera[i % frames] if jpeg else decoded[i % frames]
                return navigator.step(frame, next(clock) * period)

            return frame_rate(step, n)

        def torch_nav() -> Navigator:
            return Navigator.from_files(memory, model, steer, config=config, threads=1)

        def runtime_nav() -> RuntimeNavigator:
            return RuntimeNavigator(memory, export, config=config, threads=1)

        results = {
            (name, jpeg): rate(make, jpeg)
            for jpeg in (True, False)
            for name, make in (("torch", torch_nav), ("runtime", runtime_nav))
        }
        name = torch_nav().detector_name

    print(f"\n1 thread each, {frames} stereo frames of {eye}; MCN {name}")
    print(
        f"onnxruntime vs torch on {check['frames']} frames, max |diff|: embeddings "
        f"{check['embeddings_max_abs_diff']:.2g}, p {check['probability_max_abs_diff']:.2g}, "
        f"steering {check['steering_max_abs_diff']:.2g}"
    )
    print(f"{'input':<34} {'torch fps':>10} {'runtime fps':>12} {'runtime/torch':>14}")
    for jpeg, label in (
        (True, "camera JPEGs (decode included)"),
        (False, "decoded model-size frames"),
    ):
        t, r = results[("torch", jpeg)], results[("runtime", jpeg)]
        print(f"{label:<34} {t:>10.1f} {r:>12.1f} {r / t:>14.2f}")


if __name__ == "__main__":
    main()
