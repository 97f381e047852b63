"""Ingest speed and memory: drivelog ingest against a bare read-and-write loop, in one run.

Recordings: stereo 672x376 JPEG frames at 30 fps plus a control topic, generated in a temporary
folder (never committed): an MCAP file (foxglove.CompressedImage in protobuf, JSON controls) and a
ROS 2 bag (sqlite3 storage, sensor_msgs/CompressedImage and std_msgs/Float32 in CDR).

The bare loop reads the same source with its library (the mcap SeekingReader in file order;
rosbags' AnyReader) and writes every message it read, unchanged, with the mcap Writer (same chunk
size and compression as a drive log). drivelog does more per frame: it decodes each image message,
checks the JPEG, synchronises left/right/control, normalises the steering and writes foxglove
images plus a control message. Target: >= 0.8 of the bare loop's frames/s. Each loop runs
``--repeats`` times, alternating with the other; the table gives the best run of each (other work
on the machine only ever slows a run down) and, last, the ratio of the medians.

Writers: drivelog's ingest end to end with the drive log written by the mcap library's `Writer`
(what drive logs use) and by the fork drivelog used to carry (`ChunkedWriter`, which wrote the
same bytes with one copy of each image instead of several), alternating, in the same run; and a
drive log read back whole by drivelog's chunk reader (`iter_chunked`) and by the stock
`SeekingReader.iter_messages()`. Prints the stock-vs-fork ratio (fork frames/s over stock's:
how much the fork buys; it was kept only for >= 1.3x, and it bought less).

Memory: peak RSS (VmHWM) of a fresh process ingesting the recording at two lengths (x1 and x4);
streaming means the peak must not grow with the length.

    .venv/bin/python bench/ingest.py            # 3,000 frames; memory at 1,000 and 4,000
    .venv/bin/python bench/ingest.py --quick    # 600 frames; memory at 300 and 1,200
    .venv/bin/python bench/ingest.py --writers  # only the stock-vs-fork writer and reader rows
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np

if TYPE_CHECKING:
    from collections.abc import Callable

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # bench._mcap_fork

WIDTH, HEIGHT, FPS = 672, 376, 30.0
PERIOD_NS = round(1e9 / FPS)
T0 = 1_700_000_000_000_000_000
CHUNK_SIZE = 4 * 1024 * 1024


def make_jpegs(n_distinct: int = 30, quality: int = 90) -> list[tuple[bytes, bytes]]:
    """Distinct stereo JPEG pairs with texture and noise (~40-60 kB each, like a real camera)."""
    rng = np.random.default_rng(0)
    ys, xs = np.mgrid[0:HEIGHT, 0:WIDTH].astype(np.float32)
    pairs = []
    for i in range(n_distinct):
        eyes = []
        for eye in range(2):
            phase = i * 0.2 + eye * 0.4
            b = 127 + 90 * np.sin(xs / 37.0 + phase) * np.cos(ys / 23.0)
            g = 127 + 90 * np.cos((xs + ys) / 51.0 - phase)
            r = 127 + 90 * np.sin(ys / 17.0 + phase * 1.3)
            image = np.stack([b, g, r], axis=-1) + rng.normal(0, 6, (HEIGHT, WIDTH, 3))
            ok, buf = cv2.imencode(
                ".jpg", np.clip(image, 0, 255).astype(np.uint8), [cv2.IMWRITE_JPEG_QUALITY, quality]
            )
            assert ok
            eyes.append(bytes(buf))
        pairs.append((eyes[0], eyes[1]))
    return pairs


def write_mcap(path: Path, frames: int, jpegs: list[tuple[bytes, bytes]]) -> None:
    from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
    from mcap.writer import CompressionType, Writer
    from mcap_protobuf.schema import build_file_descriptor_set

    with path.open("wb") as stream:
        writer = Writer(stream, chunk_size=CHUNK_SIZE, compression=CompressionType.NONE)
        writer.start()
        image_schema = writer.register_schema(
            "foxglove.CompressedImage",
            "protobuf",
            build_file_descriptor_set(CompressedImage).SerializeToString(),
        )
        control_schema = writer.register_schema("rc.Control", "jsonschema", b'{"type":"object"}')
        left = writer.register_channel("/zed/left/image/compressed", "protobuf", image_schema)
        right = writer.register_channel("/zed/right/image/compressed", "protobuf", image_schema)
        control = writer.register_channel("/rc/control", "json", control_schema)
        for i in range(frames):
            t = T0 + i * PERIOD_NS
            control_data = json.dumps({"steering": np.sin(i / 50.0), "throttle": 0.3}).encode()
            writer.add_message(control, t - 1_000_000, control_data, t - 1_000_000)
            for channel, data in (
                (left, jpegs[i % len(jpegs)][0]),
                (right, jpegs[i % len(jpegs)][1]),
            ):
                message = CompressedImage(data=data, format="jpeg", frame_id="zed")
                message.timestamp.seconds, message.timestamp.nanos = divmod(t, 1_000_000_000)
                writer.add_message(channel, t + 3_000_000, message.SerializeToString(), t)
        writer.finish()


def write_rosbag2(path: Path, frames: int, jpegs: list[tuple[bytes, bytes]]) -> None:
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    image_type = store.types["sensor_msgs/msg/CompressedImage"]
    header_type = store.types["std_msgs/msg/Header"]
    time_type = store.types["builtin_interfaces/msg/Time"]
    float_type = store.types["std_msgs/msg/Float32"]
    with Writer(path, version=9) as writer:
        left = writer.add_connection(
            "/zed/left/image/compressed", image_type.__msgtype__, typestore=store
        )
        right = writer.add_connection(
            "/zed/right/image/compressed", image_type.__msgtype__, typestore=store
        )
        steering = writer.add_connection("/rc/steering", float_type.__msgtype__, typestore=store)
        for i in range(frames):
            t = T0 + i * PERIOD_NS
            raw = store.serialize_cdr(
                float_type(data=float(np.sin(i / 50.0))), float_type.__msgtype__
            )
            writer.write(steering, t - 1_000_000, raw)
            sec, nanosec = divmod(t, 1_000_000_000)
            for connection, data in (
                (left, jpegs[i % len(jpegs)][0]),
                (right, jpegs[i % len(jpegs)][1]),
            ):
                message = image_type(
                    header=header_type(stamp=time_type(sec=sec, nanosec=nanosec), frame_id="zed"),
                    format="jpeg",
                    data=np.frombuffer(data, dtype=np.uint8),
                )
                writer.write(
                    connection, t + 3_000_000, store.serialize_cdr(message, image_type.__msgtype__)
                )


def bare_mcap(source: Path, out: Path, *, log_time_order: bool = True) -> int:
    """Read every message with the mcap reader, write it unchanged with the mcap Writer."""
    from mcap.reader import make_reader
    from mcap.writer import CompressionType, Writer

    frames = 0
    with source.open("rb") as stream, out.open("wb") as sink:
        reader = make_reader(stream)
        writer = Writer(sink, chunk_size=CHUNK_SIZE, compression=CompressionType.NONE)
        writer.start()
        channels: dict[int, int] = {}
        for schema, channel, message in reader.iter_messages(log_time_order=log_time_order):
            if channel.id not in channels:
                schema_id = writer.register_schema(schema.name, schema.encoding, schema.data)
                channels[channel.id] = writer.register_channel(
                    channel.topic, channel.message_encoding, schema_id
                )
            writer.add_message(
                channels[channel.id], message.log_time, message.data, message.publish_time
            )
            frames += channel.topic == "/zed/left/image/compressed"
        writer.finish()
    return frames


def bare_mcap_file_order(source: Path, out: Path) -> int:
    """The same with ``log_time_order=False`` (mcap 1.6 then queues the whole file in memory)."""
    return bare_mcap(source, out, log_time_order=False)


def bare_rosbag2(source: Path, out: Path) -> int:
    """Read every message with rosbags' AnyReader, write it unchanged with the mcap Writer."""
    from mcap.writer import CompressionType, Writer
    from rosbags.highlevel import AnyReader

    frames = 0
    with AnyReader([source]) as reader, out.open("wb") as sink:
        writer = Writer(sink, chunk_size=CHUNK_SIZE, compression=CompressionType.NONE)
        writer.start()
        channels: dict[int, int] = {}
        for connection in reader.connections:
            schema_id = writer.register_schema(connection.msgtype, "ros2msg", b"")
            channels[connection.id] = writer.register_channel(connection.topic, "cdr", schema_id)
        for connection, t, raw in reader.messages():
            writer.add_message(channels[connection.id], t, raw, t)
            frames += connection.topic == "/zed/left/image/compressed"
        writer.finish()
    return frames


