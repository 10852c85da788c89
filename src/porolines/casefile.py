"""Reading case files (YAML) into a validated :class:`Case`.

Every problem becomes one line naming the file, the line in it and the
field (a misspelt field with the name it resembles), collected in a
:class:`CaseError`; nothing is run or written before a case validates.
"""

from pathlib import Path
from typing import get_args

import yaml
from pydantic import BaseModel, ValidationError

from .booleans import refuse_yes_no
from .case import Case
from .errors import CaseError, LawError, closest
from .integrators import choose
from .materials import materials
from .units import context_of


# libyaml's loader where PyYAML has it (its wheels do): 5-10x faster than the
# pure-Python one, the same data and the same error marks
LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


class _UniqueKeys(LOADER):
    """The loader, refusing a key given twice in one mapping (PyYAML keeps
    the last silently: ``cell: {geometry: spherical, geometry: planar}``
    would be a planar cell)."""

    def construct_mapping(self, node, deep=False):
        lines = {}  # the line of each key, from 1
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":  # '<<: *base' may repeat keys
                continue
            key = self.construct_object(key_node, deep=True)
            try:
                again = key in lines
            except TypeError:  # an unhashable key: the constructor below says so
                continue
            if again:
                raise yaml.constructor.ConstructorError(
                    None, None, f"'{key}' is given twice in one mapping (first on line "
                    f"{lines[key]})", key_node.start_mark)
            lines[key] = key_node.start_mark.line + 1
        return super().construct_mapping(node, deep)


def read_yaml(text: str, unique_keys: bool = True):
    """The data of a YAML text (yaml.YAMLError if malformed, or if a key is
    given twice in a mapping, unless ``unique_keys`` is false: a case kept
    in a result written before porolines refused them)."""
    return yaml.load(text, Loader=_UniqueKeys if unique_keys else LOADER)


def _location(loc) -> str:
    return ".".join(str(part) for part in loc) or "(top level)"


def key_lines(text: str) -> dict[tuple, int]:
    """The line (from 1) of every key and list item of a YAML text, by its
    path: ``("cell", "gap")``, ``("schedule", "phases", 0)``."""
    lines: dict[tuple, int] = {}

    def walk(node, path):
        if isinstance(node, yaml.MappingNode):
            for key, value in node.value:
                here = (*path, key.value)
                lines[here] = key.start_mark.line + 1
                walk(value, here)
        elif isinstance(node, yaml.SequenceNode):
            for k, item in enumerate(node.value):
                lines[(*path, k)] = item.start_mark.line + 1
                walk(item, (*path, k))

    try:
        walk(yaml.compose(text, Loader=LOADER), ())
    except yaml.YAMLError:
        pass
    return lines


