"""Training on several ranks (torch.distributed, gloo): the same steps as one process on the whole batch."""

import json
import os

import pytest

from tests.deps import need

torch = need("torch")

from sdm_core.exceptions import InvalidInputError, TrainingDivergedError  # noqa: E402
from sdm_core.nets import distributed  # noqa: E402
from sdm_core.nets.spvae import SPVAE, SPVAEConfig  # noqa: E402
from sdm_core.nets.training import TrainConfig, load_checkpoint, train_vae  # noqa: E402


def _fresh(slots: int = 0) -> SPVAE:
    torch.manual_seed(11)
    # a strong l2 (Adam's weight decay): with it a wrongly scaled gradient changes the steps (Adam alone
    # is blind to a gradient's scale). slots: the input split into slots whose structure numbers weigh
    # 32x (the training code's default)
    split = {"slots": slots, "structure_width": 4} if slots else {}
    return SPVAE(SPVAEConfig(input_dim=36 if slots else 37, hidden=(64, 32, 16), latent=8, l2_weight=0.05, **split))


def _data(slots: int = 0) -> torch.Tensor:
    torch.manual_seed(0)
    return torch.rand(40, 36 if slots else 37)


def _train(steps: int, config: TrainConfig, path: str, resume: bool = False, slots: int = 0) -> None:
    """What each rank runs (module level: spawned ranks import it)."""
    train_vae(_fresh(slots), _data(slots), steps, config, checkpoint=path, resume=resume)


def _close(a: dict, b: dict) -> bool:
    return all(torch.allclose(a[k], b[k], rtol=1e-4, atol=1e-6) for k in a)


# batches of 7: shares of 3 and 4 rows, so the weighting by share size is exercised
CFG = TrainConfig(batch_size=7, checkpoint_every=100, seed=3, decay_every=4, lr=3e-3, grad_clip=None)


def test_shards_cover_the_batch_once_and_differ_by_at_most_one_row():
    for n in (1, 2, 7, 16, 513):
        for size in (1, 2, 3, 8):
            if n < size:
                continue
            shares = [distributed.shard(n, r, size) for r in range(size)]
            assert shares[0][0] == 0 and shares[-1][1] == n
            assert all(a[1] == b[0] for a, b in zip(shares, shares[1:]))
            assert max(hi - lo for lo, hi in shares) - min(hi - lo for lo, hi in shares) <= 1
    assert distributed.world_size() == 1 and distributed.rank() == 0 and distributed.shard(7) == (0, 7)


def test_two_gloo_ranks_take_the_steps_of_one_process_and_resume_with_another_number(tmp_path):
    one, two = str(tmp_path / "one.pt"), str(tmp_path / "two.pt")
    _train(6, CFG, one)
    distributed.launch(_train, 2, 6, CFG, two)
    a, b = load_checkpoint(one), load_checkpoint(two)
    assert b["step"] == 6 and _close(a["model"], b["model"])
    # the same batches and noise were drawn: the generator's state is the one-process run's, exactly
    assert torch.equal(a["generator"], b["generator"])
    assert [h["total"] for h in b["history"]] == pytest.approx([h["total"] for h in a["history"]], rel=1e-5)
    assert not [p for p in os.listdir(tmp_path) if p not in ("one.pt", "two.pt")]  # no temporaries left
    # the structure weight (slots of 12 numbers, 4 of them weighted 32x): the same steps
    _train(6, CFG, str(tmp_path / "w1.pt"), False, 3)
    distributed.launch(_train, 2, 6, CFG, str(tmp_path / "w2.pt"), False, 3)
    a, b = load_checkpoint(tmp_path / "w1.pt"), load_checkpoint(tmp_path / "w2.pt")
    assert a["model_config"]["structure_weight"] == 32.0 and _close(a["model"], b["model"])
    assert [h["total"] for h in b["history"]] == pytest.approx([h["total"] for h in a["history"]], rel=1e-5)
    for name in ("w1.pt", "w2.pt"):
        os.remove(tmp_path / name)

    # resumed with another number of ranks: 2 ranks -> 1 process, and 1 process -> 2 ranks
    straight = str(tmp_path / "straight.pt")
    _train(10, CFG, straight)
    _train(10, CFG, two, resume=True)
    distributed.launch(_train, 2, 10, CFG, one, True)
    s = load_checkpoint(straight)
    for path in (one, two):
        c = load_checkpoint(path)
        assert c["step"] == 10 and _close(s["model"], c["model"]) and torch.equal(s["generator"], c["generator"])


