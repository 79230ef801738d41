"""The teacher: a person who answers "What kind of place is this?" at a candidate point."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from spcoae_torch.envs.errors import EnvError
from spcoae_torch.observation import Observation

if TYPE_CHECKING:
    from spcoae_torch.envs.environment import Environment


class Teacher:
    """Answers at a candidate with its position and the ground-truth words said there.

    Args:
        env: the environment.
        include: names of :attr:`Environment.extras` to add to each answer as further
            modalities (e.g. ``("features_path",)``); a candidate whose value is None gives
            no such modality.
    """

    def __init__(self, env: Environment, include: Sequence[str] = ()) -> None:
        missing = [name for name in include if name not in env.extras]
        if missing:
            raise EnvError(
                f"environment {env.name!r} has no per-candidate {', '.join(missing)} "
                f"(it has: {', '.join(env.extras) or 'none'})"
            )
        self.env = env
        self.include = tuple(include)

    def words(self, a: int) -> list[str]:
        """The words said at candidate ``a``."""
        return list(self.env.words[self.env._index(a)])

    def answer(self, a: int) -> Observation:
        """The observation at candidate ``a``: ``position`` (``[2]`` float64 metres, the
        candidate's coordinates), ``words`` (list of str) and any included extras."""
        a = self.env._index(a)
        values: dict[str, object] = {
            "position": np.array(self.env.candidates[a], dtype=np.float64),
            "words": self.words(a),
        }
        for name in self.include:
            value = self.env.extras[name][a]
            if value is not None:
                values[name] = value
        return Observation(values)
