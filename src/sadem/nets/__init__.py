"""Point-cloud networks: the PointNet++ backbone and per-point heads."""

from sadem.nets.heads import ActorHead, QHead, clip_params, project_params
from sadem.nets.pointnet2 import (
    BACKBONES,
    CPU,
    PAPER,
    Geometry,
    PointNet2,
    PointNet2Config,
    SetAbstractionConfig,
    farthest_point_sample,
    plan_geometry,
)

__all__ = [
    "BACKBONES",
    "CPU",
    "PAPER",
    "ActorHead",
    "Geometry",
    "PointNet2",
    "PointNet2Config",
    "QHead",
    "SetAbstractionConfig",
    "clip_params",
    "farthest_point_sample",
    "plan_geometry",
    "project_params",
]
