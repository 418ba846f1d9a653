"""The fixed seeded "camera": what each of the 36 views sees, turned into a D-dim feature.

A view feature is a weighted sum of embeddings from a visual vocabulary that is the same in every house (one
seeded unit vector per room type, object category, colour, material, size and structure token — a stand-in for a
frozen CLIP): the room region the view looks into, every unoccluded object by angular proximity to the view
direction, distance and size (with its attributes), doors (with the room beyond) and stairs. Per-house style,
per-room decoration and per-view noise are added on top so that houses look different without changing what
words mean. Object features (REVERIE / SOON) embed single objects the same way, with their boxes.
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass

import numpy as np

from samenav.sim.walls import line_of_sight, ray_hit
from samenav.world import catalog
from samenav.world.config import CameraConfig
from samenav.world.geometry import (
    FOCAL,
    HFOV,
    IMAGE_H,
    IMAGE_W,
    NUM_VIEWS,
    VFOV,
    VIEW_ELEVATIONS,
    VIEW_HEADINGS,
    elevation_of,
    heading_of,
    wrap,
)
from samenav.world.house import House, ObjectInstance

BBOX_RADIUS = 3.0  # REVERIE BBoxes.json lists objects within 3 m of the viewpoint
SOON_IMAGE = 600  # SOON boxes are in 600x600 images


class VisualVocabulary:
    """Seeded unit vectors per token; a token's vector depends only on (seed, token), never on a catalog order."""

    def __init__(self, dim: int, seed: int) -> None:
        self.dim = dim
        self.seed = seed
        self._cache: dict[str, np.ndarray] = {}

    def vec(self, token: str) -> np.ndarray:
        v = self._cache.get(token)
        if v is None:
            rng = np.random.default_rng([self.seed, zlib.crc32(token.encode())])
            v = rng.standard_normal(self.dim)
            v /= np.linalg.norm(v)
            self._cache[token] = v
        return v

    def room(self, rtype: str) -> np.ndarray:
        return self.vec(f"room:{rtype}")

    def category(self, category: str) -> np.ndarray:
        group = catalog.CATEGORY_SPECS[category].group
        v = self.vec(f"object:{category}") + 0.35 * self.vec(f"group:{group}")
        return v / np.linalg.norm(v)

    def obj(self, o: ObjectInstance) -> np.ndarray:
        """Category first, then colour, material and size: what a crop of the object shows."""
        v = self.category(o.category) + 0.6 * self.vec(f"colour:{o.colour}") + 0.35 * self.vec(f"material:{o.material}")
        if o.size:
            v = v + 0.25 * self.vec(f"size:{o.size}")
        return v / np.linalg.norm(v)


@dataclass
class SeenObject:
    """An object as seen from one viewpoint."""

    obj: ObjectInstance
    heading: float  # absolute, radians
    elevation: float
    distance: float  # metres, 3D
    width_px: float
    height_px: float


