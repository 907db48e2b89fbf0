"""The package layers of docs/architecture.md hold: import-linter's contracts (pyproject.toml) and
no import cycle between any two of the project's modules."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import grimp
import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("fmu_plant", "controller", "cosim")
#: Cycles being removed by the redesign of issue 24 (each is a pair of modules); empty when it lands.
KNOWN_CYCLES: set[frozenset[str]] = set()


def cycles(imports: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(imports.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for module in sorted(imports):
        if module not in index:
            visit(module)
    return found


def test_the_cycle_finder_finds_a_cycle():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycle_between_modules():
    graph = grimp.build_graph(*PACKAGES)  # every import statement, at any depth in a module
    imports = {m: graph.find_modules_directly_imported_by(m) for m in graph.modules}
    found = [c for c in cycles(imports) if frozenset(c) not in KNOWN_CYCLES]
    assert found == [], f"import cycles: {found}"


def test_the_layers_hold():
    pytest.importorskip("importlinter", reason="import-linter is in the test extras: pip install -e '.[test]'")
    proc = subprocess.run([sys.executable, "-c", "from importlinter.cli import lint_imports_command; "
                           "lint_imports_command()"], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-2000:]
    assert "0 broken" in proc.stdout


DOC = ROOT / "docs" / "architecture.md"
GENERATED = {"model_config.h", "modelDescription.xml", "smc_state.h", "smc_constants.h"}  # written by a build
#: `path` in backquotes, a file of the checkout (from the root, or under a package named before it)
PATH_RE = re.compile(r"`((?:[\w.-]+/)*[\w.-]+\.(?:py|c|h|toml|md))(?:::(\w+))?`")


def test_every_file_and_test_the_architecture_names_exists():
    text = DOC.read_text(encoding="utf-8")
    missing = []
    for m in PATH_RE.finditer(text):
        path, test = m.group(1), m.group(2)
        if path in GENERATED:
            continue
        candidates = [ROOT / path, *(ROOT / p / path for p in (*PACKAGES, "cosim/execution", "cosim/studies",
                                                               "cosim/reports", "docs"))]
        found = next((c for c in candidates if c.is_file()), None)
        if found is None:
            missing.append(path)
        elif test and not re.search(rf"^def {test}\(", found.read_text(encoding="utf-8"), re.M):
            missing.append(f"{path}::{test}")
    for prefix in re.findall(r"`(tests/[\w/]+\.py)::(test_\w+)_\*`", text):
        source = (ROOT / prefix[0]).read_text(encoding="utf-8")
        if not re.search(rf"^def {prefix[1]}_", source, re.M):
            missing.append(f"{prefix[0]}::{prefix[1]}_*")
    assert not missing, f"docs/architecture.md names what does not exist: {missing}"
    assert len(PATH_RE.findall(text)) > 30  # the pattern still reads the document's names


def deferred_imports_without_a_reason(root: Path = ROOT) -> list[str]:
    """Imports of the project's own modules that are not at a module's top (nor under ``if
    TYPE_CHECKING:``) and say nowhere on their line or the two before it that they are deferred, and why."""
    import ast

    bad = []
    for package in PACKAGES:
        for path in sorted((root / package).rglob("*.py")):
            source = path.read_text(encoding="utf-8")
            lines = source.splitlines()
            tree = ast.parse(source)
            type_only = {id(n) for node in tree.body
                         if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test)
                         for n in ast.walk(node)}
            top = {id(node) for node in tree.body}
            for node in ast.walk(tree):
                if not isinstance(node, ast.Import | ast.ImportFrom) or id(node) in top or id(node) in type_only:
                    continue
                module = "." if isinstance(node, ast.ImportFrom) and node.level else (
                    node.module if isinstance(node, ast.ImportFrom) else node.names[0].name) or ""
                if not module.startswith((*PACKAGES, ".")):
                    continue
                context = " ".join(lines[max(0, node.lineno - 3):node.lineno]).lower()
                if "deferred" not in context:
                    bad.append(f"{path.relative_to(root)}:{node.lineno}: {lines[node.lineno - 1].strip()}")
    return bad


def test_every_deferred_import_of_the_project_says_why(tmp_path):
    assert deferred_imports_without_a_reason() == []
    (tmp_path / "cosim").mkdir()  # the check finds one that does not
    (tmp_path / "cosim" / "m.py").write_text("def f():\n    from . import x\n    return x\n")
    for package in PACKAGES[:2]:
        (tmp_path / package).mkdir()
    assert deferred_imports_without_a_reason(tmp_path) == ["cosim/m.py:2: from . import x"]


def test_the_kernels_operation_codes_are_the_step_plans():
    """The step plan's operation codes (cosim/execution/algorithm.py) are numbers the C kernel reads
    by its own enum: the two lists must be the same names in the same order."""
    from cosim.execution import algorithm

    kernel = (ROOT / "cosim" / "execution" / "c" / "kernel.c").read_text(encoding="utf-8")
    enum = re.search(r"enum cosim_op_code \{([^}]*)\}", kernel)
    assert enum is not None, "kernel.c has no enum cosim_op_code"
    names = [n.strip().removeprefix("OP_") for n in enum.group(1).split(",") if n.strip()]
    assert names == list(algorithm.OP_NAMES)
    assert [getattr(algorithm, n) for n in names] == list(range(len(names)))
