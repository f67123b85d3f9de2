"""Each loss term against a value computed by hand; the KL schedule at its phase boundaries;
Gumbel sampling modes."""

from __future__ import annotations

import dataclasses
import math

import pytest
import torch
import torch.nn.functional as F

from b2f.model.config import make_config
from b2f.model.style import argmax_onehot, gumbel_softmax
from b2f.training import losses


def test_recon_loss_by_hand():
    pred = torch.zeros(1, 2, 53)
    target = torch.cat([torch.ones(1, 2, 50), torch.full((1, 2, 3), 0.1)], dim=-1)
    # by hand: MSE(expr) = 1, MSE(jaw) = 0.01, so 1 + 1000 * 0.01 = 11
    assert float(losses.recon_loss(pred, target, 1000.0)) == pytest.approx(11.0, rel=1e-6)
    assert float(losses.recon_loss(pred, target, 0.0)) == pytest.approx(1.0, rel=1e-6)


def test_align_loss_by_hand():
    face = torch.tensor([[[1.0, 0.0], [1.0, 0.0]]])
    body = torch.tensor([[[0.0, 2.0], [3.0, 0.0]]])
    # cosines 0 and 1 -> 1 - mean = 0.5
    assert float(losses.align_loss(face, body)) == pytest.approx(0.5, abs=1e-7)


def test_l2_distance_by_hand():
    a = torch.tensor([[3.0, 4.0]])
    b = torch.tensor([[1.0, 0.0]])
    # normalised: (0.6, 0.8) - (1, 0) = (-0.4, 0.8); sqrt(0.16 + 0.64 + 1e-8)
    assert float(losses.l2_distance(a, b)) == pytest.approx(math.sqrt(0.8 + 1e-8), rel=1e-6)
    # (B, T, d): mean over all vectors; identical vectors give sqrt(1e-8) = 1e-4
    same = torch.randn(2, 3, 5)
    assert float(losses.l2_distance(same, same)) == pytest.approx(1e-4, rel=1e-3)


def test_kl_uniform_by_hand():
    logits = torch.tensor([[[0.0, math.log(3.0)]]])
    # q = (1/4, 3/4): q log q summed + log 2
    expected = 0.25 * math.log(0.25) + 0.75 * math.log(0.75) + math.log(2.0)
    assert float(losses.kl_uniform(logits)) == pytest.approx(expected, rel=1e-6)
    assert float(losses.kl_uniform(torch.zeros(3, 12, 16))) == pytest.approx(0.0, abs=1e-6)


@pytest.mark.parametrize("epoch, expected", [
    (0, 0.0), (12.5, 0.15), (24.99, 0.3 * 24.99 / 25),  # warm-up
    (25, 0.3), (49.99, 0.3),  # hold
    (50, 0.3), (75, 0.15), (100, 0.0),  # decay
])
def test_kl_schedule_phase_boundaries(epoch, expected):
    assert losses.kl_schedule(epoch, 100) == pytest.approx(expected, abs=1e-12)


def test_schedule_weights_fixed_vs_faithful_slots():
    fixed, faithful = make_config("tiny"), make_config("tiny", "faithful")
    # fixed: the jaw weight applies to the standardised jaw (``normalize_face``), the paper's 1000 to radians
    assert losses.schedule_weights(fixed, 0.3) == pytest.approx((0.3, 1.0))
    assert losses.schedule_weights(fixed, 0.0) == pytest.approx((0.0, 1.0))
    assert losses.schedule_weights(make_config("tiny", jaw_weight=1000.0), 0.3)[1] == 1000.0
    # authors' slip: the schedule lands in the jaw slot, KL stays 0.5 (OFFICIAL_B2F.md §4)
    assert losses.schedule_weights(faithful, 0.3) == pytest.approx((0.5, 0.3))


