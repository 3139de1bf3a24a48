"""Surface samplers for the parts of a strawberry row: fruit with calyx, leaflets, tubes, planes.

Every sampler draws a jittered-grid (stratified) sample of a *surface* with a given spacing
``h``, so the later angular z-buffer finds the front surface in almost every bin (random
samples would leave Poisson holes through which back surfaces leak). Each sample carries an
outward normal, a front and a back albedo (sheets look different from below), a near-infrared
reflectance for the scanner's intensity and the ground-truth instance id.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Albedo stops of fruit skin against local ripeness: green -> white -> pink -> red -> dark red.
_RIPENESS_STOPS = np.array([0.0, 0.35, 0.5, 0.62, 0.8, 1.0])
_SKIN_COLOURS = np.array(
    [
        [0.30, 0.52, 0.18],
        [0.62, 0.72, 0.42],
        [0.88, 0.85, 0.70],
        [0.90, 0.55, 0.45],
        [0.80, 0.15, 0.12],
        [0.55, 0.05, 0.06],
    ]
)
_ACHENE_COLOURS = np.array(
    [
        [0.35, 0.55, 0.20],
        [0.55, 0.65, 0.30],
        [0.75, 0.72, 0.40],
        [0.80, 0.70, 0.35],
        [0.78, 0.62, 0.25],
        [0.60, 0.45, 0.15],
    ]
)
_PROFILE_T = np.linspace(0.0, 1.0, 257)


def skin_colours(ripe: tuple[float, float, float], overripe: tuple[float, float, float]) -> np.ndarray:
    """The skin colour stops with a cultivar's red (ripe) and dark red (fully ripe)."""
    stops = _SKIN_COLOURS.copy()
    stops[4], stops[5] = ripe, overripe
    return stops


@dataclass
class Surface:
    """Samples of one or more surfaces; all arrays share the first dimension."""

    xyz: np.ndarray  # (n, 3)
    normal: np.ndarray  # (n, 3) unit, outward (front side)
    albedo: np.ndarray  # (n, 3) in [0, 1], seen from the front
    albedo_back: np.ndarray  # (n, 3), seen from behind (sheets)
    reflectance: np.ndarray  # (n,) near-infrared reflectance in [0, 1]
    instance: np.ndarray  # (n,) uint32, 0 = background
    two_sided: np.ndarray  # (n,) bool: sheets, seen from both sides (closed surfaces are not)

    def __len__(self) -> int:
        return int(self.xyz.shape[0])

    def subset(self, keep: np.ndarray) -> Surface:
        return Surface(
            self.xyz[keep],
            self.normal[keep],
            self.albedo[keep],
            self.albedo_back[keep],
            self.reflectance[keep],
            self.instance[keep],
            self.two_sided[keep],
        )


def concat(parts: list[Surface]) -> Surface:
    """Join samples of many parts into one set."""
    parts = [p for p in parts if len(p)]
    if not parts:
        z3 = np.zeros((0, 3))
        return Surface(z3, z3, z3, z3, np.zeros(0), np.zeros(0, np.uint32), np.zeros(0, bool))
    return Surface(
        *(
            np.concatenate([getattr(p, n) for p in parts])
            for n in ("xyz", "normal", "albedo", "albedo_back", "reflectance", "instance", "two_sided")
        )
    )


def _surface(xyz, normal, albedo, reflectance, instance=0, albedo_back=None) -> Surface:
    n = len(xyz)
    albedo = np.broadcast_to(np.asarray(albedo, float), (n, 3)).copy()
    back = albedo if albedo_back is None else np.broadcast_to(np.asarray(albedo_back, float), (n, 3)).copy()
    refl = np.broadcast_to(np.asarray(reflectance, float), (n,)).copy()
    inst = np.broadcast_to(np.asarray(instance, np.uint32), (n,)).copy()
    return Surface(xyz, normal, albedo, back, refl, inst, np.full(n, albedo_back is not None))


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def _stratified_1d(length: float, h: float, rng: np.random.Generator) -> np.ndarray:
    """Positions in [0, length): one uniform draw in each cell of size ~h."""
    n = max(1, int(round(length / h)))
    return (np.arange(n) + rng.random(n)) * (length / n)


