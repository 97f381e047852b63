"""Library calls leave process-wide state alone: the allocator (mallopt), OpenCV's thread count,
matplotlib's backend. The CLI may set them for its own process; a program that calls drivelog
keeps its own settings.

Each check runs in a fresh interpreter, so that what other tests did to this process's state
cannot hide a change (glibc's malloc parameters cannot be read back, only observed).
"""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

PROBE = textwrap.dedent(
    """
    import ctypes

    libc = ctypes.CDLL("libc.so.6")


    class MallInfo2(ctypes.Structure):
        _fields_ = [
            (name, ctypes.c_size_t)
            for name in "arena ordblks smblks hblks hblkhd usmblks fsmblks uordblks fordblks "
            "keepcost".split()
        ]


    libc.mallinfo2.restype = MallInfo2
    libc.malloc.restype = ctypes.c_void_p
    libc.malloc.argtypes = [ctypes.c_size_t]
    libc.free.argtypes = [ctypes.c_void_p]


    def big_blocks_mmapped() -> bool:
        before = libc.mallinfo2().hblks
        block = libc.malloc(64 << 20)
        mapped = libc.mallinfo2().hblks > before
        libc.free(block)
        return mapped
    """
)


def _run(code: str, tmp_path: Path) -> list[str]:
    script = tmp_path / "probe.py"
    script.write_text(PROBE + textwrap.dedent(code))
    done = subprocess.run(
        [sys.executable, str(script), str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
        cwd=Path(__file__).resolve().parents[1],
    )
    assert done.returncode == 0, done.stderr
    return done.stdout.split()


def test_ingest_leaves_the_callers_allocator_alone_and_the_probe_sees_a_change(
    tmp_path: Path,
) -> None:
    lines = _run(
        """
        import sys
        from pathlib import Path

        from drivelog.allocator import keep_freed_memory
        from drivelog.ingest import IngestConfig
        from drivelog.ingest.convert import ingest_sources

        tmp = Path(sys.argv[1])
        (tmp / "notes.txt").write_text("no recording")
        print(big_blocks_mmapped())
        result = ingest_sources([tmp / "notes.txt"], tmp / "out", IngestConfig())
        print(result.exit_code != 0)  # refused, past the point where it used to call mallopt
        print(big_blocks_mmapped())
        keep_freed_memory()  # what `drivelog ingest` does for its process: the probe sees it
        print(big_blocks_mmapped())
        """,
        tmp_path,
    )
    assert lines == ["True", "True", "True", "False"]


def test_a_renderer_leaves_opencvs_threads_and_plots_leave_matplotlibs_backend(
    tmp_path: Path,
) -> None:
    lines = _run(
        """
        import sys
        from pathlib import Path

        import cv2
        import matplotlib as mpl
        import numpy as np

        from drivelog.contracts.drive_log import CameraModel
        from drivelog.label import LabelConfig, split_run
        from drivelog.label.plots import plot_sections
        from drivelog.simulate.render import Renderer
        from drivelog.simulate.worlds import build_world

        tmp = Path(sys.argv[1])
        cv2.setNumThreads(3)
        camera = CameraModel(width=168, height=94, fx=87.5, fy=87.5, cx=84.0, cy=47.0)
        Renderer(build_world("office").scene, camera, baseline_m=0.12)
        print(cv2.getNumThreads())

        mpl.use("svg")
        steering = np.concatenate([np.zeros(60), np.full(40, -100.0), np.zeros(60)])
        plot_sections(steering, split_run(steering, LabelConfig()), tmp / "a.png")
        print(mpl.get_backend(), (tmp / "a.png").read_bytes()[:4] == b"\\x89PNG")

        from drivelog.train.epochs import plot_training_curve

        log = [{"kind": "step", "step": 1, "loss": 0.7}]
        log.append({"kind": "epoch", "step": 1, "train_loss": 0.7, "val_loss": 0.6,
                    "val_accuracy": 0.5, "val_auroc": 0.5})
        plot_training_curve(tmp / "curve.png", log)
        print(mpl.get_backend(), (tmp / "curve.png").read_bytes()[:4] == b"\\x89PNG")
        """,
        tmp_path,
    )
    assert lines == ["3", "svg", "True", "svg", "True"]


def test_training_puts_torchs_threads_back(tmp_path: Path) -> None:
    """`drivelog train --threads 2` trains on 2 threads and leaves the caller's count as it was."""
    lines = _run(
        """
        import shutil
        import sys
        from pathlib import Path

        import torch
        from typer.testing import CliRunner

        from drivelog_cli.app import app

        tmp = Path(sys.argv[1])
        shutil.copytree(Path("tests/fixtures/formats/shards-v1"), tmp / "shards")
        shutil.copytree(Path("tests/fixtures/formats/drive-log-v1"), tmp / "drive-log-v1")
        torch.set_num_threads(1)
        result = CliRunner().invoke(app, [
            "train", str(tmp / "shards"), "-o", str(tmp / "run"), "--filters", "8",
            "--embedding", "8", "--layers", "2", "--threads", "2", "--precision", "fp32",
            "--max-steps", "2", "--val-batches", "1", "--no-keep-freed-memory", "-q",
        ])
        print(result.exit_code in (0, 3), (tmp / "run" / "best.pt").is_file())
        print(torch.get_num_threads())
        """,
        tmp_path,
    )
    assert lines == ["True", "True", "1"]
