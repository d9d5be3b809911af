"""Mesh convolution, PartVAE and SP-VAE: an oracle for the convolution, shapes, gradients, training."""

import re

import numpy as np
import pytest

from tests.deps import need

torch = need("torch")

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
    with torch.no_grad():  # inference takes the CSR product: the same numbers
        assert np.allclose(conv(x).numpy(), y, atol=1e-6)


def test_mesh_convolution_gradients_match_a_dense_reference(tpl):
    """The channel-major layers (CSR products, their own backward) against plain autograd through the
    dense averaging matrix in float64: outputs and every gradient."""
    from sdm_core.nets.meshconv import ring_mean_matrix

    torch.manual_seed(1)
    conv = MeshConv(9, 5, tpl.neighbors)
    x = torch.randn(3, tpl.n_vertices, 9, requires_grad=True)
    g = torch.randn(3, tpl.n_vertices, 5)
    conv(torch.tanh(x)).backward(g)  # tanh: the layer's input needs its gradient, as inside the PartVAE
    dense = ring_mean_matrix(tpl.neighbors).to_dense().double()
    xd = x.detach().double().requires_grad_()
    w_own, w_ring, b = (t.detach().double().requires_grad_() for t in (conv.own.weight, conv.ring.weight,
                                                                        conv.own.bias))
    h = torch.tanh(xd)
    y = h @ w_own.T + (dense @ h) @ w_ring.T + b
    y.backward(g.double())
    for ours, ref in ((x.grad, xd.grad), (conv.own.weight.grad, w_own.grad), (conv.ring.weight.grad, w_ring.grad),
                      (conv.own.bias.grad, b.grad)):
        assert torch.allclose(ours.double(), ref, rtol=1e-4, atol=1e-4 * float(ref.abs().max()))
    assert torch.allclose(conv(torch.tanh(x)).double(), y, atol=1e-5)


def test_mesh_convolution_layout_errors(tpl):
    from sdm_core.nets.meshconv import RingMean

    ring = RingMean(tpl.neighbors, 9)
    with pytest.raises(ValueError, match=r"features must be \(9, 2402, B\) channel-major; got \(2402, 9, 4\)"):
        ring(torch.zeros(tpl.n_vertices, 9, 4))
    with pytest.raises(ValueError, match="ring must average 5 channels over 2402 vertices; got 9 over 2402"):
        MeshConv(5, 5, tpl.neighbors, ring=ring)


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


def test_partvae_inference_decode_equals_the_training_decode_through_updates_and_loads(tpl):
    """Under no_grad the decoder reads a channel-major copy of its expand layer (cached); it must give the
    autograd path's numbers before and after an optimizer step, a state load and a channel count of 16."""
    torch.manual_seed(0)
    for channels in (9, 16):
        vae = PartVAE(PartVAEConfig(n_vertices=tpl.n_vertices, channels=channels), tpl.neighbors)
        z = torch.randn(5, 64)

        def both(vae=vae, z=z):
            with torch.no_grad():
                fast = vae.decode(z)
            return fast, vae.decode(z).detach()

        fast, ref = both()
        assert fast.shape == (5, tpl.n_vertices, 9)
        assert torch.allclose(fast, ref, atol=1e-6)
        opt = torch.optim.SGD(vae.parameters(), lr=0.05)
        (vae.decode(z) ** 2).mean().backward()
        opt.step()  # in place: the cache must notice
        stepped, ref = both()
        assert torch.allclose(stepped, ref, atol=1e-6) and not torch.allclose(stepped, fast, atol=1e-3)
        other = PartVAE(PartVAEConfig(n_vertices=tpl.n_vertices, channels=channels), tpl.neighbors)
        vae.load_state_dict(other.state_dict())
        loaded, ref = both()
        with torch.no_grad():
            assert torch.allclose(loaded, ref, atol=1e-6) and torch.allclose(loaded, other.decode(z), atol=1e-6)


def test_channel_major_decode_and_encode_under_no_grad_equal_the_autograd_path(tpl):
    """decode_channel_major is decode without its final transpose; the inference paths (numpy's tanh in
    place, the 32-bit CSR product) give the autograd path's numbers."""
    torch.manual_seed(1)
    vae = PartVAE(PartVAEConfig(n_vertices=tpl.n_vertices), tpl.neighbors)
    z, x = torch.randn(4, 64), torch.randn(3, tpl.n_vertices, 9)
    with torch.no_grad():
        cm = vae.decode_channel_major(z)
        mu, logvar = vae.encode(x)
    assert cm.shape == (9, tpl.n_vertices, 4)
    assert torch.allclose(cm.permute(2, 1, 0), vae.decode(z).detach(), atol=1e-6)
    ref_mu, ref_logvar = vae.encode(x)
    assert torch.allclose(mu, ref_mu.detach(), atol=1e-5) and torch.allclose(logvar, ref_logvar.detach(), atol=1e-5)
    assert vae.dec1.ring_mean.block.crow_indices().dtype == torch.int32


def test_inplace_tanh_is_tanh_in_place_and_leaves_autograd_to_torch():
    from sdm_core.nets.meshconv import inplace_tanh

    x = torch.linspace(-6.0, 6.0, 10001)
    ref = torch.tanh(x)
    with torch.no_grad():
        y = x.clone()
        assert inplace_tanh(y) is y and torch.allclose(y, ref, rtol=0, atol=2e-7)
        strided = x.clone()[::2]  # not contiguous: torch's kernel, the same numbers
        assert torch.allclose(inplace_tanh(strided), ref[::2], rtol=0, atol=2e-7)
    leaf = torch.linspace(-2.0, 2.0, 7, requires_grad=True)
    out = inplace_tanh(leaf * 1.0)  # autograd on: torch's tanh_, whose gradient is 1 - tanh^2
    out.sum().backward()
    assert torch.allclose(leaf.grad, 1 - torch.tanh(leaf.detach()) ** 2, atol=1e-6)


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


