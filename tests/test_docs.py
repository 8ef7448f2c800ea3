"""The documentation builds with warnings as errors (``pip install -e ".[docs]"``)."""

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

DOCS = Path(__file__).resolve().parent.parent / "docs"

_MISSING = [m for m in ("sphinx", "myst_parser", "furo") if importlib.util.find_spec(m) is None]


@pytest.mark.skipif(bool(_MISSING), reason=f"the docs need {', '.join(_MISSING)}: "
                    'pip install -e ".[docs]"')
def test_docs_build_without_warnings(tmp_path):
    """``sphinx-build -W --keep-going``: every page, every docstring autodoc reads, every
    image; a failure lists each warning."""
    out = tmp_path / "html"
    proc = subprocess.run(
        [sys.executable, "-m", "sphinx", "-b", "html", "-W", "--keep-going", "-q",
         "-d", str(tmp_path / "doctrees"), str(DOCS), str(out)],
        capture_output=True, text=True, cwd=tmp_path, timeout=300,
    )
    assert proc.returncode == 0, f"sphinx-build failed:\n{proc.stderr}\n{proc.stdout}"
    for page in ("index", "getting_started", "envs/tipfollow", "envs/obstaclecourse",
                 "physics", "tipfollow", "results", "benchmark", "api/index"):
        assert (out / f"{page}.html").is_file(), page
    # the Gymnasium-style Markdown of the env docstring became reST (rubric and table)
    html = (out / "envs" / "tipfollow.html").read_text()
    assert "## Action Space" not in html and "|-------|" not in html
    assert "Action Space" in html and "<table" in html
