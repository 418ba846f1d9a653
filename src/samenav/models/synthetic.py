"""Random but contract-valid policy inputs, for tests and benchmarks that run the policy without an environment.

``random_text`` / ``random_panorama`` build padded batches; ``nav_inputs_from_panorama`` assembles a
``NavInputs`` the way the graph memory does (local tokens = [stop] + panorama embeddings, map nodes = [stop] +
visited + frontier nodes, candidates linked to map nodes through ``local_to_global``), with random graph geometry.
"""

from __future__ import annotations

import torch
from torch import Tensor

from .inputs import NavInputs, PanoramaInputs, PanoramaState, TextInputs


def _generator(seed: int) -> torch.Generator:
    return torch.Generator().manual_seed(seed)


def _lengths(batch: int, low: int, high: int, g: torch.Generator) -> Tensor:
    return torch.randint(low, high + 1, (batch,), generator=g)


def _mask(lengths: Tensor, width: int) -> Tensor:
    return torch.arange(width)[None, :] < lengths[:, None]


def random_text(batch: int, max_len: int = 40, vocab_size: int = 30522, num_tasks: int = 8, seed: int = 0,
                ) -> TextInputs:
    """[CLS] w1 ... [SEP] then padding (id 0), random lengths in [max_len // 2, max_len]."""
    g = _generator(seed)
    lengths = _lengths(batch, max(3, max_len // 2), max_len, g)
    ids = torch.randint(1000, vocab_size, (batch, max_len), generator=g)
    ids[:, 0] = 101
    ids[torch.arange(batch), lengths - 1] = 102
    mask = _mask(lengths, max_len)
    return TextInputs(ids=ids.masked_fill(~mask, 0), mask=mask,
                      task_ids=torch.randint(0, num_tasks, (batch,), generator=g))


def random_panorama(batch: int, img_dim: int = 512, num_views: int = 36, num_objects: int = 0,
                    obj_dim: int | None = None, angle_dim: int = 4, seed: int = 0) -> PanoramaInputs:
    """36 views with 2–6 navigable candidates each; optionally up to ``num_objects`` objects (random counts)."""
    g = _generator(seed)
    view_mask = torch.ones(batch, num_views, dtype=torch.bool)
    cand_mask = torch.zeros(batch, num_views, dtype=torch.bool)
    for b in range(batch):
        n = int(torch.randint(2, 7, (1,), generator=g))
        cand_mask[b, torch.randperm(num_views, generator=g)[:n]] = True
    pano = PanoramaInputs(
        view_feats=torch.randn(batch, num_views, img_dim, generator=g),
        view_angles=torch.randn(batch, num_views, angle_dim, generator=g).tanh(),
        view_mask=view_mask,
        cand_mask=cand_mask,
    )
    if num_objects:
        pano.obj_feats = torch.randn(batch, num_objects, obj_dim or img_dim, generator=g)
        pano.obj_angles = torch.randn(batch, num_objects, angle_dim, generator=g).tanh()
        pano.obj_boxes = torch.rand(batch, num_objects, 3, generator=g)
        pano.obj_mask = _mask(_lengths(batch, 1, num_objects, g), num_objects)
    return pano


def nav_inputs_from_panorama(pano_in: PanoramaInputs, pano: PanoramaState, num_nodes: int = 12, seed: int = 0,
                             angle_dim: int = 4) -> NavInputs:
    """A plausible step: some visited nodes, each candidate view linked to a map node (some of them visited)."""
    g = _generator(seed)
    b, length, h = pano.embeds.shape
    v = pano.num_views
    lengths = _lengths(b, min(4, num_nodes), num_nodes, g)
    gmap_mask = _mask(lengths, num_nodes)
    gmap_visited = torch.zeros(b, num_nodes, dtype=torch.bool)
    local_to_global = torch.full((b, 1 + length), -1, dtype=torch.long)
    local_to_global[:, 0] = 0
    for i in range(b):
        n = int(lengths[i])
        n_visited = int(torch.randint(1, max(2, n // 2), (1,), generator=g))
        gmap_visited[i, 1 : 1 + n_visited] = True
        cands = pano_in.cand_mask[i].nonzero().squeeze(1)
        nodes = torch.randint(1, n, (len(cands),), generator=g)
        local_to_global[i, 1 + cands] = nodes
    mean_view = pano.embeds[:, :v].mean(dim=1, keepdim=True)
    gmap_embeds = (mean_view + 0.1 * torch.randn(b, num_nodes, h, generator=g)) * gmap_mask[..., None]
    gmap_embeds[:, 0] = 0.0
    step_ids = torch.where(gmap_visited, torch.randint(1, 15, (b, num_nodes), generator=g), 0)
    dists = torch.rand(b, num_nodes, num_nodes, generator=g) * 10
    dists = (dists + dists.transpose(1, 2)) / 2 * gmap_mask[:, :, None] * gmap_mask[:, None, :]
    local_mask = torch.cat([torch.ones(b, 1, dtype=torch.bool), pano.mask], dim=1)
    nav_mask = torch.cat([torch.ones(b, 1, dtype=torch.bool), pano_in.cand_mask,
                          torch.zeros(b, length - v, dtype=torch.bool)], dim=1)
    return NavInputs(
        gmap_embeds=gmap_embeds,
        gmap_step_ids=step_ids,
        gmap_pos_fts=torch.randn(b, num_nodes, angle_dim + 3, generator=g) * gmap_mask[..., None],
        gmap_pair_dists=dists,
        gmap_visited=gmap_visited,
        gmap_mask=gmap_mask,
        local_embeds=torch.cat([pano.embeds.new_zeros(b, 1, h), pano.embeds], dim=1),
        local_pos_fts=torch.randn(b, 1 + length, 2 * angle_dim + 6, generator=g),
        local_mask=local_mask,
        local_nav_mask=nav_mask,
        local_to_global=local_to_global,
        num_views=v,
    )


__all__ = ["nav_inputs_from_panorama", "random_panorama", "random_text"]
