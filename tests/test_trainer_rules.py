"""The training loop's rules, as SPAR's release has them: one penalty per intervention event on
the transition into it, what is stored on an intervened step, no safety layer of the learner's
during the random steps, the anti-stall floor on every action."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from hjspar.training import Trainer, preset
from hjspar.training.config import SAFESAC_PENALTY

STEPS = 400


def _trainer(tmp_path: Path, name: str, agent: str, value: Path | None = None, **fields: Any) -> Trainer:
    settings: dict[str, Any] = dict(
        track="oval",
        steps=STEPS,
        warmup_steps=STEPS,  # no updates: these tests are about what is stored and applied
        random_steps=STEPS,
        eval_interval=10 * STEPS,
        log_interval=STEPS,
        checkpoint_interval=10 * STEPS,
        max_episode_steps=150,
        eval_max_steps=200,  # the run's closing evaluation lap: these tests are about training
        final_laps=0,
        device="cpu",
        overlap_env_step=False,
        buffer_size=2 * STEPS,
    )
    if value is not None:
        settings["value"] = str(value)
    settings.update(fields)
    return Trainer(preset(agent, **settings), tmp_path / name, progress=False)


class _Recorder:
    """Wraps the trainer's env: the env's own reward, intervention, applied action and episode
    end per step."""

    def __init__(self, trainer: Trainer) -> None:
        self.rewards: list[float] = []
        self.intervened: list[bool] = []
        self.applied: list[np.ndarray] = []
        self.ended: list[bool] = []
        env_step = trainer.env.step

        def step(action: np.ndarray) -> Any:
            result = env_step(action)
            _, reward, terminated, truncated, info = result
            self.rewards.append(float(reward))
            self.intervened.append(bool(info.get("intervened", False)))
            self.applied.append(np.asarray(info.get("applied_action", action), np.float32))
            self.ended.append(bool(terminated or truncated))
            return result

        trainer.env.step = step  # type: ignore[method-assign]


@pytest.mark.parametrize("penalty_per", ["event", "step"])
def test_one_penalty_per_intervention_event_on_the_transition_into_it(
    tmp_path: Path, oval_value_file: Path, penalty_per: str
) -> None:
    """SafeSAC with every transition stored (the switch), so rows line up with steps: a row is
    penalised exactly when the next step of its episode is intervened and (per event) it is not."""
    switches = {"margin": 4.0, "store_interventions": True, "penalty_per": penalty_per}
    trainer = _trainer(tmp_path, penalty_per, "safesac", oval_value_file, **switches)
    recorder = _Recorder(trainer)
    speeds: list[float] = []
    trainer.run(on_step=lambda t: speeds.append(t.episode.speed))
    trainer.close()
    intervened = np.array(recorder.intervened)
    assert len(trainer.buffer) == STEPS and 20 < intervened.sum() < STEPS - 20
    np.testing.assert_array_equal(trainer.buffer.intervened[:STEPS] > 0, intervened)
    for i in range(STEPS - 1):
        into = intervened[i + 1] and not recorder.ended[i]
        starts = into and (penalty_per == "step" or not intervened[i])
        expected = SAFESAC_PENALTY(speeds[i]) if starts else recorder.rewards[i]
        assert trainer.buffer.reward[i] == pytest.approx(expected), i
    runs = np.flatnonzero(intervened & ~np.r_[False, intervened[:-1] & ~np.array(recorder.ended[:-1])])
    events = trainer.totals["intervention_events"] + trainer.episode.intervention_events
    steps = trainer.totals["interventions"] + trainer.episode.interventions
    assert events == len(runs) < steps == intervened.sum()


def test_what_is_stored_on_an_intervened_step(tmp_path: Path, oval_value_file: Path) -> None:
    """SafeSAC (the release) stores none of the shield's transitions; with the switch it stores
    the shield's action, the one applied, not the learner's."""
    plain = _trainer(tmp_path, "plain", "safesac", oval_value_file, margin=4.0)
    recorder = _Recorder(plain)
    plain.run()
    plain.close()
    intervened = np.array(recorder.intervened)
    assert intervened.any()
    assert len(plain.buffer) == STEPS - intervened.sum()
    assert not plain.buffer.intervened[: len(plain.buffer)].any()
    kept = np.array(recorder.applied)[~intervened]
    np.testing.assert_array_equal(plain.buffer.action[: len(plain.buffer)], kept)

    stored = _trainer(tmp_path, "stored", "safesac", oval_value_file, margin=4.0, store_interventions=True)
    recorder = _Recorder(stored)
    stored.run()
    stored.close()
    np.testing.assert_array_equal(stored.buffer.action[:STEPS], np.array(recorder.applied))
    shield = np.array(recorder.intervened)
    assert shield.any()


def _always_unsafe(trainer: Trainer) -> None:
    """SPAR's critic says every state is unsafe: V_S = -100."""
    with torch.no_grad():
        for p in trainer.learner.safety_critic.parameters():
            p.zero_()
        trainer.learner.safety_critic.value_head[-1].bias.fill_(-100.0)