def test_a_rank_error_reaches_the_launcher_with_its_message(tmp_path):
    hot = TrainConfig(batch_size=4, lr=1e6, grad_clip=None)
    with pytest.raises(TrainingDivergedError, match=r"train: the loss became \S+ at step \d+ of 40 .* no checkpoint was written"):
        distributed.launch(_train, 2, 40, hot, str(tmp_path / "hot.pt"))
    with pytest.raises(InvalidInputError, match="`nproc` must be an integer >= 1; got 0"):
        distributed.launch(_train, 0)


def test_the_torchrun_environment_must_be_complete(monkeypatch):
    monkeypatch.setenv("WORLD_SIZE", "2")
    monkeypatch.delenv("MASTER_ADDR", raising=False)
    monkeypatch.setenv("RANK", "0")
    with pytest.raises(InvalidInputError, match="WORLD_SIZE=2 is set but MASTER_ADDR, MASTER_PORT is not"):
        distributed.init_from_environment()
    monkeypatch.setenv("WORLD_SIZE", "1")
    assert distributed.init_from_environment() is False


def test_sdm_train_on_two_ranks_equals_one_process(tmp_path, capsys, mug_data):
    from sdm_core.cli.main import main
    from sdm_core.nets.model import SDMNet

    steps = ["--partvae-steps", "3", "--spvae-steps", "4", "--end-to-end-steps", "3", "--batch-size", "4"]
    assert main(["train", str(mug_data.path), "-o", str(tmp_path / "one"), *steps]) == 0
    assert main(["train", str(mug_data.path), "-o", str(tmp_path / "two"), "--nproc", "2", *steps]) == 0
    assert "(4 training shapes, demo schedule, separate, 2 ranks)" in capsys.readouterr().out
    one, two = SDMNet.load(tmp_path / "one"), SDMNet.load(tmp_path / "two")
    for name in ("partvae_body.pt", "partvae_handle.pt"):  # the same losses, step by step
        a, b = (load_checkpoint(tmp_path / run / name)["history"] for run in ("one", "two"))
        assert [h["total"] for h in b] == pytest.approx([h["total"] for h in a], rel=1e-5)
    # the SP-VAE's inputs are the PartVAEs' latents, which differ at rounding level (below): its losses
    # follow them (measured rel 2e-4 after 4 steps); its exact steps on ranks are tested above
    a, b = (load_checkpoint(tmp_path / run / "spvae.pt")["history"] for run in ("one", "two"))
    assert [h["total"] for h in b] == pytest.approx([h["total"] for h in a], rel=2e-3)

    def distance(a, b):  # relative, over all parameters
        a, b = (torch.cat([p.flatten() for p in net.state_dict().values()]) for net in (a, b))
        return float((a - b).norm() / a.norm())

    # the PartVAEs (4M weights, mesh convolutions) and the SP-VAE trained on their latents. Not elementwise:
    # Adam moves a weight whose gradient is rounding noise by +-lr whatever its size, so a few hundred of
    # 4M weights differ by up to lr after 3 steps (measured distance 1e-5 to 2e-4; another seed gives 1.4)
    for label in ("body", "handle"):
        assert distance(one.partvaes[label], two.partvaes[label]) < 1e-3
    # the SP-VAE trains on those latents: its distance follows theirs (measured 1.6e-3 with the structure
    # weight of 32, which scales the gradients of the structure columns' weights)
    assert distance(one.spvae, two.spvae) < 1e-2
    # under torchrun (what runs across machines): the same command joins the group torchrun describes
    import shutil
    import subprocess
    import sys

    torchrun = shutil.which("torchrun", path=os.path.dirname(sys.executable))
    if torchrun is not None:
        run = subprocess.run([torchrun, "--standalone", "--nproc-per-node", "2", "-m", "sdm_core.cli.main", "train",
                              str(mug_data.path), "-o", str(tmp_path / "torchrun"), *steps], capture_output=True,
                             text=True, timeout=600)
        assert run.returncode == 0, run.stderr[-2000:]
        assert "separate, 2 ranks)" in run.stdout
        assert distance(SDMNet.load(tmp_path / "torchrun").spvae, two.spvae) < 1e-3
    # the end-to-end ablation runs on ranks too, with the losses of one process (its shard weighting is
    # tested term by term in test_the_end_to_end_terms_of_the_shards_sum_to_the_whole_batch)
    for run, ranks in (("joint_one", []), ("joint", ["--nproc", "2"])):
        assert main(["train", str(mug_data.path), "-o", str(tmp_path / run), *ranks, "--mode", "end-to-end",
                     *steps]) == 0
    joint = load_checkpoint(tmp_path / "joint" / "end_to_end.pt")
    assert joint["step"] == 3 and len(joint["history"]) == 3
    assert [h["total"] for h in joint["history"]] == pytest.approx(
        [h["total"] for h in load_checkpoint(tmp_path / "joint_one" / "end_to_end.pt")["history"]], rel=1e-5)
    assert json.loads((tmp_path / "joint" / "model.json").read_text())["mode"] == "end-to-end"
    assert SDMNet.load(tmp_path / "joint").spvae is not None


