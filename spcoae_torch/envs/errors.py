"""Errors raised for bad environment input (maps, labels, data folders, specs)."""

from __future__ import annotations

from spcoae_torch.errors import UserError


class EnvError(UserError, ValueError):
    """Bad environment input; the message names the file or value and says what is wrong."""


class MapError(EnvError):
    """A ROS occupancy map (YAML or image) that cannot be read or is inconsistent."""


class LabelsError(EnvError):
    """A labels file that is malformed or does not match its map."""


class DatasetError(EnvError):
    """A SIGVerse home folder that is missing or malformed."""
