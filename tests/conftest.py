import sys

import numpy as np
import pytest

#: the `workbench` command of the tests' subprocesses: this interpreter, the package under test
WORKBENCH = [sys.executable, "-c", "import sys; from workbench.cli import main; sys.exit(main())"]


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


@pytest.fixture(autouse=True, scope="session")
def _build_cache(tmp_path_factory):
    """One build cache of compiled MPC steps for the whole session (never the user's), also for
    the subprocesses and workers the tests start."""
    import os

    from workbench.codegen.cache import ENV

    old = os.environ.get(ENV)
    os.environ[ENV] = str(tmp_path_factory.mktemp("cpmpc-cache") / "cache")
    yield
    if old is None:
        os.environ.pop(ENV, None)
    else:
        os.environ[ENV] = old


@pytest.fixture(autouse=True, scope="session")
def _strict_c():
    """Every C build of the session with -Werror over the project's warnings (-std=c99 -Wall
    -Wextra, `workbench.codegen.build.WARN_FLAGS`): the packages, the loop builds, the tests'
    own make calls (`workbench.codegen.build.cflags`)."""
    import os

    from workbench.codegen.build import CFLAGS_ENV

    old = os.environ.get(CFLAGS_ENV)
    os.environ[CFLAGS_ENV] = "-Werror"
    yield
    if old is None:
        os.environ.pop(CFLAGS_ENV, None)
    else:
        os.environ[CFLAGS_ENV] = old


@pytest.fixture(scope="session")
def built_wheel(tmp_path_factory):
    """The project's wheel, built once per session from a copy of the tree (tests/wheels.py)."""
    from wheels import build_wheel

    return build_wheel(tmp_path_factory.mktemp("wheel"))


@pytest.fixture
def private_tmpfs(tmp_path):
    """tmp_path, once a tmpfs can be mounted on it in a private mount namespace (unshare -m, as
    root); the test is skipped with the reason otherwise. The test mounts it itself, inside the
    namespace of its own ``unshare -m`` command."""
    import os
    import shutil
    import subprocess

    if shutil.which("unshare") is None or os.geteuid() != 0:
        pytest.skip("needs unshare and root (a private mount namespace with a tmpfs)")
    probe = subprocess.run(["unshare", "-m", "sh", "-c", f"mount -t tmpfs tmpfs {tmp_path}"],
                           capture_output=True, text=True, check=False)
    if probe.returncode != 0:
        pytest.skip("cannot mount a tmpfs here: " + probe.stderr.strip()[:200])
    return tmp_path
