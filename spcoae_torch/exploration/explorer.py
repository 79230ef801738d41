"""The active-exploration loop (Algorithm 2's outer loop) with an ask/tell pair.

``ask()`` scores the allowed candidates with the planner from the robot's position and returns
the next destination with its A* path; ``tell(observation)`` learns the answer heard there
(Algorithm 1), moves the robot and marks the candidate visited; ``run(teacher, steps)`` drives
both. A robot's own code uses ask/tell; experiments and the CLI use run.

The loop never names a modality: the candidates reach the planner as the environment's
positions under the name of the model's position component (``given``).
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from torch import Tensor

from spcoae_torch import threads
from spcoae_torch.engine import ParticleFilter, StepResult
from spcoae_torch.envs import Environment
from spcoae_torch.envs.travel import snap_to_free
from spcoae_torch.planners.travel_cost import price_stays


class ExplorationOver(Exception):
    """Raised by :meth:`Explorer.ask` when no allowed candidate is left."""


class PoseWarning(UserWarning):
    """The position a robot reported was off the free space and was snapped to it."""


@dataclass(frozen=True)
class Decision:
    """The next destination.

    Attributes:
        index: the candidate chosen (into ``env.candidates``).
        position: ``[2]`` its coordinates (metres).
        path: ``[P, 2]`` the A* path from the robot to it (world points).
        travel_cells / travel_m: the path length in cells (the paper's unit) and metres.
        utilities: ``[A]`` the planner's utility of every candidate (−inf where not allowed).
        information_gain: ``[A]`` the planner's IG before any travel cost, when it has one.
        allowed: ``[A]`` bool, the candidates that could be chosen.
        seconds: the time the decision took.
    """

    index: int
    position: np.ndarray
    path: np.ndarray
    travel_cells: float
    travel_m: float
    utilities: Tensor
    information_gain: Tensor | None
    allowed: np.ndarray
    seconds: float

    @property
    def max_information_gain(self) -> float | None:
        """The largest IG over the allowed candidates (``None`` without IG)."""
        if self.information_gain is None:
            return None
        return float(self.information_gain[torch.as_tensor(self.allowed)].max())


@dataclass(frozen=True)
class Step:
    """One completed step: the decision, the observation and what the update did
    (``update``: the filter's log-evidence increment and ESS before resampling)."""

    number: int
    decision: Decision
    observation: Mapping[str, Any]
    seconds_update: float
    update: StepResult


@dataclass
class ExplorerState:
    """What the loop keeps beside the filter (all of it is checkpointed)."""

    position: np.ndarray
    visited: np.ndarray
    steps: int = 0
    travel_cells: float = 0.0
    travel_m: float = 0.0
    low_ig_streak: int = 0
    path: list[list[float]] = field(default_factory=list)
    history: list[int] = field(default_factory=list)  # the candidate of each observation


class Explorer:
    """A robot exploring ``env`` with ``planner``, learning with ``filter``.

    Args:
        filter: the particle filter (online learning).
        planner: a :class:`~spcoae_torch.planners.base.Planner` (see
            :func:`~spcoae_torch.planners.make_planner`).
        env: the environment (map, candidates, travel costs).
        revisits: allow choosing a visited candidate again (Experiment II) or not (I); with
            revisits a stay is priced as the cheapest move (:func:`price_stays`).
        stop_below: stop once the largest IG stays below this for ``patience`` steps.
        given: the name of the model component that the candidates' positions feed.
        seed: seeds the planner's generator (pseudo-observations, random choices).
    """

    def __init__(
        self,
        filter: ParticleFilter,
        planner: Any,
        env: Environment,
        *,
        revisits: bool = False,
        stop_below: float | None = None,
        patience: int = 3,
        given: str = "position",
        seed: int = 0,
    ) -> None:
        if patience < 1:
            raise ValueError(f"patience must be >= 1, got {patience}")
        filter.model.component(given)  # raises if the model has no such component
        self.filter, self.planner, self.env = filter, planner, env
        self.revisits, self.stop_below, self.patience, self.given = (
            revisits,
            stop_below,
            patience,
            given,
        )
        self.generator = torch.Generator(device=filter.device).manual_seed(seed)
        self.state = ExplorerState(
            position=np.asarray(env.start, dtype=float).copy(),
            visited=np.zeros(env.n_candidates, dtype=bool),
            path=[list(map(float, env.start))],
        )
        self._candidates = torch.as_tensor(env.candidates, device=filter.device, dtype=filter.dtype)
        self._pending: Decision | None = None

    @property
    def given_candidates(self) -> dict[str, Tensor]:
        """The candidates as the planner sees them: ``{given: [A, 2]}``."""
        return {self.given: self._candidates}

    @property
    def history(self) -> list[int]:
        """The candidate of every observation learned so far, in order."""
        return self.state.history

    # -- the loop --------------------------------------------------------------------------------
    def allowed(self) -> np.ndarray:
        """``[A]`` bool: the candidates the robot may choose now."""
        if self.revisits:
            return np.ones(self.env.n_candidates, dtype=bool)
        return ~self.state.visited

    def should_stop(self) -> bool:
        """The IG stopping rule: the largest IG stayed below ``stop_below`` ``patience`` times."""
        return self.stop_below is not None and self.state.low_ig_streak >= self.patience

    def ask(self) -> Decision:
        """Choose the next destination (raises :class:`ExplorationOver` when none is left)."""
        allowed = self.allowed()
        if not allowed.any():
            raise ExplorationOver("every candidate has been visited")
        threads.apply()
        start = time.perf_counter()
        costs = self.env.travel_costs(self.state.position)
        pf = self.filter
        scores = self.planner.score(
            pf.model,
            pf.state,
            self.given_candidates,
            weights=pf.weights(),
            generator=self.generator,
            travel_cost=torch.as_tensor(
                price_stays(costs) if self.revisits else costs, device=pf.device, dtype=pf.dtype
            ),
            visited=torch.as_tensor(self.state.visited, device=pf.device),
        )
        utilities = scores.utilities
        mask = torch.as_tensor(allowed, device=utilities.device)
        unvisited = torch.as_tensor(~self.state.visited, device=utilities.device)
        index = self.planner.select(utilities, mask, prefer=unvisited)
        decision = Decision(
            index=index,
            position=self.env.candidates[index].copy(),
            path=self.env.path(self.state.position, index),
            travel_cells=float(costs[index]),
            travel_m=float(costs[index] * self.env.map.resolution),
            utilities=torch.where(mask, utilities, torch.full_like(utilities, -torch.inf)),
            information_gain=scores.information_gain,
            allowed=allowed,
            seconds=time.perf_counter() - start,
        )
        self._pending = decision
        return decision

    def tell(self, observation: Mapping[str, Any], decision: Decision | None = None) -> Step:
        """Learn ``observation`` heard at ``decision`` (default: the last :meth:`ask`).

        The robot's pose is then the position it reports in the observation (under the
        ``given`` component's name; a real robot stops short or is pushed aside), snapped to
        the nearest free cell with a :class:`PoseWarning` when it is off the free space; the
        next decision's travel costs start there. Without a reported position the robot is
        at the destination. Bad input raises ``ValueError`` and changes nothing (the robot
        has not moved).
        """
        decision = decision or self._pending
        if decision is None:
            raise ValueError("tell() needs a decision: call ask() first")
        pose = self._reported_pose(observation, decision)
        threads.apply()
        start = time.perf_counter()
        update = self.filter.update(observation)
        seconds = time.perf_counter() - start
        s = self.state
        s.steps += 1
        s.visited[decision.index] = True
        s.history.append(decision.index)
        s.travel_cells += decision.travel_cells
        s.travel_m += decision.travel_m
        s.position = pose
        s.path.extend(decision.path[1:].tolist())
        best = decision.max_information_gain
        if self.stop_below is not None and best is not None:
            s.low_ig_streak = s.low_ig_streak + 1 if best < self.stop_below else 0
        self._pending = None
        return Step(s.steps, decision, observation, seconds, update)

    def _reported_pose(self, observation: Mapping[str, Any], decision: Decision) -> np.ndarray:
        """Where the robot is after ``decision``: the reported position, on free space."""
        reported = observation.get(self.given) if isinstance(observation, Mapping) else None
        if reported is None:
            return decision.position.copy()
        try:
            xy = np.asarray(reported, dtype=np.float64).reshape(2)
        except (TypeError, ValueError) as error:
            raise ValueError(
                f"{self.given}: the reported position {reported!r} is not a 2-D point"
            ) from error
        if not np.isfinite(xy).all():
            raise ValueError(f"{self.given}: the reported position {reported!r} is not finite")
        if bool(self.env.map.is_free(xy[None])[0]):
            return xy
        snapped, moved = snap_to_free(self.env.map, xy[None])
        if moved[0]:
            warnings.warn(
                f"the reported position ({xy[0]:.2f}, {xy[1]:.2f}) is off the free space: the "
                f"robot is taken to be at the nearest free cell ({snapped[0, 0]:.2f}, "
                f"{snapped[0, 1]:.2f})",
                PoseWarning,
                stacklevel=3,
            )
        return snapped[0].copy()

    def run(
        self,
        teacher: Any,
        steps: int,
        on_step: Callable[[Step], None] | None = None,
    ) -> list[Step]:
        """Ask, go, hear ``teacher.answer(a)``, tell, for ``steps`` steps or until it stops."""
        if steps < 1:
            raise ValueError(f"steps must be >= 1, got {steps}")
        done: list[Step] = []
        while self.state.steps < steps and not self.should_stop():
            try:
                decision = self.ask()
            except ExplorationOver:
                break
            step = self.tell(teacher.answer(decision.index), decision)
            done.append(step)
            if on_step is not None:
                on_step(step)
        return done

    # -- checkpoints -----------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        s = self.state
        return {
            "filter": self.filter.state_dict(),
            "generator": self.generator.get_state(),
            "position": s.position.tolist(),
            "visited": s.visited.tolist(),
            "steps": s.steps,
            "travel_cells": s.travel_cells,
            "travel_m": s.travel_m,
            "low_ig_streak": s.low_ig_streak,
            "path": list(s.path),
            "history": list(s.history),
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        try:
            visited = np.asarray(state["visited"], dtype=bool)
            if visited.shape != (self.env.n_candidates,):
                raise ValueError(
                    f"checkpoint has {visited.shape[0]} candidates, the environment "
                    f"{self.env.n_candidates}"
                )
            new = ExplorerState(
                position=np.asarray(state["position"], dtype=float),
                visited=visited,
                steps=int(state["steps"]),
                travel_cells=float(state["travel_cells"]),
                travel_m=float(state["travel_m"]),
                low_ig_streak=int(state["low_ig_streak"]),
                path=[list(p) for p in state["path"]],
                history=[int(a) for a in state["history"]],
            )
            generator_state = state["generator"]
            filter_state = state["filter"]
        except (KeyError, TypeError) as error:
            raise ValueError(f"not an explorer checkpoint: {error!r}") from error
        self.filter.load_state_dict(filter_state)
        self.generator.set_state(generator_state)
        self.state = new
        self._pending = None
