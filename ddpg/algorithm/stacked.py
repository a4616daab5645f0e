"""K MLPs of one shape as stacked tensors, and Adam over them, for ``ddpg.algorithm.fused``.

Each network's parameters live in one flat tensor, layer by layer: layer i's weights are a
contiguous ``(K, in, out)`` block, its biases a ``(K, 1, out)`` block. A side input (the
critic's action) joins one layer's input after the features from below it, as extra rows of
that layer's weights. Batched matrix
products read the blocks as views; the optimizer, the soft target update and the finiteness
check each touch the one flat tensor instead of a list of small ones.
"""

from __future__ import annotations

import math
from contextlib import nullcontext

import torch

# The out= overload, given its own input: the ReLU's backward overwrites the gradient in
# place instead of allocating a fresh (K, B, hidden) tensor each layer.
_relu_backward_ = torch.ops.aten.threshold_backward.grad_input
_MKLDNN_MATMUL = getattr(torch.backends.mkldnn, "matmul", None)
_FUSED_ADAM = getattr(torch, "_fused_adam_", None)


class _Bf16Products:
    """float32 in and out, bfloat16 multiplies with float32 accumulation (oneDNN; only where
    ``ddpg.algorithm.device.bf16_products_available``). A plain class, not @contextmanager: it is
    entered for every hidden-layer product of an update."""

    def __enter__(self):
        self.previous = _MKLDNN_MATMUL.fp32_precision
        _MKLDNN_MATMUL.fp32_precision = "bf16"

    def __exit__(self, *exc):
        _MKLDNN_MATMUL.fp32_precision = self.previous
        return False


_BF16, _EXACT = _Bf16Products(), nullcontext()
# Below this many rows (acting on one state, say) bfloat16 gains nothing: oneDNN converts
# the whole weight matrix for a handful of multiplies.
_BF16_MIN_ROWS = 64
# A product with this few columns (a last layer's: the critic's one, the actor's action) runs
# 2-10x faster computed transposed, as rows, on a batch of at least _THIN_MIN_ROWS rows; the
# one exception is one column of one member, which torch gives to a matrix-vector kernel that is
# fast already. Measured by bench/thin_products.py, which prints both forms side by side.
_THIN_COLUMNS, _THIN_MIN_ROWS = 12, 64


def _is_thin(a: torch.Tensor, b: torch.Tensor) -> bool:
    rows, columns = a.shape[1], b.shape[2]
    return columns <= _THIN_COLUMNS and rows >= _THIN_MIN_ROWS and (columns > 1 or a.shape[0] > 1)


def batched_product(a: torch.Tensor, b: torch.Tensor, bias: torch.Tensor | None = None,
                    out: torch.Tensor | None = None) -> torch.Tensor:
    """``bias + a @ b`` as torch's batched product takes it, whatever the shape."""
    if bias is None:
        return torch.bmm(a, b) if out is None else torch.bmm(a, b, out=out)
    return torch.baddbmm(bias, a, b) if out is None else torch.baddbmm(bias, a, b, out=out)


def product(a: torch.Tensor, b: torch.Tensor, bias: torch.Tensor | None = None,
            out: torch.Tensor | None = None) -> torch.Tensor:
    """``bias + a @ b`` for stacks (K, M, J) @ (K, J, N), ``bias`` (K, 1, N) or None, written
    into ``out`` where given. A thin product (``_is_thin``) is computed as ``(b^T a^T)^T`` and
    comes back as a transposed view; an outer product (J = 1) as a broadcast multiply."""
    if a.shape[2] == 1:
        result = a * b if bias is None else torch.addcmul(bias, a, b)
    elif _is_thin(a, b):
        rows = batched_product(b.transpose(1, 2), a.transpose(1, 2), None if bias is None else bias.transpose(1, 2))
        result = rows.transpose(1, 2)
    else:
        return batched_product(a, b, bias, out)
    return result if out is None else out.copy_(result)


