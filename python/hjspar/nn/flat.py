"""Flat parameter buffers: all of a network's parameters as views of one contiguous tensor.

The networks here are small (10-20k weights in 12-16 tensors), so on a CPU an optimizer step or a
Polyak average costs per tensor, not per weight: torch's fused Adam spends about 95 us per step
on a twin critic's 16 tensors and 40 us on one tensor of the same size. With a network's
parameters (and their gradients) laid out as views of one buffer each, its Adam steps one tensor,
zeroing its gradients is one fill and a target update is one lerp.

The modules keep their ordinary parameters (state dicts and ``load_state_dict`` are unchanged:
loading copies into the buffer). Two rules keep the views valid: move a module to its device
before flattening it (``Module.to`` would replace the parameters), and zero its gradients in
place (:meth:`FlatParameters.zero_grad`, which :class:`FlatAdam` does), never set them to None.
"""

from __future__ import annotations

import copy

import torch
from torch import nn

__all__ = ["FlatAdam", "FlatParameters", "flat_copy", "polyak_update"]


class FlatParameters:
    """``module``'s parameters re-created as views of ``data`` (and, if ``with_grad``, their
    ``.grad`` as views of ``grad``), in ``module.parameters()`` order.

    Attributes:
        data: the parameters, one flat tensor.
        grad: their gradients, one flat tensor (None without ``with_grad``).
        tensors: the module's parameters, now views of ``data`` (e.g. ``backward(inputs=...)``).
        parameter: ``data`` as one ``nn.Parameter`` whose ``.grad`` is ``grad``: what an
            optimizer steps.
    """

    def __init__(self, module: nn.Module, with_grad: bool = True) -> None:
        slots = [
            (owner, name, p)
            for owner in module.modules()
            for name, p in owner.named_parameters(recurse=False)
        ]
        if not slots:
            raise ValueError(f"{type(module).__name__} has no parameters to flatten")
        if len({id(p) for _, _, p in slots}) != len(slots):
            raise ValueError(
                f"{type(module).__name__}: a parameter shared between layers cannot be flattened"
            )
        first = slots[0][2]
        if any(p.dtype != first.dtype or p.device != first.device for _, _, p in slots):
            raise ValueError(
                f"{type(module).__name__}: parameters of mixed dtype or device cannot be flattened"
            )
        self.data = torch.cat([p.detach().reshape(-1) for _, _, p in slots])
        self.grad = torch.zeros_like(self.data) if with_grad else None
        self.tensors: list[nn.Parameter] = []
        offset = 0
        for owner, name, p in slots:
            size = p.numel()
            view = nn.Parameter(self.data[offset : offset + size].view_as(p), requires_grad=p.requires_grad)
            if self.grad is not None:
                view.grad = self.grad[offset : offset + size].view_as(p)
            setattr(owner, name, view)
            self.tensors.append(view)
            offset += size
        self.parameter = nn.Parameter(self.data, requires_grad=with_grad)
        if self.grad is not None:
            self.parameter.grad = self.grad

    def zero_grad(self) -> None:
        if self.grad is not None:
            self.grad.zero_()


class FlatAdam(torch.optim.Adam):
    """torch's Adam (fused where this torch supports it) stepping one network's flat buffer.

    ``zero_grad`` zeroes the flat gradient in place whatever ``set_to_none`` says: the network's
    ``.grad`` tensors are views of it and must stay so. The state dict is torch's (one parameter).
    Once Adam's state exists, a fused ``step`` calls the fused kernel directly: ``Adam.step``'s
    bookkeeping (grouping tensors by device, profiler hooks) costs 3-4 times the kernel here.
    """

    def __init__(self, flat: FlatParameters, lr: float) -> None:
        if flat.grad is None:
            raise ValueError("FlatAdam: the parameters were flattened without gradients")
        self.flat = flat
        try:
            super().__init__([flat.parameter], lr=lr, fused=True)
        except (RuntimeError, TypeError):  # no fused kernel for this device
            super().__init__([flat.parameter], lr=lr)

    def zero_grad(self, set_to_none: bool = True) -> None:
        self.flat.zero_grad()

    @torch.no_grad()
    def step(self, closure=None):  # type: ignore[no-untyped-def, override]
        group = self.param_groups[0]
        state = self.state.get(self.flat.parameter)
        if closure is not None or not state or not _direct_kernel(group):
            return super().step(closure)
        beta1, beta2 = group["betas"]
        # what torch.optim.adam._fused_adam does for one tensor, minus its bookkeeping
        state["step"].add_(1)
        torch._fused_adam_(
            [self.flat.parameter],
            [self.flat.grad],
            [state["exp_avg"]],
            [state["exp_avg_sq"]],
            [],
            [state["step"]],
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
    """target <- tau * online + (1 - tau) * target: one lerp on flat buffers, else per tensor."""
    if isinstance(online, FlatParameters) and isinstance(target, FlatParameters):
        target.data.lerp_(online.data, tau)
        return
    torch._foreach_lerp_(_tensors(target), _tensors(online), tau)


def _tensors(source: FlatParameters | nn.Module) -> list[torch.Tensor]:
    if isinstance(source, FlatParameters):
        return list(source.tensors)
    return list(source.parameters())


def flat_copy(module: nn.Module, requires_grad: bool = False) -> tuple[nn.Module, FlatParameters]:
    """A deep copy of ``module`` with its own flat buffer (a frozen target network by default)."""
    twin = copy.deepcopy(module)
    for p in twin.parameters():
        p.requires_grad_(requires_grad)
    return twin, FlatParameters(twin, with_grad=requires_grad)