def drivelog_ingest(source: Path, out_dir: Path) -> int:
    from drivelog.contracts.drive_log import UNIT_CALIBRATION
    from drivelog.ingest import IngestConfig, ingest_sources

    result = ingest_sources([source], out_dir, IngestConfig(calibration=UNIT_CALIBRATION))
    result.raise_on_failure()
    return sum(o.frames for o in result.outputs)


def drivelog_ingest_with(writer: Callable[..., object]) -> Callable[[Path, Path], int]:
    """`drivelog_ingest` with drive logs written by ``writer`` (a class like `StockWriter`)."""

    def run(source: Path, out_dir: Path) -> int:
        from drivelog.io import drive_log

        saved = drive_log.MCAP_WRITER
        drive_log.MCAP_WRITER = writer
        try:
            return drivelog_ingest(source, out_dir)
        finally:
            drive_log.MCAP_WRITER = saved

    return run


def read_chunked(drive_log: Path, _out: Path) -> int:
    """Every message of a drive log through drivelog's chunk reader (what `DriveLogReader` uses)."""
    from mcap.reader import SeekingReader

    from drivelog.io.mcap_stream import iter_chunked

    count = 0
    with drive_log.open("rb") as stream:
        summary = SeekingReader(stream).get_summary()
        for channel, _message in iter_chunked(stream, summary, views=True):
            count += channel.topic == "/control"
    return count


