"""The teacher: a person who answers "What kind of place is this?" at a candidate point."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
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
        include: entries of :attr:`Environment.extras` to add to each answer as further
            modalities: names (the observation key is the entry's name, e.g.
            ``("features_path",)``) or ``{observation key: entry}`` (e.g.
            ``{"vision": "features_path"}``); a candidate whose value is None gives no such
            modality.
    """

    def __init__(self, env: Environment, include: Sequence[str] | Mapping[str, str] = ()) -> None:
        sources = dict(include) if isinstance(include, Mapping) else {n: n for n in include}
        missing = [name for name in sources.values() if name not in env.extras]
        if missing:
            raise EnvError(
                f"environment {env.name!r} has no per-candidate {', '.join(missing)} "
                f"(it has: {', '.join(env.extras) or 'none'})"
            )
        taken = sorted(set(sources) & {"position", "words"})
        if taken:
            raise EnvError(f"a teacher's extra modality cannot be named {', '.join(taken)}")
        self.env = env
        self.include = sources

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
        for key, entry in self.include.items():
            value = self.env.extras[entry][a]
            if value is not None:
                values[key] = value
        return Observation(values)
