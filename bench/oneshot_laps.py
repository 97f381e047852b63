"""One-shot quality on laps: teach lap -> repeat lap, every ordered pair of held-out laps.

    .venv/bin/python bench/oneshot_laps.py [--quick] [--real /work/realdata/hzy/mycar/data_3]
        [--work DIR] [--seed 0] [--max-steps 600] [--members 1] [--no-val-oneshot]
        [--train-args "..."]

Small-car conditions (`drivelog simulate --preset small-car`: one 160x120 camera, 20 fps,
``--steering pulsed`` keyboard taps, ``--lookalike 0.5`` half the corridors alike), every run one
continuous session of several laps. Everything goes through drivelog's CLI, as a user would:

1. `drivelog simulate` the trained courses (world office, 3 sessions a course: r0 trains, r1 is
   tested, r2 validates with ``--val-oneshot``) and the courses never trained on (world lab, 1
   session a course);
2. `drivelog laps SESSION --cuts ...` at the simulator's ground-truth lap starts (the lap finder
   has its own bench, bench/laps.py; here the cut is not what is measured);
3. `drivelog label --rule heading` of the training laps (session r0 of each trained course) and,
   to know which laps label consistently, of each held-out folder;
4. `drivelog pairs build` (``--pairs-args``, default the README's recipe: ``--negatives-reach-back
   --positive-lead 6``), `drivelog train` (``--train-args``, default the README's: ``--filters 32
   --embedding 25 --input-norm frame``) for drivelog's MCN (an ensemble with ``--members K``) and
   ``--model naive`` for the naive classifier;
5. `drivelog eval --baseline seqslam --dataset DS --pairs FILE --gate both` on (a) every
   ordered pair of the held-out laps (session r1) of each trained course and (b) every ordered
   pair of laps of each never-trained course. Only laps that label ``ok`` (the course's sequence)
   are paired. drivelog's recipe is the MCN with the progress gate its memories carry by default
   (`drivelog.evaluate.progress_gate`); ``--gate both`` also gives every detector's ungated rows
   (the paper's rule), so the gate's effect shows on the same pairs.

``--real TUB`` adds (c): a real recording of repeated passes (a Donkey tub whose recorder stopped
while the car was carried back, e.g. mycar/data_3 of github.com/1506775595hzy/donkeycar: about 30
passes of one course, a straight then a right-hand sweep; its mycar/data is no such recording:
the recorder paused within passes too, and its pieces run 1 to 295 frames), cut into passes at
its time gaps (`drivelog ingest --split-gap`, ``--real-gap-s``; see bench/real_laps.py), labelled
by the heading rule with ``--check-ends`` (passes that stop short are no repeats; off with
``--no-real-check-ends``), every ordered pair of its first ``--real-passes`` ok passes, with the
same detectors. ``--real-train N`` also trains on the N ok passes after the tested ones (so (c)
becomes held-out passes of a trained real course) and validates on the two after those.
``--real-unseen TUB`` adds (d): a real recording of another course, never trained on (e.g.
mycar/data_2 of the same repository, another room: its passes take several routes and none has
a majority, so ``--real-unseen-sequence S,R`` names the route, `drivelog label
--course-sequence`).

Prints ONE table: per split and detector, mean, median and pairs passing (every section passed,
docs/spec.md §8; a pass can score under 0.5 when its sections pass with low accuracies). The same
options and seed give the same table. The MCN's best.pt is chosen by the one-shot score on
session r2 (``--val-pairs``; ``--no-val-oneshot``: by the pair split). The naive classifier
trains ``--naive-steps`` (default a third of the MCN's). On the 2-core EPYC (AVX2), ``--quick
--unseen 4 --real data_3 --real-passes 8 --real-unseen data_2 --real-unseen-sequence S,R`` (148
pairs x 3 detectors x gate and no gate) took 265 s (train 46, eval 145); with other work running
(load 8-13) a smaller ``--quick --real`` took 31 minutes. Trim ``--courses``/``--unseen``/
``--laps`` to go faster.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import platform
import shlex
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
OK_CODES = (0, 3)  # drivelog: 0 clean, 3 written with warnings
SIM = ["--preset", "small-car", "--steering", "pulsed", "--lookalike", "0.5"]
PAIRS_ARGS = "--negatives-reach-back --positive-lead 6"
TRAIN_ARGS = "--filters 32 --embedding 25 --input-norm frame"


def _drivelog() -> str:
    beside = Path(sys.executable).with_name("drivelog")
    return str(beside) if beside.exists() else "drivelog"


def run(args: list[str], log: list[str]) -> float:
    """`drivelog ARGS` (exit 0 or 3 expected); seconds taken. Stops the bench on a failure."""
    start = time.perf_counter()
    proc = subprocess.run([_drivelog(), *args], capture_output=True, text=True, check=False)
    if proc.returncode not in OK_CODES:
        sys.stderr.write(proc.stdout[-4000:] + proc.stderr[-4000:])
        sys.exit(f"drivelog {shlex.join(args)} exited {proc.returncode}")
    seconds = time.perf_counter() - start
    log.append(f"drivelog {shlex.join(args)}  # {seconds:.0f} s")
    return seconds


def gt_cuts(session: Path) -> list[int]:
    """The simulator's ground-truth lap boundaries of a session (frame indexes)."""
    sys.path.insert(0, str(ROOT))
    from drivelog.io.drive_log import DriveLogReader

    with DriveLogReader(session) as reader:
        laps = reader.meta.extra["ground_truth_laps"]
    return [int(laps[0][0]), *(int(stop) for _start, stop in laps)]


