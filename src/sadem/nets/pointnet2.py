"""PointNet++ segmentation backbone in pure PyTorch (batch-first, CPU and CUDA).

The network follows Qi et al. (2017) and the torch_geometric segmentation example that
HACman builds on: set-abstraction (SA) levels that sample centres by farthest point
sampling and group neighbours, an optional global level, then feature-propagation (FP)
levels that interpolate coarse features back to finer points with inverse-distance
weights over the 3 nearest neighbours.

Two choices make it fast enough for RL on a CPU:

* The sampling and grouping indices depend only on the point positions, so they are
  computed once per observation batch (:meth:`PointNet2.plan`, a :class:`Geometry`) and
  shared by every network that reads the same cloud (actor, critic and both targets).
* The last FP level can be evaluated at a subset of the input points only (``query``):
  the agents need per-point outputs at the selectable points (or at one chosen point),
  never at the whole scene.

Grouping is "k nearest neighbours inside a radius" (ball query whose members are the k
closest, padded with the centre itself), and farthest point sampling starts from the point
farthest from the centroid. Both depend on positions only, not on the order of the input,
so per-point outputs follow a permutation of the input (up to exact distance ties).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import torch
from torch import nn

from sadem.nets.layers import mlp


@dataclass(frozen=True)
class SetAbstractionConfig:
    """One set-abstraction level.

    ``ratio``: fraction of the level's input points kept as centres (farthest point
    sampling); ``radius``: grouping radius in metres; ``k``: neighbours per centre;
    ``mlp``: widths of the shared MLP applied to every (neighbour feature, offset) pair.
    """

    ratio: float
    radius: float
    k: int
    mlp: tuple[int, ...]


@dataclass(frozen=True)
class PointNet2Config:
    """Sizes of a PointNet++ segmentation network.

    ``sa``: set-abstraction levels, fine to coarse. ``global_mlp``: widths of the global
    level (one feature per cloud), or empty for none. ``fp``: feature-propagation MLP
    widths, one per level, coarse to fine; the last one produces the per-point output,
    so there are ``len(sa)`` of them (+1 with a global level) and ``fp[-1][-1]`` is
    :attr:`out_dim`.
    """

    sa: tuple[SetAbstractionConfig, ...]
    global_mlp: tuple[int, ...] = ()
    fp: tuple[tuple[int, ...], ...] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        expected = len(self.sa) + (1 if self.global_mlp else 0)
        if len(self.fp) != expected:
            raise ValueError(
                f"PointNet2Config needs {expected} feature-propagation levels "
                f"(one per SA level plus the global one), got {len(self.fp)}"
            )

    @property
    def out_dim(self) -> int:
        return self.fp[-1][-1]

    @classmethod
    def from_dict(cls, data: dict) -> PointNet2Config:
        """Inverse of ``dataclasses.asdict`` (JSON turns tuples into lists)."""
        return cls(
            sa=tuple(
                SetAbstractionConfig(
                    ratio=float(s["ratio"]),
                    radius=float(s["radius"]),
                    k=int(s["k"]),
                    mlp=tuple(int(w) for w in s["mlp"]),
                )
                for s in data["sa"]
            ),
            global_mlp=tuple(int(w) for w in data.get("global_mlp", ())),
            fp=tuple(tuple(int(w) for w in level) for level in data["fp"]),
        )


# Close to HACman's (torch_geometric's pointnet2_segmentation): ~1.4 M parameters with
# 9 input features, 128-d per point.
PAPER = PointNet2Config(
    sa=(
        SetAbstractionConfig(ratio=0.2, radius=0.2, k=64, mlp=(64, 64, 128)),
        SetAbstractionConfig(ratio=0.25, radius=0.4, k=64, mlp=(128, 128, 256)),
    ),
    global_mlp=(256, 512, 1024),
    fp=((256, 256), (256, 128), (128, 128, 128)),
)

# As light as still learns the per-point tasks: ~21 k parameters, 32-d per point. Sized
# so that Table 1's 2 critic updates per env step reach >= 10 env steps/s on 2 CPU cores.
# The first level's (B, S, k, C) pair tensors dominate a training step, so it groups
# k = 8 neighbours (32 centres x 8 = 256 pairs covers a 256-point scene once over):
# 25 % less backbone forward+backward time than k = 16.
CPU = PointNet2Config(
    sa=(
        SetAbstractionConfig(ratio=0.125, radius=0.1, k=8, mlp=(16, 32)),
        SetAbstractionConfig(ratio=0.25, radius=0.3, k=16, mlp=(32, 64)),
    ),
    global_mlp=(64,),
    fp=((64,), (32,), (32,)),
)

# The cpu backbone at twice the width (~4x the multiply-adds, ~80 k parameters, 64-d per
# point): between cpu and paper, for the question whether capacity limits the cpu agent.
MID = PointNet2Config(
    sa=(
        SetAbstractionConfig(ratio=0.125, radius=0.1, k=8, mlp=(32, 64)),
        SetAbstractionConfig(ratio=0.25, radius=0.3, k=16, mlp=(64, 128)),
    ),
    global_mlp=(128,),
    fp=((128,), (64,), (64,)),
)

BACKBONES: dict[str, PointNet2Config] = {"paper": PAPER, "mid": MID, "cpu": CPU}


def square_distance(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Pairwise squared distances ``(B, S, 3) x (B, N, 3) -> (B, S, N)``."""
    d = (a * a).sum(-1, keepdim=True) + (b * b).sum(-1).unsqueeze(1) - 2.0 * a @ b.transpose(1, 2)
    return d.clamp_min_(0.0)


