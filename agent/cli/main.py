"""``lettuce-agent``: train the CAE; run, resume, view and plot curiosity runs; sweeps and their
reports; the demo."""

from __future__ import annotations

import json
import tomllib
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from agent.cli.stop_advice import resume_advice_on_stop
from agent.cli.sweep import archive_command, report_command, sweep_command
from agent.networks.cae_train import CAETrainConfig
from agent.runs import run_files
from agent.runs.config import DataConfig, shipped_presets
from lettuce_mj import __version__
from lettuce_mj.cli.app import run_app

if TYPE_CHECKING:
    from agent.recording import RerunOptions
    from agent.runs.run import Recorder

app = typer.Typer(
    help="The curiosity-driven agent: CAE training, curiosity runs (run, resume), sweeps and their "
    "reports, rerun views, figures, demo.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
)

ConfigOption = Annotated[
    str,
    typer.Option(
        "--config", "-c", help=f"A TOML config file, or a shipped preset: {', '.join(shipped_presets())}."
    ),
]
OutOption = Annotated[Path, typer.Option("--out", "-o", help="Run directory to create.")]
QuietOption = Annotated[bool, typer.Option("--quiet", "-q", help="No progress bars.")]
RerunOption = Annotated[
    str | None,
    typer.Option(
        "--rerun",
        help="Record the run in rerun: save:PATH.rrd (a file), spawn (a native viewer) or serve "
        "(gRPC + web viewer, for a headless machine). Default: no recording.",
    ),
]
ImageEveryOption = Annotated[
    int, typer.Option("--rerun-image-every", help="Iterations between images logged to rerun.")
]
JsonOption = Annotated[
    bool,
    typer.Option(
        "--json", help="Print the whole summary.json instead of the figures' paths and the short summary."
    ),
]


def _rerun_options(rerun: str | None, image_every: int) -> RerunOptions | None:
    """The checked ``--rerun`` destination (None: no recording), before any work starts."""
    if rerun is None:
        return None
    from agent.recording import RerunOptions
    from lettuce_mj.viewing.rerun_sink import parse_sink

    return RerunOptions(parse_sink(rerun), image_every)


def _live_recorder(options: RerunOptions | None) -> Recorder | None:
    """A run's live rerun recorder on ``options`` (rerun is imported only when asked for)."""
    if options is None:
        return None
    from agent.recording import run_recorder

    return partial(run_recorder, options)


def _print_version(value: bool) -> None:
    if value:
        typer.echo(f"lettuce-agent {__version__} (package lettuce-mj)")
        raise typer.Exit()


@app.callback()
def _root_options(
    version: Annotated[
        bool,
        typer.Option(
            "--version",
            help="Print the lettuce-agent version and exit.",
            callback=_print_version,
            is_eager=True,
        ),
    ] = False,
) -> None:
    pass


app.command("sweep")(sweep_command)
app.command("archive")(archive_command)
app.command("report")(report_command)


def _parse_set(assignments: list[str]) -> dict[str, Any]:
    overrides = {}
    for assignment in assignments:
        key, sep, value = assignment.partition("=")
        if not sep:
            raise ValueError(f"--set {assignment!r}; write KEY=VALUE, e.g. --set interest.gain=2.0")
        try:
            overrides[key.strip()] = tomllib.loads(f"v = {value}")["v"]
        except tomllib.TOMLDecodeError:
            overrides[key.strip()] = value  # a bare word: take it as a string
    return overrides


