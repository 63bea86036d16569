"""Every ```python block of the docs runs as written (tests/docs.rs runs the sh blocks)."""

import pathlib
import re

import pytest

from conftest import ROOT

BLOCK = re.compile(r"^```python\n(.*?)^```", re.S | re.M)


def blocks():
    for path in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        for k, code in enumerate(BLOCK.findall(path.read_text())):
            yield pytest.param(code, id=f"{path.relative_to(ROOT)}#{k}")


@pytest.mark.parametrize("code", list(blocks()))
def test_block_runs(code, workdir):
    # The blocks run as from the repo root (they read datasets/), writing into a scratch dir.
    (workdir / "datasets").symlink_to(ROOT / "datasets")
    exec(compile(code, "<doc>", "exec"), {})


def test_there_are_python_blocks():
    assert len(list(blocks())) >= 3