class StackedMLP:
    """K MLPs: ReLU hidden layers, then tanh (actor) or identity (critic).

    ``sizes`` are the widths from the input to the output; ``side_width`` more columns (the
    action) join the input of layer ``side_layer``: the network's input at 0, the first
    hidden layer's output at 1.

    With ``bf16_hidden`` the products of the hidden-to-hidden layers (nearly all the FLOPs)
    multiply in bfloat16; the first and last layers, and everything else, stay float32.
    """

    def __init__(self, sizes: list[int], members: int, tanh: bool, flat: torch.Tensor | None = None,
                 bf16_hidden: bool = False, device: str | torch.device = "cpu", side_layer: int = 0,
                 side_width: int = 0):
        self.sizes, self.members, self.tanh, self.bf16_hidden = list(sizes), members, tanh, bf16_hidden
        self.side_layer, self.side_width = side_layer, side_width
        self.flat = torch.zeros(self.numel, device=device) if flat is None else flat
        self.weights, self.biases = self.views(self.flat)

    @classmethod
    def from_modules(cls, modules: list[torch.nn.Module], tanh: bool, device: str = "cpu", side_layer: int = 0,
                     side_width: int = 0) -> "StackedMLP":
        linears = [[m for m in module.modules() if isinstance(m, torch.nn.Linear)] for module in modules]
        first = linears[0][0].in_features - (side_width if side_layer == 0 else 0)
        sizes = [first] + [layer.out_features for layer in linears[0]]
        stack = cls(sizes, len(modules), tanh, device=device, side_layer=side_layer, side_width=side_width)
        for k, layers in enumerate(linears):
            for w, b, layer in zip(stack.weights, stack.biases, layers):
                w[k].copy_(layer.weight.detach().t())
                b[k, 0].copy_(layer.bias.detach())
        return stack

    @property
    def in_sizes(self) -> list[int]:
        """Each layer's input width, the side input's columns included."""
        return [n + (self.side_width if i == self.side_layer else 0) for i, n in enumerate(self.sizes[:-1])]

    @property
    def numel(self) -> int:
        return self.members * sum((i + 1) * o for i, o in zip(self.in_sizes, self.sizes[1:]))

    def views(self, flat: torch.Tensor) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
        """(weights, biases) of a flat tensor in this stack's layout."""
        weights, biases, at, k = [], [], 0, self.members
        for n_in, n_out in zip(self.in_sizes, self.sizes[1:]):
            weights.append(flat[at:at + k * n_in * n_out].view(k, n_in, n_out))
            at += k * n_in * n_out
            biases.append(flat[at:at + k * n_out].view(k, 1, n_out))
            at += k * n_out
        return weights, biases

    def per_member(self, values: torch.Tensor, biases: bool = True) -> torch.Tensor:
        """A flat tensor holding ``values[k]`` at every parameter of member k (at its weights
        only, zero at its biases, without ``biases``)."""
        out = torch.zeros_like(self.flat)
        values = values.to(out.device)
        weights, bias_views = self.views(out)
        for view in weights + (bias_views if biases else []):
            view.copy_(values.view(-1, 1, 1).expand_as(view))
        return out

    @property
    def params(self) -> list[torch.Tensor]:
        return [*self.weights, *self.biases]

    def _precision(self, layer: int, rows: int):
        hidden = 0 < layer < len(self.weights) - 1
        return _BF16 if self.bf16_hidden and hidden and rows >= _BF16_MIN_ROWS else _EXACT

    def forward(self, x: torch.Tensor, side: torch.Tensor | None = None, keep: bool = False):
        """x: (K, B, in), ``side`` (K, B, side_width) where the stack has a side input. With
        ``keep``, also the layer inputs the backward pass needs."""
        inputs = []
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            if i == self.side_layer and side is not None:
                x = torch.cat([x, side], dim=-1)
            inputs.append(x)
            precision = self._precision(i, x.shape[1])
            with precision:
                # oneDNN's bfloat16 product adds a broadcast bias slower than a separate add
                # does; float32 products take it as it is.
                x = product(x, w).add_(b) if precision is _BF16 else product(x, w, b)
            if i < last:
                x.relu_()
        if self.tanh:
            x.tanh_()
        return (x, inputs) if keep else x

    def backward(self, grad_out: torch.Tensor, out: torch.Tensor, inputs: list[torch.Tensor],
                 grad: torch.Tensor | None = None) -> torch.Tensor | None:
        """Backpropagates ``grad_out``, the loss's gradient at the output ``out``.

        With ``grad`` (a flat tensor in this stack's layout) the parameter gradients are
        written into it and None is returned; without, only the side input's gradient is
        computed and returned, through the layers above it alone (the actor step needs
        dQ/da: neither the critic's weight gradients nor dQ/ds), or the input's gradient
        where the stack has no side input.
        """
        g = grad_out * (1.0 - out * out) if self.tanh else grad_out
        dw, db = self._grad_views(grad) if grad is not None else (None, None)
        rows = g.shape[1]
        for i in range(len(self.weights) - 1, -1, -1):
            x = inputs[i]
            if grad is not None:
                with self._precision(i, rows):
                    product(x.transpose(1, 2), g, out=dw[i])
                torch.sum(g, dim=1, keepdim=True, out=db[i])
                if i == 0:
                    return None
            w = self.weights[i]
            if i == self.side_layer and self.side_width:
                own = self.sizes[i]  # the input's first columns come from below, the rest are the side's
                if grad is None:
                    with self._precision(i, rows):
                        return product(g, w[:, own:].transpose(1, 2))
                w, x = w[:, :own], x[..., :own]
            with self._precision(i, rows):
                g = product(g, w.transpose(1, 2))
            if i > 0:  # through the ReLU whose output was this layer's input
                g = _relu_backward_(g, x, 0, grad_input=g)
        return g

    def _grad_views(self, grad: torch.Tensor):
        """``views(grad)``, made once per gradient buffer (the update reuses two)."""
        cache = self.__dict__.setdefault("_grad_view_cache", {})
        key = (grad.data_ptr(), grad.numel())
        if key not in cache:
            cache[key] = self.views(grad)
        return cache[key]

    def member(self, k: int) -> "StackedMLP":
        """Member k alone, as views (no flat tensor of its own): it sees every update of the stack."""
        return self.members_between(k, k + 1)

    def members_between(self, start: int, stop: int) -> "StackedMLP":
        """Members start, ..., stop - 1, as views, like ``member``."""
        view = object.__new__(StackedMLP)
        view.sizes, view.members, view.tanh, view.bf16_hidden = self.sizes, stop - start, self.tanh, self.bf16_hidden
        view.side_layer, view.side_width = self.side_layer, self.side_width
        view.flat = None
        view.weights = [w[start:stop] for w in self.weights]
        view.biases = [b[start:stop] for b in self.biases]
        return view

    @classmethod
    def concat(cls, parts: list["StackedMLP"]) -> "StackedMLP":
        first = parts[0]
        stack = cls(first.sizes, sum(p.members for p in parts), first.tanh, bf16_hidden=first.bf16_hidden,
                    device=first.weights[0].device, side_layer=first.side_layer, side_width=first.side_width)
        for dst, *srcs in zip(stack.params, *(p.params for p in parts)):
            torch.cat(srcs, out=dst)
        return stack

    def clone(self) -> "StackedMLP":
        return StackedMLP(self.sizes, self.members, self.tanh, self.flat.clone(), self.bf16_hidden,
                          side_layer=self.side_layer, side_width=self.side_width)

    def is_finite(self) -> bool:
        if self.flat is not None:
            return bool(torch.isfinite(self.flat).all())
        return all(bool(torch.isfinite(p).all()) for p in self.params)

    def member_state_dict(self, k: int) -> dict[str, torch.Tensor]:
        """Member k in ``nn.Sequential`` layout (``net.{2i}.weight``), as ``ddpg.algorithm.networks`` saves."""
        state = {}
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            state[f"net.{2 * i}.weight"] = w[k].t().cpu().clone()  # checkpoints hold CPU tensors
            state[f"net.{2 * i}.bias"] = b[k, 0].cpu().clone()
        return state

    def load_member_state_dict(self, k: int, state: dict[str, torch.Tensor]) -> None:
        expected = {f"net.{2 * i}.{part}" for i in range(len(self.weights)) for part in ("weight", "bias")}
        if set(state) != expected:
            raise ValueError(f"network weights with keys {sorted(state)}; expected {sorted(expected)}")
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            weight, bias = state[f"net.{2 * i}.weight"], state[f"net.{2 * i}.bias"]
            if weight.shape != w[k].t().shape or bias.shape != b[k, 0].shape:
                raise ValueError(f"layer {i} weights of shape {tuple(weight.shape)}; expected {tuple(w[k].t().shape)}")
            w[k].copy_(weight.t())
            b[k, 0].copy_(bias)


