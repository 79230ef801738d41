"""What the commands that use a learned concept map share: the RUN argument and the output."""

from __future__ import annotations

import argparse
import json
from typing import Any

from spcoae_torch.exploration.learned import PARTICLES

RUN_HELP = (
    "a run folder (its last checkpoint is read) or a concept-map file written by "
    "spcoae export or by the run (concepts.yaml)"
)


def add_source(parser: argparse.ArgumentParser) -> None:
    """The RUN argument and ``--particle``."""
    parser.add_argument("run", metavar="RUN", help=RUN_HELP)
    parser.add_argument(
        "--particle",
        choices=PARTICLES,
        help="for a run folder: the best particle (default) or every particle, weighted",
    )


def rounded(value: Any, digits: int = 4) -> Any:
    """``value`` with every float rounded to ``digits`` decimals (for printing)."""
    if isinstance(value, float):
        return round(value, digits)
    if isinstance(value, dict):
        return {k: rounded(v, digits) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [rounded(v, digits) for v in value]
    return value


def pretty(value: Any, level: int = 0, width: int = 96) -> str:
    """``value`` as indented JSON whose lists and mappings that fit in ``width`` columns (a
    point, a word with its probability) stay on one line."""
    flat = json.dumps(value, ensure_ascii=False)
    if not isinstance(value, dict | list) or 2 * level + len(flat) <= width:
        return flat
    pad, inner = "  " * level, "  " * (level + 1)
    if isinstance(value, dict):
        items = [f"{inner}{json.dumps(k)}: {pretty(v, level + 1, width)}" for k, v in value.items()]
        return "{\n" + ",\n".join(items) + f"\n{pad}}}" if items else "{}"
    items = [inner + pretty(v, level + 1, width) for v in value]
    return "[\n" + ",\n".join(items) + f"\n{pad}]" if items else "[]"


def print_json(value: Any) -> None:
    """Print ``value`` as JSON (:func:`pretty`), floats rounded to four decimals."""
    print(pretty(rounded(value)))
