"""Commands import only what they need (the start-up of a command is mostly
imports): checked by the modules a fresh process has loaded, not by timing."""

import json
import subprocess
import sys
from pathlib import Path

CASE = Path(__file__).resolve().parent.parent / "cases" / "q16.yaml"
HEAVY = ("pint", "pydantic", "scipy", "h5py", "matplotlib", "sksundae", "yaml")
PROBE = """
import json, sys
from porolines import cli
status = cli.main(sys.argv[1:])
print(json.dumps({"status": status, "loaded": sorted(m for m in sys.modules if "." not in m)}))
"""


def loaded(*args) -> set[str]:
    """The top-level modules loaded by ``porolines ARGS`` in a fresh process."""
    done = subprocess.run([sys.executable, "-c", PROBE, *args], capture_output=True, text=True,
                          env={"OMP_NUM_THREADS": "1", "PATH": "/usr/bin:/bin"})
    report = json.loads(done.stdout.strip().splitlines()[-1])
    assert report["status"] == 0, done.stderr
    return set(report["loaded"])


def test_importing_porolines_loads_nothing_heavy():
    done = subprocess.run([sys.executable, "-c", "import sys, porolines; porolines.__version__; "
                           "print(' '.join(sys.modules))"], capture_output=True, text=True, check=True)
    assert not set(done.stdout.split()) & set(HEAVY + ("numpy",))


def test_validate_loads_neither_h5py_nor_matplotlib():
    modules = loaded("validate", str(CASE))
    assert {"pint", "pydantic", "scipy"} <= modules  # it validates, and finds the steady state
    assert not modules & {"h5py", "matplotlib", "sksundae", "numba"}  # numba: 0.15 s
    assert "dask" not in modules  # hidden from pint where installed (0.09 s)


def test_version_exits_before_loading_anything_heavy():
    done = subprocess.run([sys.executable, "-c", "import sys; from porolines import cli\n"
                           "try:\n    cli.main(['--version'])\nexcept SystemExit:\n"
                           "    print(' '.join(sys.modules))"], capture_output=True, text=True,
                          check=True)
    assert "porolines" in done.stdout
    assert not set(done.stdout.split()) & set(HEAVY + ("numpy",))


def test_a_run_without_plots_loads_no_matplotlib(tmp_path):
    case = tmp_path / "q.yaml"
    case.write_text(CASE.read_text().replace("cycles: 3", "cycles: 1").replace("cells: 400", "cells: 40"))
    modules = loaded("run", str(case), "--no-plots")
    assert "h5py" in modules and "matplotlib" not in modules


PACKAGE = Path(__file__).resolve().parent.parent / "src" / "porolines"


def imports_of(path: Path) -> list[tuple[str, list[str]]]:
    """Each import of ``path`` (at the top or inside a function) of a module
    of the package: (the module, dotted from ``porolines``; the names taken)."""
    import ast

    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    package = parts[:-1]  # the package the file is in (of __init__.py: its own)
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.level:
            base = package[:len(package) - node.level + 1]
            found.append((".".join(base + ((node.module,) if node.module else ())),
                          [a.name for a in node.names]))
        elif isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] == "porolines":
            found.append((node.module, [a.name for a in node.names]))  # as a plugin imports
        elif isinstance(node, ast.Import):
            found += [(a.name, []) for a in node.names if a.name.split(".")[0] == "porolines"]
    return found


def module_graph() -> dict[str, set[str]]:
    """Which modules of the package each imports: ``from . import files``
    names the submodule, ``from . import __version__`` the package itself."""
    modules = {".".join(p.relative_to(PACKAGE.parent).with_suffix("").parts).removesuffix(".__init__"): p
               for p in PACKAGE.rglob("*.py")}
    graph = {}
    for name, path in modules.items():
        graph[name] = set()
        for module, names in imports_of(path):
            graph[name] |= {f"{module}.{n}" if f"{module}.{n}" in modules else module
                            for n in names or [""]}
        graph[name].discard(name)
    return graph


def test_no_module_imports_another_in_a_cycle():
    graph = module_graph()
    state = {}

    def visit(name, trail):
        if state.get(name) == "open":
            raise AssertionError(" -> ".join(trail[trail.index(name):] + [name]))
        if state.get(name) != "done":
            state[name] = "open"
            for other in sorted(graph.get(name, ())):
                visit(other, trail + [name])
            state[name] = "done"

    for name in sorted(graph):
        visit(name, [])


def private_uses(path: Path) -> list[str]:
    """The private names of the package's other modules that ``path`` uses:
    imported (``from .solver import _Failure``) or read off a module it
    imports (``results._WRITERS``)."""
    import ast

    tree = ast.parse(path.read_text())
    used = [f"{module}.{n}" for module, names in imports_of(path) for n in names
            if n.startswith("_") and not n.endswith("__")]
    modules = {a.asname or a.name for node in ast.walk(tree)
               if isinstance(node, ast.ImportFrom)
               and ((node.level and not node.module) or node.module == "porolines")
               for a in node.names if (PACKAGE / f"{a.name}.py").exists()
               or (path.parent / f"{a.name}.py").exists()}
    return used + [f"{node.value.id}.{node.attr}" for node in ast.walk(tree)
                   if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
                   and node.value.id in modules and node.attr.startswith("_")
                   and not node.attr.endswith("__")]


def test_no_module_uses_a_private_name_of_another():
    assert [(path.name, use) for path in PACKAGE.rglob("*.py") for use in private_uses(path)] == []
