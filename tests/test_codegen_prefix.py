"""Two packages of two designs in one C program: ``workbench codegen --prefix``.

Every C name of a package is under ``cpmpc_`` by default, so two packages would define the
same symbols. With a prefix of its own each package's names are under it
(`workbench.codegen.prefix`): the two libraries link into one program, each exports only its
own prefix (nm), and each steps its own vectors interleaved with the other's as the Python
reference solved them. Needs a C compiler, make and nm."""

from __future__ import annotations

import shutil
import subprocess

import numpy as np
import pytest
from c_symbols import check_library, have_nm

from workbench import codegen
from workbench.codegen.build import cflags
from workbench.codegen.prefix import rename
from workbench.codegen.vectors import read_vectors
from workbench.config import Design
from workbench.errors import SpecError

pytestmark = pytest.mark.skipif(shutil.which("cc") is None or shutil.which("make") is None,
                                reason="needs a C compiler and make")

#: two designs of the paper (Table 1 and Tables 2-3) on a short walk
DESIGNS = {"walker_a": {"name": "C", "mpc.schedule": "table1"},
           "walker_b": {"name": "D", "mpc.schedule": "table2_3"}}
SHORT = {"walk.n_steps": 3, "walk.t_final": 0.5}
INPUTS = ("xi", "p_prev", "xi_ref", "con_a", "con_lb", "con_ub")

#: steps A and B interleaved, each on its own context, from raw inputs (the vectors' fields in
#: order, row-major doubles); prints "A|B index status P..." per step
DRIVER = r"""
#include <stdio.h>
#include <stdlib.h>
#include "a/cpmpc.h"
#include "b/cpmpc.h"
#define NA_IN (4 + 2 * WALKER_A_NP + 2 * WALKER_A_NR + 2 * WALKER_A_NR)
#define NB_IN (4 + 2 * WALKER_B_NP + 2 * WALKER_B_NR + 2 * WALKER_B_NR)
static walker_a_ctx ca;
static walker_b_ctx cb;
static double* load(const char* path, long per, long* n) {
  FILE* f = fopen(path, "rb");
  double* buf;
  long bytes;
  if (!f) return 0;
  fseek(f, 0, SEEK_END); bytes = ftell(f); fseek(f, 0, SEEK_SET);
  *n = bytes / (long)(sizeof(double) * per);
  buf = malloc((size_t)bytes);
  if (!buf || fread(buf, 1, (size_t)bytes, f) != (size_t)bytes) { fclose(f); return 0; }
  fclose(f);
  return buf;
}
int main(int argc, char** argv) {
  long na = 0, nb = 0, i;
  int k;
  double *a, *b, p[2], Pa[2 * WALKER_A_M], Pb[2 * WALKER_B_M];
  if (argc != 3) return 2;
  a = load(argv[1], NA_IN, &na); b = load(argv[2], NB_IN, &nb);
  if (!a || !b) return 3;
  walker_a_ctx_init(&ca); walker_b_ctx_init(&cb);
  for (i = 0; i < na || i < nb; ++i) {
    if (i < na) {
      const double* x = a + i * NA_IN;
      int st = walker_a_ctx_step(&ca, x, x + 2, x + 4, x + 4 + 2 * WALKER_A_NP,
                                 x + 4 + 2 * WALKER_A_NP + 2 * WALKER_A_NR,
                                 x + 4 + 2 * WALKER_A_NP + 3 * WALKER_A_NR, p, Pa);
      printf("A %ld %d", i, st);
      for (k = 0; k < 2 * WALKER_A_M; ++k) printf(" %.17g", Pa[k]);
      printf("\n");
    }
    if (i < nb) {
      const double* x = b + i * NB_IN;
      int st = walker_b_ctx_step(&cb, x, x + 2, x + 4, x + 4 + 2 * WALKER_B_NP,
                                 x + 4 + 2 * WALKER_B_NP + 2 * WALKER_B_NR,
                                 x + 4 + 2 * WALKER_B_NP + 3 * WALKER_B_NR, p, Pb);
      printf("B %ld %d", i, st);
      for (k = 0; k < 2 * WALKER_B_M; ++k) printf(" %.17g", Pb[k]);
      printf("\n");
    }
  }
  free(a); free(b);
  return 0;
}
"""


def make(path, target):
    r = subprocess.run(["make", "-s", f"CFLAGS={cflags()}", target], cwd=path,
                       capture_output=True, text=True, check=False)
    return r.returncode, r.stdout + r.stderr


