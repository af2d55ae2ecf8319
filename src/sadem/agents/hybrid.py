"""Per-point actor and critic maps of the hybrid discrete-continuous agents (Sec. IV-A..C).

Observation contract
--------------------
An agent reads a ``gymnasium.spaces.Dict`` observation described by an
:class:`ObservationSpec`. The spec names, by observation key:

* one or more **clouds**, each a ``Box (N_k, 3)`` of positions (metres, one frame for all
  clouds) with optional per-point feature keys (``Box (N_k, C)`` or ``Box (N_k,)``) and a
  segment id (optionally plus an integer-valued ``Box (N_k,)`` label key, e.g. 0 = plane,
  1 = wall), one-hot encoded;
* which cloud holds the **selectable points** (the discrete part of the action), and
  optionally a ``Box (N_sel,)`` mask key (1 = selectable, 0 = not);
* **condition** keys fed to the critic only, broadcast to every point (``Discrete(n)``,
  one-hot encoded, or a flat ``Box``).

The clouds are concatenated into one scene cloud ``(B, N, 3)`` with per-point features
``(B, N, C)``; ``C`` is the total width of all feature keys plus the number of segments
(a cloud's columns for keys it lacks are zero). The action is a ``Box (1 + P,)``:
``a[0]`` the index of the chosen point in the selectable cloud, ``a[1:]`` its ``P``
continuous parameters. :data:`LOW_LEVEL_SPEC` is the low-level agent's contract
(``sadem/Manipulate-v0``): the object cloud with goal flow and normals (selectable), the
environment cloud with plane/wall labels, conditioned on the action type. A high-level
agent uses the same maps with the plane subset of the environment cloud as selectable
points (a mask key) and ``P = 4``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import torch
from gymnasium import spaces
from torch import nn

from sadem.core.types import PLANE
from sadem.nets.heads import ActorHead, QHead
from sadem.nets.mief import ContextSpec, SceneContext
from sadem.nets.pointnet2 import BACKBONES, Geometry, PointNet2, PointNet2Config


@dataclass(frozen=True)
class CloudSpec:
    """One point cloud of the observation (see the module docstring)."""

    points: str
    features: tuple[str, ...] = ()
    segment: int = 0
    label: str | None = None


@dataclass(frozen=True)
class FrameSpec:
    """The frame the networks see the clouds in (the env's observations stay in world
    metres).

    Positions are re-expressed relative to the centroid of cloud ``centre_cloud`` (the
    object; ``None``: of all clouds together) and divided by ``scale`` (metres per
    network unit; ``None``: each scene's largest absolute coordinate after centring, so
    that it fits the [-1, 1] cube, HACman's normalisation); ``displacements`` (e.g. the
    goal flow) are divided by the same scale. ``crop[k] > 0`` keeps only the
    ``crop[k]`` points of cloud ``k`` nearest that centroid, so that the backbone spends
    its centres near the object rather than across the whole bin. ``first_cloud_share``:
    that share of the backbone's centres at every level is drawn from the first cloud
    (the object) and the rest from the others, instead of by farthest-point sampling over the
    whole scene, which spreads them by spatial extent and leaves a compact object a
    handful. The backbone's radii are in network units.
    """

    centre_cloud: int | None = 0
    scale: float | None = 0.1
    crop: tuple[int, ...] = ()
    displacements: tuple[str, ...] = ("goal_flow",)
    first_cloud_share: float | None = None

    def __post_init__(self) -> None:
        if self.first_cloud_share is not None and not 0.0 < self.first_cloud_share <= 1.0:
            raise ValueError(
                f"FrameSpec.first_cloud_share must be in (0, 1], got {self.first_cloud_share}"
            )
        if self.scale is not None and not self.scale > 0.0:
            raise ValueError(f"FrameSpec.scale must be > 0, got {self.scale}")
        if any(k < 0 for k in self.crop):
            raise ValueError(f"FrameSpec.crop sizes must be >= 0, got {self.crop}")


@dataclass(frozen=True)
class ObservationSpec:
    """Which observation keys an agent reads, and how (see the module docstring).

    ``frame``: ``None`` feeds the world-frame positions as observed; a
    :class:`FrameSpec` re-expresses them around the object first. ``select_label``: only
    the selectable cloud's points with this label may be chosen (e.g. the plane points
    of the environment cloud for the high-level agent). ``context``: MI-EF's scene-level
    branches (:class:`~sadem.nets.mief.ContextSpec`), encoded by each map and appended
    to the conditions.
    """

    clouds: tuple[CloudSpec, ...]
    selectable: int = 0
    select_mask: str | None = None
    conditions: tuple[str, ...] = ()
    n_segments: int = 1
    frame: FrameSpec | None = None
    select_label: float | None = None
    context: ContextSpec | None = None

    def crop_size(self, cloud: int, n: int) -> int:
        """How many of the ``n`` points of cloud ``cloud`` the networks see."""
        crop = self.frame.crop if self.frame is not None else ()
        k = crop[cloud] if cloud < len(crop) else 0
        return min(k, n) if k > 0 else n

    @classmethod
    def from_dict(cls, data: dict) -> ObservationSpec:
        """Inverse of ``dataclasses.asdict`` (JSON turns tuples into lists)."""
        return cls(
            clouds=tuple(
                CloudSpec(
                    points=c["points"],
                    features=tuple(c.get("features", ())),
                    segment=int(c.get("segment", 0)),
                    label=c.get("label"),
                )
                for c in data["clouds"]
            ),
            selectable=int(data.get("selectable", 0)),
            select_mask=data.get("select_mask"),
            conditions=tuple(data.get("conditions", ())),
            n_segments=int(data.get("n_segments", 1)),
            frame=_frame_from_dict(data.get("frame")),
            select_label=data.get("select_label"),
            context=ContextSpec.from_dict(data.get("context")),
        )


def _frame_from_dict(data: dict | None) -> FrameSpec | None:
    if data is None:
        return None
    return FrameSpec(
        centre_cloud=data.get("centre_cloud", 0),
        scale=data.get("scale", 0.1),
        crop=tuple(int(k) for k in data.get("crop", ())),
        displacements=tuple(data.get("displacements", ())),
        first_cloud_share=data.get("first_cloud_share"),
    )


LOW_LEVEL_SPEC = ObservationSpec(
    clouds=(
        CloudSpec("object_points", ("goal_flow", "object_normals"), segment=0),
        CloudSpec("env_points", (), segment=1, label="env_labels"),
    ),
    selectable=0,
    conditions=("action_type",),
    n_segments=3,
)

HIGH_LEVEL_SPEC = ObservationSpec(
    clouds=(CloudSpec("env_points", (), segment=0, label="env_labels"),),
    selectable=0,
    select_label=PLANE,
    conditions=(),
    n_segments=2,
    context=ContextSpec(),
)
"""The high-level agent's contract (``sadem/Decide-v0``): the environment cloud with its
plane / wall labels, per point (only plane points may be chosen as the target position),
and MI-EF's grasp-region and tactile branches (:mod:`sadem.nets.mief`)."""

