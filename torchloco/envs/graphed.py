"""Replay a fixed tensor computation as one CUDA graph.

On a GPU, the env's observation, reward and termination pass is a few hundred tiny kernels whose
launch cost (not their arithmetic) set the env's speed. :class:`GraphedPass` records such a pass
once and replays it as a single graph. The pass takes no arguments: it reads and writes tensors
at fixed addresses (the simulator's views and the env's state, always updated in place) and
returns a dict of tensors. Its outputs are packed into one flat buffer per dtype, so handing them
out costs one copy per dtype instead of one per key.

The first call runs the pass eagerly, records the graph, replays it from the same starting state
and compares: only a graph that reproduces the eager result is kept, otherwise the pass stays
eager (with a warning). On the CPU, or with ``enabled=False``, the pass simply runs eagerly.
"""

from __future__ import annotations

import logging
from typing import Callable

import torch

log = logging.getLogger(__name__)

Outputs = dict[object, torch.Tensor]


class GraphedPass:
    """``GraphedPass(fn, state, enabled)()`` returns ``fn()``'s outputs, replayed from a CUDA graph when possible.

    ``state`` lists every tensor ``fn`` writes to in place: they are saved before recording and
    restored afterwards, so recording has no side effect on the simulation.
    """

    def __init__(self, fn: Callable[[], Outputs], state: list[torch.Tensor], enabled: bool, name: str = "pass"):
        self.fn, self.state, self.name = fn, state, name
        self.enabled = bool(enabled)
        self._graph: torch.cuda.CUDAGraph | None = None
        self._layout: list[tuple[object, torch.dtype, torch.Size, int, int]] | None = None
        self._static: list[torch.Tensor] | None = None

    @property
    def captured(self) -> bool:
        return self._graph is not None

    def invalidate(self) -> None:
        """Drop the recorded graph, so that the next call records the pass again.

        A graph keeps the Python numbers the pass read while it was recorded (a reward scale, say) as
        constants: after such a number changes, only a new recording computes with it.
        """
        self._graph, self._static = None, None

    def __call__(self) -> Outputs:
        if self._graph is not None:
            self._graph.replay()
            self.last_packed = [b.clone() for b in self._static]
            return self._unpack(self.last_packed)
        self.last_packed = None
        if not self.enabled:
            if not self.pack_eagerly:
                return self.fn()
            out = self.fn()
            if self._layout is None:
                self._plan(out)
            self.last_packed = self._pack(out)
            return self._unpack(self.last_packed)
        return self._record()

    pack_eagerly = False
    """Off the graph, still hand out the outputs as views of packed buffers (tests the packed paths on CPU)."""

    last_packed: list[torch.Tensor] | None = None
    """The buffers (one per dtype) behind the outputs of the last call, when it replayed the graph."""

    @property
    def signature(self) -> tuple | None:
        """Keys, dtypes and shapes of the outputs, in buffer order (``None`` before recording)."""
        return None if self._layout is None else tuple((k, d, s) for k, d, s, _, _ in self._layout)

    def merge_where(self, mask: torch.Tensor, new: list[torch.Tensor], old: list[torch.Tensor]) -> Outputs:
        """Outputs that take ``new``'s values in the worlds (leading dimension) where ``mask`` is true and
        ``old``'s elsewhere, for two sets of buffers of this layout: one ``where`` per dtype."""
        if self._element_world is None:
            self._element_world = self._element_worlds(mask.device)
        return self._unpack([torch.where(mask[w], a, b) for w, a, b in zip(self._element_world, new, old)])

    _element_world: list[torch.Tensor] | None = None

    def _element_worlds(self, device) -> list[torch.Tensor]:
        """For each buffer, the world (leading index) of every element."""
        parts: dict[int, list[torch.Tensor]] = {}
        for _key, _d, shape, g, _o in self._layout:
            per_world = shape[1:].numel()
            parts.setdefault(g, []).append(torch.arange(shape[0], device=device).repeat_interleave(per_world))
        return [torch.cat(parts[g]) for g in range(len(self._dtypes))]

    # ------------------------------------------------------------------------------------------
    def _pack(self, out: Outputs) -> list[torch.Tensor]:
        groups: dict[torch.dtype, list[torch.Tensor]] = {}
        for key, dtype, _shape, _, _ in self._layout:
            groups.setdefault(dtype, []).append(out[key].reshape(-1))
        return [torch.cat(groups[d]) for d in self._dtypes]

    def _unpack(self, bufs: list[torch.Tensor]) -> Outputs:
        return {key: bufs[g][o : o + shape.numel()].view(shape) for key, _d, shape, g, o in self._layout}

    def _plan(self, out: Outputs) -> None:
        self._dtypes = list(dict.fromkeys(v.dtype for v in out.values()))
        offsets = {d: 0 for d in self._dtypes}
        self._layout = []
        for key, v in out.items():
            g = self._dtypes.index(v.dtype)
            self._layout.append((key, v.dtype, v.shape, g, offsets[v.dtype]))
            offsets[v.dtype] += v.numel()

    def _record(self) -> Outputs:
        saved = [t.clone() for t in self.state]
        eager = self.fn()
        eager = {k: v.clone() for k, v in eager.items()}
        after = [t.clone() for t in self.state]
        captured = False
        try:
            self._plan(eager)
            self._restore(saved)
            side = torch.cuda.Stream()
            side.wait_stream(torch.cuda.current_stream())
            with torch.cuda.stream(side):  # warm-up outside the capture (lazy initialisation)
                self._pack(self.fn())
            torch.cuda.current_stream().wait_stream(side)
            self._restore(saved)
            graph = torch.cuda.CUDAGraph()
            with torch.cuda.graph(graph):
                static = self._pack(self.fn())
            self._restore(saved)
            graph.replay()
            replayed = self._unpack([b.clone() for b in static])
            captured = True
            ok = all(_same(eager[k], replayed[k]) for k in eager) and all(
                _same(a, t) for a, t in zip(after, self.state)
            )
        except Exception as exc:  # a pass that cannot be captured still works eagerly
            log.warning("%s: CUDA graph capture failed (%s: %s); running eagerly", self.name, type(exc).__name__, exc)
            ok = False
        if not ok:
            if captured:
                log.warning("%s: the CUDA graph did not reproduce the eager pass; running eagerly", self.name)
            self.enabled = False
            self._restore(after)
            return eager
        self._graph, self._static = graph, static
        log.info("%s: recorded as a CUDA graph (%d outputs)", self.name, len(self._layout))
        return replayed

    def _restore(self, values: list[torch.Tensor]) -> None:
        for t, v in zip(self.state, values):
            t.copy_(v)


def _same(a: torch.Tensor, b: torch.Tensor) -> bool:
    if a.dtype.is_floating_point:
        return bool(torch.allclose(a, b, rtol=1e-5, atol=1e-6, equal_nan=True))
    return bool(torch.equal(a, b))