@app.command("train-cae")
def train_cae_command(
    out: Annotated[
        Path, typer.Option("--out", "-o", help="Folder for cae.pt, cae_summary.json, reconstruction.png.")
    ],
    dataset: Annotated[
        Path | None,
        typer.Option(
            help="Images with positions: an .npz (gray, positions_mm) or a Zarr scan folder. "
            "Default: render a grid over the default bed."
        ),
    ] = None,
    grid_spacing_mm: Annotated[
        float, typer.Option(help="Grid spacing when no --dataset is given.")
    ] = DataConfig.grid_spacing_mm,
    preset: Annotated[
        str,
        typer.Option(
            help="fast (light CPU preset) or paper (the paper's CAE). Default: paper with CUDA, fast without."
        ),
    ] = "",
    epochs: Annotated[int, typer.Option(help="Training epochs (paper: 50).")] = CAETrainConfig.epochs,
    batch_size: Annotated[
        int, typer.Option(help="Images per Adam step (paper: 16).")
    ] = CAETrainConfig.batch_size,
    lr: Annotated[float, typer.Option(help="Adam learning rate.")] = CAETrainConfig.lr,
    held_out: Annotated[
        float, typer.Option(help="Fraction of images held out for the reconstruction MSE.")
    ] = CAETrainConfig.held_out,
    seed: Annotated[
        int, typer.Option(help="Seed of the split, initial weights and shuffling.")
    ] = CAETrainConfig.seed,
    resume: Annotated[bool, typer.Option(help="Continue the cae.pt in --out (--epochs may grow).")] = True,
    quiet: QuietOption = False,
) -> None:
    """Train a CAE offline (Adam, MSE), checkpointing every epoch; write the held-out MSE and a figure."""
    from agent.networks.cae import default_preset, load_cae
    from agent.networks.cae_train import split, train_cae
    from agent.results.figures import cae_reconstruction_figure
    from agent.runs.config import RunConfig, SimulatorConfig
    from agent.runs.run_inputs import image_set, make_simulator

    config = CAETrainConfig(
        preset=preset or default_preset(),
        epochs=epochs,
        batch_size=batch_size,
        lr=lr,
        held_out=held_out,
        seed=seed,
    )
    run_config = RunConfig(data=DataConfig(images=str(dataset or ""), grid_spacing_mm=grid_spacing_mm))
    if dataset is not None:
        images = image_set(run_config, None, not quiet)
    else:
        sim = make_simulator(SimulatorConfig(kind="live"))
        try:
            images = image_set(run_config, sim, not quiet)
        finally:
            sim.close()
    summary = train_cae(images.gray, config, out, resume=resume, progress=not quiet)
    shown = split(len(images.gray), config.held_out, config.seed)[1][:8]
    cae_reconstruction_figure(load_cae(out / "cae.pt"), images.gray[shown], out / "reconstruction.png")
    typer.echo(
        f"held-out MSE {summary['held_out_mse']:.5f} on {summary['held_out_images']} images; "
        f"checkpoint {summary['checkpoint']}"
    )


@app.command("run")
def run_command(
    out: OutOption,
    config: ConfigOption = "paper",
    mem_size: Annotated[
        int | None, typer.Option(help="memory.mem_size: memory capacity in batches of 16.")
    ] = None,
    p_em: Annotated[
        float | None, typer.Option(help="memory.p_em: replacement probability, in [0, 1].")
    ] = None,
    seed: Annotated[int | None, typer.Option(help="The run's seed.")] = None,
    iterations: Annotated[int | None, typer.Option(help="Iterations of the loop.")] = None,
    cae: Annotated[
        Path | None,
        typer.Option(help="cae.checkpoint: a trained CAE (default: cached, trained on first use)."),
    ] = None,
    images: Annotated[
        Path | None,
        typer.Option(
            help="data.images: an image set with positions (.npz or Zarr scan) for goals and tests."
        ),
    ] = None,
    set_: Annotated[
        list[str] | None,
        typer.Option(
            "--set",
            help="Any config field, KEY=VALUE with a dotted key, e.g. --set interest.gain=2.0 (repeatable).",
        ),
    ] = None,
    quiet: QuietOption = False,
    rerun: RerunOption = None,
    rerun_image_every: ImageEveryOption = 10,
    whole_summary: JsonOption = False,
) -> None:
    """Start a curiosity run: writes config.toml, setup.npz, metrics.npz, checkpoint.pt,
    summary.json and figures/ (as `demo`), and prints the figures and a short summary."""
    from agent.runs.config import load_config
    from agent.runs.run import start_run

    recorder = _live_recorder(_rerun_options(rerun, rerun_image_every))
    overrides = _parse_set(set_ or [])
    for key, value in (
        ("memory.mem_size", mem_size),
        ("memory.p_em", p_em),
        ("seed", seed),
        ("iterations", iterations),
        ("cae.checkpoint", cae),
        ("data.images", images),
    ):
        if value is not None:
            overrides[key] = str(value) if isinstance(value, Path) else value
    with resume_advice_on_stop(out):
        start_run(load_config(config, overrides), out, progress=not quiet, recorder=recorder)
    _show_finished_run(out, whole_summary)


@app.command("resume")
def resume_command(
    run_dir: Annotated[Path, typer.Argument(help="A run directory made by `run`.")],
    quiet: QuietOption = False,
    rerun: RerunOption = None,
    rerun_image_every: ImageEveryOption = 10,
    whole_summary: JsonOption = False,
) -> None:
    """Continue a run that was stopped or killed, from its last checkpoint; same metrics as uninterrupted."""
    from agent.runs.run import resume_run

    recorder = _live_recorder(_rerun_options(rerun, rerun_image_every))
    with resume_advice_on_stop(run_dir):
        resume_run(run_dir, progress=not quiet, recorder=recorder)
    _show_finished_run(run_dir, whole_summary)


@app.command("view")
def view_command(
    run_dir: Annotated[Path, typer.Argument(help="A run directory made by `run` (finished or not).")],
    rerun: Annotated[
        str, typer.Option("--rerun", help="save:PATH.rrd (a file), spawn (a native viewer) or serve.")
    ] = "spawn",
    rerun_image_every: ImageEveryOption = 10,
    quiet: QuietOption = False,
) -> None:
    """Turn a run directory's logs into a rerun recording: the bed and gantry in 3D, explored
    positions, goals and hull, the series, and camera images re-rendered at the logged positions."""
    _record_from_logs(run_dir, _rerun_options(rerun, rerun_image_every), quiet)