# ------------------------------------------------------------------------------ fruit
@dataclass(frozen=True)
class FruitShape:
    """Shape of one strawberry in its own frame: calyx at the origin, tip along -z.

    ``radius`` is half the calyx-to-tip length (so a fruit's bounding sphere has about this
    radius); the equatorial radius is ``radius / elongation``. Two small harmonics make the
    cross-section irregular, as real berries are; ``achene_rows`` fixes the seed lattice.
    """

    radius: float
    elongation: float
    harmonics: tuple[float, float, float, float]  # a2, phase2, a3, phase3
    n_sepals: int
    calyx_ratio: float  # sepal length relative to the equatorial radius
    achene_rows: int
    achene_cols: int

    @property
    def length(self) -> float:
        return 2.0 * self.radius

    @property
    def max_radius(self) -> float:
        return self.radius / self.elongation

    def grown(self, radius: float) -> FruitShape:
        return FruitShape(
            radius,
            self.elongation,
            self.harmonics,
            self.n_sepals,
            self.calyx_ratio,
            self.achene_rows,
            self.achene_cols,
        )


def _profile(t: np.ndarray) -> np.ndarray:
    """Meridian radius (max 1) from calyx (t=0) to tip (t=1): broad shoulder, conical tip."""
    a, b = 0.35, 0.8
    tm = a / (a + b)
    peak = tm**a * (1 - tm) ** b
    t = np.clip(t, 0.0, 1.0)
    return t**a * (1 - t) ** b / peak


def fruit_radius_at(shape: FruitShape, t: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """Radius of the fruit body at axial position t and azimuth phi (its own frame)."""
    a2, p2, a3, p3 = shape.harmonics
    wobble = 1.0 + a2 * np.cos(2 * (phi - p2)) + a3 * np.cos(3 * (phi - p3))
    return shape.max_radius * _profile(t) * wobble


def _fruit_point(shape: FruitShape, t: np.ndarray, phi: np.ndarray) -> np.ndarray:
    rho = fruit_radius_at(shape, t, phi)
    return np.stack([rho * np.cos(phi), rho * np.sin(phi), -shape.length * t], axis=-1)


def inside_fruit(local: np.ndarray, shape: FruitShape) -> np.ndarray:
    """Which points (in the fruit's own frame) lie strictly inside the fruit body."""
    t = -local[:, 2] / shape.length
    phi = np.arctan2(local[:, 1], local[:, 0])
    rho = np.hypot(local[:, 0], local[:, 1])
    inside_axis = (t > 0) & (t < 1)
    return inside_axis & (rho < fruit_radius_at(shape, t, phi))


def _sepal_height(shape: FruitShape, r: np.ndarray) -> np.ndarray:
    """z of the sepals at radial distance r: just above the fruit's shoulder, tips lifted."""
    top = _PROFILE_T[: int(np.argmax(_profile(_PROFILE_T))) + 1]
    rho_top = shape.max_radius * _profile(top) * (1 + abs(shape.harmonics[0]) + abs(shape.harmonics[2]))
    z_fruit = np.interp(r, rho_top, -shape.length * top, right=-shape.length * top[-1])
    reach = shape.calyx_ratio * shape.max_radius
    return z_fruit + 0.0012 + 0.004 * (r / reach) ** 2


def fruit_local_surface(
    shape: FruitShape,
    ripeness: float,
    blush_phase: float,
    h: float,
    rng: np.random.Generator,
    fruit_id: int,
    skin_stops: np.ndarray = _SKIN_COLOURS,
) -> tuple[Surface, Surface]:
    """(body, calyx) samples in the fruit's own frame; the body carries ``fruit_id``.

    ``skin_stops``: skin albedo at each ripeness stop (see :func:`skin_colours`).
    """
    # rings equally spaced in arc length along the mean meridian
    rho_mean = shape.max_radius * _profile(_PROFILE_T)
    z = -shape.length * _PROFILE_T
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(rho_mean), np.diff(z)))])
    s = _stratified_1d(arc[-1], h, rng)
    t = np.interp(s, arc, _PROFILE_T)
    per_ring = np.maximum(1, np.round(2 * np.pi * shape.max_radius * _profile(t) / h)).astype(int)
    ring = np.repeat(np.arange(len(t)), per_ring)
    j = np.arange(len(ring)) - np.repeat(np.cumsum(per_ring) - per_ring, per_ring)
    phi = (j + rng.random(len(ring))) * (2 * np.pi / per_ring[ring])
    t = t[ring]
    xyz = _fruit_point(shape, t, phi)
    dt, dphi = 1e-4, 1e-4
    du = _fruit_point(shape, t + dt, phi) - _fruit_point(shape, t - dt, phi)
    dv = _fruit_point(shape, t, phi + dphi) - _fruit_point(shape, t, phi - dphi)
    normal = _unit(np.cross(du, dv))
    outward = np.stack([xyz[:, 0], xyz[:, 1], np.zeros(len(xyz))], axis=1)
    normal[np.sum(normal * outward, axis=1) < 0] *= -1

    q = np.clip(ripeness + 0.25 * (t - 0.4) + 0.12 * np.cos(phi - blush_phase), 0.0, 1.0)
    skin = np.stack([np.interp(q, _RIPENESS_STOPS, skin_stops[:, c]) for c in range(3)], axis=1)
    seed = np.stack([np.interp(q, _RIPENESS_STOPS, _ACHENE_COLOURS[:, c]) for c in range(3)], axis=1)
    rows = np.floor(t * shape.achene_rows)
    achene = (
        np.sin(np.pi * shape.achene_rows * t) ** 2
        * np.cos(0.5 * shape.achene_cols * phi + 0.5 * np.pi * rows) ** 2
    ) > 0.55
    albedo = np.where(achene[:, None], seed, skin)
    body = _surface(xyz, normal, albedo, 0.22 + 0.06 * q, fruit_id)

    # calyx: a star of sepals lying on the shoulder
    reach = shape.calyx_ratio * shape.max_radius
    r = np.sqrt(rng.random(max(8, int(np.pi * reach**2 / h**2)))) * reach
    ang = rng.random(len(r)) * 2 * np.pi
    star = 0.35 + 0.65 * np.abs(np.cos(0.5 * shape.n_sepals * ang)) ** 1.5
    keep = r <= reach * star
    r, ang = r[keep], ang[keep]
    cal = np.stack([r * np.cos(ang), r * np.sin(ang), _sepal_height(shape, r)], axis=1)
    slope = np.gradient(_sepal_height(shape, np.linspace(0, reach, 32)), np.linspace(0, reach, 32))
    dz = np.interp(r, np.linspace(0, reach, 32), slope)
    cal_n = _unit(np.stack([-dz * np.cos(ang), -dz * np.sin(ang), np.ones(len(r))], axis=1))
    calyx = _surface(cal, cal_n, [0.20, 0.42, 0.12], 0.3, 0, albedo_back=[0.30, 0.50, 0.20])
    return body, calyx


