"""Reading case files (YAML) into a validated :class:`Case`.

Every problem becomes one line naming the file and the field, collected in
a :class:`CaseError`; nothing is run or written before a case validates.
"""

from pathlib import Path

import yaml
from pydantic import ValidationError

from .case import Case
from .errors import LawError, PorolinesError


class CaseError(PorolinesError):
    """A case file is malformed or invalid; ``problems`` holds one line each."""

    def __init__(self, problems: list[str]):
        self.problems = problems
        super().__init__("\n".join(problems))


def _location(loc) -> str:
    return ".".join(str(part) for part in loc) or "(top level)"


def set_field(data: dict, dotted: str, text: str, source: str) -> None:
    """Apply ``--set dotted.path=value``: the value is read as YAML (so
    numbers stay numbers, ``8 mL/min`` stays a string); list items by index."""
    keys = dotted.split(".")
    node = data
    for depth, key in enumerate(keys[:-1]):
        if isinstance(node, list):
            if not key.isdigit() or int(key) >= len(node):
                raise CaseError([f"{source}: --set {dotted}: no item {key} in "
                                 f"{'.'.join(keys[:depth]) or 'the case'}"])
            node = node[int(key)]
        else:
            node = node.setdefault(key, {})
        if not isinstance(node, (dict, list)):
            raise CaseError([f"{source}: --set {dotted}: {'.'.join(keys[:depth + 1])} is not a section"])
    try:
        value = yaml.safe_load(text) if text.strip() else text
    except yaml.YAMLError:
        raise CaseError([f"{source}: --set {dotted}: '{text}' is not a valid value"]) from None
    last = keys[-1]
    if isinstance(node, list):
        if not last.isdigit() or int(last) >= len(node):
            raise CaseError([f"{source}: --set {dotted}: no item {last}"])
        node[int(last)] = value
    else:
        node[last] = value


def parse_case(data, source: str, directory: Path = Path(".")) -> Case:
    """Validate a case given as plain data (from YAML); raise :class:`CaseError`."""
    if not isinstance(data, dict):
        raise CaseError([f"{source}: expected a mapping of sections (cell, fluid, ...), "
                         f"got {type(data).__name__}"])
    context = {"physical": "dimensionless" not in data}
    try:
        case = Case.model_validate(data, context=context)
    except ValidationError as exc:
        raise CaseError([f"{source}: {_location(e['loc'])}: {e['msg']}" for e in exc.errors()]) from None
    case._directory = directory
    try:
        law, _ = case.materials()
    except LawError as exc:
        raise CaseError([f"{source}: {getattr(exc, 'section', 'law')}: {exc}"]) from None
    from .simulation import integrator_for

    _, problem = integrator_for(case.numerics.integrator, law, case.parameters().beta)
    if case.numerics.integrator == "explicit" and problem:
        raise CaseError([f"{source}: numerics.integrator: explicit cannot be used: {problem} "
                         "(use ida or auto)"])
    return case


def load_case(path: str | Path, overrides: list[str] = ()) -> Case:
    """Read, override (``key=value`` strings) and validate a case file."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise CaseError([f"{path}: cannot read: {exc.strerror}"]) from None
    except UnicodeDecodeError:
        raise CaseError([f"{path}: not a text (UTF-8) file"]) from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise CaseError([f"{path}: {where}malformed YAML: {problem}"]) from None
    if data is None:
        raise CaseError([f"{path}: the file is empty"])
    for item in overrides:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise CaseError([f"{path}: --set {item}: expected key=value"])
        if not isinstance(data, dict):
            break
        set_field(data, key.strip(), value, str(path))
    case = parse_case(data, str(path), path.parent)
    # the text kept with results: the file itself, or the data once overridden
    case._text = yaml.safe_dump(data, sort_keys=False) if overrides else text
    return case