def _record_from_logs(run_dir: Path, options: RerunOptions, quiet: bool) -> None:
    from agent.recording import APPLICATION_ID, check_run_dir, record_run_dir, run_dir_blueprint, run_identity
    from lettuce_mj.viewing.rerun_sink import open_recording

    check_run_dir(run_dir)
    identity = run_identity(run_dir)
    with open_recording(options.sink, APPLICATION_ID, run_dir_blueprint(run_dir), **identity) as recording:
        count = record_run_dir(recording, run_dir, options.image_every, progress=not quiet)
    typer.echo(f"rerun: {count} iterations of {run_dir} -> {options.sink}")


@app.command("figures")
def figures_command(run_dir: Annotated[Path, typer.Argument(help="A run directory made by `run`.")]) -> None:
    """Draw a run's figures into RUN_DIR/figures: explored positions, goal predictions, LP, MSE,
    the CAE's reconstruction of the goal images."""
    from agent.results.figures import run_figures

    for path in run_figures(run_dir):
        typer.echo(path)


@app.command("demo")
def demo_command(
    out: Annotated[Path, typer.Option("--out", "-o", help="Run directory.")] = Path("runs/demo"),
    config: ConfigOption = "demo",
    rerun: Annotated[
        str | None,
        typer.Option(
            "--rerun",
            help="Where the rerun recording goes: save:PATH.rrd, spawn or serve. "
            "Default: save:OUT/recording.rrd.",
        ),
    ] = None,
    rerun_image_every: ImageEveryOption = 10,
    quiet: QuietOption = False,
) -> None:
    """A whole headless curiosity run on the default bed with live rendering, then its figures
    and a rerun recording.

    Renders and caches the training images and trains a CAE on first use (cache:
    $LETTUCE_MJ_CACHE/agent or ~/.cache/lettuce-mj/agent). Run again, it resumes an
    unfinished demo, or only redraws the figures of a finished one, keeping its recording
    (rebuilt from the logs if it is missing or --rerun asks for another).
    """
    from agent.runs.config import load_config
    from agent.runs.run import resume_run, start_run

    out.mkdir(parents=True, exist_ok=True)
    own_recording = out / "recording.rrd"
    options = _rerun_options(rerun or f"save:{own_recording}", rerun_image_every)
    if not (out / run_files.CONFIG).exists():
        start_run(load_config(config), out, progress=not quiet, recorder=_live_recorder(options))
    elif not (out / run_files.SUMMARY).exists():
        resume_run(out, progress=not quiet)
        _record_from_logs(out, options, quiet)  # a live recording would miss the earlier part
    elif rerun is None and own_recording.exists():
        # written whole or not at all (lettuce_mj.viewing.rerun_sink): live, with the decoded
        # predictions and the simulator's time that the logs lack, or rebuilt after a resume
        typer.echo(
            f"{out} holds a finished demo; keeping its recording {own_recording} (delete it to "
            "rebuild it from the logs) and redrawing its figures"
        )
    else:
        typer.echo(f"{out} holds a finished demo; redrawing its figures and recording")
        _record_from_logs(out, options, quiet)
    _show_finished_run(out)


def _show_finished_run(run_dir: Path, whole_summary: bool = False) -> None:
    """How every run ends (``run``, ``resume``, ``demo``): the test MSE and R² of both models
    against the mean predictor and the mean goal error (``whole_summary``: summary.json
    instead), then its figures drawn into ``RUN_DIR/figures`` and, without ``whole_summary``,
    their paths. The numbers come first: a figure that fails to draw loses none of them."""
    from agent.results.figures import run_figures

    summary = json.loads((run_dir / run_files.SUMMARY).read_text())
    if whole_summary:
        typer.echo(json.dumps(summary, indent=2))
    else:
        _echo_short_summary(summary)
    paths = run_figures(run_dir)
    if not whole_summary:
        for path in paths:
            typer.echo(path)


def _echo_short_summary(summary: dict) -> None:
    for model in ("forward", "inverse"):
        typer.echo(
            f"{model} model: test MSE {summary[f'{model}_mse']['first']:.3g} -> "
            f"{summary[f'{model}_mse']['last']:.3g} (predicting the test mean: "
            f"{summary[f'{model}_mean_predictor_mse']:.3g}), R² {summary[f'{model}_r2']['last']:.2f}"
        )
    typer.echo(f"mean goal error {summary['mean_goal_error_mm']:.0f} mm")


def main() -> None:
    """Console entry point: user errors print one line and exit with status 2 (see lettuce_mj.cli.app)."""
    run_app(app)
