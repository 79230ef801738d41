"""``farthest`` (planners/farthest.py): farthest-first traversal by A* cells.

A toy layout: six candidates on a corridor whose travel costs are the path lengths along it
(plus a side room), the robot at the last candidate it visited. The order the planner picks
must be the farthest-first traversal computed here by brute force from the whole distance
matrix: next = argmax over the unvisited of the minimum distance to the start and every
visited candidate (ties to the first index, as ``select``). Then the same through the real
explorer on a generated home, against the environment's own A* costs between candidates.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from spcoae_torch.engine import ParticleFilter
from spcoae_torch.engine.factory import paper_model
from spcoae_torch.envs import load_environment
from spcoae_torch.exploration.explorer import Explorer
from spcoae_torch.planners import make_planner
from spcoae_torch.planners.farthest import Farthest
from spcoae_torch.planners.travel_cost import price_stays

#: A corridor at x = 0, 2, 5, 9, 10 and a side room 4 cells off x = 5; the start at x = 3.
CORRIDOR = np.array([0.0, 2.0, 5.0, 9.0, 10.0, 5.0])
SIDE = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 4.0])
START = 3.0


def distance(x: float, side: float, b: int) -> float:
    return abs(x - CORRIDOR[b]) + side + SIDE[b]


def brute_force_order(n: int) -> list[int]:
    """Farthest-first from the start over the full distance matrix."""
    places = [(START, 0.0)]
    order: list[int] = []
    for _ in range(n):
        best, pick = -1.0, -1
        for b in range(len(CORRIDOR)):
            if b in order:
                continue
            gap = min(distance(x, s, b) for x, s in places)
            if gap > best:
                best, pick = gap, b
        order.append(pick)
        places.append((CORRIDOR[pick], SIDE[pick]))
    return order


@pytest.mark.parametrize("revisits", [False, True])
def test_the_order_is_a_farthest_first_traversal(revisits):
    """Without revisits the visited candidates are not allowed. With revisits every candidate
    is, and the explorer gives every planner ``price_stays(costs)``: the robot's own candidate
    costs the cheapest move plus one, not 0; the traversal must not change (before the fix it
    stayed on one candidate)."""
    model = paper_model()
    state = ParticleFilter(model, 2, seed=0).state
    xy = torch.as_tensor(np.c_[CORRIDOR, SIDE])
    planner = Farthest()
    visited = torch.zeros(len(CORRIDOR), dtype=torch.bool)
    here, order = (START, 0.0), []
    for _ in range(len(CORRIDOR)):
        raw = np.array([distance(*here, b) for b in range(len(CORRIDOR))])
        cost = torch.as_tensor(price_stays(raw) if revisits else raw)
        scores = planner.score(model, state, {"position": xy}, travel_cost=cost, visited=visited)
        assert scores.information_gain is None
        pick = planner.select(scores.utilities, None if revisits else ~visited)
        order.append(pick)
        visited = visited.clone()
        visited[pick] = True
        here = (CORRIDOR[pick], SIDE[pick])
    assert order == brute_force_order(len(CORRIDOR))
    assert order[:3] == [4, 5, 0]  # the far end, the side room (6 cells off), the other end


def test_a_new_exploration_starts_afresh_and_a_lost_memory_is_reported():
    model = paper_model()
    state = ParticleFilter(model, 2, seed=0).state
    xy = {"position": torch.zeros(3, 2)}
    planner = make_planner("farthest")
    cost = torch.tensor([1.0, 5.0, 3.0])
    nothing = torch.zeros(3, dtype=torch.bool)
    first = planner.score(model, state, xy, travel_cost=cost, visited=nothing)
    assert torch.equal(first.utilities, cost)
    one = torch.tensor([False, True, False])
    second = planner.score(model, state, xy, travel_cost=torch.tensor([4.0, 0.0, 1.0]), visited=one)
    assert torch.equal(second.utilities, torch.tensor([1.0, 0.0, 1.0]))
    again = planner.score(model, state, xy, travel_cost=cost, visited=nothing)
    assert torch.equal(again.utilities, cost)  # a new exploration forgets the old one
    fresh = make_planner("farthest")
    with pytest.warns(UserWarning, match="no memory of where the robot stood"):
        lost = fresh.score(model, state, xy, travel_cost=cost, visited=one)
    # from the robot's position only; the visited candidate is 0 from the visited set
    assert torch.equal(lost.utilities, torch.tensor([1.0, 0.0, 3.0]))
    with pytest.raises(ValueError, match="farthest needs travel_cost"):
        fresh.score(model, state, xy)


def test_through_the_explorer_on_a_generated_home():
    """The explorer's farthest-first order on ``default:11`` against A* costs between the
    candidates (the environment's ``travel_costs`` from each candidate)."""
    env = load_environment("default:11")
    explorer = Explorer(ParticleFilter(paper_model(), 10, seed=0), make_planner("farthest"), env)
    steps = explorer.run(env.teacher(), steps=6)
    order = [s.decision.index for s in steps]
    gaps = env.travel_costs(env.start)
    for n, pick in enumerate(order):
        allowed = np.ones(env.n_candidates, dtype=bool)
        allowed[order[:n]] = False
        assert gaps[pick] == gaps[allowed].max()
        gaps = np.minimum(gaps, env.travel_costs(env.candidates[pick]))
