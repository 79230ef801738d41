"""A run's learned state at any logged step, replayed from its configuration and its log.

:func:`replay_run` rebuilds the run's explorer from ``config.json`` (a fresh filter with the
run's seed), then tells it the logged observations 1..N at the logged candidates, so that the
particles, the path and the visited candidates are those of step N. The filter's random draws
depend only on its seed and the observations (the planner has its own generator), so
replaying every step the checkpoint holds gives the checkpoint's particles exactly; the
replay checks that it does, which shows the log and the checkpoint belong together.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from spcoae_torch.errors import UserError
from spcoae_torch.exploration.config import RunConfig
from spcoae_torch.exploration.explorer import Decision, Explorer, PoseWarning
from spcoae_torch.exploration.run_store import RunFolder
from spcoae_torch.exploration.session import build_explorer, has_ground_truth
from spcoae_torch.observation import Observation
from spcoae_torch.records.evaluation import learning_scores


@dataclass
class Replayed:
    """A run replayed to ``step``.

    Attributes:
        explorer: the explorer after the logged steps 1..``step``.
        config: the run's configuration.
        step: N, the steps replayed.
        logged: the steps the log holds.
        checkpoint_step: the steps the checkpoint holds (those the replay was checked on).
        rows: the run's recorded rows of ``steps.csv`` up to ``step`` (from the checkpoint).
    """

    explorer: Explorer
    config: RunConfig
    step: int
    logged: int
    checkpoint_step: int
    rows: list[dict[str, Any]]

    def scores(self) -> dict[str, float] | None:
        """The ARIs of C and i (step by step and padded) at ``step``, recomputed from the
        replayed particles; ``None`` when the run has no ground truth."""
        if self.step == 0 or not has_ground_truth(self.config, self.explorer, self.rows):
            return None
        pf = self.explorer.filter
        return learning_scores(
            pf.model,
            pf.state,
            pf.weights(),
            self.explorer.given_candidates,
            self.explorer.env.place_of,
            [int(a) for a in self.explorer.history],
        )


def replay_run(run: str | Path, step: int | None = None) -> Replayed:
    """Replay the run in the folder ``run`` to ``step`` (default: every logged step).

    Raises:
        UserError: no run or no checkpoint in ``run``, a step outside 0..(steps logged), or
            a log that does not reproduce the checkpoint's particles.
    """
    folder = RunFolder(run)
    if not (folder.path / "config.json").is_file():
        raise UserError(f"{folder.path} holds no run (no config.json)")
    checkpoint = folder.load_checkpoint()
    if checkpoint is None:
        raise UserError(
            f"{folder.path} has no checkpoint.pt to check a replay against: the run stopped "
            "before its first checkpoint (resume it with spcoae explore --resume)"
        )
    config = RunConfig.from_dict(folder.config())
    log = folder.observations()
    saved = checkpoint["explorer"]
    saved_steps = int(saved["steps"])
    if step is None:
        step = len(log)
    if not 0 <= step <= len(log):
        where = "past the end" if step > len(log) else "before the start"
        raise UserError(
            f"step {step} is {where} of {folder.path}: it logged {len(log)} steps "
            f"(give --step 0..{len(log)})"
        )
    if len(log) < saved_steps:
        raise UserError(
            f"{folder.path / 'observations.jsonl'} holds {len(log)} observations but the "
            f"checkpoint {saved_steps}"
        )
    explorer = build_explorer(config)
    observations = [Observation(record["observation"]) for record in log]
    candidates = [int(record["candidate"]) for record in log]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PoseWarning)  # the run said so when it happened
        for a, observation in zip(candidates[:step], observations[:step], strict=True):
            explorer.tell(observation, _decision(explorer, a))
    if step == saved_steps:
        checked = explorer.filter
    else:  # a second, filter-only replay to the checkpoint's step
        checked = build_explorer(config, explorer.env).filter
        for observation in observations[:saved_steps]:
            checked.update(observation)
    _check(checked.state.tensors(), saved["filter"]["tensors"], folder.path, saved_steps)
    if step == saved_steps and explorer.history != [int(a) for a in saved["history"]]:
        raise UserError(f"{folder.path}: the logged candidates differ from the checkpoint's")
    rows = list(checkpoint.get("rows", []))[:step]
    return Replayed(explorer, config, step, len(log), saved_steps, rows)


def _decision(explorer: Explorer, a: int) -> Decision:
    """The logged decision to go to candidate ``a`` from where the robot is: its A* path and
    travel cost (no planner is run: the log says where the robot went)."""
    env = explorer.env
    here = explorer.state.position
    if not 0 <= a < env.n_candidates:
        raise UserError(f"the log names candidate {a}; the environment has {env.n_candidates}")
    cells = float(env.travel_costs(here)[a])
    return Decision(
        index=a,
        position=env.candidates[a].copy(),
        path=env.path(here, a),
        travel_cells=cells,
        travel_m=cells * env.map.resolution,
        utilities=torch.full((env.n_candidates,), float("nan")),
        information_gain=None,
        allowed=explorer.allowed(),
        seconds=0.0,
    )


def _check(
    replayed: dict[str, torch.Tensor], saved: dict[str, torch.Tensor], run: Path, step: int
) -> None:
    """Refuse a replay whose particles are not the checkpoint's, naming the first tensor."""
    for name in sorted(set(replayed) | set(saved)):
        a, b = replayed.get(name), saved.get(name)
        same = a is not None and b is not None and a.shape == b.shape
        if same:
            same = bool(torch.equal(a.cpu().to(b.dtype), b.cpu()))
        if not same:
            raise UserError(
                f"replaying {run / 'observations.jsonl'} does not give the particles of "
                f"{run / 'checkpoint.pt'} at step {step} ({name} differs): the log and the "
                "checkpoint do not belong together"
            )