def test_sdm_train_rank_errors(tmp_path, capsys, monkeypatch, mug_data):
    from sdm_core.cli.main import main

    data, out = str(mug_data.path), str(tmp_path / "m")
    assert main(["train", data, "-o", out, "--nproc", "2", "--workers", "2"]) == 1
    assert "--workers 2 with 2 ranks: the ranks already share every PartVAE's batches" in capsys.readouterr().err
    assert main(["train", data, "-o", out, "--nproc", "4", "--batch-size", "3"]) == 1
    assert "--batch-size 3 is smaller than the 4 ranks" in capsys.readouterr().err
    with pytest.raises(SystemExit):  # argparse: --nproc must be 1 to 64
        main(["train", data, "-o", out, "--nproc", "0"])
    assert "--nproc" in capsys.readouterr().err
    monkeypatch.setenv("WORLD_SIZE", "2")
    assert main(["train", data, "-o", out, "--nproc", "2"]) == 1
    assert "--nproc 2 under torchrun (WORLD_SIZE=2): torchrun already starts the ranks" in capsys.readouterr().err
    assert not os.path.exists(out)


def test_a_batch_smaller_than_the_ranks_is_refused(monkeypatch, tmp_path):
    monkeypatch.setattr(distributed, "world_size", lambda: 2)  # what a rank of a 2-rank group sees
    with pytest.raises(InvalidInputError, match=r"`TrainConfig.batch_size` \(1\) must be at least the number of "
                                                r"ranks \(2\): each rank computes a share of every batch"):
        _train(2, TrainConfig(batch_size=1), str(tmp_path / "x.pt"))


def test_the_end_to_end_terms_of_the_shards_sum_to_the_whole_batch(mug_data):
    """Shards with unequal part counts (one shape lacks its handle): the shard terms, weighted as training
    weights a rank's terms (its share of the shapes), sum to the whole batch's terms and gradients."""
    import numpy as np

    from sdm_core.geometry import get_template
    from sdm_core.nets.end_to_end import EndToEndConfig, JointSDMNet
    from sdm_core.nets.partvae import PartVAE, PartVAEConfig

    train = mug_data.train
    tpl = get_template("4.8k")
    owners = {k: np.asarray(v) for k, v in train.owners.items()}
    features = dict(train.features)
    keep = owners["handle"][:, 0] != 0  # shape 0 without its handle
    owners["handle"], features["handle"] = owners["handle"][keep], features["handle"][keep]
    torch.manual_seed(3)
    vaes = {k: PartVAE(PartVAEConfig(n_vertices=tpl.n_vertices, channels=2, latent=8), tpl.neighbors) for k in features}
    width = train.structure.shape[2] + 8
    model = JointSDMNet(EndToEndConfig(chain_weight=2.0), vaes, SPVAE(SPVAEConfig(input_dim=2 * width, latent=8)),
                        ["body", "handle"], train.structure, features, owners)
    index = torch.tensor([0, 0, 1, 2, 3])  # shards of 2 and 3 shapes: 2 and 3 bodies, 0 and 3 handles

    def terms_and_grad(shard):
        model.zero_grad()
        terms = model.loss(index, sample=False, shard=shard)
        weight = 1.0 if shard is None else (shard[1] - shard[0]) / len(index)
        (terms["total"] * weight).backward()
        param = model.partvaes["handle"].mu.weight
        grad = param.grad.clone() if param.grad is not None else torch.zeros_like(param)  # None: not used
        return {k: float(v.detach()) * weight for k, v in terms.items()}, grad

    whole, grad = terms_and_grad(None)
    (a, grad_a), (b, grad_b) = terms_and_grad((0, 2)), terms_and_grad((2, 5))
    for key in ("part", "chain", "recon", "kl", "total"):
        assert a[key] + b[key] == pytest.approx(whole[key], rel=1e-5), key
    assert torch.allclose(grad_a + grad_b, grad, rtol=1e-4, atol=1e-7)
    assert grad.abs().sum() > 0 and grad_a.abs().sum() == 0  # the first shard has no handle