def _spvae_data():
    torch.manual_seed(0)
    return torch.rand(40, 37)


def test_training_resumes_exactly(tmp_path):
    from sdm_core.nets.training import TrainConfig, train_vae

    cfg = TrainConfig(batch_size=8, checkpoint_every=5, seed=4, decay_every=7)
    data = _spvae_data()

    def fresh():
        torch.manual_seed(11)
        return SPVAE(SPVAEConfig(input_dim=37, hidden=(64, 32, 16), latent=8))

    straight = fresh()
    full = train_vae(straight, data, 20, cfg, checkpoint=tmp_path / "a.pt")
    interrupted = fresh()
    train_vae(interrupted, data, 10, cfg, checkpoint=tmp_path / "b.pt")  # the run "stops" at step 10
    resumed = fresh()  # a new process: fresh weights, then the checkpoint
    rest = train_vae(resumed, data, 20, cfg, checkpoint=tmp_path / "b.pt", resume=True)
    assert [h["total"] for h in rest] == [h["total"] for h in full]
    assert all(torch.equal(p, q) for p, q in zip(straight.parameters(), resumed.parameters()))
    assert full[-1]["recon"] < full[0]["recon"]


def test_checkpoint_contents_and_errors(tmp_path):
    from sdm_core.exceptions import CheckpointError, InvalidInputError
    from sdm_core.nets.training import DEMO, PAPER, load_checkpoint, train_vae

    assert (PAPER.partvae_steps, PAPER.spvae_steps, PAPER.batch_size, PAPER.lr, PAPER.decay, PAPER.decay_every) == (
        20000, 120000, 512, 1e-3, 0.8, 1000)
    model = SPVAE(SPVAEConfig(input_dim=37, hidden=(16, 8, 8), latent=4))
    train_vae(model, _spvae_data(), 3, DEMO, checkpoint=tmp_path / "c.pt")
    state = load_checkpoint(tmp_path / "c.pt")
    assert state["step"] == 3 and state["train_config"]["name"] == "demo"
    assert state["model_config"]["latent"] == 4 and len(state["history"]) == 3
    damaged = tmp_path / "bad.pt"
    damaged.write_bytes((tmp_path / "c.pt").read_bytes()[:200])
    with pytest.raises(CheckpointError, match="is damaged or not an sdm_core checkpoint"):
        train_vae(model, _spvae_data(), 5, DEMO, checkpoint=damaged, resume=True)

    class Payload:  # a pickle that would run code when loaded without weights_only
        def __reduce__(self):
            return (print, ("ran",))

    torch.save({"model": Payload(), "step": 1}, tmp_path / "evil.pt")
    with pytest.raises(CheckpointError, match=r"it holds objects other than tensors and numbers, which sdm_core "
                       r"never writes and never runs\); delete it") as caught:
        load_checkpoint(tmp_path / "evil.pt")
    assert "weights_only" not in str(caught.value)
    torch.save({"weights": torch.zeros(2)}, tmp_path / "other.pt")
    with pytest.raises(CheckpointError, match="is not an sdm_core training checkpoint"):
        load_checkpoint(tmp_path / "other.pt")
    with pytest.raises(CheckpointError, match="does not exist"):
        load_checkpoint(tmp_path / "none.pt")
    with pytest.raises(InvalidInputError, match="`steps` must be an integer >= 0"):
        train_vae(model, _spvae_data(), -1, DEMO)
    with pytest.raises(InvalidInputError, match="at least one training sample"):
        train_vae(model, torch.zeros(0, 37), 2, DEMO)


def test_a_diverging_run_stops_with_its_step_and_keeps_the_last_finite_checkpoint(tmp_path):
    from sdm_core.exceptions import TrainingDivergedError
    from sdm_core.nets.training import TrainConfig, load_checkpoint, train_vae

    cfg = TrainConfig(batch_size=8, checkpoint_every=1, seed=0, lr=1e12)
    torch.manual_seed(0)
    model = SPVAE(SPVAEConfig(input_dim=37, hidden=(16, 8, 8), latent=4))
    with pytest.raises(TrainingDivergedError, match=r"SP-VAE: the loss became (nan|inf) at step (\d+) of 50 "
                                                    r"\(learning rate 1e\+12\); the run diverged and the checkpoint "
                                                    r".*d\.pt' keeps step \d+\. Train again with a lower learning "
                                                    r"rate") as caught:
        train_vae(model, _spvae_data(), 50, cfg, checkpoint=tmp_path / "d.pt", desc="SP-VAE")
    step = int(re.search(r"at step (\d+)", str(caught.value)).group(1))
    state = load_checkpoint(tmp_path / "d.pt")
    assert state["step"] == step - 1 and all(torch.isfinite(v).all() for v in state["model"].values())
    assert all(torch.isfinite(p).all() for p in model.parameters())  # stopped before the step that broke it


def _pin_existence(model_dir, n_slots, latent=64):
    """Make every slot of a barely trained SP-VAE decode as existing (existence output pinned to 1 by its
    bias), so that tests of the decoding path check decoded shapes for certain instead of skipping them."""
    from sdm_core.nets.training import load_checkpoint, save_checkpoint

    state = load_checkpoint(model_dir / "spvae.pt")
    width = 2 * n_slots + 9 + latent
    for slot in range(n_slots):
        state["model"]["out.weight"][slot * width] = 0.0
        state["model"]["out.bias"][slot * width] = 1.0
    save_checkpoint(model_dir / "spvae.pt", state)


