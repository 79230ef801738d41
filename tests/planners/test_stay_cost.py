"""A stay priced as a move (``price_stays``): with revisits, ``ig-cost`` leaves its first
candidate, as Experiment II needs; without revisits nothing changes.

docs/results/experiment2.md: with revisits, ``ig-cost`` stayed on its first candidate for all
100 steps, because the robot's own candidate costs 0 cells and every IG in the first steps is
below ``η`` times the nearest move (all particles agree after one observation, so the IG is 0
to rounding everywhere; hearing the same sentence again keeps it so).
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from spcoae_torch.engine import ParticleFilter
from spcoae_torch.engine.factory import paper_model
from spcoae_torch.envs import load_environment
from spcoae_torch.exploration.explorer import Explorer
from spcoae_torch.planners.registry import make_planner
from spcoae_torch.planners.travel_cost import price_stays

INF = np.inf


@pytest.mark.parametrize(
    "costs, priced",
    [
        ([0.0, 16.0, 32.0, INF], [17.0, 16.0, 32.0, INF]),  # the stay: the cheapest move + 1
        ([40.0, 0.0, 0.0, 16.5], [40.0, 17.5, 17.5, 16.5]),  # two candidates on the robot's cell
        ([5.0, 16.0], [5.0, 16.0]),  # no stay: as they were
        ([0.0, INF, INF], [0.0, INF, INF]),  # no move possible: as they were
        ([0.0], [0.0]),
    ],
)
def test_price_stays(costs, priced):
    np.testing.assert_array_equal(price_stays(np.array(costs)), np.array(priced))


@pytest.fixture(scope="module")
def flat():
    return load_environment("flat6", mode="grid")


def explorer(env, revisits):
    pf = ParticleFilter(paper_model(), 50, seed=0)
    return Explorer(pf, make_planner("ig-cost", form="bayes"), env, revisits=revisits, seed=1)


def test_with_revisits_ig_cost_leaves_its_first_candidate(flat):
    robot = explorer(flat, revisits=True)
    teacher = flat.teacher()
    steps = robot.run(teacher, steps=12)
    visited = [s.decision.index for s in steps]
    # It leaves its first candidate, which it never did before stays were priced. Here every
    # IG is 0 to rounding (all particles agree after the first observation; the same word is
    # heard again), rounding ties (planners.base.TIE_TOLERANCE), and the utility is the travel
    # cost alone: the robot goes back and forth between the two nearest candidates (1, 0, ...).
    assert visited[0] != visited[1] and len(set(visited)) >= 2, visited
    # The travel recorded is the true A* length (a stay would add 0 cells, not the price).
    assert robot.state.travel_cells == pytest.approx(sum(s.decision.travel_cells for s in steps))
    assert all(s.decision.travel_cells == flat.travel_costs(p)[s.decision.index]
               for s, p in zip(steps, [flat.start] + [flat.candidates[i] for i in visited[:-1]],
                               strict=True))  # fmt: skip


def test_unpriced_the_stay_wins_the_same_decision(flat):
    # The same state and costs as the robot's second decision, scored with the raw costs: the
    # stay (0 cells) is the argmax, which is what kept the robot in place before.
    robot = explorer(flat, revisits=True)
    robot.run(flat.teacher(), steps=1)
    here = robot.history[-1]
    raw = flat.travel_costs(robot.state.position)
    pf = robot.filter
    for costs, stays in ((raw, True), (price_stays(raw), False)):
        scores = robot.planner.score(
            pf.model, pf.state, robot.given_candidates, weights=pf.weights(),
            generator=torch.Generator().manual_seed(0),
            travel_cost=torch.as_tensor(costs, dtype=pf.dtype),
        )  # fmt: skip
        assert (robot.planner.select(scores.utilities) == here) is stays


def test_without_revisits_the_costs_are_the_a_star_lengths(flat):
    # Experiment I: visited candidates cannot be chosen, and the first decision (the start is
    # a candidate) is scored with the raw costs, so its trajectories are as before.
    robot = explorer(flat, revisits=False)
    decision = robot.ask()
    pf = robot.filter
    raw = robot.planner.score(
        pf.model, pf.state, robot.given_candidates, weights=pf.weights(),
        generator=torch.Generator().manual_seed(1),  # the explorer's generator (seed=1)
        travel_cost=torch.as_tensor(flat.travel_costs(flat.start), dtype=pf.dtype),
    )  # fmt: skip
    assert decision.index == robot.planner.select(raw.utilities)
