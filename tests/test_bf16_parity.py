"""bfloat16 hidden-layer products against the float32 autograd reference (``DDPGAgent``).

The tolerance. bfloat16 keeps 8 significant bits: rounding an operand moves it by at most
2^-9 of its value, and a product of two rounded operands by at most 2^-8 (0.39%). Products
accumulate in float32, so the hidden layer's outputs move by at most about 2^-8 of the sum of
the terms' magnitudes, and by far less where the rounding errors' signs cancel. Only the
hidden-to-hidden products are bfloat16; the first and last layers stay float32. A loss is a
mean of squares of values each within ~2^-8, so it lies within ~2 x 2^-8 of float32's; over
30 updates the networks drift (Adam turns gradient differences into lr-sized steps), so the
bound is REL = 5 x 2^-8 ~ 2%, per update, on the critic loss and mean Q, and the weights must
have moved in the same direction (cosine > 0.95).

``test_the_bound_holds_for_bfloat16_rounding`` checks that argument on any machine: the
reference with its hidden products rounded as bfloat16 products round them, against the plain
reference. The native test puts the fused path's real bfloat16 products (oneDNN, AMX or
AVX512-BF16) against the plain reference; it needs such a CPU.
"""

import pytest
import torch
from test_agent import random_batch

from ddpg.algorithm.agent import DDPGAgent
from ddpg.algorithm.build import make_fused
from ddpg.algorithm.device import bf16_products_available
from ddpg.algorithm.fused import FusedAgent
from ddpg.configuration.models import AgentConfig

REL = 5 * 2.0**-8
UPDATES = 30


def _round(t: torch.Tensor) -> torch.Tensor:
    return t.to(torch.bfloat16).to(torch.float32)


class _Bf16Product(torch.autograd.Function):
    """x @ w.T + b with both factors of every product rounded to bfloat16, float32 sums:
    what a bfloat16 product with float32 accumulation computes, forward and backward."""

    @staticmethod
    def forward(ctx, x, weight, bias):
        x, weight = _round(x), _round(weight)
        ctx.save_for_backward(x, weight)
        return x @ weight.T + bias

    @staticmethod
    def backward(ctx, grad):
        x, weight = ctx.saved_tensors
        grad_r = _round(grad)
        return grad_r @ weight, grad_r.T @ x, grad.sum(0)


def _round_hidden_products(agent: DDPGAgent) -> DDPGAgent:
    for net in (agent.actor, agent.critic, agent.actor_target, agent.critic_target):
        linears = [m for m in net.modules() if isinstance(m, torch.nn.Linear)]
        for layer in linears[1:-1]:  # the hidden-to-hidden layers, as the fused path does
            layer.forward = lambda x, layer=layer: _Bf16Product.apply(x, layer.weight, layer.bias)
    return agent


def _agents(make_other):
    config = AgentConfig(hidden=[256, 256], matmul="float32")
    torch.manual_seed(0)
    reference = DDPGAgent(3, 1, config)
    torch.manual_seed(0)
    return reference, make_other()


def _assert_within_the_bound(reference, other) -> float:
    """Runs the updates; returns the largest relative critic-loss deviation seen."""
    start = {net: {k: v.clone() for k, v in getattr(reference, net).state_dict().items()} for net in ("actor", "critic")}
    worst = 0.0
    for step in range(UPDATES):
        batch = random_batch(n=256, seed=step)
        a, b = reference.update(batch), other.update(batch)
        torch.testing.assert_close(b.critic_loss, a.critic_loss, atol=0, rtol=REL)
        torch.testing.assert_close(b.mean_q, a.mean_q, atol=1e-3, rtol=REL)
        worst = max(worst, abs(float(b.critic_loss) / float(a.critic_loss) - 1))
    for net in ("actor", "critic"):
        ref_state, other_state = getattr(reference, net).state_dict(), other.state_dict()
        other_state = other_state[net] if net in other_state else getattr(other, net).state_dict()
        for name, value in ref_state.items():
            moved, other_moved = value - start[net][name], other_state[name] - start[net][name]
            assert torch.nn.functional.cosine_similarity(moved.flatten(), other_moved.flatten(), dim=0) > 0.95, name
    return worst


def test_the_bound_holds_for_bfloat16_rounding():
    config = AgentConfig(hidden=[256, 256], matmul="float32")
    reference, rounded = _agents(lambda: _round_hidden_products(DDPGAgent(3, 1, config)))
    worst = _assert_within_the_bound(reference, rounded)
    assert worst > 1e-5  # the rounding did change the numbers: the bound is not vacuous here


@pytest.mark.skipif(not bf16_products_available(), reason="no native bfloat16 matrix products on this CPU")
def test_fused_bfloat16_products_stay_within_the_bound_of_the_float32_autograd_reference():
    reference, fast = _agents(lambda: FusedAgent(make_fused(3, 1, [AgentConfig(hidden=[256, 256], matmul="bfloat16")])))
    assert fast.fused.actor.bf16_hidden
    worst = _assert_within_the_bound(reference, fast)
    assert worst > 1e-5  # the bfloat16 products did run
