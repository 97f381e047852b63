"""Drive a recorded Donkey tub through the drivelog part in Donkey's own vehicle loop.

A dry run of the car's drive loop on the desk: a part plays the tub's camera images one per loop
(as the camera part would put them in ``cam/image_array``), `DrivelogPilot` steers, and Donkey's
`TubWriter` records the image with ``pilot/angle``, ``pilot/throttle`` and ``pilot/task`` in a
new tub (open it with `donkey tubplot` or `drivelog ingest`)::

    python examples/donkey/replay_tub.py mycar/data/ path.npz export/ -o replayed/

Needs donkeycar (5.x) and ``pip install 'drivelog[car]'`` in one environment; no torch.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
from donkeycar.parts.tub_v2 import Tub, TubWriter
from donkeycar.vehicle import Vehicle
from PIL import Image

from drivelog.runtime.donkey import DrivelogPilot


class TubCamera:
    """A Donkey part that gives one recorded camera image per loop, in the tub's order."""

    def __init__(self, tub: Path) -> None:
        self._tub = Tub(str(tub), read_only=True)
        # Donkey's own reading of the tub: records marked deleted (donkey tubclean) are skipped
        self._names = [str(r["cam/image_array"]) for r in self._tub if "cam/image_array" in r]
        self._records: Iterator[str] = iter(self._names)
        self.count = len(self._names)

    def run(self) -> np.ndarray | None:
        name = next(self._records, None)
        if name is None:
            return None
        with Image.open(Path(self._tub.images_base_path) / name) as image:
            return np.asarray(image.convert("RGB"))

    def shutdown(self) -> None:
        self._tub.close()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("tub", type=Path, help="the recorded tub (a folder with manifest.json)")
    parser.add_argument("memory", type=Path, help="the taught path (drivelog teach ... -o M.npz)")
    parser.add_argument("export", type=Path, help="the models (drivelog export onnx ... -o DIR)")
    parser.add_argument("-o", "--output", type=Path, required=True, help="the tub to write")
    parser.add_argument("--throttle", type=float, default=0.2, help="the cruise throttle")
    args = parser.parse_args(argv)

    camera = TubCamera(args.tub)
    if camera.count == 0:
        print(
            f"{args.tub}: Donkey's Tub reads no camera image there; give a tub that donkey "
            f"tubplot opens (a folder with manifest.json and catalogs)",
            file=sys.stderr,
        )
        return 1
    vehicle = Vehicle()
    vehicle.add(camera, outputs=["cam/image_array"])
    vehicle.add(
        DrivelogPilot(args.memory, args.export, throttle=args.throttle),
        inputs=["cam/image_array"],
        outputs=["pilot/angle", "pilot/throttle", "pilot/task"],
    )
    keys = ["cam/image_array", "pilot/angle", "pilot/throttle", "pilot/task"]
    writer = TubWriter(
        str(args.output), inputs=keys, types=["image_array", "float", "float", "str"]
    )
    vehicle.add(writer, inputs=keys, outputs=["tub/num_records"])
    # one loop per recorded frame, as fast as the part runs (no waiting for a camera)
    done = vehicle.start(rate_hz=10_000, max_loop_count=camera.count)
    if done is None or done[0] != camera.count:  # Vehicle.start logs a part's error and returns
        print(f"{args.tub}: the vehicle loop stopped early (see the error above)", file=sys.stderr)
        return 1
    print(f"{args.output}: {camera.count} frames driven")
    return 0


if __name__ == "__main__":
    sys.exit(main())
