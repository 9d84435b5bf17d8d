"""Fixtures for the network tests: one quick random artifact and one text encoder per
session (loading MiniLM takes seconds)."""

from __future__ import annotations

import warnings

import pytest
import torch


@pytest.fixture(autouse=True, scope="module")
def _one_thread():
    """One intra-op thread: these networks are small, and on a shared 2-core machine two
    OpenMP threads spin against other processes (measured 20x slower under load)."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(autouse=True)
def _quiet_torchscript():
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", category=DeprecationWarning, module="torch")
        yield


@pytest.fixture
def seeded():
    torch.manual_seed(0)
    return torch.Generator().manual_seed(0)


@pytest.fixture(scope="session")
def text_encoder():
    from policies.text_encoder import FrozenTextEncoder

    return FrozenTextEncoder()


@pytest.fixture(scope="session")
def quick_artifact(tmp_path_factory):
    """A random artifact of the quick preset (exported once per session)."""
    from policies.export import export_random

    return export_random(tmp_path_factory.mktemp("art") / "quick", seed=3, preset="quick")


@pytest.fixture(scope="session")
def loaded_quick(quick_artifact, text_encoder):
    from policies.artifact import load_artifact

    return load_artifact(quick_artifact, text_encoder=text_encoder)
