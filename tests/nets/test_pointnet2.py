"""PointNet++ backbone: shapes, permutation equivariance, gradients, FPS reference."""

import numpy as np
import pytest
import torch

from sadem.nets.pointnet2 import (
    BACKBONES,
    PointNet2,
    farthest_point_sample,
    geometry_from_indices,
    geometry_index_shapes,
    geometry_indices,
    group_knn_in_radius,
)


def brute_force_fps(xyz: np.ndarray, n: int) -> list[int]:
    """Textbook FPS over one cloud, starting from the point farthest from the centroid."""
    start = int(np.argmax(((xyz - xyz.mean(0)) ** 2).sum(1)))
    chosen = [start]
    for _ in range(n - 1):
        d = np.array([min(((p - xyz[c]) ** 2).sum() for c in chosen) for p in xyz])
        chosen.append(int(np.argmax(d)))
    return chosen


def scene(b: int = 2, n: int = 96, c: int = 9, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    return torch.rand(b, n, 3, generator=g) * 0.4, torch.randn(b, n, c, generator=g)


def test_fps_matches_brute_force():
    xyz, _ = scene(b=3, n=60)
    idx = farthest_point_sample(xyz, 12)
    for b in range(3):
        assert idx[b].tolist() == brute_force_fps(xyz[b].double().numpy(), 12)


def test_fps_rejects_bad_count():
    xyz, _ = scene()
    with pytest.raises(ValueError, match="n_samples"):
        farthest_point_sample(xyz, 0)


def test_grouping_stays_inside_radius():
    xyz, _ = scene(b=2, n=80)
    centres = xyz[:, :10]
    idx = group_knn_in_radius(centres, xyz, radius=0.1, k=8)
    members = torch.gather(xyz, 1, idx.reshape(2, -1, 1).expand(-1, -1, 3)).reshape(2, 10, 8, 3)
    dist = (members - centres[:, :, None]).norm(dim=-1)
    assert idx.shape == (2, 10, 8)
    assert (dist <= 0.1 + 1e-6).all()


@pytest.mark.parametrize("preset", sorted(BACKBONES))
def test_shapes_and_query(preset):
    net = PointNet2(9, BACKBONES[preset])
    xyz, feats = scene()
    out = net(xyz, feats)
    assert out.shape == (2, 96, BACKBONES[preset].out_dim)
    geometry = net.plan(xyz)
    sub = net(xyz, feats, geometry, query=slice(10, 40))
    torch.testing.assert_close(sub, out[:, 10:40], atol=1e-5, rtol=1e-4)
    index = torch.tensor([[3, 50], [95, 0]])
    picked = net(xyz, feats, geometry, query=index)
    torch.testing.assert_close(picked, torch.stack([out[0, [3, 50]], out[1, [95, 0]]]))


@pytest.mark.parametrize("preset", sorted(BACKBONES))
def test_outputs_follow_a_permutation(preset):
    torch.manual_seed(0)
    net = PointNet2(9, BACKBONES[preset])
    xyz, feats = scene()
    perm = torch.randperm(96)
    out = net(xyz, feats)
    out_perm = net(xyz[:, perm], feats[:, perm])
    torch.testing.assert_close(out_perm, out[:, perm], atol=1e-5, rtol=1e-4)


@pytest.mark.parametrize("preset", sorted(BACKBONES))
def test_gradients_reach_every_parameter(preset):
    torch.manual_seed(0)
    net = PointNet2(9, BACKBONES[preset])
    xyz, feats = scene()
    net(xyz, feats).square().mean().backward()
    for name, p in net.named_parameters():
        assert p.grad is not None and p.grad.abs().sum() > 0, name


def test_paper_size_is_close_to_hacman():
    n = sum(p.numel() for p in PointNet2(9, BACKBONES["paper"]).parameters())
    assert 1.2e6 < n < 1.6e6
    assert BACKBONES["paper"].out_dim == 128


def test_stored_indices_rebuild_the_same_outputs():
    net = PointNet2(9, BACKBONES["cpu"])
    xyz, feats = scene()
    g = net.plan(xyz)
    indices = geometry_indices(g)
    shapes = geometry_index_shapes(96, BACKBONES["cpu"])
    assert {k: tuple(v.shape[1:]) for k, v in indices.items()} == shapes
    rebuilt = geometry_from_indices(xyz, {k: v.to(torch.int16) for k, v in indices.items()})
    torch.testing.assert_close(net(xyz, feats, rebuilt), net(xyz, feats, g))
