"""One exploration run from a configuration: build, explore, record, resume.

This is the glue the ``spcoae explore`` command and the experiment runners share: it composes
an environment, the paper's model, a particle filter, a planner and the explorer, and keeps
the run's folder (:class:`~spcoae_torch.exploration.run_store.RunFolder`) up to date at every step.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
import torch
from tqdm import tqdm

from spcoae_torch.engine import ParticleFilter, paper_model
from spcoae_torch.envs import EnvError, Environment, load_environment
from spcoae_torch.errors import UserError
from spcoae_torch.exploration.collectors import columns_of, default_collectors, measure
from spcoae_torch.exploration.config import RunConfig, configure
from spcoae_torch.exploration.explorer import Explorer, Step
from spcoae_torch.exploration.modalities import extra_components, teacher_sources
from spcoae_torch.exploration.monitor import TensorBoardMonitor, learned_figure
from spcoae_torch.exploration.run_store import RunFolder
from spcoae_torch.observation import Observation
from spcoae_torch.paths import set_data_root
from spcoae_torch.records.metrics import lsr, nms


def as_config(config: RunConfig | Mapping[str, Any] | None) -> RunConfig:
    """``config`` as a :class:`RunConfig`: itself, or built from the flags' short names
    (``{"particles": 300, "ig_form": "bayes"}``, :func:`configure`); ``None``: the defaults."""
    if config is None:
        return RunConfig()
    if isinstance(config, RunConfig):
        return config
    return configure(**config)


def load_run_environment(config: RunConfig) -> Environment:
    """The environment of ``config`` (with its data root, if it names one)."""
    if config.env.data_root is not None:
        set_data_root(config.env.data_root)
    return load_environment(
        config.env.name,
        mode=config.env.mode,
        spacing=config.env.spacing,
        clearance=config.env.clearance,
    )


def build_explorer(config: RunConfig, env: Environment | None = None) -> Explorer:
    """The explorer a configuration describes (environment loaded unless given)."""
    if env is None:
        env = load_run_environment(config)
    hyper = config.hyperparameters()
    model = paper_model(
        hyper,
        pseudo_length=config.model.pseudo_length,
        extra=extra_components(config.model.modalities),
    )
    pf = ParticleFilter(
        model,
        hyper.R,
        device=config.filter.device,
        seed=config.seed,
        resampling=config.filter.resampling,
        ess_threshold=config.filter.ess_threshold,
        dtype=torch.float64 if config.filter.device == "cpu" else torch.float32,
    )
    return Explorer(
        pf,
        config.planner.build(),
        env,
        revisits=config.revisits,
        stop_below=config.stop_below,
        patience=config.patience,
        seed=config.seed + 1,
    )


def restore_explorer(out: str | Path, env: Environment | None = None) -> Explorer:
    """The explorer of the run stored in ``out`` as of its last checkpoint (its
    ``config.json`` rebuilt, ``checkpoint.pt`` loaded), e.g. to look at a finished run.

    Raises:
        FileNotFoundError: the folder has no checkpoint.
    """
    folder = RunFolder(out)
    explorer = build_explorer(RunConfig.from_dict(folder.config()), env)
    checkpoint = folder.load_checkpoint()
    if checkpoint is None:
        raise FileNotFoundError(folder.path / "checkpoint.pt")
    explorer.load_state_dict(checkpoint["explorer"])
    return explorer


def total_steps(config: RunConfig, explorer: Explorer) -> int:
    """The run's length: ``steps``, or every candidate once (100 steps with revisits)."""
    if config.steps is not None:
        return config.steps
    return 100 if config.revisits else explorer.env.n_candidates


#: What the records say instead of scores when a run has no ground truth.
NO_GROUND_TRUTH = (
    "none: the map has no labels or a person answered, so no ARI, NMS or LSR is computed"
)


def has_ground_truth(
    config: RunConfig, explorer: Explorer, rows: list[dict[str, float]] | None = None
) -> bool:
    """Whether learning can be scored: the environment's places are a ground truth and the
    simulated teacher said their words at every step so far (``rows``; a person's answers are
    not scored, nor is a run a person answered in part)."""
    scored_so_far = all("ari_C" in r for r in rows or [])
    return explorer.env.ground_truth and config.teacher == "simulated" and scored_so_far


