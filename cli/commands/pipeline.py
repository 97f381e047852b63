"""`drivelog demo` and `drivelog run`: the whole job, stage by stage."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

FROM_HELP = (
    "Force this stage and every later one: drives, label, pairs, train, baselines, eval, report."
)
QUIET_HELP = "No progress bars."


def _summary(result: object) -> None:
    from rich.table import Table

    from drivelog.pipeline import PipelineResult

    from ..progress import stdout

    assert isinstance(result, PipelineResult)
    stages = Table(title=f"drivelog pipeline -> {result.out_dir}")
    for column in ("stage", "", "seconds"):
        stages.add_column(column, justify="right" if column == "seconds" else "left")
    for outcome in result.stages:
        stages.add_row(
            outcome.stage, "ran" if outcome.ran else "skipped (unchanged)", f"{outcome.seconds:.1f}"
        )
    stdout.print(stages)
    for name, data in result.records.get("eval", {}).get("sets", {}).items():
        table = Table(
            title=f"one-shot score, {name} (docs/spec.md §8; >= 0.5 = every section passed)"
        )
        table.add_column("detector")
        for pair in data["pairs"]:
            table.add_column(pair, justify="right")
        table.add_column("mean", justify="right")
        table.add_column("passed", justify="right")
        for row in data["summary"]:
            cells = [f"{row.get(p, float('nan')):.3f}" for p in data["pairs"]]
            table.add_row(row["detector"], *cells, f"{row['mean']:.3f}", str(row["passed"]))
        stdout.print(table)
    stdout.print(f"report: {result.report}")


def _run(config: object, from_stage: str | None, quiet: bool) -> None:
    from drivelog.pipeline import PipelineConfig, run_pipeline

    from ..progress import RichProgress

    assert isinstance(config, PipelineConfig)
    if config.ingest is not None:  # ingest's allocator setting: the CLI's to make
        from drivelog.allocator import keep_freed_memory

        keep_freed_memory()
    result = run_pipeline(config, from_stage=from_stage, progress=RichProgress(quiet=quiet))
    _summary(result)
    if result.warnings:
        raise typer.Exit(3)


def register(app: typer.Typer) -> None:
    @app.command("demo")
    def demo(
        output: Annotated[
            Path, typer.Option("--output", "-o", help="The folder to write everything into.")
        ] = Path("demo-out"),
        from_stage: Annotated[str | None, typer.Option("--from", help=FROM_HELP)] = None,
        quiet: Annotated[bool, typer.Option("--quiet", "-q", help=QUIET_HELP)] = False,
    ) -> None:
        """Run the whole job on the built-in simulator (the README's main command).

        Simulates 24 office courses x 3 runs spread over 8 office buildings for training and a
        lab building never seen in training (2 courses x 2 runs, clean and perturbed: dim
        light, camera turned 4 degrees) for one-shot testing; labels the sections (docs/spec.md §2),
        builds pairs (mirror, near-negatives, negatives reaching back, positives entering the
        end), trains an ensemble of three Manager Classifier Networks on the CPU, calibrates
        the SeqSLAM baseline and trains the naive classifier, teaches and repeats every test
        course and writes OUT/report.html and OUT/report.json. About 11 minutes on 2 cores.

        Running it again skips what is complete and unchanged; after Ctrl-C it continues where
        it stopped.

        Examples:

        drivelog demo

        drivelog demo -o demo-out --from train
        """
        from drivelog.pipeline import demo_config

        _run(demo_config(str(output)), from_stage, quiet)

    @app.command("run")
    def run(
        config: Annotated[
            Path, typer.Argument(help="The pipeline's TOML file (start from examples/run.toml).")
        ],
        output: Annotated[
            Path | None,
            typer.Option(
                "--output", "-o", help="Write here instead of the file's \\[pipeline] out."
            ),
        ] = None,
        from_stage: Annotated[str | None, typer.Option("--from", help=FROM_HELP)] = None,
        quiet: Annotated[bool, typer.Option("--quiet", "-q", help=QUIET_HELP)] = False,
    ) -> None:
        """Run the pipeline over your own recordings: ingest -> label -> pairs -> train ->
        baselines -> eval -> report, each stage configured by one table of CONFIG.toml.

        A stage whose outputs are complete and whose inputs and configuration did not change is
        skipped; `--from STAGE` forces it and every later one. Stopped (Ctrl-C, a crash) and run
        again, it continues where it stopped and gives the same result.

        Examples:

          drivelog run examples/run.toml

          drivelog run my-car.toml --from train
        """
        from drivelog.pipeline import load_config

        _run(load_config(config, out_dir=output), from_stage, quiet)
