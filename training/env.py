"""The training process's environment: threads (torch's and OpenBLAS's), the allocator,
the device and DistributedDataParallel ranks, seeds."""
from __future__ import annotations

import os
from typing import Optional

import numpy as np
import torch
import torch.distributed as dist
from torch import nn


def set_threads(n: int) -> None:
    """torch's intra-op threads and OpenBLAS's: Debian's torch calls OpenBLAS (through
    libblas.so.3), whose own thread pool torch.set_num_threads does not reach; left at one
    thread per core it fights the other ranks and processes (a 256x20118x512 matmul: 209 ms
    with one OpenBLAS thread, 282 ms with two, on a busy 2-core machine)."""
    torch.set_num_threads(n)
    import ctypes
    for name in (None, "libopenblas.so.0"):
        try:
            ctypes.CDLL(name).openblas_set_num_threads(n)
            return
        except (OSError, AttributeError):
            continue


def keep_freed_memory() -> bool:
    """Makes glibc's malloc keep freed memory for reuse instead of returning it to the kernel.
    A step-1 batch of the default config makes tensors of 62 MB ([3, B, T, V, 3] floats),
    above malloc's mmap threshold (32 MB at most), so every such tensor was a fresh mmap whose
    15,000 pages each faulted on first touch: 130 ms for an element-wise op that takes 2 ms in
    memory already mapped. Without mmap for large blocks and without trimming, they come from
    the heap that the previous iteration freed: 3.2 -> 1.6 s per iteration (2 threads, this
    machine). Returns False where the C library is not glibc (nothing changes)."""
    import ctypes
    try:
        libc = ctypes.CDLL("libc.so.6")
        m_trim_threshold, m_mmap_max = -1, -4   # glibc's malloc.h
        return bool(libc.mallopt(m_mmap_max, 0)) and bool(libc.mallopt(m_trim_threshold,
                                                                       2**31 - 1))
    except (OSError, AttributeError):
        return False


class Env:
    def __init__(self, device: Optional[str], threads: int):
        self.world = int(os.environ.get("WORLD_SIZE", "1"))
        self.rank = int(os.environ.get("RANK", "0"))
        self.local = int(os.environ.get("LOCAL_RANK", "0"))
        if device is None:
            device = "cuda" if torch.cuda.is_available() else "cpu"
        self.device = torch.device(f"cuda:{self.local}" if device == "cuda" else device)
        if self.world > 1 and not dist.is_initialized():
            dist.init_process_group("nccl" if self.device.type == "cuda" else "gloo")
        if self.device.type == "cuda":
            torch.cuda.set_device(self.device)
        n = threads or max(1, (os.cpu_count() or 1) // self.world)
        set_threads(n)
        if self.device.type == "cpu":
            keep_freed_memory()

    @property
    def main(self) -> bool:
        return self.rank == 0

    def wrap(self, module: nn.Module) -> nn.Module:
        module.to(self.device)
        if self.world > 1:
            return nn.parallel.DistributedDataParallel(
                module, device_ids=[self.local] if self.device.type == "cuda" else None)
        return module

    def mean(self, x: float) -> float:
        if self.world == 1:
            return x
        t = torch.tensor([x], dtype=torch.float64)
        dist.all_reduce(t)
        return float(t) / self.world

    def barrier(self):
        if self.world > 1:
            dist.barrier()


def seed_everything(seed: int, rank: int) -> None:
    torch.manual_seed(seed * 1000 + rank)
    np.random.seed((seed * 1000 + rank) % 2**32)