def test_separate_training_on_a_tiny_prepared_dataset(tmp_path, capsys, mug_data):
    import json

    from sdm_core.nets.separate import train_separate
    from sdm_core.nets.training import TrainConfig, load_checkpoint

    ds = mug_data
    cfg = TrainConfig(partvae_steps=3, spvae_steps=4, batch_size=4, checkpoint_every=2)
    model_dir = train_separate(ds, tmp_path / "model", cfg)
    doc = json.loads((model_dir / "model.json").read_text())
    assert doc["format"] == "sdm-model" and doc["slots"] == ["body", "handle"] and doc["mode"] == "separate"
    n = len(doc["slots"])
    assert doc["spvae_config"]["input_dim"] == n * (2 * n + 9 + 64)
    assert load_checkpoint(model_dir / "partvae_body.pt")["step"] == 3
    assert load_checkpoint(model_dir / "spvae.pt")["step"] == 4
    assert (model_dir / "normalization.npz").exists()
    # a longer run resumes from the checkpoints and continues to the new totals
    longer = TrainConfig(partvae_steps=3, spvae_steps=6, batch_size=4, checkpoint_every=2)
    train_separate(ds, model_dir, longer, resume=True)
    assert load_checkpoint(model_dir / "spvae.pt")["step"] == 6
    assert len(load_checkpoint(model_dir / "spvae.pt")["history"]) == 6
    # a barely trained SP-VAE may decode no existing part at all: make every slot exist (existence
    # output pinned to 1 by its bias) so that the decoding path below is exercised for certain
    from sdm_core.nets.model import SDMNet

    _pin_existence(model_dir, n)
    # the trained (barely) model decodes into valid, refined layouts with part meshes in their boxes

    net = SDMNet.load(model_dir)
    shapes = net.generate(3, seed=1)
    again = net.generate(3, seed=1)
    assert [s.status for s in shapes] == ["ok"] * 3  # every slot exists, so every shape decodes
    for shape, twin in zip(shapes, again):
        assert shape.status == twin.status
        assert shape.refinement.status.value == "optimal"
        assert {name for name, _, _ in shape.parts} == set(shape.layout.names)
        for (name, _, mesh), (_, _, mesh2) in zip(shape.parts, twin.parts):
            box = shape.layout.part(name)
            assert len(mesh.vertices) == 2402 and np.allclose(mesh.vertices, mesh2.vertices)
            assert np.allclose(mesh.bounds, [box.center - box.half_size, box.center + box.half_size], atol=1e-6)
    # representation vectors handed in directly: the encoded truth of a procedural mug decodes to its structure
    from sdm_core.categories import get_category
    from sdm_core.datasets import make_shape
    from sdm_core.exceptions import InvalidInputError
    from sdm_core.support import encode_layout

    truth = make_shape("mug", 1, variant="handle").layout
    direct = net.decode_vectors(encode_layout(truth, get_category("mug"))[None])[0]
    assert direct.status == "ok" and set(direct.layout.names) == {"body", "handle"}
    assert {(e.supporter, e.supported) for e in direct.layout.support} == {("ground", "body"), ("body", "handle")}
    with pytest.raises(InvalidInputError, match=r"representation vectors must have shape \(B, 2, 77\)"):
        net.decode_vectors(np.zeros((1, 2, 10)))
    strip = net.interpolate(torch.zeros(128), torch.ones(128), 3, refine=False)
    assert len(strip) == 3 and all(s.refinement is None for s in strip)
    # the command writes shape folders that read back
    from sdm_core.cli.main import main
    from sdm_core.io.shape_folder import read_shape_folder

    assert main(["generate", str(model_dir), "-n", "2", "-o", str(tmp_path / "gen")]) == 0
    folders = sorted((tmp_path / "gen").glob("shape_*"))
    assert folders and (tmp_path / "gen" / "index.png").exists()
    layout, parts = read_shape_folder(folders[0])
    assert "refinement" in layout.extra and {n for n, _, _ in parts} == set(layout.names)
    for name in ("shape.obj", "shape.ply", "shape.glb", "parts", "preview.png"):
        assert (folders[0] / name).exists()
    assert main(["generate", str(model_dir), "-n", "0", "-o", str(tmp_path / "gen")]) == 1
    # encode a shape folder; reconstruct and interpolate through the commands (every slot exists, so both
    # decode parts and write their folders)
    z = net.encode(folders[0])
    assert z.shape == (128,) and torch.isfinite(z).all()
    assert main(["reconstruct", str(model_dir), str(folders[0]), "-o", str(tmp_path / "rec")]) == 0
    assert set(read_shape_folder(tmp_path / "rec")[0].names) & {"body", "handle"}
    assert main(["interpolate", str(model_dir), str(folders[0]), str(folders[-1]), "--steps", "3",
                 "-o", str(tmp_path / "lerp")]) == 0
    assert (tmp_path / "lerp" / "strip.png").read_bytes()[:4] == b"\x89PNG"
    assert [f.name for f in sorted((tmp_path / "lerp").glob("step_*"))] == ["step_00", "step_01", "step_02"]
    assert main(["interpolate", str(model_dir), str(folders[0]), str(folders[-1]), "--steps", "1",
                 "-o", str(tmp_path / "lerp")]) == 1


