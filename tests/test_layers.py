"""The architecture's one-way rule, held against the real imports of `workbench/`.

`docs/architecture.md` draws the layers and their import arrows as a Mermaid graph and lists the
layer order. Every import in the package (also inside functions) is parsed here:

* an import between two layers must be an arrow of the diagram, and every arrow of the diagram
  must be an import that exists (the diagram cannot rot in either direction);
* every arrow points down the layer order (no upward import, no cycle);
* no two modules import each other, directly or around a longer circle, also through imports
  inside functions (which hide a circle from the import machinery without removing it);
* layers do not import the third-party packages of higher layers (no CasADi in the model or the
  config, no DART or pinocchio in the MPC, no plotting or cluster below the study);
* `workbench.tomlio` is the one module that imports ``tomllib`` (every TOML read goes through it).

Also: no function is longer than `MAX_LINES` lines of code unless its docstring says why.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "workbench"
DOC = ROOT / "docs" / "architecture.md"
BASE = "base"  # errors.py, tomlio.py, machine.py, __init__.py: importable from every layer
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
    if len(parts) == 1 or parts[1] in ("errors", "tomlio", "machine", "__main__"):
        return BASE
    return parts[1]


def module_of(path: Path, root: Path | None = None) -> str:
    rel = path.relative_to(root or ROOT).with_suffix("")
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


def _import_nodes(path: Path, root: Path | None = None):
    """(node, absolute module named by the statement) for every import statement of a file, at
    any depth of its AST (module level, functions, methods, conditionals)."""
    mod = module_of(path, root)
    package = mod if path.name == "__init__.py" else mod.rsplit(".", 1)[0]
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                yield node, ".".join(base + ([node.module] if node.module else []))
            else:
                yield node, node.module
        elif isinstance(node, ast.Import):
            yield node, None


def module_imports(path: Path, modules: set[str], root: Path | None = None
                   ) -> list[tuple[str, int]]:
    """The modules of `modules` a file imports, each with a line: ``import a.b`` is a.b,
    ``from a import b`` is a.b when that is a module, else a (a name defined in a). The parent
    packages that Python executes on the way are not counted (every ``__init__`` re-exporting
    its modules would be a circle)."""
    def known(name: str) -> str | None:
        while name and name not in modules:
            name = name.rpartition(".")[0]
        return name or None

    out = []
    for node, target in _import_nodes(path, root):
        names = [a.name for a in node.names]
        if isinstance(node, ast.Import):
            found = [known(n) for n in names]
        else:
            found = [f"{target}.{n}" if f"{target}.{n}" in modules else known(target)
                     for n in names]
        out += [(m, node.lineno) for m in found if m]
    return out


def module_graph() -> dict[str, dict[str, int]]:
    """module -> {module it imports: a line where it does} over the whole package."""
    files = {module_of(p): p for p in package_files()}
    graph = {}
    for mod, path in files.items():
        graph[mod] = {}
        for dst, line in module_imports(path, set(files)):
            if dst != mod:
                graph[mod].setdefault(dst, line)
    return graph


def cycles(graph: dict[str, dict]) -> list[list[str]]:
    """The import circles of a graph: its strongly connected components of more than one module
    (Tarjan, iterative), each sorted."""
    index, low, stack, on, out = {}, {}, [], set(), []
    for root in graph:
        if root in index:
            continue
        work = [(root, iter(graph[root]))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on.add(root)
        while work:
            v, edges = work[-1]
            w = next(edges, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(graph.get(w, ()))))
                elif w in on:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    out.append(sorted(comp))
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


def test_no_import_cycle_between_modules():
    graph = module_graph()
    found = []
    for comp in cycles(graph):
        members = set(comp)
        where = [f"{a} imports {b} (line {graph[a][b]})" for a in comp for b in graph[a]
                 if b in members]
        found.append(f"{' <-> '.join(comp)}: {'; '.join(where)}")
    assert not found, "import circles (move the shared names into a module below both, e.g. " \
        f"workbench/mpc/types.py): {found}"


def test_the_cycle_check_sees_a_circle_hidden_in_a_function(tmp_path):
    # a check of the checker: two modules written here, one importing the other at the top, the
    # other importing the first inside a function (the circle issue 22 found in workbench.mpc)
    pkg = tmp_path / "workbench" / "demo"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from .b import helper\n")
    (pkg / "b.py").write_text("def helper():\n    from workbench.demo.a import X\n    return X\n")
    (pkg / "c.py").write_text("from . import a\nfrom workbench.demo import b\n")
    files = {module_of(p, tmp_path): p for p in pkg.glob("*.py")}
    graph = {m: {d: n for d, n in module_imports(p, set(files), tmp_path) if d != m}
             for m, p in files.items()}
    assert graph["workbench.demo.a"] == {"workbench.demo.b": 1}
    assert graph["workbench.demo.b"] == {"workbench.demo.a": 2}  # inside the function
    assert graph["workbench.demo.c"] == {"workbench.demo.a": 1, "workbench.demo.b": 2}
    assert cycles(graph) == [["workbench.demo.a", "workbench.demo.b"]]
    assert cycles({"x": {"y": 1}, "y": {"z": 1}, "z": {"x": 1}, "w": {"x": 1}}) == \
        [["x", "y", "z"]]


def test_tomlio_is_the_one_toml_reader():
    # docs/architecture.md: every TOML file is parsed through workbench.tomlio (its SpecError
    # names the file); no other module imports tomllib / tomli
    bad = []
    for path in package_files():
        if path == PKG / "tomlio.py":
            continue
        for node, target in _import_nodes(path):
            names = [a.name if isinstance(node, ast.Import) else f"{target}.{a.name}"
                     for a in node.names]
            bad += [f"{path.relative_to(ROOT)}:{node.lineno} imports {n}" for n in names
                    if n.split(".")[0] in ("tomllib", "tomli") or n.endswith(".tomllib")]
    assert not bad, f"TOML read around workbench.tomlio (use tomlio.loads / tomlio.read): {bad}"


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