def summarise(
    rows: list[dict[str, float]], config: RunConfig, explorer: Explorer
) -> dict[str, Any]:
    """``summary.json``: the final metrics, NMS and LSR (when the run has a ground truth),
    travel and time per step."""
    last = rows[-1] if rows else {}
    steps = len(rows)
    seconds = [r["seconds_decision"] + r["seconds_update"] for r in rows]
    truth = has_ground_truth(config, explorer, rows)
    scores: dict[str, Any] = {}
    if truth:
        scores = {
            **{
                k: last.get(k, float("nan"))
                for k in ("ari_C", "ari_i", "ari_C_padded", "ari_i_padded")
            },
            "nms_C": nms([r["ari_C_padded"] for r in rows]),
            "nms_i": nms([r["ari_i_padded"] for r in rows]),
            "lsr_C": lsr([r["ari_C_padded"] for r in rows]),
            "lsr_i": lsr([r["ari_i_padded"] for r in rows]),
        }
    summary = {
        "steps": steps,
        **scores,
        "ground_truth": truth if truth else NO_GROUND_TRUTH,
        "travel_cells_per_step": explorer.state.travel_cells / steps if steps else 0.0,
        "travel_m_per_step": explorer.state.travel_m / steps if steps else 0.0,
        "travel_cells": explorer.state.travel_cells,
        "seconds_per_step": float(np.mean(seconds)) if seconds else 0.0,
        "planner": config.planner.name,
        "ig_form": getattr(config.planner.options, "form", None),
        "ig_sampler": getattr(config.planner.options, "sampler", None),
        "modalities": list(config.model.modalities),
        "seed": config.seed,
        "env": explorer.env.name,
        "candidates": explorer.env.n_candidates,
        "stopped_by_ig": explorer.should_stop(),
    }
    return summary


