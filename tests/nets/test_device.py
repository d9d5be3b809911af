"""Device correctness without a GPU: the networks are put on torch's ``meta`` device, where a tensor left
on the CPU makes the forward pass fail (as it would on a GPU). The SP-VAE runs there for real; the
PartVAE's sparse mesh convolution has no meta kernel, so its encode and decode are replaced by fakes that
check the device of what they are given. Results come back through a fake ``to_numpy`` that checks
where they were. With CUDA present the real thing runs too."""

import numpy as np
import pytest
import torch

import sdm_core.nets.device as device_module
from sdm_core.exceptions import InvalidInputError
from sdm_core.nets.device import checked_device, device_of, to_model, to_numpy


def test_inputs_follow_the_network_and_results_come_back_from_it():
    layer = torch.nn.Linear(3, 2).to("meta")
    x = to_model(np.ones((4, 3)), layer)
    assert x.device.type == "meta" and layer(x).shape == (4, 2)
    with pytest.raises((RuntimeError, NotImplementedError)):
        layer(torch.ones(4, 3))  # a CPU tensor into a network elsewhere fails: what the fakes below rely on
    assert to_numpy(torch.ones(2, requires_grad=True) * 2).tolist() == [2.0, 2.0]
    assert device_of(torch.nn.ReLU()).type == "cpu"
    with pytest.raises(InvalidInputError, match=r"`device` must be cpu, cuda or cuda:N; got 'tpu'"):
        checked_device("tpu")
    if not torch.cuda.is_available():
        with pytest.raises(InvalidInputError, match=r"device 'cuda' was asked for but no CUDA device is available"):
            checked_device("cuda")


def _checking_partvae(monkeypatch):
    from sdm_core.nets.partvae import PartVAE

    def encode(self, x):
        assert x.device == device_of(self), f"PartVAE.encode got a tensor on {x.device}, the network is on {device_of(self)}"
        zeros = torch.zeros(len(x), self.config.latent, device=x.device)
        return zeros, zeros

    def decode(self, z):
        assert z.device == device_of(self), f"PartVAE.decode got a tensor on {z.device}, the network is on {device_of(self)}"
        return torch.zeros(len(z), self.config.n_vertices, 9, device=z.device)

    def decode_channel_major(self, z):
        return decode(self, z).permute(2, 1, 0)

    monkeypatch.setattr(PartVAE, "encode", encode)
    monkeypatch.setattr(PartVAE, "decode", decode)
    monkeypatch.setattr(PartVAE, "decode_channel_major", decode_channel_major)


def _fake_numpy(expected):
    def fake(tensor):
        assert tensor.device.type == expected, f"a result read from {tensor.device}, not the network's {expected}"
        return np.zeros(tuple(tensor.shape), np.float32)
    return fake


def test_separate_training_encodes_on_the_networks_device(tmp_path, monkeypatch, mug_data):  # noqa: F811
    import sdm_core.nets.separate as separate
    from sdm_core.nets.training import TrainConfig, save_checkpoint

    def train_on_meta(model, data, steps, config, *, checkpoint, **kw):  # stands in for training on an accelerator
        save_checkpoint(checkpoint, {"model": model.state_dict(), "step": steps})
        model.to(config.device)

    _checking_partvae(monkeypatch)
    monkeypatch.setattr(separate, "train_vae", train_on_meta)
    monkeypatch.setattr(separate, "to_numpy", _fake_numpy("meta"))
    separate.train_separate(mug_data, tmp_path / "model", TrainConfig(partvae_steps=1, spvae_steps=1, device="meta"))


def test_encoding_and_decoding_run_on_the_models_device(tmp_path, monkeypatch, mug_data):  # noqa: F811
    import sdm_core.nets.model as model_module
    from sdm_core.nets.model import SDMNet
    from sdm_core.nets.separate import train_separate
    from sdm_core.nets.training import TrainConfig

    net = SDMNet.load(train_separate(mug_data, tmp_path / "model", TrainConfig(partvae_steps=1, spvae_steps=1)))
    net.to("meta")
    assert net.device.type == "meta"
    _checking_partvae(monkeypatch)
    monkeypatch.setattr(model_module, "to_numpy", _fake_numpy("meta"))
    arrays = [mug_data.arrays(i) for i in mug_data.train.ids[:2]]
    assert tuple(net.encode_arrays(arrays).shape) == (2, 128)
    shapes = net.decode(torch.zeros(2, 128), refine=False)  # SP-VAE and PartVAE decodes on the model's device
    assert len(shapes) == 2
    assert device_module.to_numpy is to_numpy  # the module itself is untouched


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_training_and_generation_on_a_gpu(tmp_path, mug_data):  # noqa: F811
    from dataclasses import replace

    from sdm_core.nets.model import SDMNet
    from sdm_core.nets.separate import train_separate
    from sdm_core.nets.training import TrainConfig

    config = replace(TrainConfig(partvae_steps=2, spvae_steps=2, batch_size=2), device="cuda")
    net = SDMNet.load(train_separate(mug_data, tmp_path / "model", config), device="cuda")
    assert net.device.type == "cuda" and len(net.generate(2, seed=0)) == 2
