"""The exploration loop: the explorer (ask/tell), one run into a folder, its records.

- :class:`Explorer`: decide (a planner over the environment's candidates), then learn.
- :func:`explore` / :func:`restore_explorer`: a whole run kept in a :class:`RunFolder`
  (observation log, checkpoint, steps, summary, TensorBoard).
"""

from spcoae_torch.exploration.explorer import Explorer, Step
from spcoae_torch.exploration.run_store import RunFolder
from spcoae_torch.exploration.session import explore, restore_explorer

__all__ = ["Explorer", "RunFolder", "Step", "explore", "restore_explorer"]
