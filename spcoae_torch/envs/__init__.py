"""Where the robot explores: occupancy maps, candidate points, travel costs, environments.

- :class:`OccupancyMap`: a ROS ``map_server`` map (YAML + PGM/PNG), world <-> cell transforms.
- :func:`lattice_candidates`: the paper's candidate rule (0.8 m lattice, 0.5 m clearance).
- :func:`travel_graph`: the cached 8-connected graph of free cells; travel costs in cells by
  one Dijkstra search, paths by networkx A*.
- :class:`Environment` and :class:`Teacher`: candidates with their ground-truth places and the
  words a person says there.
- :func:`load_environment`: ``default``, ``default:SEED``, ``flat6[:SEED]``, ``office[:SEED]``,
  a ROS map YAML, a SIGVerse home.
- :func:`generate_home` / :func:`generate_flat6` / :func:`generate_office`: seeded procedural
  layouts (``generate_flat6``: the six-area flat of Experiment II).
"""

from spcoae_torch.envs.candidates import (
    DEFAULT_CLEARANCE,
    DEFAULT_SPACING,
    clearance_map,
    lattice_candidates,
    lattice_cells,
)
from spcoae_torch.envs.environment import Environment, EnvironmentWarning, unique_names
from spcoae_torch.envs.errors import DatasetError, EnvError, LabelsError, MapError
from spcoae_torch.envs.generator import (
    GeneratedHome,
    generate_flat6,
    generate_home,
    generate_office,
)
from spcoae_torch.envs.labels import PlaceLabels, load_labels, save_labels
from spcoae_torch.envs.loader import SPEC_HELP, load_environment
from spcoae_torch.envs.occupancy import FREE, OCCUPIED, UNKNOWN, OccupancyMap
from spcoae_torch.envs.rosmap import load_ros_environment
from spcoae_torch.envs.sigverse import MODES, SigverseHome, home_folders, load_sigverse, read_home
from spcoae_torch.envs.teacher import Teacher
from spcoae_torch.envs.travel import TravelGraph, travel_costs, travel_graph, travel_path

__all__ = [
    "DEFAULT_CLEARANCE",
    "DEFAULT_SPACING",
    "FREE",
    "MODES",
    "OCCUPIED",
    "SPEC_HELP",
    "UNKNOWN",
    "DatasetError",
    "EnvError",
    "Environment",
    "EnvironmentWarning",
    "GeneratedHome",
    "LabelsError",
    "MapError",
    "OccupancyMap",
    "PlaceLabels",
    "SigverseHome",
    "Teacher",
    "TravelGraph",
    "clearance_map",
    "generate_flat6",
    "generate_home",
    "generate_office",
    "home_folders",
    "lattice_candidates",
    "lattice_cells",
    "load_environment",
    "load_labels",
    "load_ros_environment",
    "load_sigverse",
    "read_home",
    "save_labels",
    "travel_costs",
    "travel_graph",
    "travel_path",
    "unique_names",
]