def farthest_point_sample(xyz: torch.Tensor, n_samples: int) -> torch.Tensor:
    """Indices ``(B, n_samples)`` of farthest point sampling over ``xyz (B, N, 3)``.

    Starts from the point farthest from the centroid, so that the sampled set does not
    depend on the order of the points. One vectorised step per sample; the loop is over
    samples, never over points or batch items.
    """
    b, n, _ = xyz.shape
    if not 0 < n_samples <= n:
        raise ValueError(f"n_samples must be in [1, {n}], got {n_samples}")
    # Coordinates as three contiguous (B, N) planes and in-place ops: each step is a few
    # passes over B * N floats with no (B, N, 3) temporaries.
    planes = xyz.detach().permute(2, 0, 1).contiguous()
    idx = torch.empty(b, n_samples, dtype=torch.long, device=xyz.device)
    farthest = ((xyz - xyz.mean(1, keepdim=True)) ** 2).sum(-1).argmax(-1, keepdim=True)
    min_dist = torch.full((b, n), float("inf"), dtype=xyz.dtype, device=xyz.device)
    d = torch.empty_like(min_dist)
    tmp = torch.empty_like(min_dist)
    for i in range(n_samples):
        idx[:, i : i + 1] = farthest
        centre = torch.gather(planes, 2, farthest.expand(3, b, 1))
        torch.sub(planes[0], centre[0], out=d).square_()
        for axis in (1, 2):
            d.add_(torch.sub(planes[axis], centre[axis], out=tmp).square_())
        torch.minimum(min_dist, d, out=min_dist)
        farthest = min_dist.argmax(-1, keepdim=True)
    return idx


def group_knn_in_radius(
    centres: torch.Tensor, xyz: torch.Tensor, radius: float, k: int
) -> torch.Tensor:
    """Neighbour indices ``(B, S, k)`` into ``xyz (B, N, 3)`` for ``centres (B, S, 3)``.

    The ``k`` nearest points; those farther than ``radius`` are replaced by the nearest one
    (the centre itself when it is a point of ``xyz``), which max pooling then ignores.
    """
    k = min(k, xyz.shape[1])
    d, idx = torch.topk(square_distance(centres, xyz), k, dim=-1, largest=False, sorted=True)
    return torch.where(d > radius * radius, idx[..., :1], idx)


