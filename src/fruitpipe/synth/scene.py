"""The row and its week-to-week evolution, as geometry parameters (no points yet).

Row frame: x along the row, y across it (gutter centred on y = 0), z up from the floor,
metres. Plants sit on the substrate every ``plant_spacing``; trusses run from the crown over
a gutter lip and hang down; fruit hang from their pedicels below the branch point. Between
sessions fruit grow and ripen, ripe fruit are harvested, new fruit set, trusses sway or are
re-arranged, fruit swing and spin, leaves move and are replaced. After each session's
placement, contacts are resolved so no two fruit (nor fruit and gutter) interpenetrate.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from fruitpipe.synth.params import SynthParams, scheduled
from fruitpipe.synth.shapes import FruitShape, fruit_proxies

SETTING_RADIUS = (0.005, 0.007)  # size of a fruit the week it appears


def _unit(v: np.ndarray) -> np.ndarray:
    return v / max(float(np.linalg.norm(v)), 1e-12)


def rotation_about(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues rotation matrix."""
    k = _unit(np.asarray(axis, float))
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * kx + (1 - np.cos(angle)) * kx @ kx


def _random_tilt(rng: np.random.Generator, std_deg: float) -> np.ndarray:
    axis = rng.normal(size=3)
    return rotation_about(axis, np.deg2rad(rng.normal(0.0, std_deg)))


def fruit_frame(hang: np.ndarray, spin: float) -> np.ndarray:
    """Rotation taking the fruit frame (tip along -z) to the row frame, tip along ``hang``."""
    z_axis = -_unit(hang)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z_axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x_axis = _unit(np.cross(helper, z_axis))
    y_axis = np.cross(z_axis, x_axis)
    base = np.stack([x_axis, y_axis, z_axis], axis=1)
    return base @ rotation_about([0.0, 0.0, 1.0], spin)


def bezier(p0: np.ndarray, p1: np.ndarray, p2: np.ndarray, n: int = 10) -> np.ndarray:
    t = np.linspace(0, 1, n)[:, None]
    return (1 - t) ** 2 * p0 + 2 * (1 - t) * t * p1 + t**2 * p2


# ------------------------------------------------------------------------------ records
@dataclass
class Fruit:
    """A physical fruit across the season (id kept in every session it is present)."""

    id: int
    truss: int
    shape: FruitShape  # at its final size
    setting_radius: float
    growth_age: float  # weeks of growth since fruit set (a week counts growth_speed of that transition)
    ripening_age: float  # weeks of ripening since fruit set (likewise with ripening_speed)
    ripening_rate: float
    pedicel: np.ndarray  # branch point -> calyx, in the row frame (persistent, then perturbed)
    hang: np.ndarray  # direction calyx -> tip
    spin: float
    blush_phase: float
    settled: np.ndarray = field(default_factory=lambda: np.zeros(3))  # where contacts last pushed it

    def radius(self, growth_per_week: float) -> float:
        final = self.shape.radius
        return final - (final - self.setting_radius) * (1 - growth_per_week) ** self.growth_age

    def ripeness(self) -> float:
        return float(min(1.0, self.ripening_age * self.ripening_rate))


@dataclass
class Truss:
    plant: int
    side: int  # +1 or -1: which gutter lip it hangs over
    crown: np.ndarray
    lip: np.ndarray
    branch: np.ndarray  # rest position of the branch point


@dataclass
class Leaf:
    plant: int
    azimuth: float
    elevation: float
    petiole_length: float
    blade_tilt: float
    leaflet_length: float
    droop: float
    cup: float
    colour: tuple[tuple[float, float, float], tuple[float, float, float]]
    rolls: tuple[float, float, float]  # twist of each leaflet about its midrib (radians)


@dataclass
class Flower:
    truss: int
    offset: np.ndarray
    radius: float


@dataclass
class FruitPose:
    """One fruit as placed in one session."""

    id: int
    shape: FruitShape  # at its current size
    rotation: np.ndarray  # fruit frame -> row frame
    calyx: np.ndarray
    ripeness: float
    blush_phase: float

    @property
    def centre(self) -> np.ndarray:
        """Centre of the body (half-way along the axis)."""
        return self.calyx + self.rotation @ np.array([0.0, 0.0, -self.shape.radius])


@dataclass
class LeafPose:
    petiole: np.ndarray  # polyline
    leaflets: list[
        tuple[np.ndarray, np.ndarray, float, float, float, float]
    ]  # base, frame, len, width, droop, cup
    colour: tuple[tuple[float, float, float], tuple[float, float, float]]


