"""Every configuration dataclass checks itself when it is made (and by dataclasses.replace): the error
names the class, the field, the value and the range."""

import dataclasses

import pytest

from sdm_core.exceptions import InvalidInputError


def configs():
    from sdm_core.datasets.preparation import PrepareConfig
    from sdm_core.geometry import RegistrationConfig

    out = {"RegistrationConfig": RegistrationConfig(), "PrepareConfig": PrepareConfig()}
    try:
        from sdm_core.nets.end_to_end import EndToEndConfig
        from sdm_core.nets.partvae import PartVAEConfig
        from sdm_core.nets.spvae import SPVAEConfig
        from sdm_core.nets.training import TrainConfig
    except ImportError:  # the light install has no torch
        return out
    out.update({"PartVAEConfig": PartVAEConfig(2402), "SPVAEConfig": SPVAEConfig(100), "TrainConfig": TrainConfig(),
                "EndToEndConfig": EndToEndConfig()})
    return out


CASES = [
    ("RegistrationConfig", dict(stiffness=()), r"`RegistrationConfig.stiffness` must be a non-empty list of numbers > 0; got \(\)"),
    ("RegistrationConfig", dict(stiffness=(1.0, -2.0)), r"`RegistrationConfig.stiffness\[1\]` must be a float in the range \(0, inf\); got -2.0"),
    ("RegistrationConfig", dict(iterations=0), r"`RegistrationConfig.iterations` must be an integer >= 1; got 0"),
    ("RegistrationConfig", dict(samples=2.5), r"`RegistrationConfig.samples` must be an integer >= 100; got 2.5"),
    ("RegistrationConfig", dict(plane_weight=1.5), r"`RegistrationConfig.plane_weight` must be a float in the range \[0, 1\]; got 1.5"),
    ("RegistrationConfig", dict(max_normal_angle=4.0), r"`RegistrationConfig.max_normal_angle` must be a float in the range \[0, 3.14159\]"),
    ("RegistrationConfig", dict(seed=True), r"`RegistrationConfig.seed` must be an integer >= 0; got True"),
    ("PrepareConfig", dict(slots="stack"), r"slots"),
    ("PrepareConfig", dict(resolution="1k"), r"resolution must be one of"),
    ("PrepareConfig", dict(tolerance=0.7), r"`PrepareConfig.tolerance` must be a float in the range \(0.0, 0.5\); got 0.7"),
    ("PrepareConfig", dict(test_fraction=1.0), r"`PrepareConfig.test_fraction` must be a float in the range \[0, 1\); got 1.0"),
    ("PrepareConfig", dict(registration="fast"), r"`PrepareConfig.registration` must be a RegistrationConfig; got str"),
    ("PrepareConfig", dict(registration={"quality_points": 10}), r"`RegistrationConfig.quality_points` must be an integer >= 100; got 10"),
    ("RegistrationConfig", dict(fine_stiffness="0.1"), r"`RegistrationConfig.fine_stiffness` must be a list of numbers > 0; got '0.1'"),
    ("PrepareConfig", dict(category=""), r"`PrepareConfig.category` must be a category name or None; got ''"),
    ("PrepareConfig", dict(category_doc=[1]), r"`PrepareConfig.category_doc` must be an sdm-category document"),
    ("PartVAEConfig", dict(latent=0), r"`PartVAEConfig.latent` must be an integer >= 1; got 0"),
    ("PartVAEConfig", dict(kl_weight=-1), r"`PartVAEConfig.kl_weight` must be a float in the range \[0, inf\); got -1.0"),
    ("PartVAEConfig", dict(recon_reduction="max"), r"`PartVAEConfig.recon_reduction` must be one of 'sum', 'mean'; got 'max'"),
    ("SPVAEConfig", dict(hidden=()), r"`SPVAEConfig.hidden` must be a non-empty list of layer widths; got \(\)"),
    ("SPVAEConfig", dict(hidden=(64, 0)), r"`SPVAEConfig.hidden\[1\]` must be an integer >= 1; got 0"),
    ("SPVAEConfig", dict(l2_weight=float("nan")), r"`SPVAEConfig.l2_weight` must be finite; got nan"),
    ("TrainConfig", dict(batch_size=0), r"`TrainConfig.batch_size` must be an integer >= 1; got 0"),
    ("TrainConfig", dict(spvae_steps=-1), r"`TrainConfig.spvae_steps` must be an integer >= 0; got -1"),
    ("TrainConfig", dict(lr=0), r"`TrainConfig.lr` must be a float in the range \(0, inf\); got 0.0"),
    ("TrainConfig", dict(decay=0), r"`TrainConfig.decay` must be a float in the range \(0, 1\]; got 0.0"),
    ("TrainConfig", dict(grad_clip=-5), r"`TrainConfig.grad_clip` must be a float in the range \(0, inf\); got -5.0"),
    ("TrainConfig", dict(name=""), r"`TrainConfig.name` must be a non-empty string; got ''"),
    ("TrainConfig", dict(device=3), r"`TrainConfig.device` must be a device name"),
    ("EndToEndConfig", dict(chain_weight=-0.5), r"`EndToEndConfig.chain_weight` must be a float in the range \[0, inf\); got -0.5"),
]


