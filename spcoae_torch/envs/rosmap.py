"""An environment from any ROS map, with the places of an optional labels file."""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from spcoae_torch.envs.candidates import DEFAULT_CLEARANCE, DEFAULT_SPACING, lattice_candidates
from spcoae_torch.envs.environment import Environment, EnvironmentWarning, words_by_place
from spcoae_torch.envs.errors import EnvError, MapError
from spcoae_torch.envs.labels import load_labels
from spcoae_torch.envs.occupancy import OccupancyMap

#: The place of every candidate of a map that has no labels file.
UNLABELLED = "unlabelled"


def labels_beside(yaml_path: str | Path) -> Path | None:
    """``<stem>.labels.yaml`` beside a map's YAML, when it exists."""
    path = Path(yaml_path)
    beside = path.with_name(path.stem + ".labels.yaml")
    return beside if beside.is_file() else None


def load_ros_environment(
    yaml_path: str | Path,
    labels: str | Path | None = None,
    mode: str = "grid",
    spacing: float = DEFAULT_SPACING,
    clearance: float = DEFAULT_CLEARANCE,
    start: Sequence[float] | None = None,
) -> Environment:
    """A ROS ``map_server`` map as an environment.

    Args:
        yaml_path: the map's YAML.
        labels: a labels file (see :mod:`spcoae_torch.envs.labels`); default: the
            ``<stem>.labels.yaml`` beside the map if there is one, else every candidate is in
            one place, ``unlabelled``, where nothing is said.
        mode: ``grid`` (each place's word is its name) or ``spoken`` (the words the labels
            file gives).
        spacing, clearance: the candidate rule.
        start: ``[2]`` where the robot starts (default: the first candidate).
    """
    if mode not in ("grid", "spoken"):
        raise EnvError(f"a ROS map supports the modes grid and spoken, not {mode!r}")
    occupancy = OccupancyMap.load(yaml_path)
    candidates = lattice_candidates(occupancy, spacing=spacing, clearance=clearance)
    if candidates.size == 0:
        raise MapError(
            f"{yaml_path}: no candidate point: no free cell has {clearance} m of clearance on "
            f"the {spacing} m lattice"
        )
    labels = labels if labels is not None else labels_beside(yaml_path)
    name = Path(yaml_path).stem
    info: dict[str, object] = {"source": str(yaml_path), "mode": mode}
    if labels is None:
        return Environment(
            name=name,
            map=occupancy,
            candidates=candidates,
            place_of=np.zeros(len(candidates), dtype=np.int64),
            place_names=[UNLABELLED],
            words=[[] for _ in candidates],
            start=start,
            info=info,
            ground_truth=False,
        )
    places = load_labels(labels, occupancy)
    info["labels"] = str(labels)
    place_of = places.assign(occupancy, candidates)
    lost = place_of < 0
    if lost.any():
        warnings.warn(
            f"{name}: left out {int(lost.sum())} candidate(s) that no labelled place reaches",
            EnvironmentWarning,
            stacklevel=2,
        )
        info["candidates_without_place"] = candidates[lost].tolist()
        candidates, place_of = candidates[~lost], place_of[~lost]
    said = [[n] for n in places.names] if mode == "grid" else places.words
    return Environment(
        name=name,
        map=occupancy,
        candidates=candidates,
        place_of=place_of,
        place_names=places.names,
        words=words_by_place(said, place_of),
        start=start,
        info=info,
    )
