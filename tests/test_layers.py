"""The package's layers and its size rules, checked on the source (ast), so that an import hidden
inside a function counts as much as one at the top of a module.

Layers, lowest first; a module may import its own layer and the layers listed for it::

    core        errors, defaults, limits (standard library only), LTI tools, plants, data files
    robot       the simulated arm (core only)
    factors     coprime factorizations, the linear closed loop
    models      plant deviation R: from a plant, from records, as a verified model
    controller  the runnable 2-DOF controller
    synth       design problems, certificates, synthesizers
    codegen     C code and design files
    jobs        experiments on the robot, the paper's cases, reproduce, campaign
    app         command line, renderers (text, markdown, figures, JSON)
"""

import ast
from pathlib import Path


ROOT = Path(__file__).resolve().parents[1] / "qsynth"

#: layer → the layers it may import (itself included)
ALLOWED = {
    "core": {"core"},
    "robot": {"core", "robot"},
    "factors": {"core", "factors"},
    "models": {"core", "factors", "models"},
    "controller": {"core", "factors", "controller"},
    "synth": {"core", "factors", "models", "synth"},
    "codegen": {"core", "factors", "models", "controller", "synth", "codegen"},
    "jobs": {"core", "robot", "factors", "models", "controller", "synth", "codegen", "jobs"},
    "app": {"core", "robot", "factors", "models", "controller", "synth", "codegen", "jobs", "app"},
}
#: modules of ``core`` that the command line reads before any numerical import
STDLIB_ONLY = {"qsynth.core.errors", "qsynth.core.defaults", "qsynth.core.limits"}
MAX_MODULE_LINES = 500
MAX_FUNCTION_LINES = 80


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path) -> list[tuple[int, str]]:
    """(line, absolute module name) of every import in ``path``."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    mod = _module_name(path).split(".")
    package = mod if path.name == "__init__.py" else mod[:-1]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - (node.level - 1)]
                name = ".".join(base + ([node.module] if node.module else []))
                if node.module is None:
                    out += [(node.lineno, f"{name}.{a.name}") for a in node.names]
                    continue
            else:
                name = node.module or ""
            out.append((node.lineno, name))
    return out


def _sources() -> list[Path]:
    return sorted(p for p in ROOT.rglob("*.py"))


def _layer(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[0] == "qsynth" and parts[1] in ALLOWED else None


def test_every_module_lives_in_a_layer():
    loose = [_module_name(p) for p in _sources() if _layer(_module_name(p)) is None and _module_name(p) != "qsynth"]
    assert not loose, f"modules outside every layer: {loose}"


def test_no_import_reaches_a_layer_above():
    bad = []
    for p in _sources():
        me = _layer(_module_name(p))
        if me is None:  # the package root: lazy names of every layer
            continue
        for line, mod in _imports(p):
            other = _layer(mod)
            if mod.startswith("qsynth") and other is None and mod != "qsynth":
                bad.append(f"{p.relative_to(ROOT.parent)}:{line}: {mod} (no layer)")
            elif mod == "qsynth":
                bad.append(f"{p.relative_to(ROOT.parent)}:{line}: imports the package root")
            elif other is not None and other not in ALLOWED[me]:
                bad.append(f"{p.relative_to(ROOT.parent)}:{line}: {me} imports {mod} ({other})")
    assert not bad, "imports against the layer contract:\n" + "\n".join(bad)


def test_the_modules_the_command_line_reads_first_import_only_the_standard_library():
    bad = []
    for p in _sources():
        if _module_name(p) in STDLIB_ONLY:
            for line, mod in _imports(p):
                root = mod.split(".")[0]
                if root in ("numpy", "scipy", "control", "cvxpy", "casadi", "matplotlib") or (
                        root == "qsynth" and mod not in STDLIB_ONLY):
                    bad.append(f"{_module_name(p)}:{line}: {mod}")
    assert not bad, bad


def test_the_import_graph_has_no_cycle():
    graph = {}
    names = {_module_name(p) for p in _sources()}
    for p in _sources():
        deps = set()
        for _, mod in _imports(p):
            while mod and mod not in names:
                mod = mod.rpartition(".")[0]
            if mod and mod != "qsynth":
                deps.add(mod)
        graph[_module_name(p)] = deps - {_module_name(p)}
    state, stack, cycles = {}, [], []

    def visit(n):
        state[n] = 1
        stack.append(n)
        for m in graph.get(n, ()):
            if state.get(m) == 1:
                cycles.append(stack[stack.index(m):] + [m])
            elif m not in state:
                visit(m)
        stack.pop()
        state[n] = 2

    for n in sorted(graph):
        if n not in state:
            visit(n)
    assert not cycles, "import cycles: " + "; ".join(" → ".join(c) for c in cycles)


def test_modules_and_functions_stay_small():
    long_modules = [f"{p.relative_to(ROOT.parent)}: {n} lines" for p in _sources()
                    if (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_MODULE_LINES]
    long_functions = []
    for p in _sources():
        for node in ast.walk(ast.parse(p.read_text(encoding="utf-8"))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n > MAX_FUNCTION_LINES:
                    long_functions.append(f"{p.relative_to(ROOT.parent)}:{node.lineno} {node.name}: {n} lines")
    assert not long_modules, "modules over the limit:\n" + "\n".join(long_modules)
    assert not long_functions, "functions over the limit:\n" + "\n".join(long_functions)


def test_the_import_checker_sees_relative_absolute_and_nested_imports(tmp_path, monkeypatch):
    import sys

    pkg = tmp_path / "qsynth" / "core" / "sub"
    pkg.mkdir(parents=True)
    src = pkg / "x.py"
    src.write_text("from ..lti import a\nfrom . import model\nimport qsynth.synth\n"
                   "def f():\n    from qsynth.core.errors import DataError\n    from .simulate import b\n")
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path / "qsynth")
    assert [m for _, m in _imports(src)] == ["qsynth.core.lti", "qsynth.core.sub.model", "qsynth.synth",
                                              "qsynth.core.errors", "qsynth.core.sub.simulate"]