HIGH_LEVEL_OBJECT_SPEC = ObservationSpec(
    clouds=(
        CloudSpec("env_points", (), segment=0, label="env_labels"),
        CloudSpec("grasp_points", (), segment=2, label="grasp_labels"),
    ),
    selectable=0,
    select_label=PLANE,
    conditions=(),
    n_segments=4,
    frame=FrameSpec(centre_cloud=1, scale=1.0, crop=(0, 64), displacements=()),
    context=ContextSpec(),
)
"""The high-level contract in the object's frame: as :data:`HIGH_LEVEL_SPEC`, and the
environment cloud's per-point backbone also sees the 64 grasp-prior points nearest the
object's centre (segments 2 non-graspable, 3 graspable), all positions relative to that
centre (metres). A plane point's feature then says where it lies from the object (the
suggested poses of Eq. 6 are the object's own place for a poke and the nearest panel for
a flip), which the world frame leaves to the critic to work out from the scene context."""

HACMAN_SPEC = ObservationSpec(
    clouds=(
        CloudSpec("object_points", ("goal_flow",), segment=0),
        CloudSpec("env_points", (), segment=1),
    ),
    selectable=0,
    conditions=(),
    n_segments=2,
    frame=FrameSpec(centre_cloud=None, scale=None, displacements=()),
)
"""HACman's observation (Zhou et al. 2023, code ``HACMan-2023/HACMan``): the object cloud
with its goal flow in metres and an object / background mask, the background without
labels, no action type and no stiffness; the whole scene centred on its mean and scaled
into the [-1, 1] cube (``hacman/networks/pointnet2.py``, ``normalize_pos``)."""