def ok_laps(dataset: Path) -> dict[str, list[str]]:
    """course -> run ids whose labels are ``ok`` (the course's common sequence), in order."""
    import pyarrow.parquet as pq

    out: dict[str, list[str]] = {}
    for drive in pq.read_table(dataset / "meta" / "drives.parquet").to_pylist():
        if drive["status"] == "ok":
            out.setdefault(str(drive["course_id"]), []).append(str(drive["run_id"]))
    return {c: sorted(r) for c, r in sorted(out.items())}


def ordered_pairs(folder: Path, laps: dict[str, list[str]], split: str) -> list[dict[str, str]]:
    pairs = []
    for course, runs in laps.items():
        for a, b in itertools.permutations(runs, 2):
            pairs.append(
                {
                    "split": split,
                    "name": f"{split}/{course}:{a}->{b}",
                    "teach": str(folder / course / f"{a}.mcap"),
                    "repeat": str(folder / course / f"{b}.mcap"),
                }
            )
    return pairs


def write_pairs(path: Path, pairs: list[dict[str, str]]) -> None:
    lines = []
    for p in pairs:
        lines += [
            "[[pair]]",
            f"name = {json.dumps(p['name'])}",
            f"teach = {json.dumps(p['teach'])}",
            f"repeat = {json.dumps(p['repeat'])}",
            "",
        ]
    path.write_text("\n".join(lines))


def simulate_laps(  # noqa: PLR0917 - one call per split
    work: Path, name: str, world: str, courses: int, runs: int, laps: int, seed: int,
    log: list[str],
) -> Path:  # fmt: skip
    sim = work / f"sim-{name}"
    run(["simulate", "-o", str(sim), "--world", world, "--courses", str(courses),
         "--runs", str(runs), "--laps", str(laps), "--seed", str(seed), "-j", "2", "-q", *SIM],
        log)  # fmt: skip
    out = work / f"laps-{name}"
    for session in sorted(sim.glob("*/*.mcap")):
        cuts = ",".join(str(c) for c in gt_cuts(session))
        run(["laps", str(session), "-o", str(out / session.parent.name), "--cuts", cuts, "-q"],
            log)  # fmt: skip
    return out


def split_by_run(laps: Path, dest: Path, run_prefix: str) -> Path:
    """A folder of links to the laps of ``laps`` whose run id starts with ``run_prefix``."""
    runs: dict[str, list[str]] = {}
    for lap in sorted(laps.glob("*/*.mcap")):
        if lap.stem.startswith(run_prefix + "-"):
            runs.setdefault(lap.parent.name, []).append(lap.stem)
    return link_runs(laps, dest, runs)


def link_runs(folder: Path, dest: Path, runs: dict[str, list[str]]) -> Path:
    """A folder of links to the runs ``runs`` (course -> run ids) of ``folder``."""
    for course, ids in runs.items():
        for run_id in ids:
            target = dest / course / f"{run_id}.mcap"
            target.parent.mkdir(parents=True, exist_ok=True)
            if not target.exists():
                target.symlink_to((folder / course / f"{run_id}.mcap").resolve())
    return dest


def role(detector: str) -> str:
    """What a detector row of the table stands for."""
    base, _, gate = detector.partition(" (")
    name = "SeqSLAM" if base == "seqslam" else "naive" if base.startswith("naive") else "MCN"
    if not gate:
        return "**drivelog's recipe** (MCN + progress gate)" if name == "MCN" else f"{name} + gate"
    return f"{name}, paper's rule (no gate)"