def test_no_safety_layer_during_the_random_steps_and_spar_stores_its_safety_actions(tmp_path: Path) -> None:
    trainer = _trainer(tmp_path, "spar", "spar_cold", random_steps=STEPS // 2)
    assert preset("spar_cold").random_steps == 5000 and preset("sac").random_steps == 2000
    _always_unsafe(trainer)
    decisions: list[bool] = []
    decide = trainer.learner.decide

    def recording(
        obs: np.ndarray, action: np.ndarray, step: int, deterministic: bool = False, **kw: Any
    ) -> Any:
        decision = decide(obs, action, step, deterministic, **kw)
        if not deterministic:  # a training step, not the run's final evaluation lap
            decisions.append(decision.intervened)
        return decision

    trainer.learner.decide = recording  # type: ignore[method-assign]
    trainer.run()
    trainer.close()
    assert len(decisions) == STEPS // 2 and all(decisions)  # asked only after the random steps
    assert len(trainer.buffer) == STEPS  # the safety policy's transitions are stored
    assert not trainer.buffer.intervened[: STEPS // 2].any()
    assert trainer.buffer.intervened[STEPS // 2 : STEPS].all()


def test_every_action_is_floored_when_the_car_is_nearly_stopped(tmp_path: Path) -> None:
    """Random exploration too: below 2 m/s the accel is at least 0.3."""
    trainer = _trainer(tmp_path, "sac", "sac")
    speeds: list[float] = []
    choose = trainer._choose

    def recording(ep: Any) -> Any:
        speeds.append(float(ep.obs[-1]))  # the speed the action is chosen at
        return choose(ep)

    trainer._choose = recording  # type: ignore[method-assign]
    trainer.action_log = []
    trainer.run()
    trainer.close()
    actions, slow = np.array(trainer.action_log), np.array(speeds) < 2.0
    assert slow.sum() > 3 and np.all(actions[slow, 1] >= 0.3 - 1e-6)
    assert np.any(actions[~slow, 1] < 0.3)  # above the threshold the exploration range is untouched


def test_binned_gap_of_the_learned_and_the_hj_value() -> None:
    from hjspar.training.diagnostics import SPEED_EDGES, binned_gap

    gap = np.array([1.0, 3.0, -2.0, np.nan, 4.0])
    speed = np.array([1.0, 4.0, 12.0, 12.0, 40.0])
    rows = binned_gap(gap, speed, SPEED_EDGES, 7, "speed")
    assert [(r["bin"], r["count"], r["gap_mean"]) for r in rows] == [
        ("0-5", 2, 2.0),
        ("10-15", 1, -2.0),
        ("30+", 1, 4.0),
    ]
    assert all(r["step"] == 7 and r["by"] == "speed" for r in rows)
    with pytest.raises(ValueError, match="same shape"):
        binned_gap(gap, speed[:2], SPEED_EDGES, 0, "speed")


def test_the_spar_presets_carry_their_switches() -> None:
    from hjspar.agents import SPAR

    release = preset("spar", critic="critic.pt")
    assert release.spar.safety_actor == "squashed_gaussian" and release.spar.pretrained_actor
    assert release.penalty_per == "event" and release.store_interventions and release.random_steps == 5000
    assert not preset("spar_critic_warm_start", critic="critic.pt").spar.pretrained_actor
    deterministic = preset("spar_deterministic", critic="critic.pt").spar
    assert SPAR(deterministic).safety_actor_target is not None
    safesac = preset("safesac", value="v.hjv")
    assert safesac.penalty_per == "event" and not safesac.store_interventions and safesac.random_steps == 2000


def _always_safe(trainer: Trainer) -> None:
    """SPAR's critic says every state is safe: V_S = +100."""
    with torch.no_grad():
        for p in trainer.learner.safety_critic.parameters():
            p.zero_()
        trainer.learner.safety_critic.value_head[-1].bias.fill_(100.0)


def test_the_hj_fallback_applies_the_shields_control_where_the_learned_value_lets_it_pass(
    tmp_path: Path, oval_value_file: Path
) -> None:
    """A learned value that says "safe" everywhere: without the fallback nothing intervenes; with
    it, exactly the steps whose true state has V_HJ below hj_margin get the HJ safe control."""
    from hjspar.track_value import load_track_value
    from hjspar.wrappers.shield import safe_actions

    hj = load_track_value(oval_value_file)
    fields = dict(random_steps=0, spar={"hj_fallback": True, "hj_margin": 2.0})
    trainer = _trainer(tmp_path, "fallback", "spar_cold", oval_value_file, **fields)
    _always_safe(trainer)
    states: list[np.ndarray] = []
    decide = trainer.learner.decide

    def recording(
        obs: np.ndarray, action: np.ndarray, step: int, deterministic: bool = False, **kw: Any
    ) -> Any:
        decision = decide(obs, action, step, deterministic, **kw)
        if not deterministic:
            states.append(kw["state"])
            expected, safe = safe_actions(hj, np.asarray(kw["state"])[None], 2.0, 0.3)
            assert decision.hj_control == decision.intervened == (not expected[0] >= 2.0)
            if decision.hj_control:
                np.testing.assert_array_equal(decision.action, safe[0])
        return decision

    trainer.learner.decide = recording  # type: ignore[method-assign]
    trainer.run()
    trainer.close()
    assert len(states) == STEPS
    with open(tmp_path / "fallback" / "episodes.csv") as f:
        fallbacks = [int(r["hj_control_steps"]) for r in csv.DictReader(f)]
    assert sum(fallbacks) > 0  # random-ish driving from an untrained SAC reaches the edge
    assert trainer.buffer.intervened[: len(trainer.buffer)].sum() >= sum(fallbacks)
    with pytest.raises(ValueError, match="need the track's HJ value file"):
        preset("spar_hj_fallback", track="oval", warm_start=False)


def test_pi_s_of_the_rescue_variant_also_learns_on_states_the_hj_shield_rescued(
    tmp_path: Path, oval_value_file: Path
) -> None:
    """``spar_hj_rescues``: every update's batch carries ``rescue_batch`` observations drawn from
    the stored intervened rows only; other presets carry none."""
    fields = dict(random_steps=0, warmup_steps=STEPS // 2, warm_start=False, sac={"batch_size": 32})
    spar = {"hj_handover_steps": STEPS, "hj_margin": 4.0, "rescue_batch": 16}
    trainer = _trainer(tmp_path, "rescues", "spar_hj_rescues", oval_value_file, spar=spar, **fields)
    assert preset("spar_hj_rescues", critic="c.pt", value="v.hjv").spar.rescue_batch == 256
    batches: list[tuple[torch.Tensor, np.ndarray]] = []
    update = trainer.learner.update

    def recording(batch: Any, step: int) -> Any:
        buffer = trainer.buffer
        rescued = buffer.obs[: len(buffer)][buffer.intervened[: len(buffer)] > 0.5]
        batches.append((batch.rescue_obs.clone(), rescued.copy()))
        return update(batch, step)

    trainer.learner.update = recording  # type: ignore[method-assign]
    trainer.run()
    trainer.close()
    assert len(batches) == STEPS // 2
    with_rescues = [(obs, rescued) for obs, rescued in batches if len(rescued)]
    assert len(with_rescues) > 10  # the HJ shield rescued the untrained SAC's driving
    for obs, rescued in with_rescues:
        assert obs.shape == (16, rescued.shape[1])
        assert all((rescued == row).all(axis=1).any() for row in obs.numpy())

    plain = _trainer(tmp_path, "plain", "spar_cold", random_steps=0, warmup_steps=STEPS - 2)
    seen: list[Any] = []
    plain_update = plain.learner.update
    plain.learner.update = lambda batch, step: (seen.append(batch), plain_update(batch, step))[1]  # type: ignore[method-assign]
    plain.run()
    plain.close()
    assert seen and all("rescue_obs" not in batch for batch in seen)