@dataclass
class SessionScene:
    """Everything placed in one session, in the row frame."""

    index: int
    fruits: list[FruitPose]
    leaves: list[LeafPose]
    tubes: list[tuple[np.ndarray, float, tuple[float, float, float]]]  # path, radius, albedo
    flowers: list[tuple[np.ndarray, np.ndarray, float]]  # centre, facing, radius
    new_ids: list[int] = field(default_factory=list)
    harvested_ids: list[int] = field(default_factory=list)


# ------------------------------------------------------------------------------ the row
class Row:
    """The persistent plants, trusses, fruit and leaves, advanced one week at a time."""

    def __init__(self, params: SynthParams, rng: np.random.Generator):
        self.p = params
        self.rng = rng
        # Leaflet twists come from a stream of their own, so a row without twist (the demo) draws
        # exactly what it drew before twists existed.
        self.roll_rng = rng.spawn(1)[0]
        n_plants = max(1, int(round(params.row_length / params.plant_spacing)))
        xs = (np.arange(n_plants) + 0.5) * (params.row_length / n_plants)
        self.crowns = [
            np.array([x + rng.normal(0, 0.015), rng.normal(0, 0.01), params.gutter_height + 0.02]) for x in xs
        ]
        self.trusses: list[Truss] = []
        for plant in range(n_plants):
            for _ in range(max(1, rng.poisson(params.trusses_per_plant))):
                self.trusses.append(self._new_truss(plant))
        self.fruits: dict[int, Fruit] = {}
        self.stubs: list[tuple[int, np.ndarray]] = []  # (truss, pedicel left after picking)
        self.next_id = 1
        n_fruit = int(round(params.fruit_per_metre * params.row_length))
        weights = rng.gamma(3.0, size=len(self.trusses))
        counts = rng.multinomial(n_fruit, weights / weights.sum())
        for truss, count in enumerate(counts):
            for _ in range(count):
                self._add_fruit(truss, age=float(rng.uniform(0.0, 5.0)))
        self.leaves = [
            self._new_leaf(plant)
            for plant in range(n_plants)
            for _ in range(max(3, rng.poisson(params.leaves_per_plant)))
        ]
        self.runners = [
            (plant, rng.uniform(-np.pi, np.pi), rng.uniform(0.1, 0.35), rng.choice([-1, 1]))
            for plant in range(n_plants)
            for _ in range(rng.poisson(params.runners_per_plant))
        ]
        self.flowers = [
            Flower(t, self._flower_offset(self.trusses[t].side), rng.uniform(0.010, 0.014))
            for t in range(len(self.trusses))
            for _ in range(rng.poisson(params.flowers_per_truss))
        ]

    # --- construction -------------------------------------------------------------------
    def _new_truss(self, plant: int) -> Truss:
        rng, p = self.rng, self.p
        side = int(rng.choice([-1, 1]))
        crown = self.crowns[plant]
        lip = np.array(
            [crown[0] + rng.normal(0, 0.04), side * (p.gutter_width / 2 + 0.008), p.gutter_height + 0.012]
        )
        branch = lip + np.array(
            [rng.normal(0, 0.03), side * rng.uniform(0.02, 0.08), -rng.uniform(0.04, 0.18)]
        )
        return Truss(plant, side, crown, lip, branch)

    def _add_fruit(self, truss: int, age: float) -> int:
        rng, p = self.rng, self.p
        lo, hi = p.fruit_radius
        small = rng.random() < 0.15
        final = rng.uniform(lo, lo + 0.3 * (hi - lo)) if small else rng.uniform(lo + 0.3 * (hi - lo), hi)
        setting = min(final, rng.uniform(*SETTING_RADIUS))
        shape = FruitShape(
            radius=final,
            elongation=rng.uniform(*p.fruit_elongation),
            harmonics=(
                rng.uniform(0, 0.07 * p.fruit_irregularity),
                rng.uniform(0, np.pi),
                rng.uniform(0, 0.05 * p.fruit_irregularity),
                rng.uniform(0, np.pi),
            ),
            n_sepals=int(rng.integers(8, 12)),
            calyx_ratio=rng.uniform(0.7, 1.05),
            achene_rows=int(rng.integers(9, 15)),
            achene_cols=int(rng.integers(12, 20)),
        )
        side = self.trusses[truss].side
        direction = _unit(
            np.array([rng.normal(0, 0.5), side * rng.uniform(0.1, 0.8), -rng.uniform(0.4, 1.0)])
        )
        pedicel = direction * rng.uniform(*p.pedicel_length)
        hang = _unit(direction * rng.uniform(0.2, 0.8) + np.array([0, 0, -1.0]) + rng.normal(0, 0.2, 3))
        fruit = Fruit(
            self.next_id,
            truss,
            shape,
            setting,
            age,
            age,
            rng.uniform(*p.ripening_per_week),
            pedicel,
            hang,
            rng.uniform(0, 2 * np.pi),
            rng.uniform(0, 2 * np.pi),
        )
        self.fruits[fruit.id] = fruit
        self.next_id += 1
        return fruit.id

    def _new_leaf(self, plant: int) -> Leaf:
        rng, p = self.rng, self.p
        old = rng.random() < p.old_leaf_fraction
        front = (
            (0.50, 0.42, 0.14)
            if old and rng.random() < 0.5
            else (0.48, 0.20, 0.10)
            if old
            else tuple(np.array(p.leaf_colour) * rng.uniform(0.8, 1.2))
        )
        back = tuple(np.clip(np.array(front) * 1.3 + 0.08, 0, 1))
        return Leaf(
            plant,
            rng.uniform(-np.pi, np.pi),
            np.deg2rad(rng.uniform(*p.leaf_elevation_deg)),
            rng.uniform(*p.petiole_length),
            np.deg2rad(rng.uniform(-5, 40)),
            rng.uniform(*p.leaflet_length),
            rng.uniform(*p.leaf_droop),
            rng.uniform(-p.leaflet_cup, p.leaflet_cup),
            (front, back),
            tuple(np.deg2rad(self.roll_rng.uniform(-p.leaflet_roll_deg, p.leaflet_roll_deg, 3))),
        )

    def _flower_offset(self, side: int) -> np.ndarray:
        rng = self.rng
        return np.array([rng.normal(0, 0.02), side * rng.uniform(0.01, 0.04), rng.uniform(-0.02, 0.03)])

    # --- one week later -------------------------------------------------------------------
    def advance(self, transition: int) -> tuple[list[int], list[int]]:
        """Age the row by a week: grow, ripen, harvest, set new fruit, turn leaves over."""
        rng, p = self.rng, self.p
        growth, ripening = scheduled(p.growth_speed, transition), scheduled(p.ripening_speed, transition)
        for fruit in self.fruits.values():
            fruit.growth_age += growth
            fruit.ripening_age += ripening
        rate = scheduled(p.harvest_rates, transition)
        ids = np.array(sorted(self.fruits))
        n_remove = int(round(rate * len(ids)))
        harvested: list[int] = []
        if n_remove:
            ripeness = np.array([self.fruits[i].ripeness() for i in ids])
            key = 6.0 * ripeness + rng.gumbel(size=len(ids))  # Gumbel top-k: ripest most likely
            harvested = sorted(int(i) for i in ids[np.argsort(-key)[:n_remove]])
            for i in harvested:  # picking leaves a stub of the pedicel on the truss
                fruit = self.fruits.pop(i)
                self.stubs.append((fruit.truss, fruit.pedicel * rng.uniform(0.2, 0.5)))
        n_new = int(rng.poisson(p.new_fruit_rate * len(ids)))
        new = [self._add_fruit(int(rng.integers(len(self.trusses))), age=0.0) for _ in range(n_new)]
        keep = rng.random(len(self.leaves)) >= p.leaf_turnover
        self.leaves = [leaf for leaf, k in zip(self.leaves, keep) if k]
        self.leaves += [
            self._new_leaf(int(rng.integers(len(self.crowns)))) for _ in range(int((~keep).sum()))
        ]
        keep_f = rng.random(len(self.flowers)) >= 0.5
        self.flowers = [f for f, k in zip(self.flowers, keep_f) if k]
        for _ in range(int((~keep_f).sum())):
            t = int(rng.integers(len(self.trusses)))
            self.flowers.append(
                Flower(t, self._flower_offset(self.trusses[t].side), rng.uniform(0.010, 0.014))
            )
        return new, harvested

    # --- this week's placement --------------------------------------------------------------
    def place(self, index: int) -> SessionScene:
        """Positions of everything this session: random sway on the persistent rest state."""
        rng, p = self.rng, self.p
        branches = []
        for truss in self.trusses:
            move = rng.normal(0, p.truss_sway, 3)
            if rng.random() < p.big_move_probability:
                move += rng.normal(0, p.big_move, 3)
            b = truss.branch + move
            b[1] = truss.side * max(truss.side * b[1], p.gutter_width / 2 + 0.01)
            b[2] = min(b[2], p.gutter_height + 0.005)
            branches.append(b)
        poses = []
        free_calyx, rest = {}, []
        for fruit in self.fruits.values():
            swing = _random_tilt(rng, p.fruit_swing_deg)
            fruit.spin += np.deg2rad(rng.normal(0, p.fruit_spin_deg))
            shape = fruit.shape.grown(fruit.radius(p.growth_per_week))
            free = branches[fruit.truss] + swing @ fruit.pedicel
            # gravity draws the fruit of a truss together below the branch point ...
            below = branches[fruit.truss] - np.array([0.0, 0.0, np.linalg.norm(fruit.pedicel)])
            calyx = free + fruit.settled
            rest.append(calyx + p.cluster_pull * (below - calyx))
            poses.append(
                FruitPose(
                    fruit.id,
                    shape,
                    fruit_frame(swing @ fruit.hang, fruit.spin),
                    calyx,
                    fruit.ripeness(),
                    fruit.blush_phase,
                )
            )
            free_calyx[fruit.id] = free
        resolve_contacts(poses, p, np.array(rest).reshape(-1, 3))  # ... until they press on each other
        for pose in poses:  # and a fruit stays about where it settled
            self.fruits[pose.id].settled = pose.calyx - free_calyx[pose.id]
        tubes = self._stems(poses, branches)
        leaves = [self._leaf_pose(leaf) for leaf in self.leaves]
        flowers = []
        for flower in self.flowers:
            centre = branches[flower.truss] + flower.offset
            tubes.append((np.stack([branches[flower.truss], centre]), 0.0008, (0.35, 0.55, 0.22)))
            flowers.append((centre, _unit(flower.offset + np.array([0, 0, 0.02])), flower.radius))
        return SessionScene(index, poses, leaves, tubes, flowers)

    def _stems(self, poses: list[FruitPose], branches: list[np.ndarray]):
        rng, p = self.rng, self.p
        stem = (0.40, 0.50, 0.22)
        tubes = []
        for truss, b in zip(self.trusses, branches):
            top = np.array(
                [(truss.crown[0] + truss.lip[0]) / 2, truss.side * p.gutter_width / 4, p.gutter_height + 0.07]
            )
            first = bezier(truss.crown, top, truss.lip, 8)
            second = bezier(truss.lip, truss.lip + np.array([0, truss.side * 0.02, -0.004]), b, 6)[1:]
            tubes.append((np.concatenate([first, second]), 0.0018, stem))
        by_id = {f.id: f for f in self.fruits.values()}
        for pose in poses:
            b = branches[by_id[pose.id].truss]
            mid = (b + pose.calyx) / 2 + np.array([0, 0, 0.006])
            tubes.append((bezier(b, mid, pose.calyx, 5), 0.0010, stem))
        for truss, stub in self.stubs:
            b = branches[truss]
            tubes.append((np.stack([b, b + stub]), 0.0010, stem))
        for plant, azimuth, length, side in self.runners:
            crown = self.crowns[plant]
            lip = np.array(
                [
                    crown[0] + 0.05 * np.cos(azimuth),
                    side * (p.gutter_width / 2 + 0.004),
                    p.gutter_height + 0.01,
                ]
            )
            tip = lip + np.array(
                [rng.normal(0, 0.03) + 0.06 * np.cos(azimuth), side * rng.uniform(0.01, 0.05), -length]
            )
            path = np.concatenate(
                [
                    bezier(crown, (crown + lip) / 2 + [0, 0, 0.04], lip, 6),
                    bezier(lip, lip + [0, side * 0.03, -0.02], tip, 8)[1:],
                ]
            )
            tubes.append((path, 0.0015, (0.60, 0.25, 0.20)))
        return tubes

    def _leaf_pose(self, leaf: Leaf) -> LeafPose:
        rng, p = self.rng, self.p
        jitter = np.deg2rad(p.leaf_jitter_deg)
        az = leaf.azimuth + rng.normal(0, jitter)
        el = leaf.elevation + rng.normal(0, jitter)
        crown = self.crowns[leaf.plant]
        out = np.array([np.cos(az), np.sin(az), 0.0])
        end = crown + leaf.petiole_length * (np.cos(el) * out + np.array([0, 0, np.sin(el)]))
        ctrl = (
            crown + np.array([0, 0, 0.8 * leaf.petiole_length * np.sin(el)]) + 0.2 * leaf.petiole_length * out
        )
        petiole = bezier(crown, ctrl, end, 8)
        tilt = leaf.blade_tilt + rng.normal(0, jitter)
        leaflets = []
        turns = ((0.0, 1.0), (np.deg2rad(55), 0.85), (np.deg2rad(-55), 0.85))
        for (turn, scale), roll in zip(turns, leaf.rolls):
            mid = rotation_about([0, 0, 1], az + turn) @ np.array([1.0, 0.0, 0.0])
            mid = rotation_about(np.cross(mid, [0, 0, 1]), -tilt) @ mid
            flat = _unit(np.cross([0, 0, 1], mid))
            normal = np.cross(mid, flat)
            lateral = np.cos(roll) * flat + np.sin(roll) * normal
            up = np.cos(roll) * normal - np.sin(roll) * flat
            frame = np.stack([mid, lateral, up])
            length = leaf.leaflet_length * scale
            leaflets.append((end, frame, length, p.leaflet_width_ratio * length, leaf.droop, leaf.cup))
        return LeafPose(petiole, leaflets, leaf.colour)


