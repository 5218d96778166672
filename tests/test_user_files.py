"""Nothing of the user's is lost: ``codegen --out`` onto a previous package is refused without
--force and, with it, replaces only the files the package's manifest names (what the user added
inside stays, and is named); a directory this tool did not create is never written into; a
report rewrite replaces only the report's own files in figures/."""

import json
import shutil
import subprocess

import pytest
from conftest import WORKBENCH

from workbench import codegen
from workbench.cli import main
from workbench.config import Design
from workbench.errors import SpecError

STUDY = """
[study]
name = "mine"
[base]
walk.n_steps = 1
walk.t_final = 0.5
mpc.backend = "python"
[[designs]]
name = "B"
mpc.schedule = "uniform_80ms_x20"
"""


def _design():
    return Design.from_dict({"name": "B", "mpc.schedule": "uniform_80ms_x20",
                             "walk.n_steps": 1}, "test_user_files")


def _users_things(out):
    (out / "my_controller.c").write_text("int mine(void) { return 1; }\n")
    (out / "mynotes").mkdir()
    (out / "mynotes" / "todo.md").write_text("tune q\n")
    (out / "build").mkdir()
    (out / "build" / "CMakeCache.txt").write_text("# cmake\n")


def test_codegen_keeps_what_the_user_added_and_replaces_only_its_own_files(tmp_path):
    out = tmp_path / "pkg"
    codegen.generate_package(_design(), out, "qrqp", n_vectors=5, verify=False)
    manifest = json.loads((out / codegen.MARKER).read_text())["files"]
    assert {"cpmpc.c", "cpmpc.h", "Makefile", codegen.MARKER} <= set(manifest)
    assert set(manifest) == {p.relative_to(out).as_posix() for p in out.rglob("*")
                             if p.is_file()}
    _users_things(out)
    (out / "cpmpc.h").write_text("edited")  # a file of the package: --force replaces it
    with pytest.raises(SpecError, match="--force") as e:
        codegen.generate_package(_design(), out, "qrqp", n_vectors=5, verify=False)
    assert "\n" not in str(e.value) and (out / "cpmpc.h").read_text() == "edited"
    pkg = codegen.generate_package(_design(), out, "qrqp", n_vectors=5, verify=False,
                                   force=True)
    assert set(pkg.kept) == {"my_controller.c", "mynotes/", "build/"}
    assert (out / "my_controller.c").read_text() == "int mine(void) { return 1; }\n"
    assert (out / "mynotes" / "todo.md").read_text() == "tune q\n"
    assert (out / "build" / "CMakeCache.txt").read_text() == "# cmake\n"
    assert (out / "cpmpc.h").read_text() != "edited"
    # the user's files are not the package's: its manifest leaves them out
    again = json.loads((out / codegen.MARKER).read_text())["files"]
    assert not {"my_controller.c", "mynotes/todo.md", "build/CMakeCache.txt"} & set(again)
    assert not list(tmp_path.glob(".pkg*"))  # no temporary or old directory left
    # a package written before the manifest: the files the new package writes are its own
    meta = json.loads((out / codegen.MARKER).read_text())
    del meta["files"]
    (out / codegen.MARKER).write_text(json.dumps(meta))
    pkg = codegen.generate_package(_design(), out, "qrqp", n_vectors=5, verify=False,
                                   force=True)
    assert set(pkg.kept) == {"my_controller.c", "mynotes/", "build/"}
    assert (out / "mynotes" / "todo.md").read_text() == "tune q\n"


def test_cli_codegen_refuses_a_package_without_force_and_names_what_it_kept(tmp_path,
                                                                             monkeypatch):
    study = tmp_path / "s.toml"
    study.write_text(STUDY)
    out = tmp_path / "pkg"
    codegen.generate_package(_design(), out, "qrqp", n_vectors=5, verify=False)
    _users_things(out)
    before = sorted(p.relative_to(out).as_posix() for p in out.rglob("*"))
    r = subprocess.run([*WORKBENCH, "codegen", str(study), "--design", "B", "--out", str(out),
                        "--solver", "qrqp"], capture_output=True, text=True, timeout=300)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1 and "--force" in lines[0], r.stderr
    assert sorted(p.relative_to(out).as_posix() for p in out.rglob("*")) == before
    r = subprocess.run([*WORKBENCH, "codegen", str(study), "--design", "B", "--out", str(out),
                        "--solver", "qrqp", "--force"], capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr
    assert "kept 3 of yours" in r.stderr and "my_controller.c" in r.stderr, r.stderr
    assert (out / "mynotes" / "todo.md").is_file() and (out / "build").is_dir()
    # a directory the tool did not create: refused, with --force too, untouched
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "main.c").write_text("x")
    for extra in ([], ["--force"]):
        r = subprocess.run([*WORKBENCH, "codegen", str(study), "--design", "B", "--out",
                            str(foreign), "--solver", "qrqp", *extra], capture_output=True,
                           text=True, timeout=300)
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
        assert "did not create" in r.stderr
    assert [p.name for p in foreign.iterdir()] == ["main.c"]


def test_a_report_rewrite_touches_only_its_own_files(tmp_path, capsys):
    study = tmp_path / "s.toml"
    study.write_text(STUDY)
    out = tmp_path / "out"
    assert main(["run", str(study), "--out", str(out), "--workers", "1", "--quiet"]) == 0
    own = json.loads((out / ".report_files.json").read_text())
    assert "report.md" in own and any(f.startswith("figures/") for f in own)
    (out / "figures" / "my_plot.png").write_bytes(b"mine")
    (out / "figures" / "drafts").mkdir()
    (out / "figures" / "drafts" / "notes.txt").write_text("mine")
    stale = out / own[[f.startswith("figures/") for f in own].index(True)]
    assert main(["report", str(out)]) == 0
    assert (out / "figures" / "my_plot.png").read_bytes() == b"mine"
    assert (out / "figures" / "drafts" / "notes.txt").read_text() == "mine"
    assert stale.exists()  # written again
    again = json.loads((out / ".report_files.json").read_text())
    assert "figures/my_plot.png" not in again and sorted(again) == sorted(own)


def test_a_report_without_its_store_is_still_a_directory_of_this_tool(tmp_path):
    """What reports/* commit (no results.sqlite): with the report's manifest, a run may still
    write there."""
    from workbench.study.store import check_out_dir

    out = tmp_path / "out"
    study = tmp_path / "s.toml"
    study.write_text(STUDY)
    assert main(["run", str(study), "--out", str(out), "--workers", "1", "--quiet"]) == 0
    for name in ("results.sqlite", "runs", ".workbench-run.lock"):
        p = out / name
        if p.is_dir():
            shutil.rmtree(p)
        else:
            p.unlink(missing_ok=True)
    for p in out.glob("results.sqlite-*"):
        p.unlink()
    assert (out / ".report_files.json").is_file()
    check_out_dir(out)  # no error
