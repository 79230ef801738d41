"""Where the robot explores: occupancy maps and candidate points (more to come).

- :class:`OccupancyMap`: a ROS ``map_server`` map (YAML + PGM/PNG), world <-> cell transforms.
- :func:`lattice_candidates`: the paper's candidate rule (0.8 m lattice, 0.5 m clearance).
"""

from spcoae_torch.envs.candidates import (
    DEFAULT_CLEARANCE,
    DEFAULT_SPACING,
    clearance_map,
    lattice_candidates,
    lattice_cells,
)
from spcoae_torch.envs.errors import DatasetError, EnvError, LabelsError, MapError
from spcoae_torch.envs.occupancy import FREE, OCCUPIED, UNKNOWN, OccupancyMap

__all__ = [
    "DEFAULT_CLEARANCE",
    "DEFAULT_SPACING",
    "FREE",
    "OCCUPIED",
    "UNKNOWN",
    "DatasetError",
    "EnvError",
    "LabelsError",
    "MapError",
    "OccupancyMap",
    "clearance_map",
    "lattice_candidates",
    "lattice_cells",
]
