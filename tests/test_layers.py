"""Layering: the robot package is a foundation that imports nothing else from qsynth (issue 12).

Checked on the source (ast), so an import hidden inside a function counts as much as one at the
top of a module.
"""

import ast
from pathlib import Path

ROBOT = Path(__file__).resolve().parents[1] / "qsynth" / "robot"


def _qsynth_imports(path: Path) -> list[tuple[int, str]]:
    """(line, absolute module name) of every import of a qsynth module in ``path``."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    package = ["qsynth", "robot"]  # the package the file lives in
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names if a.name.split(".")[0] == "qsynth"]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
                if node.module is None:  # from . import x / from .. import x
                    out += [(node.lineno, f"{mod}.{a.name}") for a in node.names]
                    continue
            else:
                mod = node.module or ""
            if mod.split(".")[0] == "qsynth":
                out.append((node.lineno, mod))
    return out


def test_robot_package_imports_nothing_else_from_qsynth():
    files = sorted(ROBOT.glob("*.py"))
    assert {"model.py", "params.py", "simulate.py", "timing.py"} <= {f.name for f in files}
    bad = [f"{f.name}:{line}: {mod}" for f in files for line, mod in _qsynth_imports(f)
           if not (mod == "qsynth.robot" or mod.startswith("qsynth.robot."))]
    assert not bad, "the robot package imports other qsynth modules:\n" + "\n".join(bad)


def test_the_import_checker_sees_relative_absolute_and_nested_imports(tmp_path):
    src = tmp_path / "x.py"
    src.write_text("from ..lti import a\nfrom . import model\nimport qsynth.synth\n"
                   "def f():\n    from qsynth.errors import DataError\n    from .simulate import b\n")
    mods = [m for _, m in _qsynth_imports(src)]
    assert mods == ["qsynth.lti", "qsynth.robot.model", "qsynth.synth", "qsynth.errors", "qsynth.robot.simulate"]


def test_experiments_left_the_robot_package():
    assert not (ROBOT / "experiments.py").exists()
    import qsynth.experiments as ex
    import qsynth.robot as robot

    assert not hasattr(robot, "RobotSetup") and hasattr(ex, "RobotSetup")
