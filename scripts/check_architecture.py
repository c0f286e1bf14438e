"""Checks the shape of the code: no plant-name comparisons outside the plant modules, no import cycles
between the project's modules, and the sizes of the largest module and the longest function.

    python scripts/check_architecture.py [--root .]     # exits 1 on a name comparison or a cycle
"""

from __future__ import annotations

import argparse
import ast
import sys
from dataclasses import dataclass
from pathlib import Path

import networkx as nx  # comes with torch

# Where the project's importable packages live, relative to the repository root.
PACKAGE_ROOTS = (".", "datasets", "policies", "robots")
PACKAGES = ("ppg_lerobot", "ppg_datasets", "lerobot_policy_srpnet", "ppg_experiments", "lerobot_robot_ppg")
PLANT_NAMES = ("vines", "dracaena")
PLANT_MODULES = "ppg_lerobot.plants"  # the only place a plant's name may decide behaviour


@dataclass
class Module:
    name: str
    path: Path
    tree: ast.Module
    is_package: bool


def project_modules(root: Path) -> dict[str, Module]:
    """Every module of the project's packages, and the scripts (as ``scripts.<name>``)."""
    modules = {}
    for path in sorted((root / "scripts").glob("*.py")):
        name = f"scripts.{path.stem}"
        modules[name] = Module(name, path, ast.parse(path.read_text(), str(path)), False)
    for base in PACKAGE_ROOTS:
        for package in PACKAGES:
            for path in sorted((root / base / package).rglob("*.py")) if (root / base / package).is_dir() else []:
                parts = path.relative_to(root / base).with_suffix("").parts
                is_package = parts[-1] == "__init__"
                name = ".".join(parts[:-1] if is_package else parts)
                modules[name] = Module(name, path, ast.parse(path.read_text(), str(path)), is_package)
    return modules


def _resolve(module: Module, node: ast.ImportFrom) -> str:
    if not node.level:
        return node.module or ""
    parts = module.name.split(".")
    base = parts if module.is_package else parts[:-1]
    base = base[: len(base) - node.level + 1]
    return ".".join([*base, node.module] if node.module else base)


def import_graph(modules: dict[str, Module]) -> dict[str, set[str]]:
    """Module -> the project modules it imports, at import time or inside a function (a deferred import
    still ties the two modules together; TYPE_CHECKING blocks are skipped)."""

    def target(name: str) -> str | None:
        while name and name not in modules:
            name = name.rpartition(".")[0]
        return name or None

    graph: dict[str, set[str]] = {name: set() for name in modules}
    for module in modules.values():
        for node in _imports(module.tree.body):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = _resolve(module, node)
                names = [f"{base}.{a.name}" for a in node.names] + [base]
            for name in names:
                found = target(name)
                if found and found != module.name:
                    graph[module.name].add(found)
        # importing a submodule first runs its parents' __init__
        parent = module.name.rpartition(".")[0]
        if parent in modules:
            graph[module.name].add(parent)
    return graph


def _imports(body):
    for node in body:
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            continue
        if isinstance(node, ast.Import | ast.ImportFrom):
            yield node
        else:
            for child in ast.iter_child_nodes(node):
                if isinstance(child, ast.stmt):
                    yield from _imports([child])


def import_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Groups of modules that import each other, directly or through others, ignoring package -> own
    submodule edges (a package's __init__ importing its submodules is how packages work)."""
    edges = nx.DiGraph([(a, b) for a, bs in graph.items() for b in bs if not b.startswith(a + ".")])
    return sorted(sorted(group) for group in nx.strongly_connected_components(edges) if len(group) > 1)


def plant_name_comparisons(modules: dict[str, Module]) -> list[str]:
    """``x == "vines"``, ``"dracaena" != y``, ``x in ("vines", ...)`` and ``match`` cases on a plant name,
    outside the plant modules."""
    found = []
    for module in modules.values():
        if module.name == PLANT_MODULES or module.name.startswith(PLANT_MODULES + "."):
            continue
        for node in ast.walk(module.tree):
            constants = []
            if isinstance(node, ast.Compare):
                for operand in [node.left, *node.comparators]:
                    if isinstance(operand, ast.Constant):
                        constants.append(operand.value)
                    elif isinstance(operand, ast.Tuple | ast.List | ast.Set):
                        constants += [e.value for e in operand.elts if isinstance(e, ast.Constant)]
            elif isinstance(node, ast.MatchValue) and isinstance(node.value, ast.Constant):
                constants.append(node.value.value)
            if any(c in PLANT_NAMES for c in constants):
                found.append(f"{module.path}:{node.lineno}: {ast.unparse(node)}")
    return found


def sizes(modules: dict[str, Module]) -> tuple[tuple[int, str], tuple[int, str]]:
    """(lines, module) of the largest module and (lines, function) of the longest function."""
    largest = max((len(m.path.read_text().splitlines()), str(m.path)) for m in modules.values())
    longest = max(
        (node.end_lineno - node.lineno + 1, f"{m.path}:{node.lineno} {node.name}")
        for m in modules.values()
        for node in ast.walk(m.tree)
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef)
    )
    return largest, longest


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--root", default=str(Path(__file__).resolve().parents[1]))
    args = parser.parse_args()
    modules = project_modules(Path(args.root))
    comparisons = plant_name_comparisons(modules)
    cycles = import_cycles(import_graph(modules))
    (module_lines, module), (function_lines, function) = sizes(modules)
    print(f"{len(modules)} modules")
    print(f"plant-name comparisons outside {PLANT_MODULES}: {len(comparisons)}")
    print("".join(f"  {c}\n" for c in comparisons), end="")
    print(f"import cycles: {len(cycles)}")
    print("".join(f"  {' <-> '.join(c)}\n" for c in cycles), end="")
    print(f"largest module: {module} ({module_lines} lines)")
    print(f"longest function: {function} ({function_lines} lines)")
    return 1 if comparisons or cycles else 0


if __name__ == "__main__":
    sys.exit(main())