def fruit_proxies(shape: FruitShape, k: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """Spheres along the axis (centres in the fruit frame, radii) that enclose the body.

    Used to resolve contacts: fruit whose proxies do not overlap cannot interpenetrate. Short
    segments keep the spheres tight, so resolved fruit end up touching. The thin sepals are
    left out: where a neighbour presses on them they are cut (see the scanner's sampling).
    """
    t = np.linspace(0, 1, 8 * k + 1)
    phi = np.linspace(0, 2 * np.pi, 32, endpoint=False)
    tt, pp = np.meshgrid(t, phi, indexing="ij")
    pts = _fruit_point(shape, tt.ravel(), pp.ravel())
    centres_t = (np.arange(k) + 0.5) / k
    centres = np.stack([np.zeros(k), np.zeros(k), -shape.length * centres_t], axis=1)
    seg = np.clip(np.floor(tt.ravel() * k), 0, k - 1).astype(int)
    d = np.linalg.norm(pts - centres[seg], axis=1)
    radii = np.zeros(k)
    np.maximum.at(radii, seg, d)
    return centres, radii * 1.01 + 1e-4  # slack for the surface between the sampled meridians


# ------------------------------------------------------------------------------ sheets
def leaflet_surface(
    base: np.ndarray,
    frame: np.ndarray,
    length: float,
    width: float,
    droop: float,
    cup: float,
    h: float,
    rng: np.random.Generator,
    albedo,
    albedo_back,
) -> Surface:
    """A curved, serrated ovate leaflet: midrib along frame[0], lateral frame[1], up frame[2]."""
    u = _stratified_1d(length, h, rng)
    v_all, u_all = [], []
    for ui in u:
        frac = ui / length
        half = 0.5 * width * np.sin(np.pi * frac**0.75) * (1 + 0.05 * np.sin(2 * np.pi * frac * 11))
        if half <= 0:
            continue
        vv = _stratified_1d(2 * half, h, rng) - half
        v_all.append(vv)
        u_all.append(np.full(len(vv), ui))
    if not v_all:
        return concat([])
    uu, vv = np.concatenate(u_all), np.concatenate(v_all)
    w = -droop * uu**2 + cup * vv**2
    dwdu, dwdv = -2 * droop * uu, 2 * cup * vv
    local = np.stack([uu, vv, w], axis=1)
    n_local = _unit(np.stack([-dwdu, -dwdv, np.ones(len(uu))], axis=1))
    return _surface(base + local @ frame, n_local @ frame, albedo, 0.30, 0, albedo_back=albedo_back)


def tube_surface(
    path: np.ndarray, radius: float, h: float, rng: np.random.Generator, albedo, reflectance: float = 0.3
) -> Surface:
    """A tube of constant radius along a polyline (petioles, peduncles, pedicels, runners, posts)."""
    seg = np.diff(path, axis=0)
    seglen = np.linalg.norm(seg, axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seglen)])
    s = _stratified_1d(cum[-1], h, rng)
    idx = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(seg) - 1)
    frac = (s - cum[idx]) / np.maximum(seglen[idx], 1e-12)
    centre = path[idx] + frac[:, None] * seg[idx]
    tangent = _unit(seg[idx])
    helper = np.where(np.abs(tangent[:, 2:3]) < 0.9, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
    e1 = _unit(np.cross(tangent, helper))
    e2 = np.cross(tangent, e1)
    n_around = max(3, int(round(2 * np.pi * radius / h)))
    ring = np.repeat(np.arange(len(s)), n_around)
    phi = (np.tile(np.arange(n_around), len(s)) + rng.random(len(ring))) * (2 * np.pi / n_around)
    normal = np.cos(phi)[:, None] * e1[ring] + np.sin(phi)[:, None] * e2[ring]
    return _surface(centre[ring] + radius * normal, normal, albedo, reflectance, 0)


def rect_surface(
    origin: np.ndarray,
    edge_u: np.ndarray,
    edge_v: np.ndarray,
    h: float,
    rng: np.random.Generator,
    albedo,
    reflectance: float,
    bulge: float = 0.0,
) -> Surface:
    """A planar (or, with ``bulge``, cylindrically domed across v) rectangle."""
    lu, lv = np.linalg.norm(edge_u), np.linalg.norm(edge_v)
    nu, nv = max(1, int(round(lu / h))), max(1, int(round(lv / h)))
    iu, iv = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    a = (iu.ravel() + rng.random(iu.size)) / nu
    b = (iv.ravel() + rng.random(iv.size)) / nv
    normal0 = _unit(np.cross(edge_u, edge_v))
    height = bulge * (1 - (2 * b - 1) ** 2)
    xyz = origin + a[:, None] * edge_u + b[:, None] * edge_v + height[:, None] * normal0
    slope = bulge * (-4 * (2 * b - 1)) / lv
    normal = _unit(normal0[None, :] - slope[:, None] * (edge_v / lv)[None, :])
    return _surface(xyz, normal, albedo, reflectance, 0)


def flower_surface(
    centre: np.ndarray, up: np.ndarray, radius: float, h: float, rng: np.random.Generator
) -> Surface:
    """A five-petalled white flower with a yellow centre, facing ``up``."""
    n = max(6, int(np.pi * radius**2 / h**2))
    r = np.sqrt(rng.random(n)) * radius
    ang = rng.random(n) * 2 * np.pi
    petal = 0.55 + 0.45 * np.abs(np.cos(2.5 * ang))
    keep = r <= radius * petal
    r, ang = r[keep], ang[keep]
    up = _unit(up)
    e1 = _unit(np.cross(up, [0.0, 0.0, 1.0] if abs(up[2]) < 0.9 else [1.0, 0.0, 0.0]))
    e2 = np.cross(up, e1)
    cup = 0.15 * r**2 / radius
    xyz = centre + (r * np.cos(ang))[:, None] * e1 + (r * np.sin(ang))[:, None] * e2 + cup[:, None] * up
    albedo = np.where((r < 0.3 * radius)[:, None], [0.85, 0.75, 0.15], [0.93, 0.93, 0.88])
    return _surface(xyz, np.tile(up, (len(r), 1)), albedo, 0.45, 0, albedo_back=albedo)