def test_total_is_the_weighted_sum():
    from b2f.model import B2F
    from b2f.training.dataset import Batch
    from b2f.training.train import Objective

    torch.manual_seed(0)
    m = B2F(make_config("tiny")).eval()
    for p in m.parameters():
        p.data += 0.05 * torch.randn_like(p)
    b = Batch(torch.randn(3, 60, 144), torch.randn(3, 60, 53), torch.randn(3, 60, 53))
    with torch.no_grad():
        t = Objective(m)(b, torch.randn(3, 60, 53), 0.5)
    c = m.cfg

    def weighted(t):  # noqa: ANN001, ANN202 - LossTerms -> tensor
        return (c.w_recon * (t.recon_expr + t.w_jaw * t.recon_jaw) + c.w_align * t.align + t.w_kl * t.kl
                + c.w_consi_content * t.consi_content + c.w_consi_style * t.consi_style
                + c.w_cross_content * t.cross_content + c.w_cross_style * t.cross_style)

    assert float(t.total) == pytest.approx(float(weighted(t)), rel=1e-5)
    assert float(t.motion) == 0.0  # w_motion off by default: the paper's objective
    m.cfg = dataclasses.replace(c, w_motion=2.0)
    with torch.no_grad():
        t2 = Objective(m)(b, torch.randn(3, 60, 53), 0.5)
    assert float(t2.motion) > 0
    assert float(t2.total) == pytest.approx(float(weighted(t2)) + 2.0 * float(t2.motion), rel=1e-5)
    m.cfg = c
    # the fused (one call per module) and the plain objective agree
    with torch.no_grad():
        torch.manual_seed(1)
        s = torch.randn(3, 60, 53)
        a, u = Objective(m, fuse=True)(b, s, 0.5), Objective(m, fuse=False)(b, s, 0.5)
    for k, v in a.as_floats().items():
        assert v == pytest.approx(u.as_floats()[k], rel=1e-5, abs=1e-7), k


def test_motion_loss_by_hand():
    # w_motion: squared differences of the per-coefficient temporal std (population), in scale units
    t = torch.zeros(1, 4, 53)
    t[0, :, 0] = torch.tensor([1.0, -1.0, 1.0, -1.0])  # std 1
    p = torch.zeros(1, 4, 53)
    p[0, :, 0] = torch.tensor([0.5, -0.5, 0.5, -0.5])  # std 0.5
    p[0, :, 1] = torch.tensor([0.0, 2.0, 0.0, 2.0])  # std 1 where the truth is still
    assert float(losses.motion_loss(p, t)) == pytest.approx((0.25 + 1.0) / 53)
    scale = torch.ones(53)
    scale[0] = 0.5
    assert float(losses.motion_loss(p, t, scale)) == pytest.approx((1.0 + 1.0) / 53)
    # a constant offset does not move a face: no motion penalty
    assert float(losses.motion_loss(t + 3.0, t)) == pytest.approx(0.0, abs=1e-7)
    with pytest.raises(ValueError, match="w_motion"):
        make_config("tiny", w_motion=-1.0)


def test_gumbel_hard_gives_exact_onehots_with_soft_gradient():
    logits = torch.randn(5, 12, 16, requires_grad=True)
    y = gumbel_softmax(logits, tau=0.7, hard=True)
    assert set(y.detach().unique().tolist()) <= {0.0, 1.0}
    assert torch.equal(y.detach().sum(-1), torch.ones(5, 12))
    (y * torch.randn_like(y)).sum().backward()
    assert logits.grad is not None and logits.grad.abs().sum() > 0


def test_gumbel_matches_torch_sampler_and_argmax_mode():
    logits = torch.randn(4, 12, 16)
    torch.manual_seed(3)
    ours = gumbel_softmax(logits, tau=0.7)
    torch.manual_seed(3)
    theirs = F.gumbel_softmax(logits, tau=0.7)
    torch.testing.assert_close(ours, theirs)
    onehot = argmax_onehot(logits)
    assert torch.equal(onehot, F.one_hot(logits.argmax(-1), 16).float())
    # tau = 1e-6 soft sample is numerically the one-hot of argmax(logits + g) (OFFICIAL_B2F.md §2.1)
    g = -torch.empty_like(logits).exponential_().log()
    assert torch.equal(gumbel_softmax(logits, 1e-6, noise=g), argmax_onehot(logits + g))
