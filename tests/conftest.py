import os

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture(autouse=True, scope="session")
def _logs_in_a_temporary_folder(tmp_path_factory):
    """Run the tests in a temporary working folder, so that MuJoCo's MUJOCO_LOG.TXT (its
    instability warnings, written to the working folder) and any default output folder
    stay out of the repository; the tests name repository files by absolute path."""
    here = os.getcwd()
    os.chdir(tmp_path_factory.mktemp("cwd"))
    try:
        yield
    finally:
        os.chdir(here)
