"""The fused inference kernel of the scan block's conv stack computes what the Conv1d stack computes."""

import pytest
import torch
from torch import nn

from wbc.agent.models import N_SCAN, NetConfig, ScanBlock, make_actor_critic
from wbc.agent.scan_kernel import conv_params, fused_forward, layer_table, leaky_slope


def _scans(n: int, seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    x = torch.rand(n, N_SCAN, generator=g) * 2 - 1
    x[: n // 2, 40:120] = 0.5  # long runs of one value (free space at the LIDAR's range) give ties in the pools
    return x


@pytest.mark.parametrize("cfg", [NetConfig(), NetConfig(conv=((3, 5), (0, 2), (6, 9), (5, 4), (0, 5), (2, 1)))],
                         ids=["reference", "other-sizes"])
def test_fused_forward_equals_the_conv1d_stack(cfg):
    torch.manual_seed(1)
    block = ScanBlock(cfg)
    x = _scans(37)
    ref = block.conv(x.unsqueeze(1))
    out = fused_forward(x, conv_params(block.conv), block.table, block.n_acts, block.slope)
    assert out.shape == ref.shape and out.dtype == torch.float32
    torch.testing.assert_close(out, ref, rtol=1e-5, atol=1e-6)


def test_no_grad_forward_takes_the_fused_kernel_and_matches_autograd_path():
    torch.manual_seed(2)
    block = ScanBlock(NetConfig())
    x = _scans(16, seed=3)
    with_grad = block(x)  # autograd: PyTorch's kernels
    with torch.no_grad():
        fused = block(x)
        block.fused_inference = False
        unfused = block(x)
    with torch.inference_mode():
        block.fused_inference = True
        inference = block(x)
    torch.testing.assert_close(fused, with_grad.detach(), rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(unfused, with_grad.detach(), rtol=1e-5, atol=1e-6)
    assert torch.equal(inference, fused)
    assert not torch.equal(fused, unfused)  # the two paths really are different code (rounding differs)


def test_fused_kernel_follows_parameter_updates():
    torch.manual_seed(4)
    ac = make_actor_critic(-torch.ones(412), torch.ones(412))
    obs = torch.rand(8, 412) * 2 - 1
    with torch.no_grad():
        before = ac.logits(obs)
        for p in ac.common_net.scan.conv.parameters():
            p.add_(0.05)
        after = ac.logits(obs)
        ac.common_net.scan.fused_inference = False
        reference = ac.logits(obs)
    assert not torch.allclose(before, after)
    torch.testing.assert_close(after, reference, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("layers, message", [
    ([nn.Conv1d(1, 2, 3, stride=2), nn.LeakyReLU(0.2)], "stride 1"),
    ([nn.Conv1d(1, 2, 3), nn.ReLU()], "followed by a LeakyReLU"),
    ([nn.Conv1d(1, 2, 3), nn.LeakyReLU(0.2), nn.MaxPool1d(3, stride=2)], "stride = kernel"),
    ([nn.Conv1d(1, 2, 3), nn.LeakyReLU(0.2), nn.AvgPool1d(2)], "unsupported layer AvgPool1d"),
])
def test_layer_table_rejects_what_it_cannot_compute(layers, message):
    with pytest.raises(ValueError, match=message):
        layer_table(nn.Sequential(*layers), N_SCAN)


def test_mixed_slopes_are_rejected():
    stack = nn.Sequential(nn.Conv1d(1, 2, 3), nn.LeakyReLU(0.2), nn.Conv1d(2, 2, 3), nn.LeakyReLU(0.1))
    with pytest.raises(ValueError, match="one slope"):
        leaky_slope(stack)


def test_the_agent_config_switches_the_fused_kernel():
    from types import SimpleNamespace

    import numpy as np

    from wbc.agent.models import actor_critic_for

    sim = SimpleNamespace(obs_norm_low=-np.ones(412), obs_norm_high=np.ones(412),
                          action_space=SimpleNamespace(nvec=np.full(5, 5)))
    assert actor_critic_for(sim, {}).common_net.scan.fused_inference
    assert not actor_critic_for(sim, {"fused_scan_inference": False}).common_net.scan.fused_inference


def test_vmapped_inputs_fall_back_to_pytorch_kernels():
    torch.manual_seed(5)
    block = ScanBlock(NetConfig())
    x = _scans(12).reshape(2, 6, N_SCAN)
    with torch.no_grad():
        out = torch.vmap(block)(x)  # functorch's wrapped tensors have no storage to hand to numba
        plain = block(x.reshape(12, N_SCAN)).reshape(2, 6, -1)
    torch.testing.assert_close(out, plain, rtol=1e-5, atol=1e-6)
