"""Mesh convolution, PartVAE and SP-VAE: an oracle for the convolution, shapes, gradients, training."""

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from sdm_core.geometry import get_template  # noqa: E402
from sdm_core.nets import SPVAE, MeshConv, PartVAE, PartVAEConfig, SPVAEConfig, kl_divergence  # noqa: E402
from sdm_core.nets.meshconv import neighbor_table  # noqa: E402


@pytest.fixture(scope="module")
def tpl():
    return get_template("4.8k")


def test_mesh_convolution_matches_a_loop(tpl):
    torch.manual_seed(0)
    conv = MeshConv(9, 5, tpl.neighbors)
    x = torch.randn(2, tpl.n_vertices, 9)
    y = conv(x).detach().numpy()
    w_own, b = conv.own.weight.detach().numpy(), conv.own.bias.detach().numpy()
    w_ring = conv.ring.weight.detach().numpy()
    xs = x.numpy()
    for batch in (0, 1):
        for v in (0, 57, 1200, tpl.n_vertices - 1):
            ring = [int(j) for j in tpl.neighbors[v] if j >= 0]
            expected = w_own @ xs[batch, v] + b + w_ring @ xs[batch, ring].mean(axis=0)
            assert np.allclose(y[batch, v], expected, atol=1e-5)


def test_neighbor_table_rejects_isolated_vertices():
    with pytest.raises(ValueError, match="isolated vertex"):
        neighbor_table(np.array([[1, -1], [-1, -1]]))


def test_partvae_shapes_gradients_and_training(tpl):
    torch.manual_seed(0)
    vae = PartVAE(PartVAEConfig(n_vertices=tpl.n_vertices), tpl.neighbors)
    x = 0.5 * torch.tanh(torch.randn(4, tpl.n_vertices, 9))
    mu, logvar = vae.encode(x)
    assert mu.shape == (4, 64) and logvar.shape == (4, 64)
    assert vae.decode(mu).shape == (4, tpl.n_vertices, 9)
    terms = vae.loss(x)
    terms["total"].backward()
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in vae.parameters())
    opt = torch.optim.Adam(vae.parameters(), lr=1e-3)
    first = None
    for _ in range(20):
        opt.zero_grad()
        loss = vae.loss(x, sample=False)["recon"]
        loss.backward()
        opt.step()
        first = first if first is not None else loss.item()
    assert loss.item() < 0.7 * first
    with pytest.raises(ValueError, match="one row per vertex"):
        PartVAE(PartVAEConfig(n_vertices=10), tpl.neighbors)


def test_spvae_shapes_gradients_training_and_determinism():
    def make():
        torch.manual_seed(3)
        return SPVAE(SPVAEConfig(input_dim=37))

    a, b = make(), make()
    assert all(torch.equal(p, q) for p, q in zip(a.parameters(), b.parameters()))
    x = torch.rand(16, 37)
    recon, mu, logvar = a(x)
    assert recon.shape == (16, 37) and mu.shape == (16, 128)
    torch.manual_seed(1)
    la = a.loss(x)["total"]
    torch.manual_seed(1)
    lb = b.loss(x)["total"]
    assert torch.equal(la, lb)
    la.backward()
    assert all(p.grad is not None for p in a.parameters())
    opt = torch.optim.Adam(a.parameters(), lr=1e-3)
    start = a.loss(x, sample=False)["recon"].item()
    for _ in range(30):
        opt.zero_grad()
        a.loss(x, sample=False)["recon"].backward()
        opt.step()
    assert a.loss(x, sample=False)["recon"].item() < 0.5 * start


def test_kl_divergence_is_zero_at_the_prior_and_matches_the_formula():
    mu, logvar = torch.zeros(3, 4), torch.zeros(3, 4)
    assert float(kl_divergence(mu, logvar)) == 0.0
    mu, logvar = torch.full((1, 2), 1.0), torch.full((1, 2), np.log(4.0))
    # per dimension: 0.5 (sigma^2 + mu^2 - 1 - log sigma^2) = 0.5 (4 + 1 - 1 - log 4)
    assert float(kl_divergence(mu, logvar)) == pytest.approx(2 * 0.5 * (4 - np.log(4.0)), rel=1e-6)
