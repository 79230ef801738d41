"""One exploration run from a configuration: build, explore, record, resume.

This is the glue the ``spcoae explore`` command and the experiment runners share: it composes
an environment, the paper's model, a particle filter, a planner and the explorer, and keeps
the run's folder (:class:`~spcoae_torch.exploration.run_store.RunFolder`) up to date at every step.
"""

from __future__ import annotations

import contextlib
import dataclasses
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
from tqdm import tqdm

from spcoae_torch.engine import ParticleFilter, paper_model
from spcoae_torch.envs import EnvError, Environment, load_environment
from spcoae_torch.errors import UserError
from spcoae_torch.exploration.collectors import columns_of, default_collectors, measure
from spcoae_torch.exploration.config import RunConfig, configure
from spcoae_torch.exploration.explorer import Explorer, Step
from spcoae_torch.exploration.interactive import PromptTeacher, QuitRequested
from spcoae_torch.exploration.learned import write_run_concepts
from spcoae_torch.exploration.modalities import extra_components, teacher_sources
from spcoae_torch.exploration.monitor import TensorBoardMonitor, learned_figure
from spcoae_torch.exploration.run_files import LogError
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
        dtype=config.filter.torch_dtype(),
        rejuvenate=config.filter.rejuvenate,
        rejuvenate_window=config.filter.rejuvenate_window,
        rejuvenate_every=config.filter.rejuvenate_every,
        rejuvenate_split_merge=config.filter.rejuvenate_split_merge,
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
    folder behind. One process at a time writes to a folder: it holds the folder's lock
    (:meth:`RunFolder.lock`) from before its first read of the run until it returns or
    raises; a second process is refused (``RunLocked``, naming the holder's pid). Every
    observation is logged before it is learned and a checkpoint is written every
    ``checkpoint_every`` steps. On resume, the checkpoint is loaded and the logged
    observations after it are replayed (validated as fresh ones; the decisions are
    recomputed and checked against the log, so the teacher is never asked twice), which
    gives exactly the uninterrupted run.

    Raises:
        QuitRequested: the teacher (a person typing ``quit``) stopped the run; it has been
            checkpointed where it stopped (the exception says where) and resumes exactly.
    """
    folder = RunFolder(out)
    lock = None
    try:
        if resume:
            stored = folder.config(resuming=True)  # no folder, no run: nothing to lock
            lock = folder.lock()
            config, changes = _resumed_config(stored, config, steps, switch_teacher)
        else:
            config = as_config(config)
            if steps is not None:
                config = dataclasses.replace(config, steps=steps)
        explorer = build_explorer(config, env)
        teacher = _make_teacher(config, explorer, teacher)
        if resume:
            if changes:
                folder.write_json("config.json", config.to_dict())
        else:
            lock = _create(folder, config, overwrite)
        return _run(folder, config, explorer, teacher, resume, progress, tensorboard, on_step)
    finally:
        if lock is not None:
            lock.release()


def _resumed_config(
    stored: Mapping[str, Any],
    config: RunConfig | Mapping[str, Any] | None,
    steps: int | None,
    switch_teacher: str | None,
) -> tuple[RunConfig, dict[str, Any]]:
    """The stored configuration with the changes a resume may make (and those changes)."""
    if config is not None:
        other = sorted(set(config) - {"steps"}) if isinstance(config, Mapping) else [config]
        if other:
            raise UserError(
                f"a resumed run keeps its stored settings; only steps may change, not {other}"
            )
        steps = config.get("steps") if steps is None else steps
    config = RunConfig.from_dict(stored)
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
    return config, changes


def _make_teacher(
    config: RunConfig, explorer: Explorer, make: Callable[[Environment], Any] | None
) -> Any:
    """The run's teacher: made by ``make``, a person at the prompt, or the simulated one."""
    if make is not None:
        return make(explorer.env)
    if config.teacher == "prompt":
        return PromptTeacher(explorer.env)
    try:
        return explorer.env.teacher(include=teacher_sources(config.model.modalities))
    except EnvError as error:
        raise UserError(f"--modality: {error}") from None


def _create(folder: RunFolder, config: RunConfig, overwrite: bool) -> Any:
    """Lock the folder (made now if need be) and start a new run in it; returns the lock. A
    refusal (the folder is in use, or holds another run) leaves no folder it made behind."""
    made = not folder.path.exists()
    folder.path.mkdir(parents=True, exist_ok=True)
    lock = None
    try:
        lock = folder.lock()
        folder.create(config.to_dict(), overwrite=overwrite)
    except BaseException:
        if lock is not None:
            lock.release()
        if made:
            with contextlib.suppress(OSError):
                folder.path.rmdir()  # only if still empty
        raise
    return lock


def _replayed(record: Mapping[str, Any], number: int, path: Path, model: Any) -> Observation:
    """The logged observation of line ``number``, validated as a fresh one would be."""
    try:
        observation = Observation(record["observation"])
        model.validate(observation)
    except (TypeError, ValueError) as error:
        raise LogError(
            f"{path}, line {number} (step {record['step']}): the logged observation is "
            f"refused by the model: {error}; correct or delete that line (and those after "
            "it) to resume"
        ) from None
    return observation


def _run(
    folder: RunFolder,
    config: RunConfig,
    explorer: Explorer,
    teacher: Any,
    resume: bool,
    progress: bool,
    tensorboard: bool,
    on_step: Callable[[Explorer, Step, dict[str, float]], None] | None,
) -> dict[str, Any]:
    """The run itself, in a folder this process has locked (see :func:`explore`)."""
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
    log_path = folder.path / "observations.jsonl"
    if len(log) < explorer.state.steps:
        raise UserError(
            f"{log_path} holds {len(log)} observations but the checkpoint "
            f"{explorer.state.steps}: restore the log, or delete checkpoint.pt to resume from "
            f"the log's {len(log)} (the later steps are taken again)"
        )
    replay = [
        (record, _replayed(record, number, log_path, explorer.filter.model))
        for number, record in enumerate(log[explorer.state.steps :], explorer.state.steps + 1)
    ]  # every logged observation checked before the first is learned again
    folder.truncate_log(len(log))
    monitor = (
        TensorBoardMonitor(
            folder.path / "tensorboard", config.image_every, purge_step=explorer.state.steps + 1
        )
        if tensorboard
        else None
    )
    try:
        return _steps(
            folder, config, explorer, teacher, replay, rows, collectors, monitor, progress, on_step
        )
    finally:
        if monitor is not None:
            monitor.writer.close()  # again after finish(): nothing


def _steps(
    folder: RunFolder,
    config: RunConfig,
    explorer: Explorer,
    teacher: Any,
    replay: list[tuple[Mapping[str, Any], Observation]],
    rows: list[dict[str, float]],
    collectors: Any,
    monitor: TensorBoardMonitor | None,
    progress: bool,
    on_step: Callable[[Explorer, Step, dict[str, float]], None] | None,
) -> dict[str, Any]:
    """Replay the logged steps after the checkpoint, then explore to the end."""
    if monitor is not None and not has_ground_truth(config, explorer, rows):
        monitor.note("run/ground_truth", NO_GROUND_TRUTH)
    T = total_steps(config, explorer)
    person = getattr(teacher, "interactive", False)
    bar = tqdm(
        total=T,
        initial=explorer.state.steps,
        disable=not progress or person,  # a bar would write into the person's prompt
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

    log_path = folder.path / "observations.jsonl"
    for record, observation in replay:  # logged but not in the checkpoint: replay
        decision = explorer.ask()
        if decision.index != record["candidate"]:
            raise UserError(
                f"{log_path} step {record['step']} went "
                f"to candidate {record['candidate']} but the replay chose "
                f"{decision.index}: the log does not belong to this checkpoint"
            )
        if hasattr(teacher, "state_dict"):
            # A teacher with state (e.g. a deck of sentences) says the same again: advance it
            # so that the resumed run continues its draws exactly. A person is never re-asked.
            teacher.answer(decision.index)
        learn(decision, observation)
    while explorer.state.steps < T and not explorer.should_stop():
        if not explorer.allowed().any():
            break
        before = explorer.generator.get_state()
        decision = explorer.ask()
        if person:
            teacher.progress = (explorer.state.steps + 1, T)
        try:
            observation = teacher.answer(decision.index)
        except QuitRequested as stop:
            # Stopped before this step: the checkpoint is the state before its decision (the
            # decision's random draws undone), so the resumed run takes it again, exactly.
            bar.close()
            explorer.generator.set_state(before)
            save()
            stop.out, stop.steps, stop.total = folder.path, explorer.state.steps, T
            raise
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
        if getattr(teacher, "last_answer", None) is not None:
            record["answer"] = teacher.last_answer
        folder.append_observation(record)
        learn(decision, observation)
    bar.close()
    save()
    summary = summarise(rows, config, explorer)
    folder.write_csv("steps.csv", rows, columns_of(collectors))
    folder.write_json("summary.json", summary)
    write_run_concepts(folder.path, explorer, config)  # concepts.yaml: docs/concept_map.md
    figure = learned_figure(
        explorer, f"{explorer.env.name}, {config.planner.name}, step {explorer.state.steps}"
    )
    figure.savefig(folder.path / "final.png", dpi=110)
    plt.close(figure)
    if monitor is not None:
        monitor.finish(
            {k: v for k, v in config.flat().items() if v is not None},
            {k: v for k, v in summary.items() if isinstance(v, int | float)},
            explorer,  # the last step's picture and PMI words
        )
    return summary
