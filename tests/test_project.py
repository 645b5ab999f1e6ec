"""Project-level promises: the README's quick start, CI running it, style, layering."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
LAYERS = ["config", "world", "render", "perception", "actions", "policies", "motion", "robots"]


def _quickstart(which: str) -> str:
    out = subprocess.run([sys.executable, str(ROOT / ".ci" / "quickstart.py"), which],
                         check=True, capture_output=True, text=True)
    return out.stdout.strip()


def test_quick_start_has_exactly_two_lines_and_ci_runs_the_second():
    text = (ROOT / "README.md").read_text()
    block = text.split("## Quick start", 1)[1].split("```bash\n", 1)[1].split("```", 1)[0]
    lines = [line for line in block.splitlines() if line.strip()]
    assert len(lines) == 2
    assert _quickstart("test") == lines[1]
    assert "[test]" in lines[1] and "pytest" in lines[1]
    ci = (ROOT / ".ci" / "run").read_text()
    assert "quickstart.py test" in ci and 'bash -c "$test_command"' in ci
    assert "set -euo pipefail" in ci


def test_torch_if_required_is_pinned_to_the_cpu_wheel():
    text = (ROOT / "pyproject.toml").read_text()
    for line in text.splitlines():
        if line.strip().startswith('"torch'):
            assert "==2.13.0" in line


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
        elif isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
    return names


def _layer(module: str) -> int | None:
    parts = module.split(".")
    if parts[0] != "staxbt" or len(parts) < 2:
        return None
    return LAYERS.index(parts[1]) if parts[1] in LAYERS else len(LAYERS)


@pytest.mark.parametrize("layer", LAYERS[1:])
def test_a_lower_layer_never_imports_a_higher_one(layer):
    folder = ROOT / "staxbt" / layer
    if not folder.exists():
        pytest.skip(f"{layer} not written yet")
    own = LAYERS.index(layer)
    for path in folder.rglob("*.py"):
        for module in _imports(path):
            other = _layer(module)
            assert other is None or other <= own, f"{path.relative_to(ROOT)} imports {module}"


def test_ruff_is_clean():
    result = subprocess.run([sys.executable, "-m", "ruff", "check", "staxbt", "tests",
                             "benchmarks"], cwd=ROOT, capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