@pytest.mark.parametrize("owner, change, message", CASES, ids=[f"{c[0]}-{next(iter(c[1]))}" for c in CASES])
def test_a_bad_field_is_refused_when_the_config_is_made(owner, change, message):
    base = configs().get(owner)
    if base is None:
        pytest.skip(f"{owner} needs torch")
    with pytest.raises(InvalidInputError, match=message):
        dataclasses.replace(base, **change)


def test_the_defaults_are_valid_and_lists_become_tuples():
    from sdm_core.geometry import RegistrationConfig

    for config in configs().values():
        assert dataclasses.replace(config) == config
    assert RegistrationConfig(stiffness=[3, 1]).stiffness == (3.0, 1.0)
    if "SPVAEConfig" in configs():
        from sdm_core.nets.spvae import SPVAEConfig

        assert SPVAEConfig(10, hidden=[32, 16]).hidden == (32, 16)  # as a model.json gives it


def test_a_prepare_config_nests_its_registration_and_reads_older_flat_documents():
    """PrepareConfig.registration is a RegistrationConfig (4000 points for the Chamfer figure by default);
    a stored document round-trips through from_dict, and one written when the registration fields were
    top-level (older datasets and models) reads into the nested form."""
    from dataclasses import asdict

    from sdm_core.datasets.preparation import PrepareConfig, prepare_registration
    from sdm_core.geometry import RegistrationConfig

    config = PrepareConfig(resolution="4.8k", registration=RegistrationConfig(iterations=2, quality_points=500))
    assert PrepareConfig().registration == prepare_registration() and prepare_registration().quality_points == 4000
    assert PrepareConfig.from_dict(asdict(config)) == config
    older = {"resolution": "4.8k", "stiffness": [10.0, 1.0], "fine_stiffness": [], "iterations": 2, "samples": 3000,
             "quality_points": 500, "split_seed": 3, "retired_field": 1}
    got = PrepareConfig.from_dict(older)
    assert got.registration == RegistrationConfig(stiffness=(10.0, 1.0), fine_stiffness=(), iterations=2, samples=3000,
                                                  quality_points=500)
    assert got.split_seed == 3 and got.resolution == "4.8k"


def test_the_command_line_reads_the_library_defaults():
    """sdm refine / sdm analyze take their defaults from the functions' own (sdm_core._defaults), so a
    changed default changes both."""
    import inspect

    from sdm_core._defaults import ANALYSIS, REFINE
    from sdm_core.cli.main import build_parser
    from sdm_core.refine import refine
    from sdm_core.support import analyze_shape

    parser = build_parser()
    refine_args = parser.parse_args(["refine", "x.json"])
    signature = inspect.signature(refine).parameters
    for name in ("backend", "alpha", "eps", "time_limit", "formulation"):
        assert getattr(refine_args, name) == signature[name].default == getattr(REFINE, name), name
    analyze_args = parser.parse_args(["analyze", "parts/", "-o", "x.json"])
    signature = inspect.signature(analyze_shape).parameters
    for name in ("tolerance", "length_tolerance"):
        assert getattr(analyze_args, name) == signature[name].default == getattr(ANALYSIS, name), name