def test_end_to_end_training_gradients_resume_and_model(tmp_path, mug_data):
    import json

    from sdm_core.nets.end_to_end import EndToEndConfig, JointSDMNet, train_end_to_end
    from sdm_core.nets.model import SDMNet
    from sdm_core.nets.training import TrainConfig, load_checkpoint, train_vae

    ds = mug_data
    slot_labels = ["body", "handle"]
    tpl = get_template("4.8k")

    def fresh():
        torch.manual_seed(3)
        vaes = {k: PartVAE(PartVAEConfig(n_vertices=tpl.n_vertices), tpl.neighbors) for k in ds.train.features}
        width = ds.train.structure.shape[2] + 64
        return JointSDMNet(EndToEndConfig(), vaes, SPVAE(SPVAEConfig(input_dim=2 * width)), slot_labels,
                           ds.train.structure, ds.train.features, ds.train.owners)

    model = fresh()
    terms = model.loss(torch.tensor([0, 1, 2]), sample=False)
    assert set(terms) == {"recon", "mse", "kl", "l2", "part", "chain", "total"}
    # the chain term (geometry through both levels) reaches the PartVAE encoders and the SP-VAE decoder
    terms["chain"].backward()
    assert model.partvaes["body"].enc1.own.weight.grad.abs().sum() > 0
    assert model.spvae.out.weight.grad.abs().sum() > 0
    # exact resume of the joint run
    cfg = TrainConfig(batch_size=3, checkpoint_every=2, seed=2)
    index = torch.arange(len(ds.train))
    full = train_vae(fresh(), index, 4, cfg, checkpoint=tmp_path / "a.pt")
    train_vae(fresh(), index, 2, cfg, checkpoint=tmp_path / "b.pt")
    resumed = fresh()
    rest = train_vae(resumed, index, 4, cfg, checkpoint=tmp_path / "b.pt", resume=True)
    assert [h["total"] for h in rest] == [h["total"] for h in full]
    # the whole command path writes a model directory SDMNet loads
    out = train_end_to_end(ds, tmp_path / "model", TrainConfig(end_to_end_steps=3, batch_size=3, checkpoint_every=2))
    doc = json.loads((out / "model.json").read_text())
    assert doc["mode"] == "end-to-end" and doc["end_to_end_config"] == {"part_weight": 1.0, "chain_weight": 1.0}
    assert load_checkpoint(out / "end_to_end.pt")["step"] == 3 and load_checkpoint(out / "spvae.pt")["step"] == 3
    net = SDMNet.load(out)
    joint = load_checkpoint(out / "end_to_end.pt")["model"]
    assert torch.equal(net.spvae.out.weight, joint["spvae.out.weight"])
    assert torch.equal(net.partvaes["handle"].mu.weight, joint["partvaes.handle.mu.weight"])
    assert len(net.generate(2, seed=0)) == 2
    from sdm_core.cli.main import main

    assert main(["train", str(ds.path), "-o", str(tmp_path / "cli"), "--mode", "end-to-end", "--end-to-end-steps",
                 "2", "--batch-size", "2"]) == 0
    assert json.loads((tmp_path / "cli" / "model.json").read_text())["train_config"]["end_to_end_steps"] == 2


def test_model_directory_errors(tmp_path):
    from sdm_core.exceptions import CheckpointError
    from sdm_core.nets.model import SDMNet

    with pytest.raises(CheckpointError, match="is not a model directory"):
        SDMNet.load(tmp_path)
    (tmp_path / "model.json").write_text('{"format": "other"}')
    with pytest.raises(CheckpointError, match="`format` must be 'sdm-model'"):
        SDMNet.load(tmp_path)


def test_cli_train_errors(tmp_path, capsys):
    from sdm_core.cli.main import main

    assert main(["train", str(tmp_path / "nothing"), "-o", str(tmp_path / "m")]) == 1
    assert "is not a dataset directory" in capsys.readouterr().err
    if not torch.cuda.is_available():
        assert main(["train", str(tmp_path), "-o", str(tmp_path / "m"), "--device", "cuda"]) == 1
        assert "no CUDA device is available" in capsys.readouterr().err
    assert main(["train", str(tmp_path), "-o", str(tmp_path / "m"), "--batch-size", "0"]) == 1
    assert "--batch-size must be >= 1; got 0" in capsys.readouterr().err
    assert main(["train", str(tmp_path), "-o", str(tmp_path / "m"), "--mode", "end-to-end", "--partvae-sharing",
                 "all"]) == 1
    assert "--partvae-sharing is an option of --mode separate" in capsys.readouterr().err
    assert main(["train", str(tmp_path), "-o", str(tmp_path / "m"), "--lr", "-1"]) == 1
    assert "--lr must be a positive learning rate; got -1.0" in capsys.readouterr().err
    assert main(["train", str(tmp_path), "-o", str(tmp_path / "m"), "--partvae-lr", "nan"]) == 1
    assert "--partvae-lr must be a positive learning rate; got nan" in capsys.readouterr().err


def test_one_partvae_for_all_part_types(tmp_path, mug_data):
    import json

    from sdm_core.cli.main import main
    from sdm_core.nets.model import SDMNet
    from sdm_core.nets.training import load_checkpoint

    assert main(["train", str(mug_data.path), "-o", str(tmp_path / "shared"), "--partvae-sharing", "all", "--partvae-steps",
                 "2", "--spvae-steps", "2", "--batch-size", "2"]) == 0
    doc = json.loads((tmp_path / "shared" / "model.json").read_text())
    assert doc["partvae_sharing"] == "all" and doc["partvae_files"] == {"body": "partvae_shared.pt", "handle": "partvae_shared.pt"}
    assert sorted(p.name for p in (tmp_path / "shared").glob("partvae_*.pt")) == ["partvae_shared.pt"]
    assert load_checkpoint(tmp_path / "shared" / "partvae_shared.pt")["step"] == 4  # 2 steps x 2 labels
    net = SDMNet.load(tmp_path / "shared")
    assert net.partvaes["body"] is net.partvaes["handle"]
    copy = SDMNet.load(net.save(tmp_path / "copy"))
    assert copy.partvaes["body"] is copy.partvaes["handle"] and len(net.generate(2)) == 2


