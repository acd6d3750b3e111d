"""The actor's Gaussian: a blow-up of the networks is a NonFiniteActorError, wherever it is met."""

from __future__ import annotations

import pytest
import torch

from safecl.agents.ewc import diagonal_fisher
from safecl.agents.networks import ActorCritic, NonFiniteActorError, gaussian


def _model(obs_dim: int = 3, act_dim: int = 2) -> ActorCritic:
    torch.manual_seed(0)
    return ActorCritic(obs_dim, act_dim, (8,))


def test_the_gaussian_of_finite_arguments_is_torchs_normal():
    mean, std = torch.tensor([0.5, -1.0]), torch.tensor([1.0, 0.25])
    act = torch.tensor([0.0, 0.0])
    expected = torch.distributions.Normal(mean, std).log_prob(act)
    torch.testing.assert_close(gaussian(mean, std).log_prob(act), expected, rtol=0, atol=0)


@pytest.mark.parametrize("mean, std, what", [
    ([float("nan"), 0.0], [1.0, 1.0], "mean"),
    ([float("inf"), 0.0], [1.0, 1.0], "mean"),
    ([0.0, 0.0], [float("nan"), 1.0], "standard deviation"),
    ([0.0, 0.0], [0.0, 1.0], "standard deviation"),  # exp(log_std) underflowed
])
def test_a_non_finite_mean_or_a_bad_std_is_a_floating_point_error(mean, std, what):
    with pytest.raises(NonFiniteActorError, match=what) as caught:
        gaussian(torch.tensor(mean), torch.tensor(std))
    assert isinstance(caught.value, FloatingPointError) and not isinstance(caught.value, ValueError)


def test_acting_and_log_probs_on_nan_observations_raise_it():
    model = _model()
    obs = torch.full((4, 3), float("nan"))
    with pytest.raises(NonFiniteActorError):
        model.step(obs, torch.Generator().manual_seed(0))
    with pytest.raises(NonFiniteActorError):
        model.actor.log_prob(obs, torch.zeros(4, 2))


def test_the_ewc_fishers_per_sample_gradients_raise_it_too():
    """The Fisher's log-probs run under torch.func.vmap, where the check must still work."""
    model = _model()
    obs, act = torch.randn(6, 3), torch.randn(6, 2)
    fisher = diagonal_fisher(model.actor, obs, act)
    assert all(torch.isfinite(f).all() for f in fisher.values())
    obs[2, 0] = float("nan")
    with pytest.raises(NonFiniteActorError):
        diagonal_fisher(model.actor, obs, act)