class StackedAdam:
    """Adam over a stack's flat parameters, with torch.optim.Adam's arithmetic (its default
    betas and eps); the learning rate may differ per member, and so may ``weight_decay``:
    Adam's coupled L2 decay, on the weights and not the biases."""

    def __init__(self, net: StackedMLP, lr: list[float], weight_decay: list[float] | None = None,
                 betas=(0.9, 0.999), eps=1e-8):
        self.net, self.betas, self.eps = net, betas, eps
        self.lr = lr[0] if len(set(lr)) == 1 else net.per_member(torch.tensor(lr, dtype=torch.float32))
        decay = weight_decay or [0.0]
        self.decay = (net.per_member(torch.tensor(decay, dtype=torch.float32), biases=False)
                      if any(decay) else None)
        self.m = torch.zeros_like(net.flat)
        self.v = torch.zeros_like(net.flat)
        self._denom = torch.empty_like(net.flat)
        self._step = torch.zeros((), device=net.flat.device)
        self.steps = 0

    def step(self, grad: torch.Tensor) -> None:
        """One step from ``grad``, which the decay's term is added to in place."""
        self.steps += 1
        b1, b2 = self.betas
        if self.decay is not None:  # grad + decay * w, as torch.optim.Adam's weight_decay adds it
            grad.addcmul_(self.net.flat, self.decay)
        if isinstance(self.lr, float) and _FUSED_ADAM is not None:  # one pass over the parameters
            self._step.fill_(self.steps)
            _FUSED_ADAM([self.net.flat], [grad], [self.m], [self.v], [], [self._step], lr=self.lr, beta1=b1,
                        beta2=b2, weight_decay=0.0, eps=self.eps, amsgrad=False, maximize=False)
            return
        self.m.lerp_(grad, 1.0 - b1)
        self.v.mul_(b2).addcmul_(grad, grad, value=1.0 - b2)
        denom = torch.sqrt(self.v, out=self._denom).div_(math.sqrt(1.0 - b2**self.steps)).add_(self.eps)
        correction = 1.0 - b1**self.steps
        if isinstance(self.lr, float):
            self.net.flat.addcdiv_(self.m, denom, value=-(self.lr / correction))
        else:  # a learning rate per member
            update = torch.div(self.m, denom, out=denom).mul_(self.lr)
            self.net.flat.sub_(update, alpha=1.0 / correction)

    def member_state_dict(self, k: int) -> dict:
        m, v = (sum(self.net.views(t), []) for t in (self.m, self.v))
        return {"steps": self.steps, "m": [x[k].cpu().clone() for x in m], "v": [x[k].cpu().clone() for x in v]}

    def load_member_state_dict(self, k: int, state: dict) -> None:
        m, v = (sum(self.net.views(t), []) for t in (self.m, self.v))
        if len(state["m"]) != len(m) or len(state["v"]) != len(v):
            raise ValueError("optimizer state for another network shape")
        for dst, src in zip(m + v, list(state["m"]) + list(state["v"])):
            if src.shape != dst[k].shape:
                raise ValueError(f"optimizer state of shape {tuple(src.shape)}; expected {tuple(dst[k].shape)}")
            dst[k].copy_(src)
        self.steps = int(state["steps"])
