"""Ray, when a run or a sweep asks for it: one place that starts or joins a cluster."""

from __future__ import annotations

import os

from torchrl_dcrl.training.config import require_ray

__all__ = ["init_ray", "ray_init_kwargs"]


def ray_init_kwargs(address: str = "", num_cpus: int | None = None) -> dict:
    """``ray.init`` arguments: join ``address``, or start a local cluster bound to loopback.

    The local cluster is sized to this machine's cores (or ``num_cpus``), has no dashboard, and
    keeps its workers' output out of the driver's terminal (errors still reach the driver as
    exceptions).
    """
    if address:
        return {"address": address, "log_to_driver": False}
    return {
        "address": "local",
        "num_cpus": num_cpus or os.cpu_count(),
        "include_dashboard": False,
        "_node_ip_address": "127.0.0.1",
        "log_to_driver": False,
    }


def init_ray(address: str = "", num_cpus: int | None = None):
    """Start or join Ray once per process (a no-op when it is already up); returns ``ray``."""
    ray = require_ray("this")
    if not ray.is_initialized():
        ray.init(**ray_init_kwargs(address, num_cpus))
    return ray
