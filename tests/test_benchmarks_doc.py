"""docs/benchmarks.md is generated from the stored benchmark results, and `make bench` runs every
benchmark (no benchmark runs here: the generator only reads files)."""

from __future__ import annotations

import importlib.util
import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "benchmarks"


def _render():
    spec = importlib.util.spec_from_file_location("bench_render", BENCH / "render.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_doc_is_what_the_generator_makes_of_the_committed_results():
    render = _render()
    page = render.build()
    doc = (ROOT / "docs" / "benchmarks.md").read_text()
    assert doc == page, "docs/benchmarks.md is out of date: run make bench-docs"


def test_every_benchmark_script_runs_in_make_and_writes_a_stored_result():
    render = _render()
    commands = render.make_commands()
    assert set(commands) == {"bench", "bench-long"}
    run = {m for cmds in commands.values() for c in cmds
           for m in re.findall(r"benchmarks/(bench_\w+)\.py", c)}
    scripts = {p.stem for p in BENCH.glob("bench_*.py")}
    assert scripts == run, f"not in make bench / bench-long: {sorted(scripts - run)}"
    stored = {json.loads(p.read_text())["benchmark"] for p in (BENCH / "results").glob("*.json")}
    assert scripts <= stored, f"no stored result of {sorted(scripts - stored)}"
    # and the page lists exactly these commands, under their target
    doc = (ROOT / "docs" / "benchmarks.md").read_text()
    for target, cmds in commands.items():
        block = doc.split(f"`make {target}`: ", 1)[1].split("```sh\n", 1)[1].split("```", 1)[0]
        assert block.splitlines() == cmds


def test_every_table_number_of_the_page_is_a_number_of_a_results_file():
    """Each table row of the page is a row of a stored table, cell by cell (the numbers are
    not typed into the template)."""
    render = _render()
    stored = render.load_results()
    rows = {tuple(render._cell(v) for v in row)
            for d in stored.values() for t in d["tables"] for row in t["rows"]}
    doc = (ROOT / "docs" / "benchmarks.md").read_text()
    table_rows = [ln for ln in doc.splitlines() if ln.startswith("| ")
                  and not re.match(r"^\|[-|]+\|$", ln)]
    heads = {"| " + " | ".join(t["columns"]) + " |"
             for d in stored.values() for t in d["tables"]}
    body = [ln for ln in table_rows if ln not in heads]
    assert body, "no table rows on the page"
    for ln in body:
        cells = tuple(c.strip().replace("\\|", "|")
                      for c in re.split(r"(?<!\\)\|", ln.strip())[1:-1])
        assert cells in {tuple(c.replace("\\|", "|") for c in r) for r in rows}, ln
    template = (BENCH / "template.md").read_text()
    assert not re.search(r"^\|", template, re.M), "a table typed into the template"


def test_results_files_are_small_and_say_where_they_ran():
    for p in (BENCH / "results").glob("*.json"):
        assert p.stat().st_size < 8000, p
        d = json.loads(p.read_text())
        assert d["command"].split()[-1] and "benchmarks/" in d["command"], p
        assert {"cpu", "cores", "python", "numpy", "casadi"} <= set(d["machine"]), p
        assert d["tables"] and all(len(r) == len(t["columns"])
                                   for t in d["tables"] for r in t["rows"]), p


def test_a_marker_without_its_results_file_and_an_unshown_file_are_errors(tmp_path):
    render = _render()
    stored = {"bench_x": {"benchmark": "bench_x", "benchmark_file": "bench_x.json",
                          "command": "python benchmarks/bench_x.py", "date": "d",
                          "version": "v", "wall_s": 1.0, "load_average": [1.0, 2.0],
                          "machine": {"cpu": "CPU", "cores": 2, "python": "3.11"},
                          "tables": [{"title": "T", "columns": ["a", "b"],
                                      "rows": [[1.5, None], ["x|y", True]], "notes": ["n"]}],
                          "notes": ["finding"]}}
    page = render.render("A\n{{results bench_x}}\n", stored, {})
    assert "| 1.5 | - |" in page and "| x\\|y | yes |" in page and "* finding" in page
    assert "Command: `python benchmarks/bench_x.py`" in page and "CPU, 2 cores" in page
    with pytest.raises(render.RenderError, match="no benchmarks/results/bench_y.json"):
        render.render("{{results bench_x}} {{results bench_y}}", stored, {})
    with pytest.raises(render.RenderError, match="bench_x.json"):
        render.render("no markers", stored, {})
