"""The architecture's one-way rule, held against the real imports of `workbench/`.

`docs/architecture.md` draws the layers and their import arrows as a Mermaid graph and lists the
layer order. Every import in the package (also inside functions) is parsed here:

* an import between two layers must be an arrow of the diagram, and every arrow of the diagram
  must be an import that exists (the diagram cannot rot in either direction);
* every arrow points down the layer order (no upward import, no cycle);
* layers do not import the third-party packages of higher layers (no CasADi in the model or the
  config, no DART or pinocchio in the MPC, no plotting or cluster below the study).

Also: no function is longer than `MAX_LINES` lines of code unless its docstring says why.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "workbench"
DOC = ROOT / "docs" / "architecture.md"
BASE = "base"  # errors.py, tomlio.py, __init__.py: importable from every layer
#: third-party packages a layer must not import
FORBIDDEN = {
    "model": {"casadi", "dartpy", "pinocchio", "matplotlib", "distributed", "dask"},
    "config": {"casadi", "dartpy", "pinocchio", "matplotlib", "distributed", "dask"},
    "mpc": {"dartpy", "pinocchio", "matplotlib", "distributed", "dask"},
    "sim": {"matplotlib", "distributed", "dask"},
    "codegen": {"dartpy", "pinocchio", "matplotlib", "distributed", "dask"},
    BASE: {"casadi", "dartpy", "pinocchio", "matplotlib", "distributed", "dask", "numpy"},
}
MAX_LINES = 80
WHY = "longer than 80 lines because"


def layer_of(module: str) -> str:
    """`workbench.mpc.problem` -> "mpc"; the cli module is "cli"; base modules "base"."""
    parts = module.split(".")
    if len(parts) == 1 or parts[1] in ("errors", "tomlio", "__main__"):
        return BASE
    return parts[1]


def module_of(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imports_of(path: Path) -> list[tuple[str, int]]:
    """Absolute names of every module imported by a file (relative imports resolved)."""
    mod = module_of(path)
    package = mod if path.name == "__init__.py" else mod.rsplit(".", 1)[0]
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [(a.name, node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module
            if node.module is None or target in ("workbench",):
                # `from . import x` / `from workbench import x`: x is a module of that package
                out += [(f"{target}.{a.name}", node.lineno) for a in node.names]
            else:
                out.append((target, node.lineno))
    return out


def package_files() -> list[Path]:
    return sorted(p for p in PKG.rglob("*.py") if "templates" not in p.parts)


def real_edges() -> dict[tuple[str, str], str]:
    """(importing layer, imported layer) -> one place where it happens."""
    edges = {}
    for path in package_files():
        src = layer_of(module_of(path))
        for name, line in imports_of(path):
            if name.split(".")[0] != "workbench":
                continue
            dst = layer_of(name)
            if dst not in (src, BASE):
                edges.setdefault((src, dst), f"{path.relative_to(ROOT)}:{line} imports {name}")
    return edges


def doc_graph() -> tuple[set[tuple[str, str]], list[str]]:
    text = DOC.read_text()
    block = re.search(r"```mermaid\n(.*?)```", text, re.DOTALL)
    assert block, f"{DOC}: no ```mermaid block"
    edges = set()
    for a, b in re.findall(r"^\s*(\w+)(?:\[[^\]]*\])?\s*-->\s*(\w+)", block.group(1), re.M):
        edges.add((a, b))
    order = re.search(r"Layer order, top to bottom: (.*)\.", text)
    assert order, f"{DOC}: no 'Layer order, top to bottom: ...' line"
    return edges, [s.strip(" `") for s in order.group(1).split(",")]


def test_every_import_between_layers_is_an_arrow_of_the_diagram():
    drawn, _ = doc_graph()
    real = real_edges()
    undrawn = {e: where for e, where in real.items() if e not in drawn}
    assert not undrawn, "imports that the diagram does not draw (an upward import, or a new " \
        f"dependency to draw): {undrawn}"


def test_every_arrow_of_the_diagram_is_a_real_import():
    drawn, _ = doc_graph()
    stale = drawn - set(real_edges())
    assert not stale, f"arrows in docs/architecture.md with no such import: {sorted(stale)}"


def test_arrows_point_down_the_layer_order():
    drawn, order = doc_graph()
    layers = {p.parts[len(PKG.parts)] for p in package_files()
              if len(p.parts) > len(PKG.parts) + 1} | {"cli"}
    assert layers <= set(order), f"layers missing from the order: {layers - set(order)}"
    rank = {name: i for i, name in enumerate(order)}
    up = [(a, b) for a, b in drawn if rank[a] >= rank[b]]
    assert not up, f"arrows that point up the order {order}: {up}"


def test_lower_layers_do_not_import_the_packages_of_higher_ones():
    bad = []
    for path in package_files():
        layer = layer_of(module_of(path))
        for name, line in imports_of(path):
            if name.split(".")[0] in FORBIDDEN.get(layer, ()):
                bad.append(f"{path.relative_to(ROOT)}:{line} ({layer}) imports {name}")
    assert not bad, bad


def test_the_import_parser_sees_lazy_and_relative_imports(tmp_path):
    # a check of the checker: the names it reports for a file written here
    f = PKG / "sim" / "nominal.py"
    names = {n for n, _ in imports_of(f)}
    assert "workbench.mpc.controller" in names and "workbench.model.dynamics" in names
    stages = {n for n, _ in imports_of(PKG / "study" / "stages.py")}
    assert any(n.startswith("workbench.sim") for n in stages)  # imported inside a function


def test_no_function_is_longer_than_80_lines_unless_it_says_why():
    long = []
    for path in package_files():
        for node in ast.walk(ast.parse(path.read_text())):
            if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            body = node.body
            doc = ast.get_docstring(node) or ""
            if body and isinstance(body[0], ast.Expr) and isinstance(
                    getattr(body[0], "value", None), ast.Constant):
                body = body[1:]
            if not body:
                continue
            n = body[-1].end_lineno - body[0].lineno + 1
            if n > MAX_LINES and WHY not in " ".join(doc.split()):
                long.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.name} ({n} lines)")
    assert not long, f"functions over {MAX_LINES} lines without '{WHY} ...' in the docstring: " \
        f"{long}"
