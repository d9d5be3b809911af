"""SDMNet.decode_vectors' geometry path against an oracle that decodes every part on its own."""

from pathlib import Path

import numpy as np

from tests.deps import need

torch = need("torch")

from sdm_core.categories import get_category  # noqa: E402
from sdm_core.datasets import make_shape, perturb  # noqa: E402
from sdm_core.datasets.dataset import denormalize_features  # noqa: E402
from sdm_core.geometry import get_template, place_in_box, reconstruct  # noqa: E402
from sdm_core.nets import SPVAE, PartVAE, PartVAEConfig, SPVAEConfig  # noqa: E402
from sdm_core.nets.model import SDMNet  # noqa: E402
from sdm_core.nets.separate import partvae_groups  # noqa: E402
from sdm_core.structures import Box  # noqa: E402
from sdm_core.support import encode_layout, vector_blocks  # noqa: E402
from sdm_core.support.representation import slot_names  # noqa: E402

#: the features of the undeformed template: no rotation, identity stretch
IDENTITY = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0, 1.0])


def _chair_model() -> SDMNet:
    """A chair model at 4.8K with fresh networks, shared between labels as training shares them (the arms'
    pair, the legs' pairs and the four stretcher slots each decode through one network), and per-label
    statistics of different widths around the undeformed template."""
    torch.manual_seed(0)
    tpl, spec = get_template("4.8k"), get_category("chair")
    labels = sorted({label for label, _ in spec.slots})
    partvaes, minimum, maximum = {}, {}, {}
    for _, members in partvae_groups(labels, spec):
        vae = PartVAE(PartVAEConfig(n_vertices=tpl.n_vertices), tpl.neighbors).eval()
        for label in members:
            partvaes[label] = vae
    for k, label in enumerate(labels):
        width = 0.02 * (k + 1) * np.linspace(0.5, 1.5, tpl.n_vertices)[:, None]
        minimum[label], maximum[label] = IDENTITY - width, IDENTITY + 2 * width
    n = spec.n_slots
    spvae = SPVAE(SPVAEConfig(input_dim=n * vector_blocks(n).width)).eval()
    return SDMNet(Path("unsaved"), {"category": "chair", "resolution": "4.8k"}, partvaes, spvae, minimum, maximum)


def test_slots_that_share_a_network_decode_in_one_call_with_what_each_part_decodes_to_alone(monkeypatch):
    net = _chair_model()
    spec, n = net.spec, net.spec.n_slots
    rng = np.random.default_rng(3)
    layouts = [perturb(make_shape("chair", seed, base="legs").layout, seed=seed) for seed in range(3)]
    reps = np.stack([encode_layout(lay, spec, latents=rng.normal(size=(lay.n_parts, 64))) for lay in layouts])
    calls = []
    real = PartVAE.decode_channel_major
    monkeypatch.setattr(PartVAE, "decode_channel_major", lambda self, z: (calls.append(len(z)), real(self, z))[1])
    shapes = net.decode_vectors(reps, refine=False)
    present = {spec.slots[s][0] for s in range(n) if reps[:, s, 0].max() > 0.5}
    assert len(calls) == len({id(net.partvaes[label]) for label in present}) < len([s for s in range(n)
                                                                                     if reps[:, s, 0].max() > 0.5])
    assert sum(calls) == sum(lay.n_parts for lay in layouts)
    names, latent = slot_names(spec), vector_blocks(n).latent
    monkeypatch.setattr(PartVAE, "decode_channel_major", real)
    for b, shape in enumerate(shapes):
        assert shape.status == "ok" and len(shape.parts) == layouts[b].n_parts
        for name, label, mesh in shape.parts:
            s = names.index(name)
            with torch.no_grad():  # the oracle: this part alone through its network, denormalized in float64
                alone = net.partvaes[label].decode(torch.as_tensor(reps[b, s, latent][None], dtype=torch.float32))
            feats = denormalize_features(alone[0].numpy(), net.minimum[label], net.maximum[label])
            part = shape.layout.part(name)
            expect = place_in_box(reconstruct(feats, template=net.template),
                                  Box(part.center, np.maximum(part.half_size, 1e-9)), fit="scale")
            assert np.allclose(mesh.vertices, expect, rtol=0, atol=1e-5), name