def read_stock(drive_log: Path, _out: Path) -> int:
    """Every message of a drive log through the mcap library's reader, in log-time order."""
    from mcap.reader import SeekingReader

    count = 0
    with drive_log.open("rb") as stream:
        for _schema, channel, _message in SeekingReader(stream).iter_messages():
            count += channel.topic == "/control"
    return count


def compare_writers(root: Path, source: Path, frames: int, repeats: int) -> None:
    """Print the stock-vs-fork table: ingest end to end, then reading a drive log back."""
    from bench._mcap_fork import ChunkedWriter
    from drivelog.io.mcap_stream import StockWriter

    loops = (
        ("ingest, fork writer (ChunkedWriter)", drivelog_ingest_with(ChunkedWriter)),
        ("ingest, stock writer (mcap Writer)", drivelog_ingest_with(StockWriter)),
    )
    walls: dict[str, list[float]] = {name: [] for name, _ in loops}
    cpus: dict[str, list[float]] = {name: [] for name, _ in loops}
    outputs: dict[str, bytes] = {}
    for _ in range(repeats):  # alternate, so load from other work hits both alike
        for name, run in loops:
            out = root / f"out-{len(outputs)}"
            wall, cpu, count = timed(run, source, out)
            assert count == frames, (name, count)
            walls[name].append(wall)
            cpus[name].append(cpu)
            outputs[name] = b"".join(p.read_bytes() for p in sorted(out.rglob("*.mcap")))
    drive_log = next(iter(sorted((root / "out-1").rglob("*.mcap"))))
    readers = (
        ("read a drive log, chunk reader (iter_chunked)", read_chunked),
        ("read a drive log, stock reader (iter_messages)", read_stock),
    )
    for name, _ in readers:
        walls[name], cpus[name] = [], []
    for _ in range(repeats):
        for name, read in readers:
            wall, cpu, count = timed(read, drive_log, root / "unused")
            assert count == frames, (name, count)
            walls[name].append(wall)
            cpus[name].append(cpu)
    print(f"| {frames} stereo frames | best wall s | median wall s | CPU s (best) | frames/s |")
    print("| --- | ---: | ---: | ---: | ---: |")
    for name, times in walls.items():
        best = min(times)
        print(
            f"| {name} | {best:.3f} | {statistics.median(times):.3f} | "
            f"{min(cpus[name]):.3f} | {frames / best:,.0f} |"
        )
    fork, stock = (n for n, _ in loops)
    chunked, plain = (n for n, _ in readers)
    same = outputs[fork] == outputs[stock]
    print(
        f"stock-vs-fork ratio (ingest end to end, stock time / fork time): best "
        f"{min(walls[stock]) / min(walls[fork]):.3f}x, median "
        f"{statistics.median(walls[stock]) / statistics.median(walls[fork]):.3f}x, CPU "
        f"{min(cpus[stock]) / min(cpus[fork]):.3f}x; drive logs byte-identical: {same}"
    )
    print(
        f"stock-vs-chunk reader ratio (stock time / chunk reader time): best "
        f"{min(walls[plain]) / min(walls[chunked]):.3f}x, median "
        f"{statistics.median(walls[plain]) / statistics.median(walls[chunked]):.3f}x"
    )
    print(f"(best and median of {repeats} alternating runs each)")


def timed(run: Callable[[Path, Path], int], source: Path, out: Path) -> tuple[float, float, int]:
    """(wall seconds, CPU seconds of this process, frames)."""
    if out.is_dir():
        shutil.rmtree(out)
    else:
        out.unlink(missing_ok=True)
    start, cpu = time.perf_counter(), time.process_time()
    frames = run(source, out)
    return time.perf_counter() - start, time.process_time() - cpu, frames


def peak_rss_mib(source: Path, out_dir: Path) -> float:
    """Peak RSS of a fresh process that ingests ``source`` (so earlier work does not count)."""
    result = subprocess.run(
        [sys.executable, __file__, "--child", str(source), str(out_dir)],
        check=True,
        capture_output=True,
        text=True,
    )
    return float(json.loads(result.stdout.strip().splitlines()[-1])["peak_rss_mib"])


