"""What machine and BLAS a benchmark ran on, for the record in BENCHMARKS.md."""

from __future__ import annotations

import os
import platform


def describe() -> dict:
    """CPU, core count, memory, Python, numpy and the BLAS actually loaded."""
    info = {
        "machine": platform.machine(),
        "processor": _cpu_model(),
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "OPENBLAS_CORETYPE": os.environ.get("OPENBLAS_CORETYPE", "(unset)"),
    }
    import numpy as np

    info["numpy"] = np.__version__
    try:
        from threadpoolctl import threadpool_info

        blas = [p for p in threadpool_info() if p.get("user_api") == "blas"]
        info["blas"] = ", ".join(f"{p['internal_api']} {p['version']} ({p.get('architecture')}, "
                                 f"{p['num_threads']} threads)" for p in blas)
    except ImportError:
        cfg = np.show_config(mode="dicts")
        b = cfg.get("Build Dependencies", {}).get("blas", {})
        info["blas"] = f"{b.get('name')} {b.get('version')}"
    return info


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"
