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


@pytest.fixture(scope="session")
def tiny_model(tmp_path_factory, mug_data):
    """A barely trained mug model whose every slot decodes as existing (so generated shapes have parts)."""
    from sdm_core.nets.separate import train_separate
    from sdm_core.nets.training import TrainConfig
    from tests.nets.test_nets import _pin_existence

    model_dir = train_separate(mug_data, tmp_path_factory.mktemp("tiny") / "model",
                               TrainConfig(partvae_steps=2, spvae_steps=2, batch_size=4))
    _pin_existence(model_dir, 2)
    return model_dir
