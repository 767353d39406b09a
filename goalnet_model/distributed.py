"""Data-parallel training under ``torchrun``: the rank context, identical starts, row-weighted gradient sums.

``torchrun --nproc_per_node N`` starts N processes with ``RANK`` / ``WORLD_SIZE`` / ``LOCAL_RANK`` set;
:meth:`RankContext.from_env` joins the process group (nccl with CUDA, else gloo). Each rank reads its own rows
(:func:`goalnet_model.loader.reader_slot`) and trains on ``global batch / world size`` of them per step.

One collective per step, :meth:`RankContext.reduce_step`, sums ``rows x gradient`` and ``rows x loss`` over
the ranks and divides by the rows of the whole step, so every rank applies the gradient of the **mean loss over
the global batch** - the gradient one process computes on the union of the ranks' rows (the losses are row
means). A rank whose share of the data is used up takes part with zero rows until every rank is out, so all
ranks run the same number of steps on uneven shards and none waits forever in a collective; every row of the
selection is trained on once per epoch. The same summed gradient on every rank keeps the parameters identical,
which :meth:`RankContext.broadcast_module` guarantees at the start.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from pathlib import Path
from typing import Any

import torch
import torch.distributed as dist
from torch import nn

DEBUG_DIR_ENV = "GOALNET_DDP_DEBUG_DIR"
"""When set, every rank writes ``rank-<r>.json`` there after training: the (sample_id, actor_id) of each row it
trained on, its step and batch counts and a hash of its parameters (for tests and for checking a cluster setup)."""


@dataclasses.dataclass
class RankContext:
    """This process's place in a data-parallel run (rank 0 of 1 without torchrun).

    Attributes:
        rank: global rank.
        world: number of ranks.
        local_rank: rank on this node (the CUDA device index).
        started_group: this context initialised the process group (and :meth:`close` destroys it).
    """

    rank: int = 0
    world: int = 1
    local_rank: int = 0
    started_group: bool = False

    @property
    def distributed(self) -> bool:
        """More than one rank."""
        return self.world > 1

    @property
    def is_main(self) -> bool:
        """Rank 0: the rank that prints, logs, validates and writes checkpoints."""
        return self.rank == 0

    @classmethod
    def from_env(cls) -> RankContext:
        """The context torchrun's environment describes; joins the process group when WORLD_SIZE > 1."""
        world = int(os.environ.get("WORLD_SIZE", "1"))
        if "RANK" not in os.environ or world <= 1:
            return cls()
        started = False
        if not dist.is_initialized():
            dist.init_process_group("nccl" if torch.cuda.is_available() else "gloo")
            started = True
        return cls(dist.get_rank(), dist.get_world_size(), int(os.environ.get("LOCAL_RANK", "0")), started)

    def local_batch(self, global_batch: int) -> int:
        """Rows per rank per step.

        Raises:
            ValueError: ``global_batch`` is not a multiple of the world size.
        """
        if global_batch % self.world:
            raise ValueError(
                f"--batch-size {global_batch} is the global batch and must be a multiple of the {self.world} ranks"
            )
        return global_batch // self.world

    def broadcast_module(self, module: nn.Module) -> None:
        """Copy rank 0's parameters and buffers to every rank."""
        if not self.distributed:
            return
        with torch.no_grad():
            for t in [*module.parameters(), *module.buffers()]:
                dist.broadcast(t.data, src=0)

    def reduce_step(self, params: list[nn.Parameter], rows: int, loss: float) -> tuple[int, float]:
        """Turn each rank's mean-loss gradients of ``rows`` rows into the global batch's mean-loss gradient.

        Args:
            params: the trainable parameters, in the same order on every rank.
            rows: rows this rank computed the loss on (0: none left; its gradients are ignored).
            loss: this rank's mean loss over ``rows``.

        Returns:
            (rows of the whole step, mean loss over them); 0 rows when every rank is out of data (the gradients
            are then left alone and the caller ends the epoch).
        """
        if not self.distributed:
            return rows, loss
        grads = [p.grad if p.grad is not None and rows else torch.zeros_like(p) for p in params]
        count_and_loss = params[0].new_tensor([1.0, loss if rows else 0.0])
        flat = torch.cat([g.reshape(-1) for g in grads] + [count_and_loss]) * float(rows)
        dist.all_reduce(flat)
        total = round(float(flat[-2]))
        if total == 0:
            return 0, float("nan")
        flat /= total
        offset = 0
        for p in params:
            n = p.numel()
            p.grad = flat[offset : offset + n].view_as(p).clone()
            offset += n
        return total, float(flat[-1])

    def barrier(self) -> None:
        """Wait for every rank (no-op for one)."""
        if self.distributed:
            dist.barrier()

    def close(self) -> None:
        """Leave the process group if this context joined it."""
        if self.started_group and dist.is_initialized():
            dist.destroy_process_group()
            self.started_group = False


def parameter_hash(module: nn.Module) -> str:
    """sha256 over the names, shapes and bytes of a module's parameters and buffers (state-dict order)."""
    h = hashlib.sha256()
    for name, t in module.state_dict().items():
        h.update(f"{name}:{tuple(t.shape)}:{t.dtype}".encode())
        h.update(t.detach().cpu().contiguous().numpy().tobytes())
    return "sha256:" + h.hexdigest()


def write_debug_dump(
    ctx: RankContext, module: nn.Module, rows: list[tuple[str, str]], steps: int, batches: int
) -> Path | None:
    """With ``GOALNET_DDP_DEBUG_DIR`` set: write this rank's rows and parameter hash; returns the file.

    Args:
        ctx: this rank.
        module: the trained model.
        rows: (sample_id, actor_id) of every row this rank trained on.
        steps: optimizer steps (the same on every rank).
        batches: steps in which this rank had rows.
    """
    where = os.environ.get(DEBUG_DIR_ENV)
    if not where:
        return None
    out = Path(where)
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"rank-{ctx.rank}.json"
    record: dict[str, Any] = {
        "rank": ctx.rank,
        "world": ctx.world,
        "steps": steps,
        "batches": batches,
        "params_sha256": parameter_hash(module),
        "rows": [list(r) for r in rows],
    }
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(record))
    tmp.replace(path)
    return path


def trainable_parameters(module: nn.Module) -> list[nn.Parameter]:
    """The trainable parameters of ``module`` in a fixed order (for :meth:`RankContext.reduce_step`)."""
    return [p for p in module.parameters() if p.requires_grad]
