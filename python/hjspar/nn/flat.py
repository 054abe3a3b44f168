"""Flat parameter buffers: all of a network's parameters as views of one contiguous tensor.

The networks here are small (10-20k weights in 12-16 tensors), so on a CPU an optimizer step or a
Polyak average costs per tensor, not per weight: torch's fused Adam spends about 95 us per step
on a twin critic's 16 tensors and 40 us on one tensor of the same size. With a network's
parameters (and their gradients) laid out as views of one buffer each, its Adam steps one tensor,
zeroing its gradients is one fill and a target update is one lerp.

An ensemble (every parameter stacks its members along dim 0, as ``QEnsemble`` does) can hand a
range of members to an optimizer or a target update of their own (:meth:`FlatParameters.members`):
SPAR keeps its safety critic in the performance critics' ensemble, so that all its Q functions
are evaluated in one batched chain, and still trains it with its own learning rate and tau.

The modules keep their ordinary parameters (state dicts and ``load_state_dict`` are unchanged:
loading copies into the buffer). Two rules keep the views valid: move a module to its device
before flattening it (``Module.to`` would replace the parameters), and zero its gradients in
place (:meth:`FlatParameters.zero_grad`, which :class:`FlatAdam` does), never set them to None.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from typing import Any

import torch
from torch import nn

__all__ = ["FlatAdam", "FlatParameters", "flat_copy", "polyak_update"]


class FlatParameters:
    """``module``'s parameters re-created as views of ``data`` (and, if ``with_grad``, their
    ``.grad`` as views of ``grad``), in ``module.parameters()`` order.

    Attributes:
        data: the parameters, one flat tensor (None for a range of members: see ``segments``).
        grad: their gradients, one flat tensor (None without ``with_grad``, or for a range).
        tensors: the module's parameters, now views of ``data`` (e.g. ``backward(inputs=...)``;
            empty for a range).
        segments: what an optimizer steps and a target update averages, as ``nn.Parameter`` s
            whose ``.grad`` are views of ``grad``: ``data`` itself, or for a range of members one
            slice per parameter.
        member_count: the ensemble's members (``members=``), else None.
    """

    def __init__(self, module: nn.Module, with_grad: bool = True, members: int | None = None) -> None:
        kind = type(module).__name__
        slots = [
            (owner, name, p)
            for owner in module.modules()
            for name, p in owner.named_parameters(recurse=False)
        ]
        if not slots:
            raise ValueError(f"{kind} has no parameters to flatten")
        if len({id(p) for _, _, p in slots}) != len(slots):
            raise ValueError(f"{kind}: a parameter shared between layers cannot be flattened")
        first = slots[0][2]
        if any(p.dtype != first.dtype or p.device != first.device for _, _, p in slots):
            raise ValueError(f"{kind}: parameters of mixed dtype or device cannot be flattened")
        if members is not None and any(p.ndim == 0 or p.shape[0] != members for _, _, p in slots):
            raise ValueError(f"{kind}: every parameter must stack {members} members along dim 0")
        self.member_count = members
        data = torch.cat([p.detach().reshape(-1) for _, _, p in slots])
        grad = torch.zeros_like(data) if with_grad else None
        self.tensors: list[nn.Parameter] = []
        offset = 0
        for owner, name, p in slots:
            size = p.numel()
            view = nn.Parameter(data[offset : offset + size].view_as(p), requires_grad=p.requires_grad)
            if grad is not None:
                view.grad = grad[offset : offset + size].view_as(p)
            setattr(owner, name, view)
            self.tensors.append(view)
            offset += size
        self.data: torch.Tensor | None = data
        self.grad: torch.Tensor | None = grad
        self.segments = [self._segment(data, grad)]

    @staticmethod
    def _segment(values: torch.Tensor, grad: torch.Tensor | None) -> nn.Parameter:
        segment = nn.Parameter(values, requires_grad=grad is not None)
        if grad is not None:
            segment.grad = grad
        return segment

    def members(self, start: int, stop: int) -> FlatParameters:
        """Members ``start`` to ``stop - 1`` of an ensemble: the same memory, one slice per
        parameter, for an optimizer or a target update of their own (``tensors`` is empty)."""
        if self.member_count is None:
            raise ValueError("members: the parameters were not flattened as an ensemble (members=)")
        if not 0 <= start < stop <= self.member_count:
            raise ValueError(
                f"members: expected 0 <= start < stop <= {self.member_count}, got {start} and {stop}"
            )
        if (start, stop) == (0, self.member_count):
            return self
        part = copy.copy(self)
        part.data, part.grad, part.tensors, part.member_count = None, None, [], stop - start
        part.segments = [
            self._segment(t.detach()[start:stop], None if t.grad is None else t.grad[start:stop])
            for t in self.tensors
        ]
        return part

    def zero_grad(self) -> None:
        grads = [s.grad for s in self.segments if s.grad is not None]
        if len(grads) == 1:
            grads[0].zero_()
        elif grads:
            torch._foreach_zero_(grads)


class FlatAdam(torch.optim.Adam):
    """torch's Adam (fused where this torch supports it) stepping a network's flat buffer (or a
    range of an ensemble's members).

    ``zero_grad`` zeroes the gradients in place whatever ``set_to_none`` says: the network's
    ``.grad`` tensors are views of the flat buffer and must stay so. The state dict is torch's.
    Once Adam's state exists, a fused ``step`` calls the fused kernel directly: ``Adam.step``'s
    bookkeeping (grouping tensors by device, profiler hooks) costs 3-4 times the kernel here.
    """

    def __init__(self, flat: FlatParameters, lr: float) -> None:
        if any(s.grad is None for s in flat.segments):
            raise ValueError("FlatAdam: the parameters were flattened without gradients")
        self.flat = flat
        self._lists: tuple[list[torch.Tensor], ...] | None = None
        try:
            super().__init__(flat.segments, lr=lr, fused=True)
        except (RuntimeError, TypeError):  # no fused kernel for this device
            super().__init__(flat.segments, lr=lr)

    def zero_grad(self, set_to_none: bool = True) -> None:
        self.flat.zero_grad()

    def state_dict(self) -> dict[str, Any]:
        """torch's Adam state dict, with one step tensor per segment as torch keeps them."""
        state = super().state_dict()
        state["state"] = {k: {**v, "step": v["step"].clone()} for k, v in state["state"].items()}
        return state

    def load_state_dict(self, state_dict: Mapping[str, Any]) -> None:
        super().load_state_dict(state_dict)  # type: ignore[arg-type]
        self._lists = None  # new state tensors

    @torch.no_grad()
    def step(self, closure=None):  # type: ignore[no-untyped-def, override]
        group = self.param_groups[0]
        if closure is not None or not self.state or not _direct_kernel(group):
            if self._lists is not None:  # torch's step increments each segment's step count
                for p in group["params"]:
                    self.state[p]["step"] = self.state[p]["step"].clone()
                self._lists = None
            return super().step(closure)
        if self._lists is None:
            self._lists = self._kernel_lists(group["params"])
        params, grads, exp_avgs, exp_avg_sqs, steps = self._lists
        beta1, beta2 = group["betas"]
        # what torch.optim.adam._fused_adam does, minus its bookkeeping
        steps[0].add_(1)  # every segment's step is this one tensor
        torch._fused_adam_(
            params,
            grads,
            exp_avgs,
            exp_avg_sqs,
            [],
            steps,
            amsgrad=False,
            lr=group["lr"],
            beta1=beta1,
            beta2=beta2,
            weight_decay=group["weight_decay"],
            eps=group["eps"],
            maximize=False,
            grad_scale=None,
            found_inf=None,
        )
        return None

    def _kernel_lists(self, params: list[torch.Tensor]) -> tuple[list[torch.Tensor], ...]:
        """The fused kernel's arguments. The segments of a flat buffer are always stepped
        together, so their step counts are one tensor: one increment per step, not one each."""
        states = [self.state[p] for p in params]
        step = states[0]["step"]
        if any(not torch.equal(s["step"], step) for s in states):
            raise RuntimeError("FlatAdam: the segments' step counts differ (a foreign state dict?)")
        for s in states:
            s["step"] = step
        return (
            params,
            [p.grad for p in params],
            [s["exp_avg"] for s in states],
            [s["exp_avg_sq"] for s in states],
            [step] * len(params),
        )


def _direct_kernel(group: dict) -> bool:
    """Whether torch's fused Adam would make exactly the one kernel call FlatAdam.step makes."""
    return (
        bool(group.get("fused"))
        and hasattr(torch, "_fused_adam_")
        and not any(group.get(k) for k in ("amsgrad", "maximize", "capturable", "differentiable"))
        and not group.get("decoupled_weight_decay", False)
        and isinstance(group["lr"], float)
        and all(isinstance(b, float) for b in group["betas"])
    )


@torch.no_grad()
def polyak_update(online: FlatParameters | nn.Module, target: FlatParameters | nn.Module, tau: float) -> None:
    """target <- tau * online + (1 - tau) * target: one lerp per flat segment, else per tensor."""
    if isinstance(online, FlatParameters) and isinstance(target, FlatParameters):
        if len(online.segments) != len(target.segments):
            raise ValueError("polyak_update: online and target are laid out differently")
        if len(online.segments) == 1:
            target.segments[0].data.lerp_(online.segments[0].data, tau)
        else:
            torch._foreach_lerp_([s.data for s in target.segments], [s.data for s in online.segments], tau)
        return
    torch._foreach_lerp_(list(target.parameters()), list(online.parameters()), tau)  # type: ignore[union-attr]


def flat_copy(
    module: nn.Module, requires_grad: bool = False, members: int | None = None
) -> tuple[nn.Module, FlatParameters]:
    """A deep copy of ``module`` with its own flat buffer (a frozen target network by default)."""
    twin = copy.deepcopy(module)
    for p in twin.parameters():
        p.requires_grad_(requires_grad)
    return twin, FlatParameters(twin, with_grad=requires_grad, members=members)