def test_symmetric_partners_share_a_partvae():
    from sdm_core.categories import get_category
    from sdm_core.exceptions import InvalidInputError
    from sdm_core.nets.separate import partvae_groups

    chair = get_category("chair")
    labels = ["seat", "back", "arm_left", "arm_right", "leg_front_left", "leg_front_right", "leg_back_left",
              "leg_back_right", "base"]
    assert partvae_groups(labels, chair) == [
        ("arm_left+arm_right", ["arm_left", "arm_right"]), ("back", ["back"]), ("base", ["base"]),
        ("leg_back_left+leg_back_right", ["leg_back_left", "leg_back_right"]),
        ("leg_front_left+leg_front_right", ["leg_front_left", "leg_front_right"]), ("seat", ["seat"])]
    # a partner absent from the data: the label keeps its own network
    assert partvae_groups(["arm_left", "seat"], chair) == [("arm_left", ["arm_left"]), ("seat", ["seat"])]
    assert [k for k, _ in partvae_groups(labels, chair, "labels")] == sorted(labels)
    assert partvae_groups(labels, chair, "all") == [("shared", sorted(labels))]
    with pytest.raises(InvalidInputError, match="`sharing` must be one of partners, labels, all; got 'pairs'"):
        partvae_groups(labels, chair, "pairs")


