"""``replay train-legs RECORDINGS... [--suite paper|hard] -o MODEL.npz``: train P(leg)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from replay.cli.common import handle_errors
from replay.errors import ConfigError


def register(app: typer.Typer) -> None:
    @app.command("train-legs")
    @handle_errors
    def train_legs_cmd(
        recordings: Annotated[list[Path] | None, typer.Argument(
            help="Recordings to learn from: simulator recordings (labelled from the re-simulated "
                 "feet and shins), recordings with truth, or with legs false_positive/ok "
                 "annotations.")] = None,
        out: Annotated[Path, typer.Option("--out", "-o", help="The model to write (.npz; its "
                                                               "manifest .json goes beside it).")
                       ] = Path("legs_model.npz"),
        suite: Annotated[list[str] | None, typer.Option(
            "--suite", help="Also simulate a suite (paper: its trousers runs; hard: every case); "
                            "repeatable.")] = None,
        runs: Annotated[int, typer.Option("--runs", min=1, help="Runs per suite scenario.")] = 1,
        seed: Annotated[int, typer.Option("--seed", help="First suite seed, and the forest's.")
                        ] = 0,
        duration_s: Annotated[float | None, typer.Option(
            "--duration-s", min=0.1, help="Cut every simulated scenario short (seconds).")] = None,
        trees: Annotated[int, typer.Option("--trees", min=1, help="Number of trees.")] = 20,
        max_depth: Annotated[int, typer.Option("--max-depth", min=1, help="Tree depth limit.")
                             ] = 12,
        holdout: Annotated[float, typer.Option(
            "--holdout", min=0.0, max=0.9, help="Share of each source's last frames held back "
                                                "for precision and recall.")] = 0.2,
        config: Annotated[Path | None, typer.Option(
            "--config", help="TOML config: its [legs] clustering and [frames] apply.")] = None,
        set_: Annotated[list[str] | None, typer.Option("--set", help="Override a config field."
                                                       )] = None,
    ) -> None:
        """Train the legs tracker's random forest P(leg) and write it with its manifest."""
        from rich.console import Console

        from replay.config import load_config
        from replay.legs_train import (
            ForestParams,
            Samples,
            recording_samples,
            sim_samples,
            train,
            write_model,
        )

        cfg = load_config(config, set_ or [])
        legs_cfg = cfg.tracker("legs")
        if out.suffix != ".npz":
            raise ConfigError("the model must be written as a .npz file", path=out)
        if not recordings and not suite:
            raise ConfigError("give recordings to learn from, --suite paper|hard, or both")
        console = Console(stderr=True)
        samples: list[Samples] = []
        for path in recordings or []:
            s = recording_samples(path, legs_cfg, cfg.frames)
            console.print(f"{path}: {s.frames} frames, {len(s.y)} clusters, "
                          f"{int(s.y.sum())} legs ({s.how})")
            samples.append(s)
        for name in suite or []:
            for sc in _suite_scenarios(name, runs, seed):
                s = sim_samples(sc, legs_cfg, duration_s=duration_s)
                console.print(f"{sc.name}: {s.frames} frames, {len(s.y)} clusters, "
                              f"{int(s.y.sum())} legs (simulator)")
                samples.append(s)
        params = ForestParams(n_estimators=trees, max_depth=max_depth, seed=seed,
                              holdout=holdout)
        rf, evaluation = train(samples, params)
        manifest = write_model(out, rf, samples, params, evaluation)
        held = evaluation.get("held_back")
        if held is not None:
            typer.echo(f"held back: precision {held['precision']:.3f}, recall "
                       f"{held['recall']:.3f} at P(leg) >= 0.5 "
                       f"({evaluation['test_clusters']} clusters, "
                       f"{evaluation['test_legs']} legs)")
        typer.echo(f"wrote {out} and {manifest}")

    del train_legs_cmd


def _suite_scenarios(name: str, runs: int, seed: int) -> list[Any]:
    from replay.sim.scenario import Clothing
    from replay.sim.suites import Suite, suite

    if name not in {s.value for s in Suite}:
        raise ConfigError(f"--suite {name!r} is not one of paper, hard")
    # the skirt hides the legs: it teaches the forest nothing about legs
    return [sc for sc in suite(name, runs=runs, seed=seed)
            if sc.target.clothing is not Clothing.SKIRT]