OBJECT_FRAME = FrameSpec(centre_cloud=0, scale=0.1, crop=(0, 64), first_cloud_share=0.75)
"""The low-level agent's object-centric frame: the object's centroid at the origin,
decimetres as units (the object spans about 1-2 units, a 2 cm stride 0.2), and the 64
environment points nearest the object (of 128: the floor and panel within about
12 cm), three quarters of the backbone's centres on the object."""


def geometry_parts(layout: CloudLayout) -> tuple[tuple[int, ...], float] | None:
    """The ``parts`` argument of :func:`~sadem.nets.pointnet2.plan_geometry` for
    ``layout``'s frame (``None``: sample the whole scene)."""
    frame = layout.spec.frame
    if frame is None or frame.first_cloud_share is None:
        return None
    return layout.cloud_sizes, frame.first_cloud_share


@dataclass(frozen=True)
class CloudLayout:
    """Sizes and column offsets of the scene an :class:`ObservationSpec` builds."""

    spec: ObservationSpec
    cloud_sizes: tuple[int, ...]
    feature_columns: dict[str, tuple[int, int]] = field(default_factory=dict)
    feature_dim: int = 0
    cond_dims: tuple[int, ...] = ()

    @property
    def n_points(self) -> int:
        return sum(self.cloud_sizes)

    @property
    def selectable(self) -> slice:
        start = sum(self.cloud_sizes[: self.spec.selectable])
        return slice(start, start + self.cloud_sizes[self.spec.selectable])

    @property
    def n_selectable(self) -> int:
        return self.cloud_sizes[self.spec.selectable]

    @property
    def in_dim(self) -> int:
        return self.feature_dim + self.spec.n_segments

    @property
    def cond_dim(self) -> int:
        return sum(self.cond_dims)


def cloud_layout(spec: ObservationSpec, space: spaces.Space) -> CloudLayout:
    """Check ``space`` against ``spec`` and compute the scene layout.

    Raises ``ValueError`` naming the missing key or the bad shape.
    """
    if not isinstance(space, spaces.Dict):
        raise ValueError(f"the observation space must be a gymnasium.spaces.Dict, got {space}")

    def box(key: str) -> spaces.Box:
        if key not in space.spaces:
            raise ValueError(f"observation key {key!r} missing; the space has {list(space.spaces)}")
        sub = space.spaces[key]
        if not isinstance(sub, spaces.Box):
            raise ValueError(f"observation key {key!r} must be a Box, got {sub}")
        return sub

    sizes, columns, width = [], {}, 0
    for cloud in spec.clouds:
        pts = box(cloud.points)
        if len(pts.shape) != 2 or pts.shape[1] != 3:
            raise ValueError(f"{cloud.points!r} must have shape (N, 3), got {pts.shape}")
        n = pts.shape[0]
        sizes.append(n)
        for key in (*cloud.features, *([cloud.label] if cloud.label else [])):
            sub = box(key)
            if sub.shape[0] != n or len(sub.shape) > 2:
                raise ValueError(f"{key!r} must have shape ({n},) or ({n}, C), got {sub.shape}")
        for key in cloud.features:
            if key not in columns:
                c = 1 if len(space.spaces[key].shape) == 1 else space.spaces[key].shape[1]
                columns[key] = (width, width + c)
                width += c
    if not 0 <= spec.selectable < len(spec.clouds):
        raise ValueError(f"selectable cloud index {spec.selectable} out of range")
    if spec.select_mask is not None and box(spec.select_mask).shape != (sizes[spec.selectable],):
        raise ValueError(f"{spec.select_mask!r} must have shape ({sizes[spec.selectable]},)")
    cond_dims = []
    for key in spec.conditions:
        if key not in space.spaces:
            raise ValueError(f"observation key {key!r} missing; the space has {list(space.spaces)}")
        sub = space.spaces[key]
        if isinstance(sub, spaces.Discrete):
            cond_dims.append(int(sub.n))
        elif isinstance(sub, spaces.Box):
            cond_dims.append(int(torch.Size(sub.shape).numel()))
        else:
            raise ValueError(f"condition key {key!r} must be Discrete or Box, got {sub}")
    centre = None if spec.frame is None else spec.frame.centre_cloud
    if centre is not None and not 0 <= centre < len(spec.clouds):
        raise ValueError(f"frame centre cloud {spec.frame.centre_cloud} out of range")
    if spec.crop_size(spec.selectable, sizes[spec.selectable]) != sizes[spec.selectable]:
        raise ValueError("the selectable cloud cannot be cropped: its indices are the action")
    seen = tuple(spec.crop_size(i, n) for i, n in enumerate(sizes))
    return CloudLayout(spec, seen, columns, width, tuple(cond_dims))


