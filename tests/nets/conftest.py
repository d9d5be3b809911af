"""Fixtures of the network tests."""

import pytest


@pytest.fixture(scope="session")
def mug_data(tmp_path_factory):
    """A tiny prepared dataset: 5 procedural mugs at 4.8K with a quick registration."""
    from sdm_core.datasets import load, prepare, procedural_sources
    from sdm_core.datasets.preparation import PrepareConfig
    from sdm_core.geometry import RegistrationConfig

    quick = PrepareConfig(resolution="4.8k", registration=RegistrationConfig(
        iterations=2, stiffness=(10.0, 1.0), fine_stiffness=(), samples=3000, quality_points=500))
    root = tmp_path_factory.mktemp("mugs") / "data"
    prepare(procedural_sources("mug", 5, seed=0), root, config=quick, progress=False)
    return load(root)
