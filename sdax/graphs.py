"""One optimizer step (forward, backward, clip, Adam) replayed as a captured CUDA graph.

An update of small networks on a large batch is bound by kernel launches, not arithmetic: each of PPO's 20
minibatch steps launches hundreds of small kernels from Python. Captured once, a step is one graph launch.
The optimizer must be built with `capturable=True` and its learning rate must not change after capture.
"""

from __future__ import annotations

from collections.abc import Callable

import torch

_WARMUP = 3  # eager calls on a side stream before capture, as torch's capture rules ask


def load_optimizer(optimizer: torch.optim.Optimizer, state: dict, graphs: bool) -> None:
    """Load an optimizer's state; `capturable` follows this run, not the run that saved it (a CUDA-graph
    run's checkpoint can continue on CPU, where capturable Adam is not allowed)."""
    optimizer.load_state_dict(state)
    for group in optimizer.param_groups:
        group["capturable"] = graphs


def _on_side_stream(fn: Callable, *args):
    """fn(*args) eagerly on a fresh side stream, ordered after and before the current one: the warm-up that
    torch's capture rules ask for before a graph is recorded."""
    side = torch.cuda.Stream()
    side.wait_stream(torch.cuda.current_stream())
    with torch.cuda.stream(side):
        out = fn(*args)
    torch.cuda.current_stream().wait_stream(side)
    return out


class CapturedStep:
    """`step(*inputs, index)`, one minibatch step on rows `index` of an update's inputs, eager or captured.

    `load(*inputs)` once per update, then one call per minibatch. Eager, the step reads the given tensors.
    Enabled (CUDA), `load` copies them into tensors of its own that keep their storage, which the graph reads;
    after a few warm-up calls every call is one replay, and its result is overwritten by the next.
    """

    def __init__(self, step: Callable[..., torch.Tensor], enabled: bool):
        self.step, self.enabled = step, enabled
        self.inputs: tuple[torch.Tensor, ...] = ()
        self.index: torch.Tensor | None = None
        self.calls = 0
        self.graph: torch.cuda.CUDAGraph | None = None
        self.out: torch.Tensor | None = None

    def load(self, *inputs: torch.Tensor) -> None:
        if not self.enabled:
            self.inputs = inputs
        elif not self.inputs:
            self.inputs = tuple(x.clone() for x in inputs)
        else:
            for mine, theirs in zip(self.inputs, inputs, strict=True):
                mine.copy_(theirs)

    def __call__(self, index: torch.Tensor) -> torch.Tensor:
        if not self.enabled:
            return self.step(*self.inputs, index)
        if self.index is None:
            self.index = index.clone()
        else:
            self.index.copy_(index)
        if self.calls < _WARMUP:
            self.calls += 1
            return _on_side_stream(self.step, *self.inputs, self.index)
        if self.graph is None:
            self.graph = torch.cuda.CUDAGraph()
            with torch.cuda.graph(self.graph):
                self.out = self.step(*self.inputs, self.index)
        self.graph.replay()
        return self.out


class CapturedRollout:
    """`rollout()` runs `collect()`, the rollout's control steps, eagerly or as one captured graph.

    Enabled (CUDA), the first call runs eagerly on a side stream (it compiles and warms up), the second records
    the steps into one CUDA graph, the env's launches included (`env.captured_by_caller`), and every call
    replays it, then checks the env's error flags once. `collect` must write every result into a tensor that
    keeps its storage and must not sync with the host.
    """

    def __init__(self, collect: Callable[[], None], env, enabled: bool):
        self.collect, self.env, self.enabled = collect, env, enabled
        self.calls = 0
        self.graph: torch.cuda.CUDAGraph | None = None
        self.warp_capture = None  # Warp's record of the capture: keeps what Warp allocated in it alive

    def __call__(self) -> None:
        if not self.enabled:
            self.collect()
            return
        if self.calls == 0:
            self.calls += 1
            _on_side_stream(self.collect)
            return
        if self.graph is None:
            self.graph = torch.cuda.CUDAGraph()
            with torch.cuda.graph(self.graph), self.env.captured_by_caller() as capture:
                self.collect()
            self.warp_capture = capture
        self.graph.replay()
        self.env.check_errors()