@pytest.fixture(scope="module")
def pkgs(tmp_path_factory):
    """The two designs' packages (daqp), each under its prefix, in one directory: a/ and b/."""
    root = tmp_path_factory.mktemp("prefix")
    out = {}
    for (prefix, keys), sub in zip(DESIGNS.items(), ("a", "b"), strict=True):
        d = Design.from_dict({**keys, **SHORT}, "test_codegen_prefix")
        out[prefix] = codegen.generate_package(d, root / sub, "daqp", n_vectors=100,
                                               prefix=prefix)
    return root, out


def test_each_package_passes_its_test_and_exports_only_its_prefix(pkgs):
    _, out = pkgs
    for prefix, p in out.items():
        assert p.test_failed == 0 and p.test_passed == p.n_vectors
        header = (p.path / "cpmpc.h").read_text()
        assert f"int {prefix}_step(" in header and "cpmpc_step" not in header
        assert f"#define {prefix.upper()}_M " in header and "CPMPC_" not in header
        if have_nm():
            check_library(p.path, make)


def test_two_packages_link_into_one_program_and_step_as_python(pkgs, tmp_path):
    """Both libraries in one executable (a symbol of both would not link), stepped
    interleaved on their contexts: every step of each has the status and, within 1e-9 m, the
    plan that the Python reference gave for its vector."""
    root, out = pkgs
    for sub in ("a", "b"):
        rc, text = make(root / sub, "libcpmpc.a")
        assert rc == 0, text
    (root / "driver.c").write_text(DRIVER)
    exe = tmp_path / "driver"
    r = subprocess.run(["cc", *cflags().split(), "-I", str(root), str(root / "driver.c"),
                        str(root / "a" / "libcpmpc.a"), str(root / "b" / "libcpmpc.a"), "-lm",
                        "-o", str(exe)], capture_output=True, text=True, check=False)
    assert r.returncode == 0, r.stderr
    vec, files = {}, []
    for prefix, sub in zip(out, ("a", "b"), strict=True):
        v = read_vectors(out[prefix].path / codegen.VECTORS)
        raw = np.concatenate([np.concatenate([np.ravel(v[k][i]) for k in INPUTS])
                              for i in range(len(v["xi"]))])
        files.append(tmp_path / f"{sub}.bin")
        raw.astype("<f8").tofile(files[-1])
        vec[sub.upper()] = v
    run = subprocess.run([str(exe), *map(str, files)], capture_output=True, text=True,
                         check=False, timeout=120)
    assert run.returncode == 0, run.stderr
    seen = {"A": 0, "B": 0}
    for line in run.stdout.splitlines():
        who, i, st, *P = line.split()
        v, i = vec[who], int(i)
        assert int(st) == int(v["status"][i]), (who, i)
        assert np.max(np.abs(np.array(P, float) - np.ravel(v["P"][i]))) <= 1e-9, (who, i)
        seen[who] += 1
    assert seen == {"A": len(vec["A"]["xi"]), "B": len(vec["B"]["xi"])}
    for m in out.values():
        assert m.n_vectors >= 100


def test_rename_keeps_file_names_and_the_vector_magic():
    src = ('#include "cpmpc_config.h"\n#include "cpmpc.h"\nint cpmpc_step(void);\n'
           '#define CPMPC_M 4\nstatic const char m[] = "CPMPCV1";\nx = my_cpmpc_x;\n')
    out = rename(src, "walker_a")
    assert '#include "cpmpc_config.h"' in out and '#include "cpmpc.h"' in out
    assert "int walker_a_step(void);" in out and "#define WALKER_A_M 4" in out
    assert '"CPMPCV1"' in out and "my_cpmpc_x" in out


@pytest.mark.parametrize("bad", ["Walker", "9lives", "a-b", "walker_", ""])
def test_a_bad_prefix_is_refused_before_any_work(bad, tmp_path):
    d = Design.from_dict({**DESIGNS["walker_a"], **SHORT}, "test_codegen_prefix")
    with pytest.raises(SpecError, match="--prefix"):
        codegen.generate_package(d, tmp_path / "p", "daqp", prefix=bad)
    assert not (tmp_path / "p").exists()


def test_the_cli_refuses_a_bad_prefix_in_one_line(tmp_path):
    from conftest import WORKBENCH

    study = tmp_path / "s.toml"
    study.write_text('[study]\nname = "s"\nstages = ["nominal"]\n[base]\nwalk.n_steps = 2\n'
                     '[[designs]]\nname = "C"\nmpc.schedule = "table1"\n')
    r = subprocess.run([*WORKBENCH, "codegen", str(study), "--design", "C", "--out",
                        str(tmp_path / "pkg"), "--prefix", "Walker-C"],
                       capture_output=True, text=True)
    assert r.returncode == 2, r.stderr
    line = r.stderr.strip()
    assert len(line.splitlines()) == 1 and "Traceback" not in line
    assert "--prefix" in line and "Walker-C" in line
    assert not (tmp_path / "pkg").exists()