class CloudBatch(NamedTuple):
    """A batch of scene clouds ready for the maps.

    ``xyz (B, N, 3)``, ``feats (B, N, C)``, ``cond (B, D)``, ``mask (B, M)`` bool over the
    selectable points or ``None`` (all selectable), ``geometry`` for the backbones.
    """

    xyz: torch.Tensor
    feats: torch.Tensor
    cond: torch.Tensor
    mask: torch.Tensor | None
    geometry: Geometry
    context: dict[str, torch.Tensor]
    """The raw observation tensors of the spec's context keys (empty without one)."""


class _Cloud(NamedTuple):
    xyz: torch.Tensor
    """``(B, n, 3)`` positions in the networks' frame."""
    rows: torch.Tensor | None
    """``(B, n)`` rows of the observed cloud kept by the crop, or ``None`` (all)."""


def _frame_clouds(
    obs: dict[str, torch.Tensor], layout: CloudLayout
) -> tuple[list[_Cloud], torch.Tensor | float]:
    """Each cloud's positions in the networks' frame, after the crop, and the metres per
    network unit (a float, or ``(B, 1, 1)``)."""
    spec, frame = layout.spec, layout.spec.frame
    raw = [obs[c.points].float() for c in spec.clouds]
    if frame is None:
        return [_Cloud(xyz, None) for xyz in raw], 1.0
    centred_on = torch.cat(raw, dim=1) if frame.centre_cloud is None else raw[frame.centre_cloud]
    centre = centred_on.mean(dim=1, keepdim=True)  # (B, 1, 3)
    kept = []
    for xyz, n in zip(raw, layout.cloud_sizes, strict=True):
        rows = None
        if n < xyz.shape[1]:
            distance = ((xyz - centre) ** 2).sum(-1)
            rows = distance.topk(n, dim=1, largest=False, sorted=True).indices
            xyz = torch.gather(xyz, 1, rows.unsqueeze(-1).expand(-1, -1, 3))
        kept.append(_Cloud(xyz - centre, rows))
    scale = _frame_scale(frame, [c.xyz for c in kept])
    return [_Cloud(c.xyz / scale, c.rows) for c in kept], scale


def _frame_scale(frame: FrameSpec, centred: list[torch.Tensor]) -> torch.Tensor | float:
    """Metres per network unit: fixed, or (``scale=None``) each scene's largest absolute
    coordinate ``(B, 1, 1)``, a hair above so the cloud lies strictly inside the cube."""
    if frame.scale is not None:
        return frame.scale
    extent = torch.cat(centred, dim=1).abs().amax(dim=(1, 2), keepdim=True)
    return extent.clamp_min(1e-6) / 0.999999


def _rows(value: torch.Tensor, rows: torch.Tensor | None) -> torch.Tensor:
    """``value (B, N, ...)`` at the kept ``rows (B, n)``."""
    if rows is None:
        return value
    index = rows.reshape(*rows.shape, *([1] * (value.dim() - 2))).expand(-1, -1, *value.shape[2:])
    return torch.gather(value, 1, index)


def cloud_xyz(obs: dict[str, torch.Tensor], layout: CloudLayout) -> torch.Tensor:
    """The scene positions ``(B, N, 3)`` the networks see: the clouds of ``obs``
    concatenated (in the spec's frame, after its crop)."""
    return torch.cat([c.xyz for c in _frame_clouds(obs, layout)[0]], dim=1)


