"""The layering rule: the engine never imports the HMI or viser, by name or at run time."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

ENGINE = Path(__file__).resolve().parents[1] / "engine"
FORBIDDEN = ("hmi", "viser")


def _imported_modules(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
        elif (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Attribute)
            and node.func.attr == "import_module"
            and node.args
            and isinstance(node.args[0], ast.Constant)
        ):
            names.add(str(node.args[0].value))
    return names


def test_no_engine_module_imports_the_hmi() -> None:
    offenders = {}
    for path in ENGINE.rglob("*.py"):
        bad = {m for m in _imported_modules(path) if m.split(".")[0] in FORBIDDEN}
        if bad:
            offenders[str(path.relative_to(ENGINE.parent))] = sorted(bad)
    assert not offenders


def test_dpc_commands_do_not_load_the_hmi() -> None:
    code = (
        "import sys\n"
        "from engine.cli.main import main\n"
        "main(['reproduce', 'noise', '--repeats', '1', '--json'])\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] in ('hmi', 'viser')))\n"
    )
    out = (
        subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
        .stdout.strip()
        .splitlines()[-1]
    )
    assert out == "[]"