def table(
    results: dict[str, Any], split_of: dict[str, str], splits: list[str], detectors: list[str]
) -> str:
    """The one table: per split and detector, mean, median and pairs passing."""

    def rank(detector: str) -> tuple[int, bool, str]:
        base = detector.partition(" (")[0]
        kind = 1 if base == "seqslam" else 2 if base.startswith("naive") else 0
        return kind, ("(no gate)" in detector) == (kind == 0), detector

    order = sorted(detectors, key=rank)
    lines = [
        "| split | detector | row | mean | median | pairs passing |",
        "| --- | --- | --- | ---: | ---: | ---: |",
    ]
    for split in splits:
        for detector in order:
            rows = [
                r for r in results["rows"] if r["detector"] == detector
                and split_of.get(r["pair"]) == split
            ]  # fmt: skip
            if not rows:
                lines.append(f"| {split} | {role(detector)} | {detector} | - | - | 0 / 0 |")
                continue
            scores = [float(r["score"]) for r in rows]
            passed = sum(bool(r["passed"]) for r in rows)
            lines.append(
                f"| {split} | {role(detector)} | {detector} | {statistics.fmean(scores):.3f} | "
                f"{statistics.median(scores):.3f} | {passed} / {len(rows)} |"
            )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="fewer courses, laps and steps")
    parser.add_argument("--real", type=Path, help="a real recording of laps (e.g. a Donkey tub)")
    parser.add_argument(
        "--real-passes", type=int, default=6, help="real passes paired (first N that label ok)"
    )
    parser.add_argument(
        "--real-gap-s", type=float, default=1.5, help="time gap that starts a real pass"
    )
    parser.add_argument(
        "--real-train",
        type=int,
        default=0,
        help="train on the N ok real passes after the tested ones as well (a trained real "
        "course; its next two ok passes join --val-pairs)",
    )
    parser.add_argument(
        "--real-unseen", type=Path, help="a real recording of another course, never trained on"
    )
    parser.add_argument(
        "--real-unseen-sequence",
        help="the route --real-unseen's passes were driven as (e.g. S,R: `drivelog label "
        "--course-sequence`), where its passes take several and none has a majority",
    )
    parser.add_argument(
        "--real-check-ends",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="label the real passes with `drivelog label --check-ends` (passes that stop short "
        "are no repeats of the course and are left out)",
    )
    parser.add_argument("--work", type=Path, help="output folder (default: a new temp folder)")
    parser.add_argument("--seed", type=int, default=0, help="simulation and training seed")
    parser.add_argument("--courses", type=int, help="trained courses (default 3, quick 2)")
    parser.add_argument("--unseen", type=int, help="never-trained courses (default 2, quick 1)")
    parser.add_argument("--laps", type=int, help="laps a session (default 3)")
    parser.add_argument("--max-steps", type=int, help="training steps (default 600, quick 200)")
    parser.add_argument("--naive-steps", type=int, help="naive classifier steps (MAX_STEPS/3)")
    parser.add_argument("--members", type=int, default=1, help="MCN ensemble members")
    parser.add_argument("--no-naive", action="store_true", help="leave the naive classifier out")
    parser.add_argument(
        "--val-oneshot",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="train the MCN with --val-pairs (laps of a third session r2 of each trained "
        "course, never tested on) and --val-every-steps MAX_STEPS/6: best.pt by one-shot score",
    )
    parser.add_argument("--pairs-args", default=PAIRS_ARGS, help="`drivelog pairs build` options")
    parser.add_argument("--train-args", default=TRAIN_ARGS, help="`drivelog train` options (MCN)")
    args = parser.parse_args()
    courses = args.courses or (2 if args.quick else 3)
    unseen = args.unseen or (1 if args.quick else 2)
    n_laps = args.laps or 3
    steps = args.max_steps or (200 if args.quick else 600)
    naive_steps = args.naive_steps or max(1, steps // 3)
    work = args.work or Path(tempfile.mkdtemp(prefix="oneshot-laps-"))
    work.mkdir(parents=True, exist_ok=True)
    log: list[str] = []
    started = time.perf_counter()
    load = os.getloadavg()

    laps_train = simulate_laps(work, "trained", "office", courses, 3, n_laps, args.seed, log)
    laps_unseen = simulate_laps(work, "unseen", "lab", unseen, 1, n_laps, args.seed + 1, log)
    train_dir = split_by_run(laps_train, work / "train-laps", "r0")
    held_dir = split_by_run(laps_train, work / "held-laps", "r1")
    val_dir = split_by_run(laps_train, work / "val-laps", "r2")

    splits: dict[str, tuple[Path, Path]] = {
        "held-out laps": (held_dir, work / "label-held"),
        "unseen courses": (laps_unseen, work / "label-unseen"),
    }
    real_train: dict[str, list[str]] = {}  # real passes trained on (--real-train)
    real_val: dict[str, list[str]] = {}  # and the two after them, for --val-pairs
    recordings = (
        ("real passes", args.real, "real"),
        ("real, other course", args.real_unseen, "real-unseen"),
    )
    for name, tub, course in recordings:
        if tub is None:
            continue
        real = work / course
        run(["ingest", str(tub), "-o", str(real / "passes"), "--course", course,
             "--run", "pass", "--split-gap", str(args.real_gap_s), "--overwrite", "-q"],
            log)  # fmt: skip
        splits[name] = (real / "passes", real / "label")
    pairs: list[dict[str, str]] = []
    for split, (folder, labelled) in splits.items():
        label_args = ["--check-ends"] if split.startswith("real") and args.real_check_ends else []
        if split == "real, other course" and args.real_unseen_sequence:
            label_args += ["--course-sequence", f"real-unseen={args.real_unseen_sequence}"]
        run(["label", str(folder), "-o", str(labelled), "--rule", "heading", "-q", *label_args],
            log)  # fmt: skip
        laps = ok_laps(labelled)
        if split == "real passes":  # a long recording: its first --real-passes ok passes are
            # tested, the next --real-train trained on and the two after those validate
            rest = {c: r[args.real_passes :] for c, r in laps.items()}
            real_train = {c: r[: args.real_train] for c, r in rest.items() if args.real_train}
            real_val = {c: r[args.real_train : args.real_train + 2] for c, r in rest.items()}
            laps = {c: r[: args.real_passes] for c, r in laps.items()}
        elif split.startswith("real"):
            laps = {c: r[: args.real_passes] for c, r in laps.items()}
        pairs += ordered_pairs(folder, laps, split)

    ds = work / "dataset"
    trained = [str(train_dir)]
    if real_train:
        real_folder = splits["real passes"][0]
        trained.append(str(link_runs(real_folder, work / "train-real", real_train)))
    run(["label", *trained, "-o", str(ds), "--rule", "heading", "-q"], log)
    run(["pairs", "build", str(ds), "-q", *shlex.split(args.pairs_args)], log)

    mcn = work / "mcn"
    members = ["--members", str(args.members)] if args.members > 1 else []
    if args.val_oneshot:  # validation laps: the first two ok laps of session r2 of each course
        run(["label", str(val_dir), "-o", str(work / "label-val"), "--rule", "heading", "-q"], log)
        val_laps = {c: r[:2] for c, r in ok_laps(work / "label-val").items()}
        val_pairs = ordered_pairs(val_dir, val_laps, "val")
        if real_train:  # a trained real course validates on two of its passes trained on not
            real_val = {c: r for c, r in real_val.items() if len(r) == 2}
            val_pairs += ordered_pairs(splits["real passes"][0], real_val, "val")
        write_pairs(work / "val-pairs.toml", val_pairs)
        every = max(1, steps // 6)
        members += ["--val-pairs", str(work / "val-pairs.toml"), "--val-every-steps", str(every)]
    common = ["--max-steps", str(steps), "--seed", str(args.seed), "--val-batches", "30", "-q"]
    t_train = run(["train", str(ds), "-o", str(mcn), *common, *members,
                   *shlex.split(args.train_args)], log)  # fmt: skip
    models = [mcn / ("ensemble.json" if args.members > 1 else "best.pt")]
    if not args.no_naive:
        naive = ["--max-steps", str(naive_steps), *common[2:]]
        run(["train", str(ds), "-o", str(work / "naive"), "--model", "naive", *naive], log)
        models.append(work / "naive" / "best.pt")
    pairs_file = work / "pairs.toml"
    write_pairs(pairs_file, pairs)
    evaluated = work / "eval"
    cmd = ["eval", "--dataset", str(ds), "--baseline", "seqslam", "--pairs", str(pairs_file),
           "-o", str(evaluated), "--no-plots", "--gate", "both", "-q"]  # fmt: skip
    for model in models:
        cmd += ["-m", str(model)]
    t_eval = run(cmd, log)
    results = json.loads((evaluated / "results.json").read_text())

    split_of = {p["name"]: p["split"] for p in pairs}
    detectors = list(results["detectors"])
    print(f"bench/oneshot_laps.py -> {work} (seed {args.seed}{', quick' if args.quick else ''})")
    print(
        f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"load {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} at start; "
        f"{time.perf_counter() - started:.0f} s in all (train {t_train:.0f} s, eval {t_eval:.0f} s)"
    )
    print(
        f"trained: {courses} office courses x {n_laps} laps (session r0), {steps} steps"
        f"{', best.pt by one-shot score on session r2' if args.val_oneshot else ''}; "
        f"held out: session r1 of those courses; unseen: {unseen} lab courses"
        + (f"; real passes: {args.real_train} trained on, the next two validate"
           if real_train else "; real passes: never trained on" if args.real else "")
    )  # fmt: skip
    print()
    print(table(results, split_of, list(splits), detectors))
    (work / "commands.txt").write_text("\n".join(log) + "\n")
    print(f"\ncommands: {work / 'commands.txt'}; per-pair results: {evaluated / 'results.md'}")


if __name__ == "__main__":
    main()
