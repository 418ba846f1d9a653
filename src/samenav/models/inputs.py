"""Tensor contracts between the agent (environment + graph memory) and the policy.

The agent turns a batch of observations into these padded tensors once per navigation step; the policy never
sees Python objects. Shapes: B batch, T text tokens, V views (36 in the discrete env), K objects, L = V + K
panorama tokens, N graph-map nodes including the [stop] node at index 0, H hidden size.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from torch import Tensor


@dataclass
class TextInputs:
    ids: Tensor  # (B, T) long, bert-base-uncased ids, [CLS] first
    mask: Tensor  # (B, T) bool, True = real token
    task_ids: Tensor  # (B,) long, index into samenav.data.episode.TASKS


@dataclass
class TextState:
    """Encoded instruction, computed once per episode and reused at every step."""

    embeds: Tensor  # (B, T, H)
    mask: Tensor  # (B, T) bool
    task_ids: Tensor  # (B,) long
    # per cross-modal layer, its text keys / values (dense W_k, W_v): computed at the first step, reused after
    cache: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def cls(self) -> Tensor:
        return self.embeds[:, 0]

    def select(self, index: Tensor) -> TextState:
        """The rows ``index`` (the episodes still navigating), cached text keys / values included."""
        embeds = self.embeds[index]
        cache = {slot: (embeds, k[index], v[index]) for slot, (ctx, k, v) in self.cache.items() if ctx is self.embeds}
        return TextState(embeds, self.mask[index], self.task_ids[index], cache)


@dataclass
class PanoramaInputs:
    """The current panorama of each sample: 36 views, then up to K objects (REVERIE / SOON)."""

    view_feats: Tensor  # (B, V, D_img) float
    view_angles: Tensor  # (B, V, A) angle features relative to the agent heading, A = angle_feat_size (4)
    view_mask: Tensor  # (B, V) bool
    cand_mask: Tensor  # (B, V) bool, True where the view holds a navigable candidate
    obj_feats: Tensor | None = None  # (B, K, D_obj)
    obj_angles: Tensor | None = None  # (B, K, A)
    obj_boxes: Tensor | None = None  # (B, K, 3) box feature [h/H, w/W, area]
    obj_mask: Tensor | None = None  # (B, K) bool

    @property
    def num_objects(self) -> int:
        return 0 if self.obj_feats is None else self.obj_feats.shape[1]


@dataclass
class PanoramaState:
    """Panorama encoder output: one embedding per view and object token."""

    embeds: Tensor  # (B, L, H), views first then objects
    mask: Tensor  # (B, L) bool
    num_views: int  # V: tokens [V:] are objects


@dataclass
class NavInputs:
    """Everything the two cross-modal branches need at one step, built by the graph memory.

    Global branch (topological map): node 0 is [stop], then visited and unvisited (frontier) nodes.
    Local branch (current panorama): token 0 is [stop], then the L panorama tokens.
    """

    # global branch
    gmap_embeds: Tensor  # (B, N, H) node embeddings (row 0 zeros = stop); visited = mean pano embed,
    #                      unvisited = running mean of the candidate-view embeds it was seen from
    gmap_step_ids: Tensor  # (B, N) long, last visited step (0 = unvisited / stop)
    gmap_pos_fts: Tensor  # (B, N, 7) [sin/cos heading, sin/cos elevation, euclid/30, graph_dist/30, steps/10]
    gmap_pair_dists: Tensor  # (B, N, N) float shortest graph distances between map nodes (metres)
    gmap_visited: Tensor  # (B, N) bool, visited nodes (and stop? no: False for stop)
    gmap_mask: Tensor  # (B, N) bool, real nodes incl. stop
    # local branch
    local_embeds: Tensor  # (B, 1 + L, H): zeros (stop) then panorama embeds
    local_pos_fts: Tensor  # (B, 1 + L, 14) position features relative to start node and to the candidate
    local_mask: Tensor  # (B, 1 + L) bool
    local_nav_mask: Tensor  # (B, 1 + L) bool, stop + navigable candidate views
    local_to_global: Tensor  # (B, 1 + L) long, map-node index of each local token (0 for stop, -1 for
    #                          non-candidate views and objects): drives the vectorised dynamic fusion
    num_views: int  # V, so local tokens [1 + V:] are objects
    # (global, local): the most tokens any sample's heads read (policy.head_reads), counted on the host when the
    # batch is built, so the policy sizes its readout without reading the device; None: the policy counts them
    read_sizes: tuple[int, int] | None = None


@dataclass
class RoutingInfo:
    """What one MoE router decided at one step, for the balance loss and the routing statistics."""

    probs: Tensor  # (B, E) router softmax over experts (per sample), or (B*T_tokens, E) for token routing
    topk_idx: Tensor  # (B, k) or (tokens, k) chosen experts
    topk_weight: Tensor  # same shape, renormalised over the k chosen experts
    mask: Tensor | None = None  # (rows,) bool, which rows are real (token routing over padded tokens)


@dataclass
class NavOutput:
    global_logits: Tensor  # (B, N) visited nodes masked to -inf
    local_logits: Tensor  # (B, 1 + L) non-navigable masked to -inf
    fused_logits: Tensor  # (B, N) the action scores over map nodes, index 0 = stop
    fuse_weight: Tensor  # (B,) the dynamic fusion weight w of the global branch
    obj_logits: Tensor | None  # (B, K) object grounding scores (REVERIE / SOON), padding masked to -inf
    balance_loss: Tensor  # () Eq. 7-9 over the routers used at this step, moe.balance_reduction (0 for dense)
    routing: dict[str, RoutingInfo]  # keyed by router name, e.g. "local", "global" (token routing: per layer)


def masked_mean(x: Tensor, mask: Tensor, dim: int = 1) -> Tensor:
    """Mean over ``dim`` counting only ``mask`` positions (the SAME release divided by padded length)."""
    m = mask.to(x.dtype).unsqueeze(-1)
    return (x * m).sum(dim) / m.sum(dim).clamp_min(1.0)


__all__ = [
    "NavInputs",
    "NavOutput",
    "PanoramaInputs",
    "PanoramaState",
    "RoutingInfo",
    "TextInputs",
    "TextState",
    "masked_mean",
]