def _model_in(annotation) -> type[BaseModel] | None:
    """The pydantic model inside a field's annotation (``Phase | None``, ``list[Phase]``)."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    for inner in get_args(annotation):
        found = _model_in(inner)
        if found is not None:
            return found
    return None


def _fields_at(loc) -> list[str]:
    """The fields a case allows beside the last part of ``loc``."""
    model = Case
    for part in loc[:-1]:
        if isinstance(part, int):
            continue
        info = model.model_fields.get(part)
        model = _model_in(info.annotation) if info is not None else None
        if model is None:
            return []
    return list(model.model_fields)


def origins(text: str, overrides: list[tuple[str, str]]) -> dict[tuple, str]:
    """Where each field of a case comes from, by path: 'line 5' of the
    file, or '--set cell.gap' for an override (``(flag, "key=value")``),
    and everything under it."""
    found = {path: f"line {n}" for path, n in key_lines(text).items()}
    for flag, item in overrides:
        key = item.partition("=")[0].strip()
        path = tuple(int(p) if p.isdigit() else p for p in key.split("."))
        found = {k: v for k, v in found.items() if k[:len(path)] != path}
        found[path] = f"{flag} {key}"
    return found


def _problems(errors: list[dict], source: str, where: dict[tuple, str]) -> list[str]:
    """One line per validation error: where in the file, the field, what is
    wrong; a misspelt field says which it resembles (and the 'Field
    required' of that field, which only the misspelling causes, is dropped)."""
    hints, meant = {}, set()
    for e in errors:
        close = closest(e["loc"][-1], _fields_at(e["loc"])) if e["type"] == "extra_forbidden" else None
        if close is not None:
            hints[tuple(e["loc"])] = f" (did you mean '{close}'?)"
            meant.add((*e["loc"][:-1], close))
    problems = []
    for e in errors:
        loc = tuple(e["loc"])
        if e["type"] == "missing" and loc in meant:
            continue
        known = [where[loc[:n]] for n in range(len(loc), 0, -1) if loc[:n] in where]
        field, origin = _location(loc), (known[0] if known else "")
        message = e["msg"]
        if not loc:  # a check across sections names its field first ("schedule.phases.0: ...")
            head, colon, rest = message.removeprefix("Value error, ").partition(": ")
            if colon and " " not in head:
                field, message = head, f"Value error, {rest}"
        if origin.endswith(f" {field}"):  # '--set cell.gap: cell.gap: ...' said once
            origin = origin[:-len(field) - 1]
        at = f"{origin} " if origin.startswith("--") else f"{origin}: " if origin else ""
        problems.append(f"{source}: {at}{field}: {message}{hints.get(loc, '')}")
    return problems


def set_field(data: dict, dotted: str, text: str, source: str, flag: str = "--set") -> None:
    """Apply ``--set dotted.path=value`` (or ``flag``, the option that gave
    it): the value is read as YAML (so numbers stay numbers, ``8 mL/min``
    stays a string); list items by index."""
    keys = dotted.split(".")
    node = data
    for depth, key in enumerate(keys[:-1]):
        if isinstance(node, list):
            if not key.isdigit() or int(key) >= len(node):
                raise CaseError([f"{source}: {flag} {dotted}: no item {key} in "
                                 f"{'.'.join(keys[:depth]) or 'the case'}"])
            node = node[int(key)]
        else:
            node = node.setdefault(key, {})
        if not isinstance(node, (dict, list)):
            raise CaseError([f"{source}: {flag} {dotted}: {'.'.join(keys[:depth + 1])} is not a section"])
    try:
        value = read_yaml(text) if text.strip() else text
    except yaml.YAMLError:
        raise CaseError([f"{source}: {flag} {dotted}: '{text}' is not a valid value"]) from None
    last = keys[-1]
    if isinstance(node, list):
        if not last.isdigit() or int(last) >= len(node):
            raise CaseError([f"{source}: {flag} {dotted}: no item {last}"])
        node[int(last)] = value
    else:
        node[last] = value


def parse_case(data, source: str, directory: Path = Path("."), where=None, text=None) -> Case:
    """Validate a case given as plain data (from YAML), read from a file in
    ``directory`` whose text it keeps (``text``, see :meth:`Case.read_from`);
    raise :class:`CaseError`. ``where``: :func:`origins` of its fields, to
    say where a problem is, or a function that makes them (called only if
    there is a problem: finding the lines parses the YAML again)."""
    return _parsed(data, source, directory, where, text)[0]


def _parsed(data, source: str, directory: Path, where, text) -> tuple[Case, tuple]:
    """:func:`parse_case`'s case, and the laws its check built (:func:`check_case`)."""
    if not isinstance(data, dict):
        raise CaseError([f"{source}: expected a mapping of sections (cell, fluid, ...), "
                         f"got {type(data).__name__}"])
    try:
        refuse_yes_no(Case, data)
        case = Case.model_validate(data, context=context_of(data))
    except ValidationError as exc:
        where = where() if callable(where) else where
        raise CaseError(_problems(exc.errors(), source, where or {})) from None
    case.read_from(directory, text)
    return case, check_case(case, source)


def check_case(case: Case, source: str) -> tuple:
    """The laws of the validated ``case`` (from ``source``), built and
    checked as loading a case file checks them: (stress law, permeability
    law), which :class:`porolines.simulation.Simulation` takes. CaseError
    if a law refuses the case, a piston's limits are passed or the
    integrator does not apply."""
    try:
        law, permeability = materials(case)
    except LawError as exc:
        raise CaseError([f"{source}: {exc.section or 'law'}: {exc}"]) from None
    problems = []
    if case.piston is not None:
        from .limits import piston_errors  # scipy: only where a piston needs it

        problems = piston_errors(case, law, permeability)
    if problems:
        raise CaseError([f"{source}: {problem}" for problem in problems])
    try:
        choose(case.numerics.integrator, law, case.parameters().beta, case.numerics.stretching,
               permeability)
    except ValueError as exc:
        raise CaseError([f"{source}: numerics.integrator: {exc}"]) from None
    return law, permeability


def load_plugins(path: str | Path) -> list[Path]:
    """Load the single-file plugins a case file names (``plugins:``,
    relative to it), without validating the rest of the case; their paths."""
    path = Path(path)
    data = _read(path)
    files = data.get("plugins", []) if isinstance(data, dict) else []
    if not isinstance(files, list) or not all(isinstance(f, str) for f in files):
        raise CaseError([f"{path}: plugins: expected a list of file names"])
    from .plugins import load_file

    for name in files:
        try:
            load_file(path.parent / name)
        except LawError as exc:
            raise CaseError([f"{path}: plugins: {exc}"]) from None
    return [(path.parent / name).resolve() for name in files]


def _read(path: Path):
    """The data of the YAML file ``path`` (not None); CaseError if unreadable."""
    return _parse_yaml(path, _text(path))


def _text(path: Path) -> str:
    """The text of the case file ``path``; CaseError if it cannot be read."""
    try:
        return path.read_text()
    except OSError as exc:
        raise CaseError([f"{path}: cannot read: {exc.strerror}"]) from None
    except UnicodeDecodeError:
        raise CaseError([f"{path}: not a text (UTF-8) file"]) from None


def _parse_yaml(path: Path, text: str):
    """The data of YAML ``text`` from ``path`` (not None); CaseError if malformed."""
    try:
        data = read_yaml(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise CaseError([f"{path}: {where}malformed YAML: {problem}"]) from None
    if data is None:
        raise CaseError([f"{path}: the file is empty"])
    return data


def load_case(path: str | Path, overrides: list[str] = (), varied: str | None = None) -> Case:
    """Read, override (``key=value`` strings from --set, then ``varied``
    from --vary) and validate a case file."""
    return load_built(path, overrides, varied)[0]


def load_built(path: str | Path, overrides: list[str] = (),
               varied: str | None = None) -> tuple[Case, tuple]:
    """:func:`load_case`'s case, and the laws its check built (see
    :func:`check_case`), for a Simulation to take: ``Simulation(*load_built(path))``."""
    path = Path(path)
    text = _text(path)
    data = _parse_yaml(path, text)
    given = [("--set", item) for item in overrides] + ([("--vary", varied)] if varied else [])
    for flag, item in given:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise CaseError([f"{path}: {flag} {item}: expected key=value"])
        if not isinstance(data, dict):
            break
        set_field(data, key.strip(), value, str(path), flag)
    # the text kept with results: the file itself, or the data once overridden
    kept = (lambda: yaml.safe_dump(data, sort_keys=False)) if given else text
    return _parsed(data, str(path), path.parent, lambda: origins(text, given), kept)
