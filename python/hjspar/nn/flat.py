"""Flat parameter buffers: all of a network's parameters as views of one contiguous tensor.

The networks here are small (10-20k weights in 12-16 tensors), so on a CPU an optimizer step or a
Polyak average costs per tensor, not per weight. With a network's parameters (and gradients) laid
out as views of one buffer each, its Adam steps one tensor, zeroing its gradients is one fill and
a target update is one lerp. Only torch's public API is used.

The modules keep their ordinary parameters (state dicts and ``load_state_dict`` are unchanged:
loading copies into the buffer). Two rules keep the views valid: move a module to its device
before flattening it (``Module.to`` would replace the parameters), and zero its gradients in
place (:meth:`FlatParameters.zero_grad`, which :class:`FlatAdam` does), never set them to None.
"""

from __future__ import annotations

import copy

import torch
from torch import nn
from torch.optim.adam import adam as functional_adam

__all__ = ["FlatAdam", "FlatParameters", "flat_copy", "polyak_update"]


class FlatParameters:
    """``module``'s parameters re-created as views of ``data`` (and, if ``with_grad``, their
    ``.grad`` as views of ``grad``), in ``module.parameters()`` order.

    Attributes:
        data: the parameters, one flat ``nn.Parameter`` (what an optimizer steps); its ``.grad``
            is ``grad``.
        grad: their gradients, one flat tensor (None without ``with_grad``).
        tensors: the module's parameters, now views of ``data`` (e.g. for ``backward(inputs=...)``).
    """

    def __init__(self, module: nn.Module, with_grad: bool = True) -> None:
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
        values = torch.cat([p.detach().reshape(-1) for _, _, p in slots])
        grad = torch.zeros_like(values) if with_grad else None
        self.tensors: list[nn.Parameter] = []
        offset = 0
        for owner, name, p in slots:
            size = p.numel()
            view = nn.Parameter(values[offset : offset + size].view_as(p), requires_grad=p.requires_grad)
            if grad is not None:
                view.grad = grad[offset : offset + size].view_as(p)
            setattr(owner, name, view)
            self.tensors.append(view)
            offset += size
        self.data = nn.Parameter(values, requires_grad=grad is not None)
        self.data.grad = grad
        self.grad = grad

    def zero_grad(self) -> None:
        if self.grad is not None:
            self.grad.zero_()


class FlatAdam(torch.optim.Adam):
    """torch's Adam (fused where this torch supports it) stepping a network's flat buffer.

    ``zero_grad`` zeroes the gradients in place whatever ``set_to_none`` says: the network's
    ``.grad`` tensors are views of the flat buffer and must stay so. The state dict is torch's.
    Once Adam's state exists, ``step`` calls torch's functional Adam (``torch.optim.adam.adam``,
    what ``Adam.step`` calls) on the one tensor directly: ``Adam.step``'s bookkeeping (gathering
    the group's tensors, profiler and grad-mode wrappers) costs more than the update itself here
    (about 130 against 55 us per step for a twin critic).
    """

    def __init__(self, flat: FlatParameters, lr: float) -> None:
        if flat.grad is None:
            raise ValueError("FlatAdam: the parameters were flattened without gradients")
        self.flat = flat
        try:
            super().__init__([flat.data], lr=lr, fused=True)
        except (RuntimeError, TypeError):  # no fused kernel for this device
            super().__init__([flat.data], lr=lr)

    def zero_grad(self, set_to_none: bool = True) -> None:
        self.flat.zero_grad()

    @torch.no_grad()
    def step(self, closure=None):  # type: ignore[no-untyped-def, override]
        group = self.param_groups[0]
        state = self.state.get(self.flat.data)
        if closure is not None or not state or not _plain_adam(group):
            return super().step(closure)  # the first step creates the state
        functional_adam(
            [self.flat.data],
            [self.flat.data.grad],
            [state["exp_avg"]],
            [state["exp_avg_sq"]],
            [],
            [state["step"]],
            fused=group["fused"],
            foreach=group["foreach"],
            amsgrad=False,
            beta1=group["betas"][0],
            beta2=group["betas"][1],
            lr=group["lr"],
            weight_decay=group["weight_decay"],
            eps=group["eps"],
            maximize=False,
        )
        return None


def _plain_adam(group: dict) -> bool:
    """Whether ``Adam.step`` would make exactly the functional call ``FlatAdam.step`` makes."""
    special = ("amsgrad", "maximize", "capturable", "differentiable", "decoupled_weight_decay")
    return not any(group.get(k) for k in special)


@torch.no_grad()
def polyak_update(online: FlatParameters | nn.Module, target: FlatParameters | nn.Module, tau: float) -> None:
    """target <- tau * online + (1 - tau) * target: one lerp of the flat buffers, else per tensor."""
    if isinstance(online, FlatParameters) and isinstance(target, FlatParameters):
        if online.data.shape != target.data.shape:
            raise ValueError("polyak_update: online and target are laid out differently")
        target.data.lerp_(online.data, tau)
        return
    for t, o in zip(target.parameters(), online.parameters(), strict=True):  # type: ignore[union-attr]
        t.lerp_(o, tau)


def flat_copy(module: nn.Module, requires_grad: bool = False) -> tuple[nn.Module, FlatParameters]:
    """A deep copy of ``module`` with its own flat buffer (a frozen target network by default)."""
    twin = copy.deepcopy(module)
    for p in twin.parameters():
        p.requires_grad_(requires_grad)
    return twin, FlatParameters(twin, with_grad=requires_grad)
