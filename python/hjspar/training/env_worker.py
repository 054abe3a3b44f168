"""The training env with its frame encoder, in this process or in a worker process.

The trainer never needs a camera frame itself, only its observation vector (frozen VAE mean and
speed), so the env and the encoder travel together as an :class:`EncodedEnv`.

:class:`EnvWorker` runs one in a child process so that a step and its encode (about 2 ms per
training step on this machine's CPU) overlap the update (``step_async``, update, ``step_wait``).
A helper *thread* could do the same, and did before: but an update is about 2,000 short torch
calls, each releasing and retaking the GIL, and any Python thread running beside it makes them
wait. Measured on the 2-core development machine, a thread stepping the env slowed the SPAR update
from 5.6 ms to 7.3-8.3 ms; the same work in another process, 5 %. A process has its own
interpreter, so only the core is shared.

The child is a fresh interpreter (forking a process that has run OpenMP or torch threads is
unsafe) that imports only hjspar, not the caller's script, and talks over its stdin and stdout
pipes (pickled messages). It ignores Ctrl-C (the trainer stops, saves, then closes it) and exits
when the trainer closes it or the pipe breaks.
"""

from __future__ import annotations

import contextlib
import os
import pickle
import signal
import subprocess
import sys
import traceback
import weakref
from collections.abc import Callable
from typing import Any

import numpy as np

from hjspar.nn.features import FeatureExtractor

StepResult = tuple[np.ndarray, float, bool, bool, dict[str, Any]]

__all__ = ["EncodedEnv", "EnvWorker", "StepResult", "serve"]


class EncodedEnv:
    """A racing env (possibly shield-wrapped) whose observations come out as (33,) vectors."""

    def __init__(self, env: Any, features: FeatureExtractor) -> None:
        self.env = env
        self.features = features
        self.track_length = float(env.unwrapped.track_length)
        self._pending: StepResult | None = None

    def reset(
        self, seed: int | None = None, rng_state: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict]:
        """A new episode, drawn with ``seed`` or from the reset RNG's saved ``rng_state``."""
        if rng_state is not None:
            self.env.unwrapped.np_random.bit_generator.state = rng_state
        obs, info = self.env.reset(seed=seed)
        return self.features.observation(obs), info

    def step(self, action: np.ndarray) -> StepResult:
        """(next observation vector, reward, terminated, truncated, info)."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        return self.features.observation(obs), float(reward), bool(terminated), bool(truncated), info

    def rng_state(self) -> dict[str, Any]:
        """The reset RNG's state: what the next ``reset(rng_state=...)`` would draw from."""
        return self.env.unwrapped.np_random.bit_generator.state

    # the same two-call protocol as EnvWorker, done at once
    def step_async(self, action: np.ndarray) -> None:
        self._pending = self.step(action)

    def step_wait(self) -> StepResult:
        if self._pending is None:
            raise RuntimeError("step_wait: no step_async before it")
        result, self._pending = self._pending, None
        return result

    def close(self) -> None:
        self.env.close()


class EnvWorker:
    """An :class:`EncodedEnv` built by ``factory(*args)`` in a child Python process.

    ``factory`` and ``args`` must pickle (a module-level function and plain data). Errors in the
    child come back as ``RuntimeError`` carrying its traceback; its prints go to our stderr.
    """

    def __init__(self, factory: Callable[..., EncodedEnv], *args: Any) -> None:
        environment = dict(os.environ)
        environment["PYTHONPATH"] = os.pathsep.join(p for p in sys.path if p)  # import what we import
        self._process = subprocess.Popen(
            [sys.executable, "-c", "from hjspar.training.env_worker import serve; serve()"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            env=environment,
        )
        self._waiting = False
        self._finalizer = weakref.finalize(self, _shutdown, self._process)
        try:
            self._send("start", (factory, args))
            self.track_length = float(self._receive("start"))
        except BaseException:
            self.close()
            raise

    def reset(
        self, seed: int | None = None, rng_state: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict]:
        return self._call("reset", seed, rng_state)

    def step(self, action: np.ndarray) -> StepResult:
        return self._call("step", action)

    def rng_state(self) -> dict[str, Any]:
        return self._call("rng_state")

    def step_async(self, action: np.ndarray) -> None:
        """Starts a step in the child; collect it with :meth:`step_wait`."""
        self._send("step", (np.asarray(action),))
        self._waiting = True

    def step_wait(self) -> StepResult:
        if not self._waiting:
            raise RuntimeError("step_wait: no step_async before it")
        self._waiting = False
        return self._receive("step")

    def close(self) -> None:
        """Stops the child: asks it, waits up to 10 s, then kills it. Also run on garbage
        collection and at exit, so a trainer left open leaves no process behind."""
        self._waiting = False
        self._finalizer()

    def _call(self, command: str, *args: Any) -> Any:
        if self._waiting:
            raise RuntimeError(f"{command}: a step_async is still waiting for step_wait")
        self._send(command, args)
        return self._receive(command)

    def _send(self, command: str, args: tuple[Any, ...]) -> None:
        pipe = self._process.stdin
        try:
            assert pipe is not None
            pickle.dump((command, args), pipe, protocol=pickle.HIGHEST_PROTOCOL)
            pipe.flush()
        except (OSError, ValueError) as err:
            raise self._died(command) from err

    def _receive(self, command: str) -> Any:
        try:
            assert self._process.stdout is not None
            status, payload = pickle.load(self._process.stdout)
        except (OSError, EOFError, ValueError, pickle.UnpicklingError) as err:
            raise self._died(command) from err
        if status == "error":
            raise RuntimeError(f"env worker: {command} failed in the child process:\n{payload}")
        return payload

    def _died(self, command: str) -> RuntimeError:
        try:
            code = self._process.wait(1.0)
        except subprocess.TimeoutExpired:
            code = None
        return RuntimeError(f"env worker: the child process exited during {command} (exit code {code})")


def _shutdown(process: subprocess.Popen[bytes]) -> None:
    if process.poll() is None:
        try:
            assert process.stdin is not None
            pickle.dump(("close", ()), process.stdin)
            process.stdin.close()  # and EOF, should the child be waiting for something else
            process.wait(10.0)
        except (OSError, ValueError, subprocess.TimeoutExpired):
            process.kill()
            process.wait()
    for pipe in (process.stdin, process.stdout):
        if pipe is not None:
            with contextlib.suppress(OSError):  # a write the dead child never read
                pipe.close()


def serve() -> None:
    """The child's loop: build the env, then answer (command, args) until told to close.

    The pipe to the parent is the process's stdout on entry; stdout is then pointed at stderr so
    that prints cannot corrupt the stream."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C, then closes us
    requests = sys.stdin.buffer
    replies = os.fdopen(os.dup(sys.stdout.fileno()), "wb")
    os.dup2(sys.stderr.fileno(), sys.stdout.fileno())

    def reply(status: str, payload: Any) -> None:
        pickle.dump((status, payload), replies, protocol=pickle.HIGHEST_PROTOCOL)
        replies.flush()

    try:
        _, (factory, args) = pickle.load(requests)
        env = factory(*args)
    except BaseException:
        reply("error", traceback.format_exc())
        return
    reply("ok", env.track_length)
    commands = {"reset": env.reset, "step": env.step, "rng_state": env.rng_state}
    try:
        while True:
            try:
                command, call_args = pickle.load(requests)
            except EOFError:  # the parent is gone
                break
            if command == "close":
                break
            try:
                reply("ok", commands[command](*call_args))
            except Exception:
                reply("error", traceback.format_exc())
    finally:
        env.close()
