"""A run's concept map from its particles: ``spcoae export`` and :meth:`ConceptMap.from_run`.

The run's explorer is rebuilt from its ``config.json`` and its last ``checkpoint.pt``
(:func:`~spcoae_torch.exploration.session.restore_explorer`), and its particles are turned
into a concept-map document (:func:`~spcoae_torch.exploration.learned.concept_document`).
"""

from __future__ import annotations

from pathlib import Path

from spcoae_torch.concepts.concept_map import ConceptMap
from spcoae_torch.errors import UserError
from spcoae_torch.exploration.config import RunConfig
from spcoae_torch.exploration.explorer import Explorer
from spcoae_torch.exploration.learned import PARTICLES, run_document
from spcoae_torch.exploration.run_store import RunFolder
from spcoae_torch.exploration.session import restore_explorer


def check_run(run: str | Path) -> RunFolder:
    """The run folder ``run``; :class:`UserError` when it holds no run or no checkpoint."""
    folder = RunFolder(run)
    if not folder.path.is_dir():
        raise UserError(f"{folder.path}: no such run folder")
    if not (folder.path / "config.json").is_file():
        raise UserError(f"{folder.path} holds no run (no config.json)")
    if not (folder.path / "checkpoint.pt").is_file():
        raise UserError(
            f"{folder.path} has no checkpoint.pt: the run stopped before its first checkpoint, "
            "so there is nothing learned to read (resume it with spcoae explore --resume)"
        )
    return folder


def restored(run: str | Path) -> tuple[Explorer, RunConfig]:
    """The explorer of the run in ``run`` as of its last checkpoint, and its configuration."""
    folder = check_run(run)
    config = RunConfig.from_dict(folder.config())
    return restore_explorer(folder.path), config


def run_concept_map(run: str | Path, particle: str = "best") -> ConceptMap:
    """The concept map of the run in ``run`` (see :meth:`ConceptMap.from_run`)."""
    if particle not in PARTICLES:
        raise UserError(f"particle must be one of {', '.join(PARTICLES)}, got {particle!r}")
    explorer, config = restored(run)
    document = run_document(explorer, config, run, particle)
    return ConceptMap(document, occupancy=explorer.env.map)


def open_concept_map(source: str | Path, particle: str | None = None) -> ConceptMap:
    """A concept map from ``source``: a concept-map file (``concepts.yaml``, ``.json``), or a
    run folder (:func:`run_concept_map` of its ``particle``, default ``best``).

    Raises:
        UserError: no such file or folder, a bad file, a folder with no run or checkpoint,
            or ``particle`` given with a file (a file holds the particles it was made from).
    """
    path = Path(source)
    if path.is_file():
        if particle is not None:
            raise UserError(
                f"{path} is a concept-map file: it holds the particles it was exported from "
                "(--particle chooses them for a run folder)"
            )
        return ConceptMap.load(path)
    if not path.exists():
        raise UserError(f"{path}: no such run folder or concept-map file")
    return run_concept_map(path, particle or "best")
