"""The machine a number was measured on, in one line: measurement pages and model cards name it
(the machines that run this project's commands differ from one session to the next)."""

from __future__ import annotations

import os
import platform
import sys
from pathlib import Path


def cpu_name(cpuinfo: str | None = None) -> str:
    """The CPU's model and its widest vector ISA ("Intel(R) Xeon(R) Processor, AVX-512 + AMX"):
    the machines that run these commands differ (an AVX2-only AMD EPYC ran the rollout at half
    an AVX-512 Xeon's GEMM rate), so a number is only read beside the CPU that gave it.
    `cpuinfo`: /proc/cpuinfo's text (read where None; `platform.processor()` without it)."""
    if cpuinfo is None:
        try:
            cpuinfo = Path("/proc/cpuinfo").read_text()
        except OSError:
            return platform.processor() or "unknown CPU"
    first = cpuinfo.split("\n\n", 1)[0]  # the first processor's block
    fields = {k.strip(): v.strip() for k, v in
              (line.split(":", 1) for line in first.splitlines() if ":" in line)}
    name = fields.get("model name") or platform.processor() or "unknown CPU"
    flags = set(fields.get("flags", "").split())
    isa = next((label for flag, label in (("avx512f", "AVX-512"), ("avx2", "AVX2"),
                                          ("avx", "AVX")) if flag in flags), None)
    if isa and "amx_tile" in flags:
        isa += " + AMX"
    return f"{name}, {isa}" if isa else name


def machine() -> str:
    """One line: CPU, cores, Python and (if loaded) torch with its thread count."""
    parts = [platform.machine(), cpu_name(), f"{os.cpu_count()} CPU cores"]
    parts.append(f"Python {platform.python_version()}")
    torch = sys.modules.get("torch")
    if torch is not None:
        parts.append(f"torch {torch.__version__} ({torch.get_num_threads()} threads)")
    return ", ".join(parts)