def _norm(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(n, 1e-12)


class Camera:
    """Renders one house's view and object features; all randomness from the house's own generator."""

    def __init__(self, house: House, vocab: VisualVocabulary, cfg: CameraConfig, rng: np.random.Generator) -> None:
        self.house = house
        self.vocab = vocab
        self.cfg = cfg
        self.rng = rng
        d = vocab.dim
        self.style = cfg.house_style * _norm(rng.standard_normal(d))
        self.room_style = cfg.room_style * _norm(rng.standard_normal((len(house.rooms), d)))
        self.obj_vecs = np.array([vocab.obj(o) for o in house.objects]).reshape(-1, d)
        self.obj_pos = np.array([o.position for o in house.objects]).reshape(-1, 3)
        self._seen: dict[int, list[SeenObject]] = {}

    # ------------------------------------------------------------------------------------------ visibility
    def seen_objects(self, v: int) -> list[SeenObject]:
        """Objects on the viewpoint's floor in line of sight and range, nearest first."""
        if v in self._seen:
            return self._seen[v]
        house = self.house
        p = house.pos[v]
        floor = int(house.vp_floor[v])
        idx = [k for k, o in enumerate(house.objects) if o.floor == floor]
        out: list[SeenObject] = []
        if idx:
            q = self.obj_pos[idx]
            off = q - p
            horiz = np.hypot(off[:, 0], off[:, 1])
            dist = np.sqrt(horiz**2 + off[:, 2] ** 2)
            ok = dist <= self.cfg.max_view_dist
            los = np.zeros(len(idx), dtype=bool)
            if ok.any():
                los[ok] = line_of_sight(np.repeat(p[None, :2], ok.sum(), 0), q[ok, :2], house.walls[floor])
            for n in np.flatnonzero(los):
                o = house.objects[idx[n]]
                dd = max(float(dist[n]), 0.3)
                heading = float(heading_of(off[n, 0], off[n, 1]))
                elevation = float(elevation_of(off[n, 2], horiz[n]))
                out.append(SeenObject(o, heading, elevation, dd, min(IMAGE_W, FOCAL * o.width / dd),
                                      min(IMAGE_H, FOCAL * o.height / dd)))  # fmt: skip
        out.sort(key=lambda s: (s.distance, s.obj.oid))
        self._seen[v] = out
        return out

    # ------------------------------------------------------------------------------------------ view features
    def _items(self, v: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(headings, elevations, weights, embeddings) of the things that can appear in a view."""
        house, vocab = self.house, self.vocab
        p = house.pos[v]
        floor = int(house.vp_floor[v])
        hs, es, ws, vecs = [], [], [], []
        for s in self.seen_objects(v):
            hs.append(s.heading)
            es.append(s.elevation)
            ws.append(min(1.2, math.sqrt(s.obj.width * s.obj.height) / max(s.distance, 0.7)))
            vecs.append(self.obj_vecs[s.obj.oid - 1])
        walls = house.walls[floor]
        for door in house.doors:
            if door.floor != floor:
                continue
            c = np.array(door.center)
            off = np.array([c[0] - p[0], c[1] - p[1], house.floor_z[floor] + 1.0 - p[2]])
            horiz = float(np.hypot(off[0], off[1]))
            if horiz > self.cfg.max_view_dist or horiz < 0.2:
                continue
            # the door centre sits in the gap; test against a point just before it
            near = p[:2] + (c - p[:2]) * max(0.0, 1 - 0.05 / horiz)
            if not line_of_sight(p[None, :2], near[None], walls)[0]:
                continue
            here = int(house.vp_room[v])
            other = door.b if door.a == here else door.a if door.b == here else None
            beyond = vocab.room(house.rooms[other].rtype) if other is not None else 0.0
            token = vocab.vec("door") if door.kind == "door" else vocab.vec("wall") * 0.3
            hs.append(float(heading_of(off[0], off[1])))
            es.append(float(elevation_of(off[2], horiz)))
            ws.append(0.9 / max(horiz, 0.7))
            vecs.append(token + 0.6 * beyond)
        for m in np.flatnonzero(house.adj[v]):  # flights of stairs seen from their ends (and from the flight)
            dz = house.pos[m, 2] - p[2]
            if abs(dz) > 0.5:
                off = house.pos[m] - p
                horiz = float(np.hypot(off[0], off[1]))
                hs.append(float(heading_of(off[0], off[1])))
                es.append(float(elevation_of(off[2], horiz)))
                ws.append(1.0)
                vecs.append(vocab.vec("stairs"))
        d = vocab.dim
        return np.array(hs), np.array(es), np.array(ws), np.array(vecs).reshape(-1, d)

    def _regions(self, v: int) -> np.ndarray:
        """(36, D) room-region part of each view: the room looked into, the floor or the ceiling."""
        house, vocab = self.house, self.vocab
        p = house.pos[v]
        floor = int(house.vp_floor[v])
        here = int(house.vp_room[v])
        heads = VIEW_HEADINGS[:12]
        hit = ray_hit(p[:2], heads, house.walls[floor], self.cfg.max_view_dist)
        cur = vocab.room(house.rooms[here].rtype) + self.room_style[here]
        out = np.zeros((NUM_VIEWS, vocab.dim))
        floor_dist = house.height[v] / math.tan(math.radians(30))
        for k, h in enumerate(heads):
            direction = np.array([math.sin(h), math.cos(h)])

            def region_at(t: float, direction: np.ndarray = direction) -> np.ndarray:
                x, y = p[:2] + direction * t
                room = house.room_at(floor, x, y)
                if room is None:
                    return cur
                return vocab.room(room.rtype) + self.room_style[room.rid]

            far = region_at(max(0.0, hit[k] - 0.3))
            out[k + 12] = 0.45 * cur + 0.75 * far + 0.25 * vocab.vec("wall")  # level: across the room
            out[k] = 0.9 * region_at(min(floor_dist, max(0.0, hit[k] - 0.3))) + 0.35 * vocab.vec("floor")
            out[k + 24] = 0.8 * cur + 0.2 * far + 0.4 * vocab.vec("ceiling")
        return out

    def view_features(self, v: int) -> np.ndarray:
        """(36, D) float32 features of viewpoint ``v``."""
        hs, es, ws, vecs = self._items(v)
        feats = self._regions(v)
        if len(ws):
            sigma = math.radians(self.cfg.sigma_deg)
            dh = wrap(VIEW_HEADINGS[:, None] - hs[None, :])
            de = VIEW_ELEVATIONS[:, None] - es[None, :]
            kernel = np.exp(-0.5 * (dh / sigma) ** 2 - 0.5 * (de / sigma) ** 2)
            feats = feats + (kernel * ws[None, :]) @ vecs
        feats = feats + self.style + self.cfg.noise * self.rng.standard_normal(feats.shape)
        return _norm(feats).astype(np.float32)

    # ---------------------------------------------------------------------------------------- object features
    def object_features(self, v: int, max_objects: int) -> tuple[np.ndarray, list[SeenObject]]:
        """(K, D) float32 crop features of the nearest visible objects (those within 3 m first, as BBoxes lists)."""
        seen = self.seen_objects(v)[:max_objects]
        if not seen:
            return np.zeros((0, self.vocab.dim), dtype=np.float32), []
        base = np.array([self.obj_vecs[s.obj.oid - 1] for s in seen])
        feats = base + 0.5 * self.style + self.cfg.noise * self.rng.standard_normal(base.shape)
        return _norm(feats).astype(np.float32), seen

    def bbox_entries(self, v: int) -> dict[str, dict]:
        """REVERIE ``BBoxes.json`` entry of one viewpoint: objects within 3 m with the views showing them."""
        out: dict[str, dict] = {}
        for s in self.seen_objects(v):
            if s.distance > BBOX_RADIUS:
                break
            dh = wrap(s.heading - VIEW_HEADINGS)
            de = s.elevation - VIEW_ELEVATIONS
            views = np.flatnonzero((np.abs(dh) < HFOV / 2) & (np.abs(de) < VFOV / 2))
            if len(views) == 0:
                continue
            boxes = []
            for ix in views:
                cx = IMAGE_W / 2 + FOCAL * math.tan(float(dh[ix]))
                cy = IMAGE_H / 2 - FOCAL * math.tan(float(de[ix]))
                x0 = max(0.0, cx - s.width_px / 2)
                y0 = max(0.0, cy - s.height_px / 2)
                x1 = min(float(IMAGE_W), cx + s.width_px / 2)
                y1 = min(float(IMAGE_H), cy + s.height_px / 2)
                boxes.append([round(x0, 1), round(y0, 1), round(x1 - x0, 1), round(y1 - y0, 1)])
            out[str(s.obj.oid)] = {"name": s.obj.name, "visible_pos": [int(i) for i in views], "bbox2d": boxes}
        return out


def soon_box(s: SeenObject) -> list[float]:
    """x1, y1, x2, y2 of the object in a 600x600 view centred on it (SOON boxes)."""
    f = (SOON_IMAGE / 2) / math.tan(VFOV / 2)
    w = min(SOON_IMAGE, f * s.obj.width / s.distance)
    h = min(SOON_IMAGE, f * s.obj.height / s.distance)
    c = SOON_IMAGE / 2
    return [round(c - w / 2, 1), round(c - h / 2, 1), round(c + w / 2, 1), round(c + h / 2, 1)]


def target_polygon(s: SeenObject) -> dict[str, dict[str, float]]:
    """SOON ``target``: heading/elevation of the box centre and corners (radians, absolute)."""
    aw = 2 * math.atan(s.obj.width / 2 / s.distance)
    ah = 2 * math.atan(s.obj.height / 2 / s.distance)

    def pt(dh: float, de: float) -> dict[str, float]:
        return {"heading": round((s.heading + dh) % (2 * math.pi), 5), "elevation": round(s.elevation + de, 5)}

    return {"center": pt(0, 0), "left_top": pt(-aw / 2, ah / 2), "right_top": pt(aw / 2, ah / 2),
            "left_bottom": pt(-aw / 2, -ah / 2), "right_bottom": pt(aw / 2, -ah / 2)}  # fmt: skip
