"""Training at smoke scale on the bundled oval: pretraining, each agent, exact resume, logs."""

from __future__ import annotations

import csv
import dataclasses
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from hjspar.data import collect, open_dataset
from hjspar.nn.features import FeatureExtractor, load_vae
from hjspar.nn.vae import VAE
from hjspar.pretrain.critic import CriticPretrainConfig, pretrain_critic
from hjspar.pretrain.simulator_labels import simulator_labels
from hjspar.pretrain.vae import VAEPretrainConfig, pretrain_vae
from hjspar.training import ReplayBuffer, TrainConfig, Trainer, preset
from hjspar.training.env_worker import EnvWorker
from hjspar.training.plots import plot_run
from hjspar.training.replay import FIELDS
from hjspar.training.trainer import EVAL_COLUMNS, build_train_env

STEPS, CHECKPOINT_AT = 600, 500


@pytest.fixture(scope="module")
def dataset_dir(oval_value, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("data") / "oval_saferandom"
    collect(out, track="oval", value=oval_value, margin=4.2, steps=600, shard_size=250, max_episode_steps=200)
    return out


@pytest.fixture(scope="module")
def pretrained(dataset_dir: Path, oval_value, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    return _pretrain(dataset_dir, oval_value, tmp_path_factory.mktemp("pretrained"))


def _pretrain(dataset_dir: Path, oval_value, out: Path) -> tuple[Path, Path]:
    """A small VAE and critic pretrained on the oval records into ``out``, on one thread."""
    dataset = open_dataset(dataset_dir)
    torch.set_num_threads(1)
    pretrain_vae(
        dataset, out / "vae.pt", VAEPretrainConfig(frames=200, epochs=1, batch_size=32), log=lambda s: None
    )
    extractor = FeatureExtractor.from_file(out / "vae.pt")
    config = CriticPretrainConfig(epochs=2, actor_epochs=1, simulator_states=20, max_records=500)
    pretrain_critic(dataset, extractor, out / "critic.pt", config, value=oval_value, log=lambda s: None)
    return out / "vae.pt", out / "critic.pt"


@pytest.fixture(scope="module")
def residual_critic(dataset_dir: Path, oval_value, pretrained: tuple[Path, Path]) -> Path:
    """``hjspar-pretrain critic --safety-critic residual`` on the same records and VAE."""
    out = pretrained[1].with_name("residual.pt")
    config = CriticPretrainConfig(
        epochs=2, actor_epochs=1, simulator_states=20, max_records=500, safety_critic="residual"
    )
    extractor = FeatureExtractor.from_file(pretrained[0])
    pretrain_critic(open_dataset(dataset_dir), extractor, out, config, value=oval_value, log=lambda s: None)
    return out


def test_pretraining_writes_weights_figure_and_table3(pretrained: tuple[Path, Path]) -> None:
    vae_file, critic_file = pretrained
    assert vae_file.with_suffix(".png").stat().st_size > 0
    load_vae(vae_file)
    report = critic_file.with_suffix(".md").read_text()
    assert "V_S <= 3" in report and "simulator" in report
    import json

    data = json.loads(critic_file.with_suffix(".json").read_text())
    assert set(data["table3_hj"]) == {"3", "4", "5"}
    assert 0 < data["simulator"]["states"] <= 20


def test_the_pretrained_files_are_a_function_of_their_inputs(
    dataset_dir: Path, oval_value, pretrained: tuple[Path, Path], tmp_path: Path
) -> None:
    """The same records and config write the same bytes (no wall-clock time, no output path in
    the files), so a rebuilt VAE or critic is checked against a recorded SHA-256."""
    vae, critic = _pretrain(dataset_dir, oval_value, tmp_path)
    assert vae.read_bytes() == pretrained[0].read_bytes()
    assert critic.read_bytes() == pretrained[1].read_bytes()


def test_the_residual_warm_start_file(residual_critic: Path) -> None:
    """A residual file (R fitted onto V_HJ - l), its report says so, and it fits SPAR's residual
    critic only."""
    import json

    from hjspar.agents import SPAR, SPARConfig
    from hjspar.agents.spar import load_safety_critic

    assert load_safety_critic(residual_critic)["critic_kind"] == "residual"
    report = json.loads(residual_critic.with_suffix(".json").read_text())
    assert report["safety_critic"] == "residual" and set(report["table3_hj"]) == {"3", "4", "5"}
    assert "Safety critic: residual." in residual_critic.with_suffix(".md").read_text()
    SPAR(SPARConfig(safety_critic="residual")).load_pretrained(residual_critic)
    with pytest.raises(ValueError, match="a residual safety critic, but SPAR's is dueling"):
        SPAR().load_pretrained(residual_critic)


def test_simulator_labels_kinematic_safe_at_rest_on_centreline(oval_value) -> None:
    track = oval_value.track
    xy = track.position(np.array([0.0, 50.0]))
    heading = np.arctan2(*(track.position(np.array([1.0, 51.0])) - xy)[:, ::-1].T)
    states = np.column_stack([xy, np.zeros(2), heading])
    assert not simulator_labels(states, oval_value, horizon_s=1.0).any()
    off_track = states.copy()
    off_track[:, :2] += 100.0
    assert simulator_labels(off_track, oval_value, horizon_s=1.0).all()


def _config(
    agent: str, oval_value_path: Path, pretrained: tuple[Path, Path], residual: Path | None = None
) -> TrainConfig:
    fields = dict(
        track="oval",
        steps=STEPS,
        warmup_steps=200,
        random_steps=200,
        eval_interval=300,
        eval_max_steps=200,
        log_interval=150,
        checkpoint_interval=10_000,
        device="cpu",
        vae=str(pretrained[0]),
        buffer_size=5000,
        max_episode_steps=400,
    )
    if agent == "safesac":
        fields["value"] = str(oval_value_path)
    if agent.startswith("spar"):
        critic = residual if agent == "spar_residual" else pretrained[1]
        fields.update(critic=str(critic), value=str(oval_value_path))
    config = preset(agent, **fields)
    config.sac.batch_size = 64
    return config


@pytest.fixture(scope="module")
def oval_value_path(oval_value, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return oval_value.save(tmp_path_factory.mktemp("value") / "oval.hjv")


@pytest.mark.parametrize(
    ("agent", "overlap"),
    [("sac", True), ("safesac", True), ("spar", True), ("spar", False), ("spar_residual", False)],
)
def test_agent_trains_and_resumes_exactly(
    agent: str,
    overlap: bool,
    tmp_path: Path,
    oval_value_path: Path,
    pretrained: tuple[Path, Path],
    request: pytest.FixtureRequest,
) -> None:
    """Also with the env step in the worker process (``overlap_env_step``, the default) and without;
    the residual critic's SPAR (warm-started from its own pretrained file) too."""
    residual = request.getfixturevalue("residual_critic") if agent == "spar_residual" else None
    config = _config(agent, oval_value_path, pretrained, residual)
    config = dataclasses.replace(config, overlap_env_step=overlap)
    rundir = tmp_path / "run"
    trainer = Trainer(config, rundir, progress=False)
    assert trainer.run(until=CHECKPOINT_AT) == "stopped"
    shutil.copytree(rundir, tmp_path / "copy")
    trainer.action_log = []
    assert trainer.run() == "done"  # the uninterrupted continuation
    trainer.close()

    resumed = Trainer(config, tmp_path / "copy", resume=True, progress=False)
    assert resumed.step == CHECKPOINT_AT
    resumed.action_log = []
    resumed.run()
    resumed.close()
    np.testing.assert_array_equal(np.asarray(resumed.action_log), np.asarray(trainer.action_log))
    spar = agent.startswith("spar")
    for name in ("safety_actor", "safety_critic") if spar else ("actor",):
        for a, b in zip(
            trainer.learner.state_dict()[name].values(),
            resumed.learner.state_dict()[name].values(),
            strict=True,
        ):
            torch.testing.assert_close(a, b, rtol=0, atol=0)

    with open(rundir / "eval.csv") as f:
        rows = list(csv.DictReader(f))
    assert [int(r["step"]) for r in rows] == [300, 600]
    assert list(rows[0]) == list(EVAL_COLUMNS)
    for key in ("ECP", "AATS", "interventions_per_km", "violations_per_km"):
        float(rows[-1][key])
    assert (rundir / "episodes.csv").exists() and list(rundir.glob("events.out.tfevents.*"))
    assert plot_run(rundir).stat().st_size > 0
    if spar:  # V_S - V_HJ by speed and by distance to the edge, resumed exactly
        gap = (rundir / "critic_gap.csv").read_text()
        assert gap == (tmp_path / "copy" / "critic_gap.csv").read_text()
        assert ",speed,0-5," in gap and ",l," in gap
    intervened = trainer.totals["interventions"] + trainer.episode.interventions
    if spar:  # the safety policy's transitions are stored (the release)
        assert len(trainer.buffer) == STEPS and trainer.buffer.intervened[:STEPS].any()
    if agent == "safesac":  # the shield's are not
        assert intervened > 0 and len(trainer.buffer) == STEPS - intervened
        assert not trainer.buffer.intervened[: len(trainer.buffer)].any()


def test_new_run_refuses_existing_checkpoint(tmp_path: Path) -> None:
    config = preset("sac", track="oval", steps=20, warmup_steps=10, eval_interval=100, log_interval=10)
    trainer = Trainer(config, tmp_path, progress=False)
    trainer.run()
    trainer.close()
    with pytest.raises(ValueError, match="--resume"):
        Trainer(config, tmp_path, progress=False)
    with pytest.raises(ValueError, match="no checkpoint"):
        Trainer(config, tmp_path / "empty", resume=True, progress=False)


def test_config_validation() -> None:
    with pytest.raises(ValueError, match="value"):
        preset("safesac")
    with pytest.raises(ValueError, match="critic"):
        preset("spar")
    with pytest.raises(ValueError, match="agent"):
        TrainConfig(agent="ppo")  # type: ignore[arg-type]
    config = preset("spar_cold", steps=1000)
    assert TrainConfig.from_dict(config.to_dict()) == config


def test_replay_buffer_wraps_and_round_trips(tmp_path: Path) -> None:
    buffer = ReplayBuffer(capacity=5, obs_dim=3, action_dim=2, seed=1)
    for i in range(7):
        row = (np.full(3, i), np.full(2, i), float(i), np.full(3, i + 1), i == 6, 1.0, 0.5, i % 2 == 0)
        buffer.add(*row, cost=i % 3)
    assert len(buffer) == 5 and buffer.position == 2
    assert sorted(buffer.reward.tolist()) == [2.0, 3.0, 4.0, 5.0, 6.0]
    buffer.set_reward(1, -3.0)
    loaded = ReplayBuffer.load(buffer.save(tmp_path / "replay.npz"))
    assert sorted(buffer.cost.tolist()) == [0.0, 0.0, 1.0, 2.0, 2.0]
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(loaded, name), getattr(buffer, name))
    assert (loaded.position, loaded.size) == (2, 5)
    batch = loaded.sample(4)
    assert batch.obs.shape == (4, 3) and batch.action.dtype == torch.float32
    with pytest.raises(ValueError, match="replay buffer"):
        ReplayBuffer.load(tmp_path / "missing.npz")


def test_cli_errors_name_the_problem(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from hjspar.cli import pretrain as pretrain_cli
    from hjspar.cli import train as train_cli

    assert train_cli.main(["--agent", "spar", "-o", str(tmp_path / "run")]) == 2
    assert "--critic" in capsys.readouterr().err
    assert train_cli.main(["--agent", "safesac", "-o", str(tmp_path / "run")]) == 2
    assert "--value" in capsys.readouterr().err
    assert train_cli.main(["-o", str(tmp_path / "nothing"), "--resume"]) == 2
    assert "no run to resume" in capsys.readouterr().err
    assert pretrain_cli.main(["vae", "--data", str(tmp_path / "missing"), "-o", str(tmp_path / "v.pt")]) == 2
    assert "missing" in capsys.readouterr().err


def test_env_worker_steps_as_the_env_in_this_process() -> None:
    """The worker process (overlap_env_step) gives exactly the in-process env's results, and its
    failures come back as errors naming them."""
    config = preset("sac", track="oval", steps=100, warmup_steps=10, device="cpu")
    torch.manual_seed(0)
    vae = VAE()
    state = vae.state_dict()
    local = build_train_env(config, state, vae.latent_dim)
    worker = EnvWorker(build_train_env, config, state, vae.latent_dim)
    try:
        assert worker.track_length == local.track_length
        (a, _), (b, _) = local.reset(seed=3), worker.reset(seed=3)
        np.testing.assert_array_equal(a, b)
        rng = np.random.default_rng(0)
        for _ in range(30):
            action = rng.uniform(-1, 1, 2).astype(np.float32)
            worker.step_async(action)
            expected, got = local.step(action), worker.step_wait()
            np.testing.assert_array_equal(got[0], expected[0])
            assert got[1:4] == expected[1:4]
            np.testing.assert_array_equal(got[4]["state"], expected[4]["state"])
        assert worker.rng_state() == local.rng_state()
        with pytest.raises(RuntimeError, match="step failed in the child process"):
            worker.step(np.zeros(5, np.float32))
        worker.step(np.zeros(2, np.float32))  # still serving after an error
        worker._process.kill()
        worker._process.wait()
        with pytest.raises(RuntimeError, match="exited during step"):
            worker.step(np.zeros(2, np.float32))
    finally:
        worker.close()
        local.close()
    with pytest.raises(RuntimeError, match="Missing key"):
        EnvWorker(build_train_env, config, {}, vae.latent_dim)


def test_the_seed_sets_the_initial_weights(tmp_path: Path) -> None:
    def initial_weights(seed: int, name: str) -> torch.Tensor:
        config = preset("sac", track="oval", steps=10, warmup_steps=5, seed=seed, overlap_env_step=False)
        trainer = Trainer(config, tmp_path / name, progress=False)
        weights = trainer.learner.actor_flat.data.clone()
        trainer.close()
        return weights

    torch.rand(3)  # whatever the process drew before
    first, again, other = initial_weights(0, "a"), initial_weights(0, "b"), initial_weights(1, "c")
    assert torch.equal(first, again) and not torch.equal(first, other)


def test_relabelling_takes_the_labels_from_another_value(
    dataset_dir: Path, pretrained: tuple[Path, Path], oval_value, tmp_path: Path
) -> None:
    from hjspar.pretrain.critic import relabelled
    from hjspar.segments import PRESETS, plan_segments
    from hjspar.track_value import TrackValue
    from hjspar.wrappers.shield import safe_actions

    dataset = open_dataset(dataset_dir)
    params = PRESETS["paper"]
    segments = plan_segments(oval_value.track, params)
    other = TrackValue(
        oval_value.track,
        params,
        segments,
        [np.ascontiguousarray(2.0 + 0.1 * s.grid.states()[..., 2], dtype=np.float32) for s in segments],
    )
    states = dataset["state"][:]
    hj, safe = relabelled(dataset, other)
    np.testing.assert_array_equal(hj, other.interpolate(states).astype(np.float32))
    np.testing.assert_array_equal(safe, safe_actions(other, states, 2.0, 0.3)[1])
    assert not np.allclose(hj, dataset["hj_value"][:])  # not the recorded labels
    config = CriticPretrainConfig(epochs=1, actor_epochs=0, simulator_states=0, max_records=300, relabel=True)
    _, critic_file = pretrained
    out = tmp_path / "critic_relabelled.pt"
    report = pretrain_critic(
        dataset, FeatureExtractor.from_file(pretrained[0]), out, config, value=other, log=lambda s: None
    )
    assert report["labels"] == {"from": "relabelled", "value_preset": "paper", "lookup": "clip"}
    assert critic_file.exists() and out.exists()
    with pytest.raises(ValueError, match="relabel needs"):
        pretrain_critic(dataset, None, out, dataclasses.replace(config, advantage_target="zero"), None)
