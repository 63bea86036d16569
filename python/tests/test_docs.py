"""Every ```python block of the docs runs as written (tests/docs.rs runs the sh blocks)."""

import pathlib
import re

import pytest

from conftest import ROOT

# ```python runs; ```python torch runs where torch is installed; ```python no-run is shown only.
BLOCK = re.compile(r"^```python( torch)?\n(.*?)^```", re.S | re.M)


def has_torch() -> bool:
    try:
        import torch  # noqa: F401
    except ImportError:
        return False
    return True


def blocks():
    for path in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        for k, (torch, code) in enumerate(BLOCK.findall(path.read_text())):
            marks = []
            if torch and not has_torch():
                marks = [pytest.mark.skip(reason="torch is not installed (pip install torch)")]
            yield pytest.param(code, id=f"{path.relative_to(ROOT)}#{k}", marks=marks)


@pytest.mark.parametrize("code", list(blocks()))
def test_block_runs(code, workdir):
    # The blocks run as from the repo root (they read datasets/), writing into a scratch dir.
    (workdir / "datasets").symlink_to(ROOT / "datasets")
    exec(compile(code, "<doc>", "exec"), {})


def test_there_are_python_blocks():
    assert len(list(blocks())) >= 3
