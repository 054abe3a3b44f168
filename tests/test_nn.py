"""SPAR's networks (Table 2, made to close) and the frozen-VAE feature extractor."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest
import torch

from hjspar.agents import SPAR
from hjspar.agents.sac import make_adam, optimizer_step
from hjspar.nn import (
    FEATURE_DIM,
    OBSERVATION_DIM,
    VAE,
    DeterministicActor,
    DuelingQNetwork,
    FeatureExtractor,
    QEnsemble,
    QNetwork,
    SquashedGaussianActor,
    vae_loss,
)
from hjspar.nn.features import load_vae, save_vae, select_device
from hjspar.nn.flat import FlatAdam, FlatParameters, flat_copy, polyak_update
from hjspar.nn.vae import HIDDEN_DIM
from hjspar.training.replay import Batch


def test_vae_closes_on_the_spar_crop() -> None:
    vae = VAE()
    x = torch.rand(3, 3, 42, 144)
    reconstruction, mu, log_var = vae(x)
    assert reconstruction.shape == x.shape
    assert mu.shape == log_var.shape == (3, 32)
    assert HIDDEN_DIM == 4608 and vae.mu.in_features == 4608
    assert [m.out_channels for m in vae.encoder if isinstance(m, torch.nn.Conv2d)] == [32, 64, 128, 256]
    assert reconstruction.min().item() >= 0 and reconstruction.max().item() <= 1  # sigmoid output
    with pytest.raises(ValueError, match="42, 144"):
        vae.encode(torch.rand(1, 3, 32, 144))


def test_vae_learns_a_batch() -> None:
    torch.manual_seed(0)
    vae = VAE()
    x = torch.rand(8, 3, 42, 144)
    optimizer = torch.optim.Adam(vae.parameters(), lr=1e-3)
    losses = []
    for _ in range(15):
        loss, _, _ = vae_loss(x, *vae(x))
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        losses.append(loss.item())
    assert losses[-1] < losses[0]


def test_table2_shapes_of_actors_and_critic() -> None:
    obs = torch.randn(5, OBSERVATION_DIM)
    q = QNetwork()
    assert q(obs, torch.zeros(5, 2)).shape == (5,)
    assert q.regressor[0].in_features == 42  # 32 latent + 8 encoded speed + 2 action
    widths = [m.out_features for m in q.regressor if isinstance(m, torch.nn.Linear)]
    assert widths == [32, 64, 64, 32, 32, 1]
    assert [m.out_features for m in q.speed_encoder.net if isinstance(m, torch.nn.Linear)] == [8, 8]
    actor = SquashedGaussianActor()
    assert actor.trunk[0].in_features == FEATURE_DIM == 40
    action, log_prob = actor(obs)
    assert action.shape == (5, 2) and log_prob.shape == (5,)
    assert torch.all(action.abs() <= 1) and torch.all(torch.isfinite(log_prob))
    mean_1, _ = actor(obs, deterministic=True)
    mean_2, _ = actor(obs, deterministic=True)
    torch.testing.assert_close(mean_1, mean_2)
    safe = DeterministicActor()(obs)
    assert safe.shape == (5, 2) and torch.all(safe.abs() <= 1)
    with pytest.raises(ValueError, match="latent \\+ speed"):
        q(torch.randn(5, 40), torch.zeros(5, 2))
    with pytest.raises(ValueError, match="action"):
        q(obs, torch.zeros(5, 3))


def test_squashed_gaussian_log_prob_matches_change_of_variables() -> None:
    torch.manual_seed(0)
    actor = SquashedGaussianActor()
    obs = torch.randn(4, OBSERVATION_DIM)
    torch.manual_seed(1)
    action, log_prob = actor(obs)
    # Recompute: log N(u) - sum log(1 - tanh(u)^2) with u = atanh(action).
    h = actor.trunk(actor.speed_encoder(obs))
    mu, log_std = actor.mu_layer(h), actor.log_std_layer(h).clamp(-20, 2)
    u = torch.atanh(action.clamp(-1 + 1e-6, 1 - 1e-6))
    expected = torch.distributions.Normal(mu, log_std.exp()).log_prob(u).sum(1)
    expected = expected - torch.log(1 - action.pow(2) + 1e-12).sum(1)
    torch.testing.assert_close(log_prob, expected, rtol=1e-3, atol=1e-3)


def test_feature_extractor_and_vae_file_round_trip(tmp_path: Path) -> None:
    torch.manual_seed(0)
    vae = VAE()
    extractor = FeatureExtractor(vae)
    frames = np.random.default_rng(0).integers(0, 256, size=(3, 144, 192, 3), dtype=np.uint8)
    speeds = np.array([0.0, 5.0, 20.0], np.float32)
    features = extractor.encode_frames(frames, speeds)
    assert features.shape == (3, OBSERVATION_DIM) and features.dtype == np.float32
    np.testing.assert_array_equal(features[:, -1], speeds)
    single = extractor.observation({"image": frames[1], "speed": np.array([5.0], np.float32)})
    np.testing.assert_allclose(single, features[1], atol=1e-5)
    assert not any(p.requires_grad for p in extractor.vae.parameters())  # frozen

    path = save_vae(vae, tmp_path / "vae.pt", {"epochs": 0})
    again = FeatureExtractor(load_vae(path)).encode_frames(frames, speeds)
    np.testing.assert_allclose(again, features, atol=1e-6)
    (tmp_path / "bad.pt").write_bytes(b"not a torch file")
    with pytest.raises(ValueError, match="bad.pt"):
        load_vae(tmp_path / "bad.pt")
    with pytest.raises(ValueError, match="frames"):
        extractor.encode_frames(frames[:, :100], speeds)
    with pytest.raises(ValueError, match="speeds"):
        extractor.encode_frames(frames, speeds[:2])


def test_device_selection() -> None:
    assert select_device("cpu").type == "cpu"
    assert select_device("auto").type == ("cuda" if torch.cuda.is_available() else "cpu")
    with pytest.raises(ValueError, match="device"):
        select_device("not-a-device")


def test_a_q_ensemble_member_is_a_table2_q_network() -> None:
    """Each member of the batched critics computes exactly what a QNetwork with its weights does,
    and converts to and from the QNetwork state dict (the pretrained critic's format)."""
    torch.manual_seed(0)
    twins = [QNetwork(), QNetwork()]
    ensemble = QEnsemble(2)
    for i, q in enumerate(twins):
        ensemble.load_member(i, q.state_dict())
    obs, action = torch.randn(7, OBSERVATION_DIM), torch.rand(7, 2) * 2 - 1
    values = ensemble(obs, action)
    assert values.shape == (2, 7)
    for i, q in enumerate(twins):
        torch.testing.assert_close(values[i], q(obs, action), rtol=1e-6, atol=1e-6)
        copy = QNetwork()
        copy.load_state_dict(ensemble.member_state_dict(i))
        torch.testing.assert_close(copy(obs, action), q(obs, action), rtol=0, atol=0)
    own_actions = torch.stack([action, -action])  # (members, N, 2): one action batch per member
    torch.testing.assert_close(ensemble(obs, own_actions)[1], twins[1](obs, -action), rtol=1e-6, atol=1e-6)
    assert sum(p.numel() for p in ensemble.parameters()) == 2 * sum(p.numel() for p in twins[0].parameters())
    with pytest.raises(ValueError, match="QNetwork state dict"):
        ensemble.load_member(0, {"weight": torch.zeros(1)})
    with pytest.raises(ValueError, match="observation"):
        ensemble(torch.randn(3, 7, OBSERVATION_DIM), action)


def test_the_squashed_gaussian_log_prob_is_the_change_of_variables_density() -> None:
    """log pi(a) = log N(u; mu, std) - sum log(1 - tanh(u)^2) with u = atanh(a), against
    torch.distributions in float64."""
    torch.manual_seed(0)
    actor = SquashedGaussianActor()
    obs = torch.randn(200, OBSERVATION_DIM)
    action, log_prob = actor(obs)
    h = actor.trunk(actor.speed_encoder(obs))
    mu = actor.mu_layer(h).double()
    std = torch.clamp(actor.log_std_layer(h), -20.0, 2.0).exp().double()
    inner = action.abs().max(1).values < 0.999  # atanh is ill-conditioned at the bounds
    u = torch.atanh(action.double()[inner])
    expected = torch.distributions.Normal(mu[inner], std[inner]).log_prob(u).sum(1)
    expected = expected - torch.log1p(-(torch.tanh(u) ** 2)).sum(1)
    torch.testing.assert_close(log_prob.double()[inner], expected, rtol=1e-4, atol=1e-4)
    assert inner.sum() > 150


def test_flat_parameters_are_views_of_one_buffer() -> None:
    """Flattening keeps the network's function, state dict and gradients; only the storage moves."""
    torch.manual_seed(0)
    module = QEnsemble(2)
    reference = copy.deepcopy(module)
    flat = FlatParameters(module)
    obs, action = torch.randn(9, OBSERVATION_DIM), torch.rand(9, 2)
    torch.testing.assert_close(module(obs, action), reference(obs, action), rtol=0, atol=0)
    for (name, a), (_, b) in zip(module.state_dict().items(), reference.state_dict().items(), strict=True):
        torch.testing.assert_close(a, b, rtol=0, atol=0, msg=name)
    module(obs, action).sum().backward()
    reference(obs, action).sum().backward()
    torch.testing.assert_close(flat.grad, torch.cat([p.grad.reshape(-1) for p in reference.parameters()]))
    assert all(p.grad.data_ptr() != 0 for p in module.parameters())
    with torch.no_grad():
        flat.data.zero_()  # the module reads the buffer
    assert torch.count_nonzero(module(obs, action)) == 0
    module.load_state_dict(reference.state_dict())  # and loading writes into it
    torch.testing.assert_close(flat.data, torch.cat([p.detach().reshape(-1) for p in reference.parameters()]))
    flat.zero_grad()
    assert not flat.grad.any() and all(not p.grad.any() for p in module.parameters())


def test_flat_adam_steps_as_torch_adam_does() -> None:
    """FlatAdam (torch's Adam on one flat tensor) against torch's Adam per tensor, over steps and
    a state-dict round trip."""
    torch.manual_seed(0)
    module = SquashedGaussianActor()
    reference = copy.deepcopy(module)
    reference_adam = make_adam(reference.parameters(), 3e-3)
    flat = FlatParameters(module)
    adam = FlatAdam(flat, 3e-3)
    obs = torch.randn(32, OBSERVATION_DIM)

    def step(net: torch.nn.Module, optimizer: torch.optim.Optimizer) -> None:
        optimizer.zero_grad()
        action, _ = net(obs, deterministic=True)
        (action**2).sum().backward()
        optimizer.step()

    for i in range(6):
        step(module, adam)
        step(reference, reference_adam)
        if i == 2:
            restored = FlatAdam(flat, 1.0)
            restored.load_state_dict(copy.deepcopy(adam.state_dict()))
            adam = restored
    for a, b in zip(module.parameters(), reference.parameters(), strict=True):
        torch.testing.assert_close(a, b, rtol=1e-6, atol=1e-7)
    assert adam.param_groups[0]["lr"] == 3e-3  # restored with the state
    target, target_flat = flat_copy(module)
    polyak_update(flat, target_flat, 0.5)
    assert all(not p.requires_grad for p in target.parameters())
    with pytest.raises(ValueError, match="without gradients"):
        FlatAdam(target_flat, 1e-3)


def test_a_copied_agent_trains_its_own_weights() -> None:
    """Deep-copying an agent goes through its state dict, so the copy's optimisers step the copy."""
    torch.manual_seed(0)
    agent = SPAR()
    twin = copy.deepcopy(agent)
    before = [p.clone() for p in agent.safety_actor.parameters()]
    obs = torch.randn(16, OBSERVATION_DIM)
    loss = twin.safety_actor_loss(Batch(obs=obs))
    optimizer_step([twin.safety_actor_optimizer], loss, inputs=twin.safety_actor_flat.tensors)
    for a, b in zip(before, agent.safety_actor.parameters(), strict=True):
        torch.testing.assert_close(a, b, rtol=0, atol=0)
    assert any(not torch.equal(a, b) for a, b in zip(before, twin.safety_actor.parameters(), strict=True))


def test_flat_parameters_refuse_what_cannot_be_one_buffer() -> None:
    with pytest.raises(ValueError, match="mixed dtype"):
        FlatParameters(torch.nn.Sequential(torch.nn.Linear(2, 2), torch.nn.Linear(2, 2).double()))
    with pytest.raises(ValueError, match="no parameters"):
        FlatParameters(torch.nn.ReLU())
    tied = torch.nn.Sequential(torch.nn.Linear(2, 2), torch.nn.Linear(2, 2))
    tied[1].weight = tied[0].weight
    with pytest.raises(ValueError, match="shared"):
        FlatParameters(tied)


def test_the_dueling_critic_is_value_plus_advantage() -> None:
    """Q_S(x, u) = V_S(x) + A_S(x, u): V does not depend on the action, and both heads are
    Table 2 regressors behind one speed encoder."""
    torch.manual_seed(0)
    critic = DuelingQNetwork()
    obs = torch.randn(11, OBSERVATION_DIM)
    a, b = torch.rand(11, 2) * 2 - 1, torch.rand(11, 2) * 2 - 1
    value, advantage = critic.value_and_advantage(obs, a)
    torch.testing.assert_close(critic(obs, a), value + advantage)
    torch.testing.assert_close(critic.value(obs), value)
    torch.testing.assert_close(critic(obs, a) - critic(obs, b), advantage - critic.advantage(obs, b))
    assert not torch.allclose(critic(obs, a), critic(obs, b))  # the action matters through A only
    assert sum(p.numel() for p in critic.advantage_head.parameters()) == sum(
        p.numel() for p in QNetwork().regressor.parameters()
    )
    with pytest.raises(ValueError, match="action"):
        critic(obs, torch.zeros(11, 3))
