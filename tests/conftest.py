"""Shared fixtures: paths into ../shared (read in place, never copied) and small inputs made in code."""

from __future__ import annotations

import os
from pathlib import Path

# One BLAS thread (set before NumPy loads; the servers and commands the tests start inherit it):
# the suite's matrices are small, and OpenBLAS's threads waiting on each other made SciPy's
# L-BFGS-B (the Bradley-Terry bootstrap) 14 times slower on 2 busy cores, for the same numbers.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import pytest  # noqa: E402

PROJECT_ROOT = Path(__file__).resolve().parents[1]
SHARED = PROJECT_ROOT.parent / "shared"
REFERENCE = SHARED / "reference" / "skeleton-pianist"
ASAP = SHARED / "data" / "asap-sample"


def pytest_configure(config) -> None:
    """Under pytest-xdist, each worker's torch takes its share of the cores: two workers on two
    cores, each running torch on two threads, spend much of their time waiting on each other."""
    workers = os.environ.get("PYTEST_XDIST_WORKER_COUNT")
    if workers:
        # and XLA (the mixed model's JAX) one thread, set before JAX loads
        os.environ.setdefault(
            "XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
        )
        import torch

        torch.set_num_threads(max(1, (os.cpu_count() or 1) // int(workers)))


# The order of the files: pytest-xdist's own (--dist loadfile hands out the files with the most
# tests first). Starting the longest files first instead (--no-loadscope-reorder and a list of
# them) was measured slower: 470 s against 445 s for the same tree, the CPU-bound files then
# running together and the browser files' waits together.


def _require(path: Path) -> Path:
    if not path.exists():
        pytest.skip(f"{path} is absent (the shared folder beside the project)")
    return path


@pytest.fixture(scope="session")
def reference_dir() -> Path:
    """The authors' pretrained network and their reference outputs."""
    return _require(REFERENCE)


@pytest.fixture(scope="session")
def asap_dir() -> Path:
    """The ASAP sample: real performances with beat annotations."""
    return _require(ASAP)


@pytest.fixture(scope="session")
def postgres_url():
    """A real PostgreSQL server (a throwaway cluster) for the survey's storage tests."""
    from tests.servers import throwaway_postgres

    with throwaway_postgres() as url:
        yield url


@pytest.fixture(scope="session")
def small_study_template(tmp_path_factory) -> Path:
    """``tests.helpers.small_study`` made once a session (its model is trained once); use
    :func:`small_study_copy` for a copy of one's own."""
    from tests.helpers import small_study

    return small_study(tmp_path_factory.mktemp("small-study-template"))


def small_study_copy(template: Path, root: Path) -> Path:
    """A copy of the session's small study (data, model, study file) under ``root``."""
    import shutil

    source = template.parents[1]
    shutil.copytree(source, root, dirs_exist_ok=True)
    return root / template.relative_to(source)
