import os
import pathlib
import shutil

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]


def prey_present() -> bool:
    """Whether tag-paper can run: its prey checkpoint is imported (mpeds prey import)."""
    env = os.environ.get("MPEDS_PREY")
    if env:
        return (pathlib.Path(env) / "model.safetensors").exists()
    return (ROOT / "datasets/external/tag-paper-prey/model.safetensors").exists()


needs_prey = pytest.mark.skipif(
    not prey_present(),
    reason="tag-paper needs the paper's prey (mpeds prey import); .ci/run runs it where it is imported",
)


@pytest.fixture
def workdir(tmp_path, monkeypatch):
    """A scratch directory that is also the cwd (verbs write relative paths)."""
    monkeypatch.chdir(tmp_path)
    return tmp_path
