"""DUET's per-episode topological map, kept for a whole batch in padded arrays.

Each element's map holds the viewpoints it has visited and the frontier viewpoints it has seen as navigable
candidates, in insertion order (node ``i`` of the map is ``node_vps[b][i]``, map token ``1 + i``; token 0 is
[stop]). Slots never move, so all per-node state lives in ``(B, capacity, ...)`` arrays and a step only touches
the nodes it adds or visits. The order of the map tokens does not matter to the policy (the map encoder has no
positional index), so insertion order replaces DUET's visited-then-unvisited listing.

Node embeddings stay torch tensors built out of place (``index_put`` on the previous step's tensor), so the
loss at a later step back-propagates into the panorama encodings of earlier steps, as in DUET.

Graph distances (pair distances and the ``graph_dist`` / ``steps`` position features):
- ``distances="map"`` (default, DUET's ``GraphMap``): shortest paths over the edges the agent has observed
  (visited node -> its candidates), maintained incrementally and exactly: when node k is first visited, all new
  edges touch k, so d'(x, y) = min(d(x, y), d'(x, k) + d'(k, y)), with d'(x, k) through one new edge.
  DUET's FloydGraph relaxes through k without first updating d(x, k) via the new edges, a slight
  overestimate on some revisit patterns; ``steps`` is the hop count of the chosen shortest path.
- ``distances="scan"``: distances on the full scan graph (``NavGraph.dist``), hops of its shortest paths; this
  leaks the layout of unexplored space to the policy, so it is an ablation switch only.
"""

from __future__ import annotations

import weakref
from collections.abc import Sequence
from typing import TYPE_CHECKING, Literal

import numpy as np
import torch
from torch import Tensor

from samenav.agent.batching import ObservationBatch, device_tensor
from samenav.models.inputs import NavInputs, PanoramaState, masked_mean
from samenav.models.policy import head_reads, read_sizes

if TYPE_CHECKING:
    from samenav.sim.graph import NavGraph

MAX_DIST = 30.0  # metres, DUET's normaliser of the distance position features
MAX_STEP = 10.0  # hops, DUET's normaliser of the step-count feature
STOP_POS_FTS = np.array([0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0], dtype=np.float32)  # sin/cos of zero angles, no distance

_SCAN_HOPS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def scan_hops(graph: NavGraph) -> np.ndarray:
    """Hop counts along the scan's shortest paths (its ``next_hop`` table), cached per graph."""
    hops = _SCAN_HOPS.get(graph)
    if hops is None:
        n = len(graph.viewpoints)
        src, dst = np.divmod(np.arange(n * n), n)
        cur = src.copy()
        hops = np.zeros(n * n, dtype=np.int64)
        moving = (cur != dst) & (graph.next_hop[src, dst] >= 0)
        while moving.any():  # at most N-1 vectorised hops
            idx = np.flatnonzero(moving)
            cur[idx] = graph.next_hop[cur[idx], dst[idx]]
            hops[idx] += 1
            moving[idx] = cur[idx] != dst[idx]
        hops = hops.reshape(n, n)
        _SCAN_HOPS[graph] = hops
    return hops


