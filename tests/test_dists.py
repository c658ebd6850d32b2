"""Analytic KL terms and distribution heads against torch.distributions."""

import pytest
import torch
from torch.distributions import Categorical, Independent, Normal, kl_divergence

from leapt.dists import Gaussian, OneHotCategorical, balanced_kl, marginal_entropy


@pytest.fixture(autouse=True)
def _threads():
    torch.set_num_threads(1)
    torch.manual_seed(0)


@pytest.mark.parametrize("shape", [(7, 3), (2, 5, 16)])
def test_gaussian_kl_matches_torch(shape):
    a = Gaussian.from_params(torch.randn(*shape[:-1], 2 * shape[-1]) * 2)
    b = Gaussian.from_params(torch.randn(*shape[:-1], 2 * shape[-1]) * 2)
    ref = kl_divergence(Independent(Normal(a.mean, a.std), 1), Independent(Normal(b.mean, b.std), 1))
    torch.testing.assert_close(a.kl(b), ref, rtol=1e-5, atol=1e-5)
    ent = Independent(Normal(a.mean, a.std), 1).entropy()
    torch.testing.assert_close(a.entropy(), ent, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("groups,classes", [(1, 16), (3, 5)])
def test_categorical_kl_matches_torch(groups, classes):
    p = OneHotCategorical.from_logits(torch.randn(4, 6, groups * classes) * 3, groups, unimix=0.01)
    q = OneHotCategorical.from_logits(torch.randn(4, 6, groups * classes) * 3, groups, unimix=0.01)
    ref = kl_divergence(Categorical(probs=p.probs), Categorical(probs=q.probs)).sum(-1)
    torch.testing.assert_close(p.kl(q), ref, rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(p.entropy(), Categorical(probs=p.probs).entropy().sum(-1), rtol=1e-5, atol=1e-5)


def test_unimix_floor_and_straight_through():
    logits = torch.tensor([[100.0, -100.0, -100.0, -100.0]])
    d = OneHotCategorical.from_logits(logits, 1, unimix=0.04)
    assert float(d.probs.min()) == pytest.approx(0.01, rel=1e-4)
    s = d.sample()
    assert s.shape == (1, 4)
    assert torch.allclose(s.detach().sum(-1), torch.ones(1))
    logits = torch.tensor([[1.0, 0.0, -1.0, 0.5]], requires_grad=True)
    s = OneHotCategorical.from_logits(logits, 1).sample()
    (s * torch.arange(4.0)).sum().backward()
    assert logits.grad is not None and logits.grad.abs().sum() > 0


def test_gaussian_std_floor_and_rsample_grad():
    params = torch.full((3, 8), -50.0, requires_grad=True)
    g = Gaussian.from_params(params, min_std=0.1)
    assert float(g.std.detach().min()) >= 0.1
    g.sample().sum().backward()
    assert params.grad is not None


def test_balanced_kl_free_nats_and_sides():
    post = Gaussian(torch.zeros(5, 2, requires_grad=True), torch.ones(5, 2))
    prior_mean = torch.full((5, 2), 0.1, requires_grad=True)
    prior = Gaussian(prior_mean, torch.ones(5, 2))
    loss, raw = balanced_kl(post, prior, 0.5, 0.1, 1.0, 1.0)
    assert torch.allclose(loss, torch.full((5,), 0.6))  # both sides clipped at 1 nat
    loss.sum().backward()
    assert prior_mean.grad is None or float(prior_mean.grad.abs().sum()) == 0.0
    loss2, _ = balanced_kl(post, prior, 2.0, 0.1, 0.0, 1.0)  # no free nats on the dynamics side
    prior_mean.grad = None
    loss2.sum().backward()
    assert float(prior_mean.grad.abs().sum()) > 0


def test_marginal_entropy_rewards_spread_codes():
    one_code = torch.zeros(10, 1, 4)
    one_code[..., 0] = 1
    spread = torch.eye(4).repeat(3, 1)[:10].unsqueeze(1)
    assert float(marginal_entropy(one_code)) == pytest.approx(0.0, abs=1e-6)
    assert float(marginal_entropy(spread)) > 1.3


def test_gumbel_max_samples_follow_probs():
    logits = torch.log(torch.tensor([0.5, 0.3, 0.2]))
    d = OneHotCategorical.from_logits(logits.expand(40000, 3), 1, unimix=0.0)
    draws = d.sample_gumbel(OneHotCategorical.gumbel_noise((40000, 1, 3))).mean(0)
    torch.testing.assert_close(draws, torch.tensor([0.5, 0.3, 0.2]), atol=0.015, rtol=0)


def test_fixed_gumbel_noise_keeps_a_particle_on_its_code_when_it_stays_possible():
    # six equally likely codes, then an "answer" rules out codes 2..5: every particle that was on
    # code 0 or 1 must stay there (a fresh draw would move half of them)
    n = 2000
    noise = OneHotCategorical.gumbel_noise((n, 1, 6))
    before = OneHotCategorical.from_logits(torch.zeros(n, 6), 1, unimix=0.0).sample_gumbel(noise).argmax(-1)
    after_logits = torch.tensor([0.0, 0.0, -9.0, -9.0, -9.0, -9.0]).expand(n, 6)
    after = OneHotCategorical.from_logits(after_logits, 1, unimix=0.0).sample_gumbel(noise).argmax(-1)
    kept = before < 2
    assert kept.sum() > 400
    assert torch.equal(after[kept], before[kept])
    assert (after < 2).all()