def build_batch(
    obs: dict[str, torch.Tensor], layout: CloudLayout, geometry: Geometry
) -> CloudBatch:
    """Assemble a :class:`CloudBatch` from a batch of observations (tensors, batch first)."""
    spec = layout.spec
    clouds, scale = _frame_clouds(obs, layout)
    xyz = torch.cat([c.xyz for c in clouds], dim=1)
    scaled = set(spec.frame.displacements) if spec.frame is not None else set()
    b = xyz.shape[0]
    parts = []
    for cloud, framed, n in zip(spec.clouds, clouds, layout.cloud_sizes, strict=True):
        feats = xyz.new_zeros(b, n, layout.feature_dim)
        for key in cloud.features:
            lo, hi = layout.feature_columns[key]
            value = _rows(obs[key].float().reshape(b, -1, hi - lo), framed.rows)
            feats[:, :, lo:hi] = value / scale if key in scaled else value
        segment = torch.full((b, n), cloud.segment, dtype=torch.long, device=xyz.device)
        if cloud.label is not None:
            label = _rows(obs[cloud.label].reshape(b, -1).float(), framed.rows)
            segment = segment + label.round().long()
        onehot = nn.functional.one_hot(segment.clamp(0, spec.n_segments - 1), spec.n_segments)
        parts.append(torch.cat([feats, onehot.to(xyz.dtype)], dim=-1))
    conds = []
    for key, dim in zip(spec.conditions, layout.cond_dims, strict=True):
        value = obs[key]
        if value.dtype.is_floating_point and value.reshape(b, -1).shape[1] == dim:
            conds.append(value.reshape(b, dim).float())
        else:
            conds.append(nn.functional.one_hot(value.reshape(b, -1)[:, 0].long(), dim).float())
    cond = torch.cat(conds, dim=-1) if conds else xyz.new_zeros(b, 0)
    mask = None
    if spec.select_mask is not None:
        mask = obs[spec.select_mask].reshape(b, -1) > 0.5
    elif spec.select_label is not None:
        labels = obs[spec.clouds[spec.selectable].label].reshape(b, -1).float()
        mask = (labels - spec.select_label).abs() < 0.5
    context = {k: obs[k] for k in spec.context.keys} if spec.context is not None else {}
    return CloudBatch(xyz, torch.cat(parts, dim=1), cond, mask, geometry, context)


def _query(layout: CloudLayout, index: torch.Tensor | None) -> slice | torch.Tensor:
    """CloudBatch rows of all selectable points, or of selectable-point indices ``(B, M)``."""
    return layout.selectable if index is None else index + layout.selectable.start


class ActorMap(nn.Module):
    """Continuous parameters for every selectable point: the actor map of Fig. 4-5.

    ``forward(batch, index=None) -> (B, M, P)``; ``index (B, M)`` restricts the output to
    those selectable points.
    """

    def __init__(
        self,
        layout: CloudLayout,
        backbone: PointNet2Config,
        param_dim: int,
        hidden: tuple[int, ...],
        kind: str,
        conditioned: bool = False,
    ) -> None:
        super().__init__()
        self.layout = layout
        self.backbone = PointNet2(layout.in_dim, backbone)
        self.context = _context(layout, backbone)
        # MI-EF's fused feature reaches the actor's decoder too (Fig. 4).
        self.conditioned = conditioned or self.context is not None
        extra = _cond_dim(layout, self.context) if self.conditioned else 0
        self.head = ActorHead(self.backbone.out_dim + extra, param_dim, hidden, kind)

    def forward(self, batch: CloudBatch, index: torch.Tensor | None = None) -> torch.Tensor:
        f = self.backbone(batch.xyz, batch.feats, batch.geometry, _query(self.layout, index))
        if self.conditioned:
            cond = _condition(batch, self.context)
            f = torch.cat([f, cond[:, None, :].expand(-1, f.shape[1], -1)], dim=-1)
        return self.head(f)


class CriticMap(nn.Module):
    """Twin per-point critics on one backbone: the critic map of Fig. 4-5.

    The critic features of a point are concatenated with that point's parameters and the
    condition (the action type) and scored by each Q-network.
    """

    def __init__(
        self,
        layout: CloudLayout,
        backbone: PointNet2Config,
        param_dim: int,
        hidden: tuple[int, ...],
        n_critics: int = 2,
    ) -> None:
        super().__init__()
        self.layout = layout
        self.backbone = PointNet2(layout.in_dim, backbone)
        self.context = _context(layout, backbone)
        cond_dim = _cond_dim(layout, self.context)
        self.head = QHead(self.backbone.out_dim, param_dim, cond_dim, hidden, n_critics)

    def features(self, batch: CloudBatch, index: torch.Tensor | None = None) -> torch.Tensor:
        """Per-point critic features ``(B, M, F)`` (all selectable points, or ``index``)."""
        return self.backbone(batch.xyz, batch.feats, batch.geometry, _query(self.layout, index))

    def forward(
        self,
        batch: CloudBatch,
        params: torch.Tensor,
        index: torch.Tensor | None = None,
        features: torch.Tensor | None = None,
        n: int | None = None,
    ) -> torch.Tensor:
        """Q-values ``(n_critics, B, M)`` of ``params (B, M, P)`` at the same points."""
        f = self.features(batch, index) if features is None else features
        return self.head(f, params, _condition(batch, self.context), n)