def child(source: Path, out_dir: Path) -> None:
    drivelog_ingest(source, out_dir)
    # VmHWM, not getrusage: ru_maxrss survives exec, so a child forked from this (large)
    # benchmark process would report the parent's size
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            print(json.dumps({"peak_rss_mib": int(line.split()[1]) / 1024}))
            return
    import resource

    print(json.dumps({"peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawTextHelpFormatter
    )
    parser.add_argument("--quick", action="store_true", help="small recordings, fewer repeats")
    parser.add_argument("--repeats", type=int, default=0, help="timed runs per loop (median)")
    parser.add_argument(
        "--writers", action="store_true", help="only the stock-vs-fork writer and reader rows"
    )
    parser.add_argument("--child", nargs=2, metavar=("SOURCE", "OUT"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        child(Path(args.child[0]), Path(args.child[1]))
        return
    from drivelog.allocator import keep_freed_memory

    keep_freed_memory()  # as ingest does; set first, so the bare loops run with it too
    frames = 600 if args.quick else 3000
    repeats = args.repeats or (3 if args.quick else 5)
    short, long = (300, 1200) if args.quick else (1000, 4000)
    with tempfile.TemporaryDirectory(prefix="drivelog-bench-") as tmp:
        root = Path(tmp)
        jpegs = make_jpegs()
        mean_kb = statistics.mean(len(a) + len(b) for a, b in jpegs) / 2 / 1024
        print(f"generating {frames} stereo frames ({mean_kb:.0f} kB per JPEG) ...", flush=True)
        write_mcap(root / "drive.mcap", frames, jpegs)
        if args.writers:
            compare_writers(root, root / "drive.mcap", frames, repeats)
            return
        write_rosbag2(root / "drive_bag", frames, jpegs)
        rows = []
        loops = (
            ("MCAP (foxglove protobuf)", "iter_messages()", root / "drive.mcap", bare_mcap),
            (
                "MCAP (foxglove protobuf)",
                "iter_messages(log_time_order=False)",
                root / "drive.mcap",
                bare_mcap_file_order,
            ),
            ("ROS 2 bag (sqlite3, CDR)", "AnyReader.messages()", root / "drive_bag", bare_rosbag2),
        )
        for name, how, source, bare in loops:
            walls: dict[str, list[float]] = {"bare": [], "ours": []}
            cpus: dict[str, list[float]] = {"bare": [], "ours": []}
            counts: dict[str, int] = {}
            for _ in range(repeats):  # alternate, so load from other work hits both alike
                for key, run, out in (
                    ("bare", bare, root / "bare.mcap"),
                    ("ours", drivelog_ingest, root / "out"),
                ):
                    wall, cpu, counts[key] = timed(run, source, out)
                    walls[key].append(wall)
                    cpus[key].append(cpu)
            # best of the repeats (as timeit does): other work on the machine only ever adds
            rows.append(
                (
                    name,
                    how,
                    counts["bare"] / min(walls["bare"]),
                    counts["ours"] / min(walls["ours"]),
                    min(cpus["bare"]) / counts["bare"],
                    min(cpus["ours"]) / counts["ours"],
                    statistics.median(walls["ours"]) / statistics.median(walls["bare"]),
                )
            )
        print()
        print(
            f"| source ({frames} stereo frames) | bare loop reads with | bare frames/s "
            "| drivelog frames/s | ratio (wall) | ratio (CPU time) | ratio (median wall) |"
        )
        print("| --- | --- | ---: | ---: | ---: | ---: | ---: |")
        for name, how, bare_fps, ours_fps, bare_cpu, ours_cpu, median_ratio in rows:
            print(
                f"| {name} | `{how}` | {bare_fps:,.0f} | {ours_fps:,.0f} | "
                f"{ours_fps / bare_fps:.2f} | {bare_cpu / ours_cpu:.2f} | {1 / median_ratio:.2f} |"
            )
        print(f"(best of {repeats} alternating runs each; the last column uses the medians)")
        print()
        memory = []
        for n in (short, long):
            write_mcap(root / f"mem-{n}.mcap", n, jpegs)
            memory.append((n, peak_rss_mib(root / f"mem-{n}.mcap", root / f"mem-out-{n}")))
        print("| recording | peak RSS of `ingest` (MiB) |")
        print("| --- | ---: |")
        for n, mib in memory:
            print(f"| {n} frames ({n / FPS:.0f} s) | {mib:.0f} |")
        print(f"| ratio {long}/{short} frames | {memory[1][1] / memory[0][1]:.2f} |")
        print()
        compare_writers(root, root / "drive.mcap", frames, repeats)


if __name__ == "__main__":
    main()
