"""docs/planners.md's tables of planners and options say what the registry and the options
dataclasses say (every planner the doc names, every option of it, each with its flag, method
spec key, default, choices and help)."""

from __future__ import annotations

from pathlib import Path

from spcoae_torch.planners import planners
from spcoae_torch.settings import option_flag, option_spec_key

DOC = Path(__file__).resolve().parents[2] / "docs" / "planners.md"


def table(header: str) -> list[list[str]]:
    """The rows (cells without their backticks) of the doc's table whose header starts so."""
    lines = DOC.read_text(encoding="utf-8").splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(header))
    rows = []
    for line in lines[start + 2 :]:
        if not line.startswith("|"):
            break
        cells = line.strip().strip("|").replace("\\|", "\0").split("|")
        rows.append([c.strip().replace("\0", "|") for c in cells])
    return rows


def names(cell: str) -> list[str]:
    return [n.strip().strip("`") for n in cell.split(",") if n.strip()]


def documented_row(spec, field) -> list[str]:
    """The options table's cells for ``field`` of planner ``spec``, from the dataclass."""
    flag = f"`--{option_flag(field)}`" if field.metadata.get("cli", True) else "—"
    choices = field.metadata.get("choices")
    return [
        f"`{field.name}`",
        flag,
        f"`{option_spec_key(field)}`",
        f"`{field.default!r}`",
        ", ".join(f"`{c}`" for c in choices) if choices else "",
        field.metadata["help"],
    ]


def test_the_named_planners_are_registered():
    registered = planners()
    listed = [names(row[0])[0] for row in table("| name | planner | paper |")]
    assert listed and set(listed) <= set(registered)


def test_the_options_table_is_the_dataclasses():
    registered = planners()
    rows = table("| planners | option | flag |")
    covered: dict[str, set[str]] = {}
    for row in rows:
        for name in names(row[0]):
            spec = registered[name]
            fields = {f.name: f for f in spec.fields()}
            option = row[1].strip("`")
            assert option in fields, (name, option)
            assert row[1:] == documented_row(spec, fields[option]), (name, option)
            covered.setdefault(name, set()).add(option)
    for name in (names(row[0])[0] for row in table("| name | planner | paper |")):
        every = {f.name for f in registered[name].fields()}
        assert covered.get(name, set()) == every, (name, every - covered.get(name, set()))
