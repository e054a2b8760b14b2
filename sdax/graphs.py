"""One optimizer step (forward, backward, clip, Adam) replayed as a captured CUDA graph.

An update of small networks on a large batch is bound by kernel launches, not arithmetic: each of PPO's 20
minibatch steps launches hundreds of small kernels from Python. Captured once, a step is one graph launch.
The step function reads only tensors whose storage stays put (the caller copies each call's inputs into
them with `copy_`) and returns one tensor, which the next replay overwrites. The optimizer must be built with
`capturable=True` (see `adam`) and its learning rate must not change after capture.
"""

from __future__ import annotations

from collections.abc import Callable

import torch

_WARMUP = 3  # eager calls on a side stream before capture, as torch's capture rules ask


def adam(params, lr: float, graphs: bool) -> torch.optim.Adam:
    """Adam; `capturable` when its steps will be captured (its step counter then lives on the device)."""
    return torch.optim.Adam(params, lr=lr, capturable=graphs)


def load_optimizer(optimizer: torch.optim.Optimizer, state: dict, graphs: bool) -> None:
    """Load an optimizer's state; `capturable` follows this run, not the run that saved it (a CUDA-graph
    run's checkpoint can continue on CPU, where capturable Adam is not allowed)."""
    optimizer.load_state_dict(state)
    for group in optimizer.param_groups:
        group["capturable"] = graphs


class CapturedStep:
    """Calls `step()` eagerly, or on CUDA after a few warm-up calls replays it as one captured graph."""

    def __init__(self, step: Callable[[], torch.Tensor], enabled: bool):
        self.step, self.enabled = step, enabled
        self.calls = 0
        self.graph: torch.cuda.CUDAGraph | None = None
        self.out: torch.Tensor | None = None

    def __call__(self) -> torch.Tensor:
        if not self.enabled:
            return self.step()
        if self.calls < _WARMUP:
            self.calls += 1
            side = torch.cuda.Stream()
            side.wait_stream(torch.cuda.current_stream())
            with torch.cuda.stream(side):
                out = self.step()
            torch.cuda.current_stream().wait_stream(side)
            return out
        if self.graph is None:
            self.graph = torch.cuda.CUDAGraph()
            with torch.cuda.graph(self.graph):
                self.out = self.step()
        self.graph.replay()
        return self.out