def resolve_contacts(
    poses: list[FruitPose],
    params: SynthParams,
    rest: np.ndarray | None = None,
    settle_iter: int = 60,
    max_iter: int = 2000,
) -> None:
    """Let fruit settle towards ``rest`` (calyx positions gravity pulls to), then push them
    apart (and off the gutter) until no proxy spheres overlap.

    Each fruit is a chain of spheres that encloses its body; overlapping pairs are separated
    by moving both fruit half the overlap along the line of centres (Jacobi steps). During
    the first ``settle_iter`` steps every fruit also moves a little towards its rest
    position, so clusters pack until they press on each other: touching, never
    interpenetrating.
    """
    if not poses:
        return
    local = [fruit_proxies(p.shape) for p in poses]
    owner = np.concatenate([np.full(len(r), i) for i, (_, r) in enumerate(local)])
    radii = np.concatenate([r for _, r in local])
    offsets = np.concatenate([(p.rotation @ c.T).T for p, (c, _) in zip(poses, local)])
    calyx = np.stack([p.calyx for p in poses])
    half_w = params.gutter_width / 2
    z_lo, z_hi = params.gutter_height - params.gutter_depth, params.gutter_height + 0.04
    margin = 3e-4
    for step in range(max_iter):
        centres = calyx[owner] + offsets
        settling = rest is not None and step < settle_iter
        shift = 0.08 * (rest - calyx) if settling else np.zeros_like(calyx)
        moved = settling
        pairs = cKDTree(centres).query_pairs(2 * radii.max(), output_type="ndarray")
        if len(pairs):
            a, b = pairs[:, 0], pairs[:, 1]
            other = owner[a] != owner[b]
            a, b = a[other], b[other]
            d = centres[b] - centres[a]
            dist = np.linalg.norm(d, axis=1)
            overlap = radii[a] + radii[b] - dist
            hit = overlap > 0
            if hit.any():
                moved = True
                a, b, d, dist, overlap = a[hit], b[hit], d[hit], dist[hit], overlap[hit]
                direction = d / np.maximum(dist, 1e-9)[:, None]
                direction[dist < 1e-9] = [1.0, 0.0, 0.0]
                push = 0.5 * (overlap + margin)[:, None] * direction
                np.add.at(shift, owner[b], push)
                np.add.at(shift, owner[a], -push)
                contacts = np.bincount(np.r_[owner[a], owner[b]], minlength=len(poses))
                shift /= np.sqrt(np.maximum(contacts, 1))[:, None]
        # the gutter (with the substrate bag on top) is a box the fruit must stay outside of
        in_band = (centres[:, 2] + radii > z_lo) & (centres[:, 2] - radii < z_hi)
        need = half_w + radii - np.abs(centres[:, 1])
        wall = in_band & (need > 0)
        if wall.any():
            moved = True
            need_fruit = np.zeros(len(poses))
            np.maximum.at(need_fruit, owner[wall], need[wall] + margin)
            side = np.where(calyx[:, 1] >= 0, 1.0, -1.0)
            shift[:, 1] += side * need_fruit
        if not moved:
            break
        calyx += shift
    else:
        raise RuntimeError("fruit contacts did not resolve; lower fruit_per_metre")
    for pose, c in zip(poses, calyx):
        pose.calyx = c


def simulate(params: SynthParams, rng: np.random.Generator) -> list[SessionScene]:
    """All sessions of the season, from one generator (deterministic for a seed)."""
    row = Row(params, rng)
    row.place(-1)  # settle the clusters once, so the first session is not a special case
    scenes = []
    for index in range(params.n_sessions):
        new, harvested = ([], []) if index == 0 else row.advance(index - 1)
        scene = row.place(index)
        scene.new_ids, scene.harvested_ids = new, harvested
        scenes.append(scene)
    return scenes