def explore(
    out: str | Path,
    config: RunConfig | Mapping[str, Any] | None = None,
    *,
    resume: bool = False,
    overwrite: bool = False,
    teacher: Callable[[Environment], Any] | None = None,
    env: Environment | None = None,
    progress: bool = True,
    tensorboard: bool = True,
    on_step: Callable[[Explorer, Step, dict[str, float]], None] | None = None,
    steps: int | None = None,
    switch_teacher: str | None = None,
) -> dict[str, Any]:
    """Run (or resume) an exploration into the folder ``out``; returns the summary.

    ``config`` is a :class:`RunConfig` (or the flags' short names, :func:`as_config`); on
    resume it is read from ``out`` and only ``steps`` (a longer run; also accepted as
    ``config={"steps": T}``) and ``switch_teacher``
    (``"simulated"`` or ``"prompt"``: who answers from now on, recorded in ``config.json``)
    may change. ``teacher`` makes the teacher from the environment (default: the
    configuration's ``teacher``: the ground-truth words with the values of its modalities, or
    a person at the prompt); ``on_step(explorer, step, row)`` is called after every step
    (replayed ones too) with its row of metrics.

    Every input is checked before anything is written: a run that cannot start leaves no
    folder behind. Every observation is logged before it is learned and a checkpoint is
    written every ``checkpoint_every`` steps. On resume, the checkpoint is loaded and the
    logged observations after it are replayed (the decisions are recomputed and checked
    against the log, so the teacher is never asked twice), which gives exactly the
    uninterrupted run.
    """
    folder = RunFolder(out)
    if resume:
        if config is not None:
            other = sorted(set(config) - {"steps"}) if isinstance(config, Mapping) else [config]
            if other:
                raise UserError(
                    f"a resumed run keeps its stored settings; only steps may change, not {other}"
                )
            steps = config.get("steps") if steps is None else steps
        config = RunConfig.from_dict(folder.config())
        changes: dict[str, Any] = {}
        if steps is not None:
            changes["steps"] = steps
        if switch_teacher is not None:
            changes["teacher"] = switch_teacher
        if changes:
            try:
                config = dataclasses.replace(config, **changes)
            except ValueError as error:
                raise UserError(str(error)) from None
    else:
        config = as_config(config)
        if steps is not None:
            config = dataclasses.replace(config, steps=steps)
    explorer = build_explorer(config, env)
    if teacher is not None:
        teacher = teacher(explorer.env)
    elif config.teacher == "prompt":
        from spcoae_torch.exploration.interactive import PromptTeacher

        teacher = PromptTeacher(explorer.env)
    else:
        try:
            teacher = explorer.env.teacher(include=teacher_sources(config.model.modalities))
        except EnvError as error:
            raise UserError(f"--modality: {error}") from None
    if resume:
        if changes:
            folder.write_json("config.json", config.to_dict())
    else:
        folder.create(config.to_dict(), overwrite=overwrite)
    rows: list[dict[str, float]] = []
    checkpoint = folder.load_checkpoint() if resume else None
    if checkpoint is not None:
        try:
            explorer.load_state_dict(checkpoint["explorer"])
            rows = list(checkpoint["rows"])
            if hasattr(teacher, "load_state_dict") and "teacher" in checkpoint:
                teacher.load_state_dict(checkpoint["teacher"])
        except (ValueError, KeyError) as error:
            raise UserError(
                f"{folder.path / 'checkpoint.pt'} does not fit this run: {error}"
            ) from None
    collectors = default_collectors(ground_truth=has_ground_truth(config, explorer, rows))
    log = folder.observations()
    if len(log) < explorer.state.steps:
        raise UserError(
            f"{folder.path / 'observations.jsonl'} holds {len(log)} observations "
            f"but the checkpoint {explorer.state.steps}"
        )
    folder.truncate_log(len(log))
    monitor = (
        TensorBoardMonitor(
            folder.path / "tensorboard", config.image_every, purge_step=explorer.state.steps + 1
        )
        if tensorboard
        else None
    )
    if monitor is not None and not has_ground_truth(config, explorer, rows):
        monitor.note("run/ground_truth", NO_GROUND_TRUTH)
    T = total_steps(config, explorer)
    bar = tqdm(
        total=T,
        initial=explorer.state.steps,
        disable=not progress,
        unit="step",
        desc=f"{config.planner.name} on {explorer.env.name}",
    )

    def save() -> None:
        state = {"explorer": explorer.state_dict(), "rows": rows}
        if hasattr(teacher, "state_dict"):
            state["teacher"] = teacher.state_dict()
        folder.save_checkpoint(state)

    def learn(decision, observation) -> None:
        step = explorer.tell(observation, decision)
        row = measure(explorer, step, collectors)
        rows.append(row)
        if monitor is not None:
            monitor.record(explorer, step, row)
        if on_step is not None:
            on_step(explorer, step, row)
        if step.number % config.checkpoint_every == 0:
            save()
        bar.update(1)
        if "ari_C_padded" in row:
            bar.set_postfix(
                ARI_C=f"{row['ari_C_padded']:.2f}", travel=f"{row['cumulative_m']:.0f}m"
            )
        else:
            bar.set_postfix(travel=f"{row['cumulative_m']:.0f}m")

    for record in log[explorer.state.steps :]:  # logged but not in the checkpoint: replay
        decision = explorer.ask()
        if decision.index != record["candidate"]:
            raise UserError(
                f"{folder.path / 'observations.jsonl'} step {record['step']} went "
                f"to candidate {record['candidate']} but the replay chose "
                f"{decision.index}: the log does not belong to this checkpoint"
            )
        if hasattr(teacher, "state_dict"):
            # A teacher with state (e.g. a deck of sentences) says the same again: advance it
            # so that the resumed run continues its draws exactly. A person is never re-asked.
            teacher.answer(decision.index)
        learn(decision, Observation(record["observation"]))
    while explorer.state.steps < T and not explorer.should_stop():
        if not explorer.allowed().any():
            break
        decision = explorer.ask()
        observation = teacher.answer(decision.index)
        try:
            explorer.filter.model.validate(observation)
        except ValueError as error:
            raise UserError(
                f"the answer at candidate {decision.index} was refused: {error}"
            ) from None
        record = {
            "step": explorer.state.steps + 1,
            "candidate": decision.index,
            "observation": dict(observation),
        }
        if getattr(teacher, "last_sentence", None) is not None:
            record["sentence"] = teacher.last_sentence
        folder.append_observation(record)
        learn(decision, observation)
    bar.close()
    save()
    summary = summarise(rows, config, explorer)
    folder.write_csv("steps.csv", rows, columns_of(collectors))
    folder.write_json("summary.json", summary)
    figure = learned_figure(
        explorer, f"{explorer.env.name}, {config.planner.name}, step {explorer.state.steps}"
    )
    figure.savefig(folder.path / "final.png", dpi=110)
    plt.close(figure)
    if monitor is not None:
        monitor.finish(
            {k: v for k, v in config.flat().items() if v is not None},
            {k: v for k, v in summary.items() if isinstance(v, int | float)},
        )
    return summary