def test_partvaes_trained_in_two_processes_equal_one_process(tmp_path, mug_data):
    from sdm_core.exceptions import InvalidInputError
    from sdm_core.nets.model import SDMNet
    from sdm_core.nets.separate import train_separate
    from sdm_core.nets.training import TrainConfig

    cfg = TrainConfig(partvae_steps=3, spvae_steps=2, batch_size=4)
    threads = torch.get_num_threads()
    torch.set_num_threads(max(1, threads // 2))  # the workers' share: then the arithmetic is the same
    try:
        one = SDMNet.load(train_separate(mug_data, tmp_path / "one", cfg))
    finally:
        torch.set_num_threads(threads)
    two = SDMNet.load(train_separate(mug_data, tmp_path / "two", cfg, workers=2))
    for label in ("body", "handle"):
        assert all(torch.equal(p, q) for p, q in zip(one.partvaes[label].parameters(),
                                                     two.partvaes[label].parameters()))
    with pytest.raises(InvalidInputError, match="`workers` must be an integer >= 1; got 0"):
        train_separate(mug_data, tmp_path / "bad", cfg, workers=0)


def test_squared_error_reductions():
    from sdm_core.nets.spvae import squared_error

    a, b = torch.arange(12.0).view(2, 2, 3), torch.zeros(2, 2, 3)
    assert float(squared_error(a, b)) == pytest.approx(sum(k * k for k in range(12)) / 2)  # per sample, batch mean
    assert float(squared_error(a, b, "mean")) == pytest.approx(sum(k * k for k in range(12)) / 12)
    with pytest.raises(ValueError, match="recon_reduction must be 'sum' or 'mean'; got 'max'"):
        squared_error(a, b, "max")


def test_prepared_arrays_encoding_and_held_out_reconstruction(tmp_path, mug_data):
    from sdm_core.datasets import make_shape
    from sdm_core.exceptions import InvalidInputError
    from sdm_core.io.shape_folder import write_shape_folder
    from sdm_core.nets.evaluation import reconstruction_errors, summarize_reconstruction
    from sdm_core.nets.model import SDMNet
    from sdm_core.nets.separate import train_separate
    from sdm_core.nets.training import TrainConfig

    ds = mug_data
    sid = ds.test.ids[0]
    # the input shape comes back in the canonical frame: its part boxes are the prepared ones
    arrays, source = ds.arrays(sid), ds.source_shape(sid)
    for part, box in zip(source.parts, arrays["boxes"]):
        assert np.allclose(part.center, box[:3], atol=1e-6) and np.allclose(part.half_size, box[3:], atol=1e-6)
    with pytest.raises(InvalidInputError, match="shape 'nope' is not prepared"):
        ds.arrays("nope")
    model_dir = train_separate(ds, tmp_path / "model", TrainConfig(partvae_steps=3, spvae_steps=3, batch_size=4))
    _pin_existence(model_dir, 2)
    net = SDMNet.load(model_dir)
    # encoding the shape's files (registered again, with the training set's registration parameters)
    # agrees with encoding its prepared arrays
    procedural = make_shape("mug", ds.record(sid)["source"]["seed"])
    parts = [(p.name, p.label, p.mesh) for p in procedural.shape.parts]
    write_shape_folder(tmp_path / "mug", procedural.layout, parts, preview=False)
    z_files, z_arrays = net.encode(tmp_path / "mug"), net.encode_arrays([arrays])[0]
    assert torch.allclose(z_files, z_arrays, atol=1e-3)
    rows = reconstruction_errors(net, ds, split="test", points=500)
    assert [r["id"] for r in rows] == list(ds.test.ids)
    assert rows and [r["status"] for r in rows] == ["ok"] * len(rows)  # every slot exists: all decode
    for row in rows:
        assert row["parts_in"] == sorted(str(n) for n in ds.arrays(row["id"])["part_names"])
        assert 0 <= row["registration_chamfer"] < 1e-2
        assert row["chamfer"] > 0 and row["refinement"] == "optimal"
    summary = summarize_reconstruction(rows)
    assert summary["shapes"] == len(rows) and summary["decoded"] == len(rows)
    values = [r["registration_chamfer"] for r in rows]
    assert summary["registration_chamfer"]["median"] == pytest.approx(float(np.median(values)))
    with pytest.raises(InvalidInputError, match="split must be 'train' or 'test'; got 'val'"):
        reconstruction_errors(net, ds, split="val")
    # save writes a model directory that loads into the same network
    from sdm_core.exceptions import CheckpointError

    copy = SDMNet.load(net.save(tmp_path / "copy"))
    assert torch.equal(copy.encode_arrays([arrays]), net.encode_arrays([arrays]))
    z = torch.randn(2, 128, generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        assert torch.equal(copy.spvae.decode(z), net.spvae.decode(z))
    assert copy.doc["saved_from"] == str(net.path)
    with pytest.raises(CheckpointError, match="cannot save a model onto its own directory"):
        net.save(net.path)


def test_weight_decay_in_adam_is_the_l2_term_of_the_loss():
    """train_vae hands the l2 penalty to Adam (weight_decay = 2 * l2_weight on the weights, none on the
    biases); an explicit loop with the penalty in the loss reaches the same parameters and losses."""
    from sdm_core.nets.training import TrainConfig, train_vae

    torch.manual_seed(0)
    data = torch.randn(40, 30)
    cfg = TrainConfig(batch_size=8, grad_clip=None, decay_every=10)

    def fresh():
        torch.manual_seed(3)
        return SPVAE(SPVAEConfig(input_dim=30, hidden=(32, 16), latent=4, l2_weight=1e-2))

    ours = fresh()
    history = train_vae(ours, data, 25, cfg)
    ref = fresh()
    opt = torch.optim.Adam(ref.parameters(), lr=cfg.lr)
    sched = torch.optim.lr_scheduler.StepLR(opt, step_size=cfg.decay_every, gamma=cfg.decay)
    gen = torch.Generator().manual_seed(cfg.seed)
    totals = []
    for _ in range(25):
        batch = data[torch.randint(len(data), (cfg.batch_size,), generator=gen)]
        opt.zero_grad()
        terms = ref.loss(batch, generator=gen)  # the penalty's gradient from the loss
        terms["total"].backward()
        opt.step()
        sched.step()
        totals.append(float(terms["total"].detach()))
    assert np.allclose([h["total"] for h in history], totals, rtol=1e-5)
    assert all(torch.allclose(p, q, atol=1e-5) for p, q in zip(ours.parameters(), ref.parameters()))
    assert history[0]["l2"] == pytest.approx(sum(float(p.detach().pow(2).sum()) for p in fresh().decayed_parameters()),
                                             rel=1e-5)


def test_a_checkpoint_with_another_optimizer_layout_is_refused(tmp_path):
    from sdm_core.exceptions import CheckpointError
    from sdm_core.nets.training import TrainConfig, save_checkpoint, train_vae

    model = SPVAE(SPVAEConfig(input_dim=37, hidden=(16, 8), latent=4))
    opt = torch.optim.Adam(model.parameters())  # one group: how checkpoints were written before
    save_checkpoint(tmp_path / "old.pt", {"model": model.state_dict(), "optimizer": opt.state_dict(), "scheduler":
                                torch.optim.lr_scheduler.StepLR(opt, 10).state_dict(),
                                "generator": torch.Generator().get_state(), "step": 2, "history": []})
    with pytest.raises(CheckpointError, match="holds an optimizer state this version cannot continue .*train "
                       "again without resuming, or remove the checkpoint"):
        train_vae(model, _spvae_data(), 5, TrainConfig(batch_size=4), checkpoint=tmp_path / "old.pt", resume=True)


def test_every_step_is_clipped_to_the_configured_gradient_norm():
    from torch.optim.optimizer import register_optimizer_step_pre_hook

    from sdm_core.nets.spvae import SPVAE, SPVAEConfig
    from sdm_core.nets.training import TrainConfig, train_vae

    norms = []

    def hook(optimizer, args, kwargs):
        grads = [p.grad for group in optimizer.param_groups for p in group["params"] if p.grad is not None]
        norms.append(float(torch.linalg.vector_norm(torch.stack([torch.linalg.vector_norm(g) for g in grads]))))

    data = torch.rand(8, 40) * 50  # far from the initial outputs: large gradients
    handle = register_optimizer_step_pre_hook(hook)
    try:
        for clip in (0.5, None):
            torch.manual_seed(0)
            train_vae(SPVAE(SPVAEConfig(input_dim=40, hidden=(16,), latent=4)), data, 3,
                      TrainConfig(batch_size=4, grad_clip=clip, checkpoint_every=100))
    finally:
        handle.remove()
    clipped, free = norms[:3], norms[3:]
    assert max(clipped) <= 0.5 + 1e-6 and min(free) > 0.5  # the same steps unclipped are larger


def test_large_decodes_go_in_batches_with_the_same_shapes(tmp_path, monkeypatch, mug_data):
    import sdm_core.nets.model as model_module
    from sdm_core.nets.model import SDMNet
    from sdm_core.nets.separate import train_separate
    from sdm_core.nets.training import TrainConfig

    net = SDMNet.load(train_separate(mug_data, tmp_path / "model", TrainConfig(partvae_steps=2, spvae_steps=2,
                                                                                batch_size=2)))
    z = torch.randn(5, net.latent_dim, generator=torch.Generator().manual_seed(1))
    whole = net.decode(z, refine=False)
    monkeypatch.setattr(model_module, "DECODE_BATCH", 2)
    batched = net.decode(z, refine=False)
    assert [s.status for s in batched] == [s.status for s in whole]
    for a, b in zip(whole, batched):
        if a.status == "ok":
            # the networks' products depend on the batch size in the last bits only
            assert np.allclose(a.layout.centers, b.layout.centers, atol=1e-6)
            assert all(np.allclose(m.vertices, n.vertices, atol=1e-5) for (_, _, m), (_, _, n) in zip(a.parts, b.parts))


def test_network_sizes_and_loss_weights_are_set_saved_and_checked_on_resume(tmp_path, mug_data, capsys):
    """train_separate(partvae=, spvae=) and `sdm train --partvae/--spvae` build the networks with the given
    sizes and weights, save them in model.json (SDMNet.load builds from there), and a resume that asks for
    other sizes is refused by name instead of failing inside torch."""
    import json

    from sdm_core.cli.main import main
    from sdm_core.exceptions import CheckpointError, InvalidInputError
    from sdm_core.nets.model import SDMNet
    from sdm_core.nets.separate import train_separate
    from sdm_core.nets.training import TrainConfig

    cfg = TrainConfig(partvae_steps=2, spvae_steps=2, batch_size=4)
    model_dir = train_separate(mug_data, tmp_path / "small", cfg, partvae={"latent": 8, "kl_weight": 0.25},
                               spvae={"hidden": [32, 16], "latent": 4, "kl_weight": 2.0})
    doc = json.loads((model_dir / "model.json").read_text())
    n = len(doc["slots"])
    assert doc["partvae_configs"]["body"]["latent"] == 8 and doc["partvae_configs"]["body"]["kl_weight"] == 0.25
    assert doc["spvae_config"]["hidden"] == [32, 16] and doc["spvae_config"]["latent"] == 4
    assert doc["spvae_config"]["input_dim"] == n * (2 * n + 9 + 8)
    net = SDMNet.load(model_dir)
    assert net.spvae.config.hidden == (32, 16) and net.partvaes["body"].config.latent == 8
    with pytest.raises(CheckpointError, match=r"was trained with kl_weight=0.25, latent=8; this run asks for "
                                              r"kl_weight=0.5, latent=64. Resume with "
                                              r"the same network settings, or train into a new folder"):
        train_separate(mug_data, model_dir, cfg, resume=True)
    with pytest.raises(InvalidInputError, match=r"`partvae.n_vertices` follows from the data and cannot be set"):
        train_separate(mug_data, tmp_path / "x", cfg, partvae={"n_vertices": 10})
    with pytest.raises(InvalidInputError, match=r"`spvae` has no field 'depth'; its fields are \['hidden', "):
        train_separate(mug_data, tmp_path / "x", cfg, spvae={"depth": 3})
    with pytest.raises(InvalidInputError, match=r"`PartVAEConfig.latent` must be an integer >= 1; got 0"):
        train_separate(mug_data, tmp_path / "x", cfg, partvae={"latent": 0})
    assert main(["train", str(mug_data.path), "-o", str(tmp_path / "cli"), "--partvae-steps", "2", "--spvae-steps", "2",
                 "--batch-size", "4", "--partvae", "latent=8,recon_reduction=mean", "--spvae", "hidden=32x16"]) == 0
    doc = json.loads((tmp_path / "cli" / "model.json").read_text())
    assert doc["partvae_configs"]["body"]["recon_reduction"] == "mean" and doc["spvae_config"]["hidden"] == [32, 16]
    capsys.readouterr()
    with pytest.raises(SystemExit):
        main(["train", str(mug_data.path), "-o", str(tmp_path / "bad"), "--spvae", "hidden"])
    assert "--spvae takes FIELD=VALUE pairs separated by commas" in capsys.readouterr().err


def test_generated_shape_status_is_an_enum_with_the_reason_apart():
    from sdm_core.nets.model import GeneratedShape, GenerationStatus

    ok = GeneratedShape(None, [], None)
    failed = GeneratedShape(None, [], None, GenerationStatus.NO_PARTS, "no part exists in the decoded vector")
    assert ok.status is GenerationStatus.OK and ok.status == "ok" and ok.message == ""
    assert failed.status.value == "no_parts" and failed.status != "ok" and "no part" in failed.message
    assert {s.value for s in GenerationStatus} == {"ok", "invalid_structure", "no_parts"}


def test_spvae_structure_weight_weights_each_slots_structure_numbers(tmp_path, mug_data):
    """structure_weight multiplies the squared error of each slot's leading structure numbers (an oracle
    with explicit weights), is the plain squared error at 1 (bit for bit), reaches model.json through
    train_separate, and its fields are checked by name."""
    import json

    from sdm_core.exceptions import InvalidInputError
    from sdm_core.nets.model import SDMNet
    from sdm_core.nets.separate import train_separate
    from sdm_core.nets.spvae import STRUCTURE_WEIGHT, squared_error
    from sdm_core.nets.training import TrainConfig

    torch.manual_seed(0)
    recon, target = torch.randn(5, 12), torch.randn(5, 12)
    plain = SPVAE(SPVAEConfig(input_dim=12, hidden=(8,), latent=2, slots=3, structure_width=1, structure_weight=1.0))
    assert torch.equal(plain.reconstruction_error(recon, target), squared_error(recon, target))
    # the default: STRUCTURE_WEIGHT on an input split into slots, the plain squared error on one that is not
    assert SPVAEConfig(input_dim=12, slots=3, structure_width=1).structure_weight == STRUCTURE_WEIGHT == 32.0
    assert SPVAEConfig(input_dim=12).structure_weight == 1.0
    weights = torch.tensor([7.0, 1, 1, 1] * 3)
    for reduction, reduce in (("sum", lambda e: e.sum(dim=1).mean()), ("mean", lambda e: e.mean())):
        net = SPVAE(SPVAEConfig(input_dim=12, hidden=(8,), latent=2, slots=3, structure_width=1, structure_weight=7.0,
                                recon_reduction=reduction))
        assert torch.allclose(net.reconstruction_error(recon, target), reduce((recon - target) ** 2 * weights))
    cfg = TrainConfig(partvae_steps=2, spvae_steps=2, batch_size=4)
    model_dir = train_separate(mug_data, tmp_path / "m", cfg, spvae={"structure_weight": 4.0, "hidden": [16]})
    doc = json.loads((model_dir / "model.json").read_text())["spvae_config"]
    n = doc["slots"]
    assert doc["structure_weight"] == 4.0 and doc["structure_width"] == 2 * n + 9 and doc["input_dim"] == n * (2 * n + 9 + 64)
    assert SDMNet.load(model_dir).spvae.config.structure_weight == 4.0
    # resuming a finished run with other SP-VAE settings is refused by name (not relabeled in model.json)
    from sdm_core.exceptions import CheckpointError

    with pytest.raises(CheckpointError, match=r"spvae.pt' was trained with structure_weight=4.0; this run asks for "
                                              r"structure_weight=32.0"):
        train_separate(mug_data, model_dir, cfg, resume=True, spvae={"hidden": [16]})
    assert json.loads((model_dir / "model.json").read_text())["spvae_config"]["structure_weight"] == 4.0
    train_separate(mug_data, model_dir, cfg, resume=True, spvae={"structure_weight": 4.0, "hidden": [16]})
    from sdm_core.nets.end_to_end import train_end_to_end

    joint = TrainConfig(end_to_end_steps=1, batch_size=2)
    train_end_to_end(mug_data, tmp_path / "e", joint, spvae={"structure_weight": 4.0, "hidden": [16]})
    with pytest.raises(CheckpointError, match=r"was trained with structure_weight=4.0; this run asks for "
                                              r"structure_weight=32.0"):
        train_end_to_end(mug_data, tmp_path / "e", joint, resume=True, spvae={"hidden": [16]})
    # training's default is written out as its value; a model.json from before the field loads at 1
    default = json.loads((train_separate(mug_data, tmp_path / "d", cfg, spvae={"hidden": [16]}) / "model.json")
                         .read_text())
    assert default["spvae_config"]["structure_weight"] == STRUCTURE_WEIGHT
    for key in ("structure_weight", "slots", "structure_width"):
        del default["spvae_config"][key]
    (tmp_path / "d" / "model.json").write_text(json.dumps(default))
    assert SDMNet.load(tmp_path / "d").spvae.config.structure_weight == 1.0
    with pytest.raises(InvalidInputError, match=r"`spvae.slots` follows from the data and cannot be set"):
        train_separate(mug_data, tmp_path / "x", cfg, spvae={"slots": 2})
    with pytest.raises(InvalidInputError, match=r"`SPVAEConfig.structure_weight` must be a float in the range \(0, inf\); got 0.0"):
        SPVAEConfig(input_dim=12, structure_weight=0.0)
    with pytest.raises(InvalidInputError, match=r"`SPVAEConfig.structure_weight` \(2.0\) needs `slots` and `structure_width`"):
        SPVAEConfig(input_dim=12, structure_weight=2.0)
    with pytest.raises(InvalidInputError, match=r"`SPVAEConfig.slots` \(5\) must divide input_dim \(12\) into blocks longer "
                                                r"than structure_width \(1 >= 1\)"):
        SPVAEConfig(input_dim=12, slots=5, structure_width=1)


def test_a_checkpoint_from_before_the_structure_weight_resumes_and_a_changed_weight_is_refused(tmp_path):
    """Checkpoints written before SPVAEConfig had structure_weight, slots and structure_width lack them:
    they resume (trained at weight 1, with the data's slots), and asking for another weight names it."""
    from sdm_core.exceptions import CheckpointError
    from sdm_core.nets.training import TrainConfig, load_checkpoint, save_checkpoint, train_vae

    cfg = TrainConfig(batch_size=4, checkpoint_every=2, seed=1)
    data = torch.randn(6, 12)
    config = SPVAEConfig(input_dim=12, hidden=(8,), latent=2, slots=3, structure_width=1, structure_weight=1.0)
    path = tmp_path / "sp.pt"
    train_vae(SPVAE(config), data, 2, cfg, checkpoint=path)
    state = load_checkpoint(path)
    for key in ("structure_weight", "slots", "structure_width"):
        del state["model_config"][key]
    save_checkpoint(path, state)
    assert len(train_vae(SPVAE(config), data, 4, cfg, checkpoint=path, resume=True)) == 4
    state = load_checkpoint(path)
    for key in ("structure_weight", "slots", "structure_width"):
        del state["model_config"][key]
    save_checkpoint(path, state)
    # today's default (32) is not what such a checkpoint was trained with: refused by name
    heavier = SPVAEConfig(input_dim=12, hidden=(8,), latent=2, slots=3, structure_width=1)
    with pytest.raises(CheckpointError, match=r"was trained with structure_weight=1.0; this run asks for structure_weight=32.0"):
        train_vae(SPVAE(heavier), data, 6, cfg, checkpoint=path, resume=True)