def _context(layout: CloudLayout, backbone: PointNet2Config) -> SceneContext | None:
    """A map's own MI-EF scene branches (same structure as its backbone), if the spec has
    any."""
    spec = layout.spec.context
    return None if spec is None else SceneContext(spec, backbone)


def _cond_dim(layout: CloudLayout, context: SceneContext | None) -> int:
    return layout.cond_dim + (0 if context is None else context.out_dim)


def _condition(batch: CloudBatch, context: SceneContext | None) -> torch.Tensor:
    """The batch's conditions, followed by the scene context when the map has one."""
    if context is None:
        return batch.cond
    return torch.cat([batch.cond, context(batch.context)], dim=-1)


# The point-selection sharpness lambda of mu(p_i | s) = softmax(lambda q) (Eq. 3-4).
# Table 1 prints "temperature 0.1". Read literally as lambda, it makes
# the selection nearly uniform at the returns these tasks have (|q| ~ 1, differences
# ~ 0.1-1 between points); read as a temperature, as in HACman's code (q / 0.1), it is
# lambda = 10. On the synthetic task lambda = 10 learns more than twice as much in the
# same budget (see docs/history.md), so it is the default; the literal value
# stays available by name.
LAMBDA_TABLE1_LITERAL = 0.1
LAMBDA_INVERSE_TEMPERATURE = 10.0


def selection_logits(q: torch.Tensor, lam: float, mask: torch.Tensor | None) -> torch.Tensor:
    """``lam * q`` over ``(B, M)`` points, ``-inf`` where not selectable."""
    logits = lam * q
    return logits if mask is None else logits.masked_fill(~mask, float("-inf"))


def selection_probs(q: torch.Tensor, lam: float, mask: torch.Tensor | None) -> torch.Tensor:
    """mu(p_i | s) = softmax(lam * q) over the selectable points, ``(B, M)`` (Eq. 3)."""
    return torch.softmax(selection_logits(q, lam, mask), dim=-1)


def expected_q(q: torch.Tensor, lam: float, mask: torch.Tensor | None) -> torch.Tensor:
    """E_{p_i ~ mu}[q_i], ``(B,)``: the bootstrap value of Eq. 4."""
    p = selection_probs(q, lam, mask)
    return (p * q.masked_fill(p == 0, 0.0)).sum(-1)


def select_points(
    q: torch.Tensor,
    lam: float,
    mask: torch.Tensor | None,
    deterministic: bool,
    epsilon: float = 0.0,
    generator: torch.Generator | None = None,
) -> torch.Tensor:
    """Indices ``(B,)``: argmax of ``q (B, M)``, or a draw from softmax(lam q).

    With ``epsilon > 0`` a draw is replaced, with that probability, by a uniform draw over
    the selectable points.
    """
    logits = selection_logits(q, 1.0 if deterministic else lam, mask)
    if deterministic:
        return logits.argmax(-1)
    probs = torch.softmax(logits, dim=-1)
    if epsilon > 0:
        uniform = torch.ones_like(probs) if mask is None else mask.to(probs.dtype)
        uniform = uniform / uniform.sum(-1, keepdim=True)
        probs = (1 - epsilon) * probs + epsilon * uniform
    return torch.multinomial(probs, 1, generator=generator).squeeze(-1)


def resolve_backbone(backbone: str | dict | PointNet2Config) -> PointNet2Config:
    """A backbone by preset name (``"paper"``, ``"cpu"``), as a dict, or as a config."""
    if isinstance(backbone, PointNet2Config):
        return backbone
    if isinstance(backbone, dict):
        return PointNet2Config.from_dict(backbone)
    if backbone not in BACKBONES:
        raise ValueError(f"unknown backbone {backbone!r}; expected one of {sorted(BACKBONES)}")
    return BACKBONES[backbone]


def resolve_spec(spec: dict | ObservationSpec | None) -> ObservationSpec:
    """An observation contract from its dict (as saved with a model), as is, or the
    low-level agent's for ``None``."""
    if spec is None:
        return LOW_LEVEL_SPEC
    return spec if isinstance(spec, ObservationSpec) else ObservationSpec.from_dict(spec)