class GraphMemory:
    """Topological maps of a batch of episodes (visited + frontier viewpoints), padded for the policy."""

    def __init__(
        self,
        graphs: Sequence[NavGraph],
        *,
        distances: Literal["map", "scan"] = "map",
        visited_embeds: Literal["views", "panorama"] = "views",
        capacity: int = 32,
    ) -> None:
        """``graphs[b]`` is the scan graph of element b; ``visited_embeds="panorama"`` also averages the object
        tokens into a visited node's embedding, as DUET's REVERIE/SOON agents do."""
        if distances not in ("map", "scan"):
            raise ValueError(f"distances must be 'map' or 'scan', got {distances!r}")
        if visited_embeds not in ("views", "panorama"):
            raise ValueError(f"visited_embeds must be 'views' or 'panorama', got {visited_embeds!r}")
        self.graphs = list(graphs)
        self.distances = distances
        self.visited_embeds = visited_embeds
        b = len(self.graphs)
        self.node_vps: list[list[str]] = [[] for _ in range(b)]
        self.node_slot: list[dict[str, int]] = [{} for _ in range(b)]
        self.num_nodes = np.zeros(b, dtype=np.int64)
        self.cur = np.zeros(b, dtype=np.int64)  # slot of the current node
        self.t = 0  # navigation steps seen so far; step ids are 1-based like DUET's
        self._cap = 0
        self._alloc(max(1, capacity))
        self._sums: Tensor | None = None  # (B, cap, H) embedding sums; mean = sums / counts
        self._hops_cache = [scan_hops(g) for g in self.graphs] if distances == "scan" else None

    # -- storage -------------------------------------------------------------------------------------------
    def _alloc(self, cap: int) -> None:
        """Grow every per-node array to ``cap`` slots (amortised doubling)."""
        b, old = len(self.graphs), self._cap

        def grow(a: np.ndarray | None, fill: float, shape: tuple[int, ...], dtype: type) -> np.ndarray:
            out = np.full(shape, fill, dtype=dtype)
            if a is not None:
                out[tuple(slice(0, s) for s in a.shape)] = a
            return out

        def get(name: str) -> np.ndarray | None:
            return getattr(self, name, None) if old else None

        self.scan_index = grow(get("scan_index"), 0, (b, cap), np.int64)
        self.positions = grow(get("positions"), 0.0, (b, cap, 3), np.float64)
        self.visited = grow(get("visited"), False, (b, cap), bool)
        self.step_ids = grow(get("step_ids"), 0, (b, cap), np.int64)
        self.stop_probs = grow(get("stop_probs"), -np.inf, (b, cap), np.float64)
        self._counts = grow(get("_counts"), 0.0, (b, cap), np.float32)
        dist = grow(get("dist"), np.inf, (b, cap, cap), np.float64)
        idx = np.arange(old, cap)
        dist[:, idx, idx] = 0.0
        self.dist = dist
        self.hops = grow(get("hops"), 0, (b, cap, cap), np.int64)
        self._cap = cap

    def _add(self, b: int, vp: str, position: np.ndarray) -> int:
        """Slot of viewpoint ``vp`` in element b's map, inserting it (with its position) if new."""
        slot = self.node_slot[b].get(vp)
        if slot is not None:
            return slot
        slot = int(self.num_nodes[b])
        if slot >= self._cap:
            self._alloc(2 * self._cap)
        graph = self.graphs[b]
        self.node_slot[b][vp] = slot
        self.node_vps[b].append(vp)
        self.num_nodes[b] = slot + 1
        g = graph.index[vp]
        self.scan_index[b, slot] = g
        self.positions[b, slot] = position
        if self._hops_cache is not None:
            others = self.scan_index[b, :slot]
            self.dist[b, slot, :slot] = self.dist[b, :slot, slot] = graph.dist[g, others]
            self.hops[b, slot, :slot] = self.hops[b, :slot, slot] = self._hops_cache[b][g, others]
        return slot

    def _relax(self, elems: list[int], nodes: list[int], neighbours: list[list[int]]) -> None:
        """Exact incremental all-pairs shortest paths after each node ``nodes[i]``'s observed edges (to the slots
        ``neighbours[i]``) join element ``elems[i]``'s map; one set of array ops for the whole batch."""
        bs, ks = np.asarray(elems), np.asarray(nodes)
        e, m = len(bs), int(self.num_nodes[bs].max())
        width = max(len(n) for n in neighbours)
        nbr = np.zeros((e, width), dtype=np.int64)
        real = np.arange(width)[None, :] < np.array([len(n) for n in neighbours])[:, None]
        nbr[real] = np.concatenate(neighbours)
        rows = np.arange(e)
        dist, hops = self.dist[bs, :m, :m], self.hops[bs, :m, :m]  # (E, m, m) copies
        pos = self.positions[bs]
        weights = np.where(real, np.linalg.norm(pos[rows[:, None], nbr] - pos[rows, ks][:, None, :], axis=-1), np.inf)
        cols = np.broadcast_to(nbr[:, None, :], (e, m, width))
        via = np.take_along_axis(dist, cols, 2) + weights[:, None, :]  # (E, m, C): x -> neighbour c -> k
        best = via.argmin(2)[..., None]
        via_best = np.take_along_axis(via, best, 2)[..., 0]
        hops_best = np.take_along_axis(np.take_along_axis(hops, cols, 2), best, 2)[..., 0] + 1
        dk, hk = dist[rows, :, ks], hops[rows, :, ks]  # (E, m): current d(x, k)
        shorter = via_best < dk
        dk, hk = np.where(shorter, via_best, dk), np.where(shorter, hops_best, hk)
        dk[rows, ks], hk[rows, ks] = 0.0, 0
        through = dk[:, :, None] + dk[:, None, :]
        better = through < dist - 1e-9
        self.dist[bs, :m, :m] = np.where(better, through, dist)
        self.hops[bs, :m, :m] = np.where(better, hk[:, :, None] + hk[:, None, :], hops)

    # -- per-step update -----------------------------------------------------------------------------------
    def update(self, obs: ObservationBatch, pano: PanoramaState, elems: np.ndarray | None = None) -> None:
        """Add this step's current viewpoint (visited) and candidates (frontier) of the elements ``elems``.

        Row i of ``obs`` / ``pano`` is element ``elems[i]`` (default: row b is element b), so a rollout encodes
        only the episodes still navigating. Visited node embedding := masked mean of the current panorama
        (overwriting whatever the frontier mean was); each unvisited candidate adds its view's embedding to its
        running mean.
        """
        self.t += 1
        rows = self._rows(obs, elems)
        offsets = np.concatenate([[0], np.cumsum(np.bincount(obs.cand_batch, minlength=obs.batch_size))])
        visit_i, visit_b, visit_k, acc_c, acc_b, acc_s = [], [], [], [], [], []
        relax_b, relax_k, relax_n = [], [], []
        for i, b in enumerate(rows.tolist()):
            k = self._add(b, obs.viewpoints[i], obs.positions[i])
            first_visit = not self.visited[b, k]
            self.visited[b, k] = True
            self.step_ids[b, k] = self.t
            self.cur[b] = k
            visit_i.append(i)
            visit_b.append(b)
            visit_k.append(k)
            lo, hi = offsets[i], offsets[i + 1]
            slots = [self._add(b, obs.cand_vps[c], obs.cand_positions[c]) for c in range(lo, hi)]
            for c, s in zip(range(lo, hi), slots):
                if not self.visited[b, s]:
                    acc_c.append(c)
                    acc_b.append(b)
                    acc_s.append(s)
            if first_visit and slots and self._hops_cache is None:
                relax_b.append(b)
                relax_k.append(k)
                relax_n.append(slots)
        if relax_b:
            self._relax(relax_b, relax_k, relax_n)
        if not visit_b:
            return
        self._update_embeds(obs, pano, visit_i, visit_b, visit_k, acc_c, acc_b, acc_s)

    def _rows(self, obs: ObservationBatch, elems: np.ndarray | None) -> np.ndarray:
        """The element of each observation row."""
        rows = np.arange(len(self.graphs)) if elems is None else np.asarray(elems, dtype=np.int64)
        if len(rows) != obs.batch_size:
            raise ValueError(f"{obs.batch_size} observation rows for {len(rows)} map elements")
        return rows

    def _update_embeds(
        self,
        obs: ObservationBatch,
        pano: PanoramaState,
        visit_i: list[int],
        visit_b: list[int],
        visit_k: list[int],
        acc_c: list[int],
        acc_b: list[int],
        acc_s: list[int],
    ) -> None:
        embeds, v = pano.embeds, pano.num_views
        if self.visited_embeds == "views":
            avg = masked_mean(embeds[:, :v], pano.mask[:, :v])
        else:
            avg = masked_mean(embeds, pano.mask)
        hidden = embeds.shape[-1]
        if self._sums is None:
            self._sums = embeds.new_zeros(len(self.graphs), self._cap, hidden)
        elif self._sums.shape[1] < self._cap:
            pad = self._sums.new_zeros(len(self.graphs), self._cap - self._sums.shape[1], hidden)
            self._sums = torch.cat([self._sums, pad], 1)
        dev = embeds.device

        def t(x: list[int] | np.ndarray) -> Tensor:
            return device_tensor(np.asarray(x, dtype=np.int64), dev)

        sums = self._sums.index_put((t(visit_b), t(visit_k)), avg[t(visit_i)])
        self._counts[visit_b, visit_k] = 1.0
        if acc_c:
            views = t(obs.cand_view[acc_c])
            sums = sums.index_put((t(acc_b), t(acc_s)), embeds[t(obs.cand_batch[acc_c]), views], True)
            np.add.at(self._counts, (np.asarray(acc_b), np.asarray(acc_s)), 1.0)
        self._sums = sums

    def record_stop(self, stop_probs: np.ndarray, elems: np.ndarray, slots: np.ndarray | None = None) -> None:
        """Remember P(stop) ``stop_probs[i]`` of element ``elems[i]`` at its node ``slots[i]`` (default: its current
        node; a rollout that decodes its steps after the fact passes the nodes of then), overwritten on revisit as
        in DUET."""
        elems = np.asarray(elems, dtype=np.int64)
        self.stop_probs[elems, self.cur[elems] if slots is None else slots] = stop_probs

    # -- queries -------------------------------------------------------------------------------------------
    @property
    def current_vps(self) -> list[str]:
        return [vps[k] if vps else "" for vps, k in zip(self.node_vps, self.cur.tolist())]

    def frontier(self) -> np.ndarray:
        """(B, max nodes) True for observed but unvisited nodes."""
        m = int(self.num_nodes.max())
        return (np.arange(m)[None, :] < self.num_nodes[:, None]) & ~self.visited[:, :m]

    def no_frontier(self) -> np.ndarray:
        """(B,) True where nothing is left to explore (DUET ends such episodes)."""
        return ~self.frontier().any(1)

    def best_stop_vp(self, b: int) -> str:
        """The visited viewpoint with the highest recorded stop probability (DUET's final position rule)."""
        n = int(self.num_nodes[b])
        return self.node_vps[b][int(np.argmax(self.stop_probs[b, :n]))]

    def node_vp(self, b: int, action: int) -> str | None:
        """Viewpoint of map token ``action`` (None for 0 = stop)."""
        return None if action <= 0 else self.node_vps[b][action - 1]

    def nav_inputs(self, obs: ObservationBatch, pano: PanoramaState, elems: np.ndarray | None = None) -> NavInputs:
        """Pad the maps of ``elems`` (row i = element ``elems[i]``, as in :meth:`update`) and the current panoramas
        into :class:`NavInputs` (all per-pair work vectorised)."""
        rows = self._rows(obs, elems)
        b_size = len(rows)
        n_nodes = self.num_nodes[rows]
        m = int(n_nodes.max())
        n = m + 1
        dev, dtype = pano.embeds.device, pano.embeds.dtype
        hidden = pano.embeds.shape[-1]
        valid = np.arange(m)[None, :] < n_nodes[:, None]  # (B, M)

        # global branch
        counts = device_tensor(self._counts[rows, :m], dev).to(dtype).clamp_min(1.0).unsqueeze(-1)
        if self._sums is None:
            sums = pano.embeds.new_zeros(b_size, m, hidden)
        else:
            sums = self._sums[:, :m] if elems is None else self._sums[device_tensor(rows, dev), :m]
        gmap_embeds = torch.cat([pano.embeds.new_zeros(b_size, 1, hidden), sums / counts], 1)

        node_fts = self._pos_fts(obs, rows, m, valid)  # (B, M, 7)
        gmap_pos = np.zeros((b_size, n, 7), dtype=np.float32)
        gmap_pos[:, 0] = STOP_POS_FTS
        gmap_pos[:, 1:] = node_fts
        pair = np.zeros((b_size, n, n), dtype=np.float32)
        sub = self.dist[rows, :m, :m]
        pair[:, 1:, 1:] = np.where(valid[:, :, None] & valid[:, None, :], sub, 0.0)
        step_ids = np.zeros((b_size, n), dtype=np.int64)
        step_ids[:, 1:] = np.where(valid, self.step_ids[rows, :m], 0)
        visited = np.zeros((b_size, n), dtype=bool)
        visited[:, 1:] = valid & self.visited[rows, :m]
        gmap_mask = np.arange(n)[None, :] <= n_nodes[:, None]

        # local branch: [stop] + views + objects
        tokens = pano.embeds.shape[1]
        local_to_global = np.full((b_size, 1 + tokens), -1, dtype=np.int64)
        local_to_global[:, 0] = 0
        if len(obs.cand_vps):
            slot = np.fromiter(
                (self.node_slot[b].get(vp, -1) for b, vp in zip(rows[obs.cand_batch].tolist(), obs.cand_vps)),
                dtype=np.int64,
                count=len(obs.cand_vps),
            )
            # one token per view: where two candidates share a view, the first listed (the env lists them by
            # angular offset from the view centre) owns it; the other stays reachable through the global map
            _, pick = np.unique(obs.cand_batch * tokens + obs.cand_view, return_index=True)
            pick = pick[slot[pick] >= 0]
            local_to_global[obs.cand_batch[pick], 1 + obs.cand_view[pick]] = 1 + slot[pick]
        local_nav = local_to_global > 0
        local_nav[:, 0] = True
        local_pos = np.zeros((b_size, 1 + tokens, 14), dtype=np.float32)
        local_pos[:, :, :7] = gmap_pos[:, 1][:, None, :]  # start node (slot 0) relative to the agent
        cand = local_to_global > 0
        local_pos[:, :, 7:][cand] = gmap_pos[np.nonzero(cand)[0], local_to_global[cand]]

        # the readout widths of the policy's last layers, counted here on the host (the objects' mask from the ids)
        local_mask = np.ones((b_size, 1 + tokens), dtype=bool)
        num_objs = np.fromiter((len(ids) for ids in obs.obj_ids), dtype=np.int64, count=b_size)
        local_mask[:, 1 + pano.num_views :] = np.arange(tokens - pano.num_views)[None, :] < num_objs[:, None]
        sizes = read_sizes(head_reads(gmap_mask, visited, local_nav, local_mask, pano.num_views))

        def t(x: np.ndarray) -> Tensor:
            return device_tensor(x, dev)

        return NavInputs(
            gmap_embeds=gmap_embeds,
            gmap_step_ids=t(step_ids),
            gmap_pos_fts=t(gmap_pos).to(dtype),
            gmap_pair_dists=t(pair).to(dtype),
            gmap_visited=t(visited),
            gmap_mask=t(gmap_mask),
            local_embeds=torch.cat([pano.embeds.new_zeros(b_size, 1, hidden), pano.embeds], 1),
            local_pos_fts=t(local_pos).to(dtype),
            local_mask=torch.cat([pano.mask.new_ones(b_size, 1), pano.mask], 1),
            local_nav_mask=t(local_nav),
            local_to_global=t(local_to_global),
            num_views=pano.num_views,
            read_sizes=sizes,
        )

    def _pos_fts(self, obs: ObservationBatch, rows: np.ndarray, m: int, valid: np.ndarray) -> np.ndarray:
        """DUET's 7 position features of every node of elements ``rows`` relative to the agent's node and
        heading / elevation."""
        cur = self.cur[rows]
        here = self.positions[rows, cur]  # (B, 3)
        delta = self.positions[rows, :m] - here[:, None, :]
        xy = np.hypot(delta[..., 0], delta[..., 1])
        xyz = np.linalg.norm(delta, axis=-1)
        heading = np.arctan2(delta[..., 0], delta[..., 1]) - obs.headings[:, None]
        elevation = np.arctan2(delta[..., 2], xy) - obs.elevations[:, None]
        graph_dist = self.dist[rows, cur, :m]
        hops = self.hops[rows, cur, :m]
        fts = np.stack(
            [
                np.sin(heading),
                np.cos(heading),
                np.sin(elevation),
                np.cos(elevation),
                xyz / MAX_DIST,
                np.where(valid, graph_dist, 0.0) / MAX_DIST,
                hops / MAX_STEP,
            ],
            -1,
        )
        fts[~valid] = 0.0
        return fts.astype(np.float32)


__all__ = ["MAX_DIST", "MAX_STEP", "GraphMemory", "scan_hops"]
