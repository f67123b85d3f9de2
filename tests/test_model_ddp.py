"""Two-process DistributedDataParallel step on CPU (gloo): replicas stay identical."""

from __future__ import annotations

import os
import socket

import numpy as np
import torch
import torch.distributed as dist
import torch.multiprocessing as mp

from b2f.model import B2F
from b2f.model.config import make_config
from b2f.training.dataset import PairSampler, Segments
from b2f.training.train import Objective, _dist_info


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _worker(rank: int, world: int, port: int, out_dir: str) -> None:
    os.environ.update(RANK=str(rank), WORLD_SIZE=str(world), MASTER_ADDR="127.0.0.1",
                      MASTER_PORT=str(port), LOCAL_RANK=str(rank))
    torch.set_num_threads(1)
    r, w = _dist_info()  # the same initialisation b2f.training.train uses under torchrun
    assert (r, w) == (rank, world)
    torch.manual_seed(0)  # same init on both ranks; DDP also broadcasts rank 0's weights
    cfg = make_config("tiny", batch_size=2, t_min=20, t_max=24)
    model = B2F(cfg)
    ddp = torch.nn.parallel.DistributedDataParallel(Objective(model))
    opt = torch.optim.AdamW(model.parameters(), lr=1e-3)
    g = torch.Generator().manual_seed(1)
    seg = Segments(torch.randn(8, 40, 144, generator=g), torch.randn(8, 40, 53, generator=g), torch.zeros(8))
    sampler = PairSampler(seg, cfg.batch_size, seed=3, rank=rank, world=world, t_min=20, t_max=24)
    a, b = sampler.pair(0)
    before = [p.detach().clone() for p in model.parameters()]
    for own, other in ((a, b), (b, a)):
        terms = ddp(own, other.style, 0.5)
        opt.zero_grad()
        terms.total.backward()
        opt.step()
    flat = torch.cat([p.detach().reshape(-1) for p in model.parameters()])
    moved = float(sum((p.detach() - q).abs().sum() for p, q in zip(model.parameters(), before, strict=True)))
    torch.save({"flat": flat, "moved": moved, "body": a.body}, os.path.join(out_dir, f"rank{rank}.pt"))
    dist.barrier()
    dist.destroy_process_group()


def test_two_process_ddp_step_keeps_replicas_identical(tmp_path):
    mp.start_processes(_worker, args=(2, _free_port(), str(tmp_path)), nprocs=2, join=True,
                       start_method="spawn")
    r0 = torch.load(tmp_path / "rank0.pt", weights_only=True)
    r1 = torch.load(tmp_path / "rank1.pt", weights_only=True)
    # each rank trained on its own share of the batch ...
    assert not torch.equal(r0["body"], r1["body"])
    # ... and after two averaged updates both replicas hold the same, changed weights
    assert r0["moved"] > 0 and r1["moved"] > 0
    np.testing.assert_array_equal(r0["flat"].numpy(), r1["flat"].numpy())