def three_nn_weights(fine: torch.Tensor, coarse: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Indices and inverse-squared-distance weights ``(B, M, k)``, ``k = min(3, S)``.

    For each of the ``fine (B, M, 3)`` points, its nearest ``coarse (B, S, 3)`` points.
    """
    k = min(3, coarse.shape[1])
    d, idx = torch.topk(square_distance(fine, coarse), k, dim=-1, largest=False, sorted=True)
    w = 1.0 / d.clamp_min(1e-10)
    return idx, w / w.sum(-1, keepdim=True)


def batched_gather(x: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """``x (B, N, C)`` at ``idx (B, *S)`` -> ``(B, *S, C)``."""
    b, n, c = x.shape
    offset = (torch.arange(b, device=idx.device) * n).view(b, *([1] * (idx.dim() - 1)))
    flat = (idx + offset).reshape(-1)
    return x.reshape(b * n, c).index_select(0, flat).view(*idx.shape, c)


class Geometry(NamedTuple):
    """Everything PointNet++ needs that depends on positions only.

    ``xyz[l]``: positions of level ``l`` (level 0 = input, ``(B, N, 3)``; level ``l`` =
    ``(B, S_l, 3)``); ``centres[l]``: indices ``(B, S_{l+1})`` of level ``l+1`` in level
    ``l``; ``groups[l]``: neighbour indices ``(B, S_{l+1}, k)`` into level ``l``;
    ``interp[l]``: 3-NN indices and weights ``(B, S_l, 3)`` from level ``l+1`` to ``l``;
    ``dense[l]``: the same weights as a dense ``(B, S_l, S_{l+1})`` matrix, so that
    interpolating is one batched matrix product (and its backward another), not a gather,
    a weighted sum and a scatter.
    """

    xyz: list[torch.Tensor]
    centres: list[torch.Tensor]
    groups: list[torch.Tensor]
    interp: list[tuple[torch.Tensor, torch.Tensor]]
    dense: list[torch.Tensor]


def dense_interpolation(idx: torch.Tensor, w: torch.Tensor, n_coarse: int) -> torch.Tensor:
    """Weights ``(B, M, k)`` at indices ``idx (B, M, k)`` as a ``(B, M, n_coarse)`` matrix."""
    out = w.new_zeros(*idx.shape[:2], n_coarse)
    return out.scatter_add_(2, idx, w)


class _MaxPool(torch.autograd.Function):
    """Max over one dimension: ``amax`` forward, mask backward.

    ``Tensor.max(dim)`` also returns indices and takes a slow strided path on CPU (about
    15x ``amax`` on the SA level's ``(B, S, k, C)`` tensors); ``amax``'s own backward
    divides by the number of ties, which costs two more full passes. Ties get the full
    gradient each here, a valid subgradient scaled by the tie count; ties between
    positive ReLU outputs only come from padded (repeated) neighbours.
    """

    @staticmethod
    def forward(  # type: ignore[override]
        ctx: torch.autograd.function.FunctionCtx, h: torch.Tensor, dim: int
    ) -> torch.Tensor:
        y = h.amax(dim)
        ctx.save_for_backward(h, y)
        ctx.dim = dim  # type: ignore[attr-defined]
        return y

    @staticmethod
    def backward(  # type: ignore[override]
        ctx: torch.autograd.function.FunctionCtx, grad: torch.Tensor
    ) -> tuple[torch.Tensor, None]:
        h, y = ctx.saved_tensors  # type: ignore[attr-defined]
        dim = ctx.dim  # type: ignore[attr-defined]
        # where() writes the result in one pass; a bool-mask product would first copy the
        # mask to floats.
        return torch.where(h == y.unsqueeze(dim), grad.unsqueeze(dim), 0.0), None


def max_pool(h: torch.Tensor, dim: int) -> torch.Tensor:
    """``h.max(dim).values``, fast on CPU (see :class:`_MaxPool`)."""
    if torch.is_grad_enabled() and h.requires_grad:
        return _MaxPool.apply(h, dim)
    return h.amax(dim)


class SetAbstraction(nn.Module):
    """Shared MLP over ``(neighbour feature, neighbour - centre)`` pairs, max-pooled.

    The first linear layer is split as ``W [f_j, p_j - p_c] = (W_f f_j + W_p p_j) - W_p p_c``
    so that it runs once per input point instead of once per (centre, neighbour) pair.
    """

    def __init__(self, in_dim: int, widths: tuple[int, ...]) -> None:
        super().__init__()
        self.first = nn.Linear(in_dim + 3, widths[0])
        self.rest = mlp(list(widths), activate_last=True)

    def forward(
        self, feats: torch.Tensor, xyz: torch.Tensor, centres: torch.Tensor, groups: torch.Tensor
    ) -> torch.Tensor:
        """``feats (B, N, C)``, ``xyz (B, N, 3)``, ``centres (B, S)``, ``groups (B, S, k)``
        -> ``(B, S, widths[-1])``."""
        w_pos = self.first.weight[:, -3:]
        pos_term = xyz @ w_pos.T
        per_point = nn.functional.linear(feats, self.first.weight[:, :-3], self.first.bias)
        h = (
            batched_gather(per_point + pos_term, groups)
            - batched_gather(pos_term, centres)[:, :, None]
        )
        return max_pool(self.rest(h.relu_()), 2)


class GlobalAbstraction(nn.Module):
    """Shared MLP over ``(feature, position)`` of every point, max-pooled to one vector."""

    def __init__(self, in_dim: int, widths: tuple[int, ...]) -> None:
        super().__init__()
        self.mlp = mlp([in_dim + 3, *widths], activate_last=True)

    def forward(self, feats: torch.Tensor, xyz: torch.Tensor) -> torch.Tensor:
        """``(B, S, C)``, ``(B, S, 3)`` -> ``(B, 1, widths[-1])``."""
        return max_pool(self.mlp(torch.cat([feats, xyz], dim=-1)), 1).unsqueeze(1)


class FeaturePropagation(nn.Module):
    """Interpolated coarse features concatenated with the skip features, then an MLP.

    The first linear layer is split as ``W [up, skip] = W_c interp(coarse) + W_s skip``
    and ``W_c`` is applied before interpolating (interpolation weights sum to 1, so the
    two commute): the product runs on the coarse points, and the concatenated
    ``(B, M, C + C_s)`` tensor (a broadcast copy for the global level) is never built.
    """

    def __init__(self, coarse_dim: int, skip_dim: int, widths: tuple[int, ...]) -> None:
        super().__init__()
        self.coarse_dim = coarse_dim
        self.first = nn.Linear(coarse_dim + skip_dim, widths[0])
        self.rest = mlp(list(widths), activate_last=True)

    def forward(
        self,
        coarse: torch.Tensor,
        skip: torch.Tensor,
        interp: torch.Tensor | None,
    ) -> torch.Tensor:
        """``coarse (B, S, C)``, ``skip (B, M, C_s)`` -> ``(B, M, widths[-1])``.

        ``interp``: dense interpolation weights ``(B, M, S)``; ``None`` broadcasts a
        single coarse feature (the global level).
        """
        c = self.coarse_dim
        up = coarse @ self.first.weight[:, :c].T
        if interp is not None:
            up = torch.bmm(interp, up)
        h = nn.functional.linear(skip, self.first.weight[:, c:], self.first.bias) + up
        return self.rest(h.relu_())


Query = slice | torch.Tensor | None


class PointNet2(nn.Module):
    """PointNet++ segmentation: ``xyz (B, N, 3)``, ``feats (B, N, C)`` -> ``(B, M, out_dim)``.

    ``M`` is ``N``, or the number of query points (see :meth:`forward`).
    """

    def __init__(self, in_dim: int, config: PointNet2Config) -> None:
        super().__init__()
        self.config = config
        self.in_dim = in_dim
        self.sa = nn.ModuleList()
        dims = [in_dim]
        for level in config.sa:
            self.sa.append(SetAbstraction(dims[-1], level.mlp))
            dims.append(level.mlp[-1])
        self.global_sa = (
            GlobalAbstraction(dims[-1], config.global_mlp) if config.global_mlp else None
        )
        coarse = config.global_mlp[-1] if config.global_mlp else dims[-1]
        skips = dims[::-1] if config.global_mlp else dims[-2::-1]
        self.fp = nn.ModuleList()
        for skip, widths in zip(skips, config.fp, strict=True):
            self.fp.append(FeaturePropagation(coarse, skip, widths))
            coarse = widths[-1]

    @property
    def out_dim(self) -> int:
        return self.config.out_dim

    def plan(self, xyz: torch.Tensor) -> Geometry:
        """Sampling, grouping and interpolation indices for ``xyz (B, N, 3)``."""
        return plan_geometry(xyz, self.config)

    def forward(
        self,
        xyz: torch.Tensor,
        feats: torch.Tensor,
        geometry: Geometry | None = None,
        query: Query = None,
    ) -> torch.Tensor:
        """Per-point features ``(B, M, out_dim)``.

        ``geometry``: from :meth:`plan` (computed here when ``None``); share it between
        networks that read the same ``xyz``. ``query``: the input points whose outputs are
        wanted: ``None`` (all, ``M = N``), a ``slice`` of point indices, or indices
        ``(B, M)``.
        """
        if feats.shape[-1] != self.in_dim:
            raise ValueError(f"expected {self.in_dim} input features, got {feats.shape[-1]}")
        g = geometry if geometry is not None else self.plan(xyz)
        levels = [feats]
        for i, sa in enumerate(self.sa):
            levels.append(sa(levels[-1], g.xyz[i], g.centres[i], g.groups[i]))
        top = len(levels) - 1
        if self.global_sa is not None:
            coarse = self.global_sa(levels[top], g.xyz[top])
            targets = range(top, -1, -1)
        else:
            coarse = levels[top]
            targets = range(top - 1, -1, -1)
        for fp, level in zip(self.fp, targets, strict=True):
            # interp[l] maps level l+1 to level l; the global feature is broadcast instead.
            interp = None if level == top else g.dense[level]
            skip = levels[level]
            if level == 0 and query is not None:
                skip = _select(skip, query)
                interp = None if interp is None else _select(interp, query)
            coarse = fp(coarse, skip, interp)
        return coarse


def _select(x: torch.Tensor, query: slice | torch.Tensor) -> torch.Tensor:
    """Rows of ``x (B, N, ...)`` at ``query`` (a slice or indices ``(B, M)``)."""
    if isinstance(query, slice):
        return x[:, query]
    if x.dim() == 2:
        return torch.gather(x, 1, query)
    b, n = x.shape[:2]
    flat = x.reshape(b, n, -1)
    out = batched_gather(flat, query)
    return out.view(b, query.shape[1], *x.shape[2:])


def _dense_levels(
    interp: list[tuple[torch.Tensor, torch.Tensor]], levels: list[torch.Tensor]
) -> list[torch.Tensor]:
    """Dense interpolation matrices from level ``l+1`` (``levels[l+1]``) to level ``l``."""
    return [
        dense_interpolation(i, w, coarse.shape[1])
        for (i, w), coarse in zip(interp, levels[1:], strict=True)
    ]


def level_quota(sizes: tuple[int, ...], n_centres: int, share: float) -> tuple[int, ...]:
    """Centres per part of a scene of parts ``sizes``: ``share`` of ``n_centres`` on part
    0 (at least one, at most its size), the rest on the other parts in proportion to
    their sizes."""
    first = min(sizes[0], max(1, round(share * n_centres)))
    rest, others = n_centres - first, sizes[1:]
    quota = [first]
    for i, n in enumerate(others):
        last = i == len(others) - 1
        quota.append(rest - sum(quota[1:]) if last else round(rest * n / sum(others)))
    return tuple(quota)


def _quota_sample(
    xyz: torch.Tensor, sizes: tuple[int, ...], quota: tuple[int, ...]
) -> torch.Tensor:
    """Farthest point sampling within each part of ``xyz``, ``quota[k]`` centres in part k."""
    out, start = [], 0
    for n, q in zip(sizes, quota, strict=True):
        if q > 0:
            out.append(farthest_point_sample(xyz[:, start : start + n], q) + start)
        start += n
    return torch.cat(out, dim=1)


def plan_geometry(
    xyz: torch.Tensor,
    config: PointNet2Config,
    parts: tuple[tuple[int, ...], float] | None = None,
) -> Geometry:
    """See :class:`Geometry`; ``xyz (B, N, 3)``. No gradients flow through indices.

    ``parts = (sizes, share)``: the scene is the concatenation of parts of ``sizes``
    points, and every level draws ``share`` of its centres from part 0 and the rest from
    the others (:func:`level_quota`), each part by its own farthest point sampling,
    instead of sampling the whole scene at once (which spreads centres by spatial extent).
    """
    with torch.no_grad():
        levels, centres, groups, interp = [xyz], [], [], []
        sizes = None if parts is None else tuple(parts[0])
        for level in config.sa:
            pts = levels[-1]
            n = max(1, round(level.ratio * pts.shape[1]))
            if sizes is None:
                c = farthest_point_sample(pts, n)
            else:
                quota = level_quota(sizes, n, parts[1])
                c = _quota_sample(pts, sizes, quota)
                sizes = quota
            c_xyz = batched_gather(pts, c)
            centres.append(c)
            groups.append(group_knn_in_radius(c_xyz, pts, level.radius, level.k))
            interp.append(three_nn_weights(pts, c_xyz))
            levels.append(c_xyz)
        dense = _dense_levels(interp, levels)
    return Geometry(xyz=levels, centres=centres, groups=groups, interp=interp, dense=dense)


def geometry_indices(geometry: Geometry) -> dict[str, torch.Tensor]:
    """The integer part of a :class:`Geometry`, by name (what a replay buffer stores)."""
    out: dict[str, torch.Tensor] = {}
    for level, (c, grp, (idx, _)) in enumerate(
        zip(geometry.centres, geometry.groups, geometry.interp, strict=True)
    ):
        out[f"centres_{level}"] = c
        out[f"groups_{level}"] = grp
        out[f"interp_{level}"] = idx
    return out


def geometry_index_shapes(n_points: int, config: PointNet2Config) -> dict[str, tuple[int, ...]]:
    """Per-cloud shapes of :func:`geometry_indices` for clouds of ``n_points`` points."""
    shapes: dict[str, tuple[int, ...]] = {}
    n = n_points
    for level, sa in enumerate(config.sa):
        s = max(1, round(sa.ratio * n))
        shapes[f"centres_{level}"] = (s,)
        shapes[f"groups_{level}"] = (s, min(sa.k, n))
        shapes[f"interp_{level}"] = (n, min(3, s))
        n = s
    return shapes


def geometry_from_indices(xyz: torch.Tensor, indices: dict[str, torch.Tensor]) -> Geometry:
    """Rebuild a :class:`Geometry` of ``xyz (B, N, 3)`` from :func:`geometry_indices`.

    Positions and interpolation weights are recomputed (cheap gathers), so only integers
    need storing.
    """
    with torch.no_grad():
        levels, centres, groups, interp = [xyz], [], [], []
        level = 0
        while f"centres_{level}" in indices:
            c = indices[f"centres_{level}"].long()
            coarse = batched_gather(levels[-1], c)
            idx = indices[f"interp_{level}"].long()
            d = ((levels[-1].unsqueeze(2) - batched_gather(coarse, idx)) ** 2).sum(-1)
            w = 1.0 / d.clamp_min(1e-10)
            centres.append(c)
            groups.append(indices[f"groups_{level}"].long())
            interp.append((idx, w / w.sum(-1, keepdim=True)))
            levels.append(coarse)
            level += 1
        dense = _dense_levels(interp, levels)
    return Geometry(xyz=levels, centres=centres, groups=groups, interp=interp, dense=dense)
