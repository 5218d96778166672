import numpy as np
import pytest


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
