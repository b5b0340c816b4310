"""The unified search space X^U of Section IV-A.

A genotype is a flat float vector of genes in a normalised box. It holds ``shared_layers`` layer *slots* that every
task reads (layer l of task k reads slot l) followed by the task-specific layers of every task. Each slot stores its
weights and its biases in separate regions. A slot is sized by the bounding box of the layers read from it: weights
``max_out x max_in`` (row-major) and biases ``max_out``. A smaller layer ``out x in`` reads the top-left sub-block
``W[:out, :in]`` and ``b[:out]``, so neuron j of layer l is the same genes for every task (see docs/algorithm.md).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

Layer = tuple[np.ndarray, np.ndarray]
"""One dense layer as ``(W, b)``, ``W`` of shape ``(out, in)`` and ``b`` of shape ``(out,)``."""


@dataclass(frozen=True)
class LayerSlot:
    """Where one layer lives in the genotype: ``[start, start + rows*cols)`` weights, then ``rows`` biases."""

    start: int
    rows: int
    cols: int

    @property
    def bias_start(self) -> int:
        return self.start + self.rows * self.cols

    @property
    def stop(self) -> int:
        return self.bias_start + self.rows

    @property
    def size(self) -> int:
        return self.stop - self.start


class UnifiedSpace:
    """Layout of the unified genotype for K task architectures (eq. 3), with per-task decode/encode.

    Args:
        architectures: per task, layer widths ``(n_in, h1, ..., n_out)``; task k has ``phi_k = len - 1`` layers.
        shared_layers: phi_sh, the number of leading layer positions shared by all tasks. ``-1`` shares every layer
            position (phi_sh = max_k phi_k). A task with fewer layers than phi_sh simply does not read the slots beyond
            its depth.
        gene_bounds: the box of every gene, ``(low, high)``.
        weight_bounds: the parameter range the gene box maps to linearly, ``(low, high)``.
        input_normalisers: per task, ``None`` or ``(shift, scale)`` of its inputs: the genes then encode the network
            of the normalised input ``(x - shift) / scale``, and decoding folds the normalisation into the first
            layer (``W1 / scale``, ``b1 - (W1 / scale) @ shift``), so the decoded network reads raw observations
            and every consumer of decoded parameters (evaluators, policy files, the policy server) needs nothing
            more. ``None``: no task normalises.
        input_frames: per task, ``None`` or an invertible ``n_in x n_in`` matrix ``T``: the genes then encode the
            network of the transformed input ``T x`` (normalised after, where the task has a normaliser, which is then
            of ``T x``), folded into the first layer the same way (``W1 @ T``). A change of coordinates: it changes
            what a gene, a mutation and a crossover mean, and, the genes being bounded, which first-layer weights
            can be decoded. ``None``: no task transforms.
    """

    def __init__(
        self,
        architectures: Sequence[Sequence[int]],
        *,
        shared_layers: int = -1,
        gene_bounds: tuple[float, float] = (0.0, 1.0),
        weight_bounds: tuple[float, float] = (-1.0, 1.0),
        input_normalisers: Sequence[tuple[Sequence[float], Sequence[float]] | None] | None = None,
        input_frames: Sequence[Sequence[Sequence[float]] | None] | None = None,
    ) -> None:
        if not architectures:
            raise ValueError("at least one task architecture is required")
        self.architectures = [tuple(int(n) for n in a) for a in architectures]
        for k, arch in enumerate(self.architectures):
            if len(arch) < 2 or min(arch) < 1:
                raise ValueError(f"architecture of task {k} must be >= 2 positive widths, got {arch}")
        self.depths = [len(a) - 1 for a in self.architectures]
        max_depth = max(self.depths)
        phi_sh = max_depth if shared_layers == -1 else int(shared_layers)
        if not 0 <= phi_sh <= max_depth:
            raise ValueError(f"shared_layers must be in [0, {max_depth}], got {shared_layers}")
        if gene_bounds[1] <= gene_bounds[0] or weight_bounds[1] <= weight_bounds[0]:
            raise ValueError(f"bounds must be (low, high) with low < high, got {gene_bounds}, {weight_bounds}")
        self.shared_layers = phi_sh
        self.gene_bounds = (float(gene_bounds[0]), float(gene_bounds[1]))
        self.weight_bounds = (float(weight_bounds[0]), float(weight_bounds[1]))

        offset = 0
        self.shared_slots: list[LayerSlot] = []
        for layer in range(phi_sh):
            users = [a for a, d in zip(self.architectures, self.depths) if d > layer]
            slot = LayerSlot(offset, max(a[layer + 1] for a in users), max(a[layer] for a in users))
            self.shared_slots.append(slot)
            offset = slot.stop
        # task_slots[k][l] is the slot task k reads its layer l from (shared or its own).
        self.task_slots: list[list[LayerSlot]] = []
        for arch, depth in zip(self.architectures, self.depths):
            slots = self.shared_slots[: min(depth, phi_sh)]
            for layer in range(phi_sh, depth):
                slot = LayerSlot(offset, arch[layer + 1], arch[layer])
                slots.append(slot)
                offset = slot.stop
            self.task_slots.append(slots)
        self.dim = offset
        self._gather = [self._task_gene_indices(k) for k in range(self.num_tasks)]
        self.input_normalisers = self._per_task(input_normalisers, "input normalisers", self._check_normaliser)
        self.input_frames = self._per_task(input_frames, "input frames", self._check_frame)

    def _per_task(self, values, what: str, check) -> list | None:
        """``values`` (one per task, or None for none) each passed through ``check(task, value)``."""
        if values is None:
            return None
        if len(values) != self.num_tasks:
            raise ValueError(f"{len(values)} {what} for {self.num_tasks} tasks")
        return [check(k, v) for k, v in enumerate(values)]

    def _check_normaliser(self, task: int, normaliser) -> tuple[np.ndarray, np.ndarray] | None:
        if normaliser is None:
            return None
        n_in = self.architectures[task][0]
        shift, scale = (np.asarray(v, dtype=np.float64) for v in normaliser)
        if shift.shape != (n_in,) or scale.shape != (n_in,):
            raise ValueError(f"input normaliser of task {task} must be two vectors of {n_in}, got {shift.shape}, "
                             f"{scale.shape}")
        if not (np.all(np.isfinite(shift)) and np.all(np.isfinite(scale)) and np.all(scale > 0)):
            raise ValueError(f"input normaliser of task {task} must be finite with positive scales")
        return shift, scale

    def _check_frame(self, task: int, frame) -> np.ndarray | None:
        if frame is None:
            return None
        n_in = self.architectures[task][0]
        frame = np.asarray(frame, dtype=np.float64)
        if frame.shape != (n_in, n_in) or not np.all(np.isfinite(frame)):
            raise ValueError(f"input frame of task {task} must be a finite {n_in} x {n_in} matrix, got {frame.shape}")
        if np.linalg.cond(frame) > 1e8:
            raise ValueError(f"input frame of task {task} must be invertible")
        return frame

    # -- layout ---------------------------------------------------------------------------------------------------
    @property
    def num_tasks(self) -> int:
        return len(self.architectures)

    @property
    def shared_dim(self) -> int:
        """Genes in the shared part (first term of eq. 3)."""
        return self.shared_slots[-1].stop if self.shared_slots else 0

    def shared_layer_range(self, layer: int) -> tuple[int, int]:
        """``[start, stop)`` of shared slot ``layer`` (0-based) in the genotype."""
        slot = self.shared_slots[layer]
        return slot.start, slot.stop

    def task_param_count(self, task: int) -> int:
        """Trainable parameters of the network decoded for ``task``."""
        return int(self._gather[task].size)

    def layer_shapes(self, task: int) -> list[tuple[int, int]]:
        """``(out, in)`` of each layer of ``task``."""
        arch = self.architectures[task]
        return [(arch[i + 1], arch[i]) for i in range(self.depths[task])]

    @property
    def task_genes(self) -> tuple[np.ndarray, ...]:
        """Per task, the genotype index of every parameter its network decodes (in :meth:`decode_flat`'s order)."""
        return tuple(self._gather)

    def _task_gene_indices(self, task: int) -> np.ndarray:
        """Genotype index of every parameter of ``task``, in the order W1 (row-major), b1, W2, b2, ..."""
        parts = []
        for (rows, cols), slot in zip(self.layer_shapes(task), self.task_slots[task]):
            w = slot.start + np.arange(rows)[:, None] * slot.cols + np.arange(cols)[None, :]
            parts += [w.ravel(), slot.bias_start + np.arange(rows)]
        return np.concatenate(parts).astype(np.int64)

    # -- genes <-> parameters ----------------------------------------------------------------------------------------
    def genes_to_params(self, genes: np.ndarray) -> np.ndarray:
        (gl, gh), (wl, wh) = self.gene_bounds, self.weight_bounds
        return wl + (np.asarray(genes) - gl) * ((wh - wl) / (gh - gl))

    def params_to_genes(self, params: np.ndarray) -> np.ndarray:
        (gl, gh), (wl, wh) = self.gene_bounds, self.weight_bounds
        return gl + (np.asarray(params) - wl) * ((gh - gl) / (wh - wl))

    def decode_flat(self, genotype: np.ndarray, task: int, dtype: type = np.float32) -> np.ndarray:
        """The flat parameter vector (W1, b1, W2, b2, ...) of ``task``'s network decoded from ``genotype``."""
        params = self._fold(self.genes_to_params(genotype[self._gather[task]]), task, inverse=False)
        return params.astype(dtype, copy=False)

    def _fold(self, params: np.ndarray, task: int, *, inverse: bool) -> np.ndarray:
        """The first layer with the task's input frame and normalisation folded in (``inverse``: taken out again);
        ``params`` itself where the task has neither."""
        normaliser = self.input_normalisers[task] if self.input_normalisers is not None else None
        frame = self.input_frames[task] if self.input_frames is not None else None
        if normaliser is None and frame is None:
            return params
        rows, cols = self.layer_shapes(task)[0]
        out = np.array(params, dtype=np.float64)
        w = out[: rows * cols].reshape(rows, cols)
        b = out[rows * cols : rows * cols + rows]
        if inverse:
            if frame is not None:
                w[...] = np.linalg.solve(frame.T, w.T).T  # W T^-1: the network of T x
            if normaliser is not None:
                b += w @ normaliser[0]
                w *= normaliser[1]
        else:
            if normaliser is not None:
                w /= normaliser[1]
                b -= w @ normaliser[0]
            if frame is not None:
                w[...] = w @ frame
        return out

    def decode(self, genotype: np.ndarray, task: int, dtype: type = np.float32) -> list[Layer]:
        """The mapping functions lambda_{k,w}, lambda_{k,b} of IV-A: ``task``'s layers ``[(W, b), ...]``."""
        return self.split_flat(self.decode_flat(genotype, task, dtype), task)

    def split_flat(self, flat: np.ndarray, task: int) -> list[Layer]:
        """Cut a flat parameter vector of ``task`` into its layers (views, no copy)."""
        flat = np.asarray(flat)
        if flat.shape != (self.task_param_count(task),):
            raise ValueError(f"task {task} has {self.task_param_count(task)} parameters, got shape {flat.shape}")
        layers, pos = [], 0
        for rows, cols in self.layer_shapes(task):
            w = flat[pos : pos + rows * cols].reshape(rows, cols)
            pos += rows * cols
            layers.append((w, flat[pos : pos + rows]))
            pos += rows
        return layers

    def encode(self, layers: Sequence[Layer], task: int, genotype: np.ndarray | None = None) -> np.ndarray:
        """Write ``task``'s layers into a genotype (a copy of ``genotype``, or mid-box genes where it is ``None``).

        Genes ``task`` does not read are left as they are.
        """
        shapes = self.layer_shapes(task)
        if len(layers) != len(shapes):
            raise ValueError(f"task {task} has {len(shapes)} layers, got {len(layers)}")
        flat = []
        for (w, b), shape in zip(layers, shapes):
            if np.shape(w) != shape or np.shape(b) != (shape[0],):
                raise ValueError(f"layer shapes {np.shape(w)}, {np.shape(b)} do not match {shape} of task {task}")
            flat += [np.ravel(w), np.ravel(b)]
        out = (
            np.full(self.dim, 0.5 * sum(self.gene_bounds)) if genotype is None else np.array(genotype, dtype=float)
        )
        params = self._fold(np.concatenate(flat), task, inverse=True)
        out[self._gather[task]] = self.params_to_genes(params)
        return out

    def describe(self) -> dict:
        """Plain-data summary of the layout (for logs and messages)."""
        return {
            "architectures": [list(a) for a in self.architectures],
            "shared_layers": self.shared_layers,
            "gene_bounds": list(self.gene_bounds),
            "weight_bounds": list(self.weight_bounds),
            "dim": self.dim,
            "shared_dim": self.shared_dim,
            **({} if self.input_normalisers is None else {"input_normalisers": [
                None if n is None else [n[0].tolist(), n[1].tolist()] for n in self.input_normalisers]}),
            **({} if self.input_frames is None else {"input_frames": [
                None if t is None else t.tolist() for t in self.input_frames]}),
        }
