"""Procedural plant meshes: seeded rosettes of parametric leaves, built with numpy and trimesh.

A plant is a rosette: leaf ``i`` (0 = oldest, outermost) sits at ``i`` times the golden
angle (137.5 degrees) around the stem. Each leaf is a grid over (u along the midrib,
v across the blade) bent into a surface:

- the midrib rises at an elevation angle and curls (outer leaves low and drooping,
  inner ones upright, curling inwards in heading types);
- the blade half-width is a tapered profile with an optional petiole and lobes;
- the blade is cupped (edges raised) and its margin ruffled (waves along the edge).

Outer leaves are longer and flatter than inner ones. The whole rosette is then scaled so
that its horizontal bounding radius equals the species' canopy radius at that age, which
makes :func:`canopy_radius_mm` exact and cheap (layouts use it to check spacing).

MuJoCo meshes carry no vertex colours, so colour comes from a small per-plant texture:
each leaf maps onto its own horizontal band (its own tone), with the petiole-to-tip
gradient along the band, a pale midrib in its middle and the margin tint at its edges.
Leaves are two sheets, the back one offset by the leaf thickness with reversed winding,
so they are visible and correctly lit from both sides (MuJoCo culls back faces). The
default level of detail, "gantry", keeps only the sides the top-down camera can see.

Same species, parameters, seed and level of detail give the same arrays, byte for byte.
Units: parameters in mm and days; mesh vertices in metres, stem base at the origin, z up.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from lettuce_mj.beds import species as species_module
from lettuce_mj.beds.species import RGB, SPECIES, Species

if TYPE_CHECKING:
    import trimesh

# Cache keys include the source of this module and of the species table, so any change to
# the generator or to a species invalidates meshes cached by an earlier version.
_SOURCE_DIGEST = hashlib.sha256(
    Path(__file__).read_bytes() + Path(species_module.__file__).read_bytes()
).hexdigest()
GOLDEN_ANGLE_RAD = math.radians(137.50776)
LEAF_THICKNESS_M = 0.0004
TEXTURE_WIDTH = 32  # texels along a leaf
TEXTURE_BAND = 8  # texels across a leaf


@dataclass(frozen=True)
class Detail:
    """A level of detail: leaf grid samples along the midrib and across the blade, and
    whether to drop the leaf sides that the gantry camera can never see."""

    along: int
    across: int
    gantry_only: bool = False


# "gantry" is for the top-down camera: coarse, and without the triangles that face away
# from every view ray of a 45-degree camera looking straight down (any ray is within
# ~30.4 degrees of vertical), which removes about a third of a bed's triangles. The
# other levels keep both sheets everywhere, for viewing from any side.
LODS: dict[str, Detail] = {
    "gantry": Detail(7, 3, gantry_only=True),
    "low": Detail(7, 3),
    "medium": Detail(11, 5),
    "high": Detail(21, 9),
}
DEFAULT_LOD = "gantry"
GANTRY_MAX_RAY_ANGLE_DEG = 30.4  # atan(tan(45 deg / 2) * sqrt(2)), the image corner


# Documented parameter ranges, checked by layouts (inclusive).
AGE_DAYS_RANGE = (5.0, 120.0)
SIZE_RANGE = (0.3, 2.0)
RUFFLE_RANGE = (0.0, 1.0)
LEAF_COUNT_RANGE = (3, 60)


@dataclass(frozen=True)
class PlantParams:
    """What defines one plant. ``None`` fields take the species' value at that age."""

    species: str
    seed: int = 0
    age_days: float = 35.0
    leaf_count: int | None = None  # default: grows with age up to the species' max_leaves
    size: float = 1.0  # scale on the species' canopy diameter
    ruffle: float | None = None  # margin wave amplitude, fraction of the half-width
    color: RGB | None = None  # blade colour (RGB in 0..1) replacing the species' one

    def species_info(self) -> Species:
        try:
            return SPECIES[self.species]
        except KeyError:
            raise ValueError(
                f"unknown species {self.species!r}; choose one of {', '.join(SPECIES)}"
            ) from None

    def resolved_leaf_count(self) -> int:
        if self.leaf_count is not None:
            return self.leaf_count
        species = self.species_info()
        return max(3, round(3 + (species.max_leaves - 3) * min(1.0, self.age_days / species.maturity_days)))


def canopy_radius_mm(params: PlantParams) -> float:
    """Horizontal bounding radius of the plant's mesh in mm (exact: the mesh is scaled to it)."""
    species = params.species_info()
    return 0.5 * species.max_diameter_mm * params.size * max(0.05, species.growth(params.age_days))


@dataclass
class PlantMesh:
    """A plant's triangle mesh with texture coordinates and its texture."""

    vertices: np.ndarray  # (V, 3) float32, metres, stem base at the origin
    faces: np.ndarray  # (F, 3) int32, front-sheet faces then back-sheet faces
    texcoords: np.ndarray  # (V, 2) float32 in [0, 1]
    texture: np.ndarray  # (H, W, 3) uint8
    leaf_count: int

    @property
    def bounding_radius_m(self) -> float:
        return float(np.hypot(self.vertices[:, 0], self.vertices[:, 1]).max())

    @property
    def height_m(self) -> float:
        return float(self.vertices[:, 2].max())

    def digest(self) -> str:
        """SHA-256 of all arrays, to check determinism."""
        sha = hashlib.sha256()
        for array in (self.vertices, self.faces, self.texcoords, self.texture):
            sha.update(np.ascontiguousarray(array).tobytes())
        return sha.hexdigest()

    def to_trimesh(self) -> trimesh.Trimesh:
        """The mesh as a textured :class:`trimesh.Trimesh` (for export or inspection)."""
        import trimesh  # slow to import; only inspection and export need it
        from PIL import Image

        visual = trimesh.visual.TextureVisuals(uv=self.texcoords, image=Image.fromarray(self.texture))
        return trimesh.Trimesh(self.vertices, self.faces, visual=visual, process=False)


def params_key(params: PlantParams, lod: str) -> str:
    """Content hash of everything the mesh depends on (a cache key)."""
    payload = repr((_SOURCE_DIGEST, sorted(asdict(params).items()), LODS[lod]))
    return hashlib.sha256(payload.encode()).hexdigest()[:24]


def _lerp(pair: tuple[float, float], t: float | np.ndarray) -> float | np.ndarray:
    return pair[0] + (pair[1] - pair[0]) * t


def _leaf_grid(
    species: Species,
    nu: int,
    nv: int,
    length: float,
    elevation: float,
    curl: float,
    cup: float,
    ruffle: float,
    phase: float,
    twist: float,
) -> tuple[np.ndarray, np.ndarray]:
    """One leaf in its own frame (midrib along +x): front-sheet points (nu, nv, 3) and normals."""
    u = np.linspace(0.0, 1.0, nu)
    v = np.linspace(-1.0, 1.0, nv)
    # Midrib: integrate the bending angle along the arc length.
    theta = elevation - curl * u
    du = length / (nu - 1)
    steps = np.stack([np.cos(theta), np.zeros(nu), np.sin(theta)], -1) * du
    centre = np.concatenate([np.zeros((1, 3)), np.cumsum(0.5 * (steps[1:] + steps[:-1]), 0)])
    normal = np.stack([-np.sin(theta), np.zeros(nu), np.cos(theta)], -1)
    lateral = np.array([0.0, 1.0, 0.0])

    # Blade half-width: a tapered profile over the blade part, a thin stalk before it.
    half_width = length / species.aspect / 2
    blade_u = np.clip((u - species.petiole) / (1 - species.petiole), 0.0, 1.0)
    power = math.log(0.5) / math.log(species.width_peak)
    profile = np.sin(np.pi * blade_u**power) ** species.tip
    if species.lobes:
        sinus = 0.5 - 0.5 * np.cos(2 * np.pi * species.lobes * blade_u)
        profile *= 1 - species.lobe_depth * sinus * (blade_u < 0.92)
    stalk = 0.04 * half_width
    width = np.where(blade_u > 0, half_width * profile, stalk)

    across = width[:, None] * v[None, :]
    lift = cup * half_width * v[None, :] ** 2 * blade_u[:, None]
    lift = lift + ruffle * width[:, None] * np.abs(v[None, :]) ** 3 * np.sin(
        2 * np.pi * species.ruffle_waves * u[:, None] + phase + 2.0 * (v[None, :] > 0)
    )
    # Twist: the blade turns about its midrib, increasingly towards the tip.
    angle = twist * u[:, None]
    side = across * np.cos(angle) - lift * np.sin(angle)
    lift = across * np.sin(angle) + lift * np.cos(angle)
    points = centre[:, None, :] + side[..., None] * lateral + lift[..., None] * normal[:, None, :]
    return points, normal


def _leaf_texture(species: Species, color: RGB | None, tone: float, rng: np.random.Generator) -> np.ndarray:
    """One leaf's texture band (TEXTURE_BAND, TEXTURE_WIDTH, 3) float in 0..1."""
    blade = np.asarray(color if color is not None else species.blade_rgb)
    blade = blade * (1 - tone) + np.asarray(species.heart_rgb) * tone
    tip = np.asarray(species.tip_rgb) * (1 - 0.6 * tone) + np.asarray(species.heart_rgb) * 0.6 * tone
    u = np.linspace(0, 1, TEXTURE_WIDTH)[None, :, None]
    v = np.abs(np.linspace(-1, 1, TEXTURE_BAND))[:, None, None]
    stalk = np.clip(1 - (u - species.petiole) / 0.25, 0, 1)
    margin = np.clip((v - (1 - species.margin_tint)) / max(species.margin_tint, 1e-3), 0, 1)
    margin = np.maximum(margin, np.clip((u - 0.85) / 0.15, 0, 1) * species.margin_tint)
    colour = blade * (1 - margin) + tip * margin
    midrib = np.clip(1 - v / species.midrib, 0, 1) * 0.6 + stalk * (1 - np.clip(v / species.midrib, 0, 1))
    colour = colour * (1 - midrib) + np.asarray(species.petiole_rgb) * midrib
    veins = 1 + 0.08 * rng.standard_normal((TEXTURE_BAND, TEXTURE_WIDTH, 1))
    return np.clip(colour * veins * rng.uniform(0.9, 1.1), 0, 1)


def _unit_normals(corners: np.ndarray) -> np.ndarray:
    """Unit normals of triangles given as (F, 3 corners, 3) by counter-clockwise winding."""
    normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    return normals / np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-15)


def generate_plant(params: PlantParams, lod: str = DEFAULT_LOD) -> PlantMesh:
    """Build the plant ``params`` describes at level of detail ``lod`` (see :data:`LODS`)."""
    species = params.species_info()
    if lod not in LODS:
        raise ValueError(f"unknown level of detail {lod!r}; choose one of {', '.join(LODS)}")
    rng = np.random.default_rng(params.seed)
    detail = LODS[lod]
    nu, nv = detail.along, detail.across
    if species.lobes:  # a lobe needs a few samples along the margin to show
        nu = max(nu, (2 if nu < 10 else 4) * species.lobes + 1)
    n_leaves = params.resolved_leaf_count()
    ruffle = species.ruffle if params.ruffle is None else params.ruffle

    fronts, normals, uvs, bands = [], [], [], []
    start_azimuth = rng.uniform(0, 2 * np.pi)
    for i in range(n_leaves):
        rank = i / max(1, n_leaves - 1)  # 0: outermost (oldest), 1: innermost (youngest)
        length = (1.0 - 0.55 * rank) * rng.uniform(0.92, 1.08)
        points, normal = _leaf_grid(
            species,
            nu,
            nv,
            length,
            elevation=math.radians(_lerp(species.elevation_deg, rank) + rng.normal(0, 4)),
            curl=_lerp(species.curl, rank) * rng.uniform(0.8, 1.2),
            cup=_lerp(species.cupping, rank) * rng.uniform(0.85, 1.15),
            ruffle=ruffle * rng.uniform(0.7, 1.3),
            phase=rng.uniform(0, 2 * np.pi),
            twist=rng.normal(0, 0.15),
        )
        azimuth = start_azimuth + i * GOLDEN_ANGLE_RAD + rng.normal(0, 0.05)
        cos_a, sin_a = math.cos(azimuth), math.sin(azimuth)
        rotation = np.array([[cos_a, -sin_a, 0], [sin_a, cos_a, 0], [0, 0, 1]])
        offset = np.array([0.03 * (1 - rank) * cos_a, 0.03 * (1 - rank) * sin_a, 0.02 * rank])
        fronts.append(points.reshape(-1, 3) @ rotation.T + offset)
        normals.append(np.repeat(normal, nv, axis=0) @ rotation.T)

        u = np.linspace(0, 1, nu)[:, None] * np.ones((1, nv))
        v = np.ones((nu, 1)) * np.linspace(0, 1, nv)[None, :]
        band_v = (i + (0.5 + (v - 0.5) * (TEXTURE_BAND - 1) / TEXTURE_BAND)) / n_leaves
        uvs.append(np.stack([u.ravel(), band_v.ravel()], -1))
        bands.append(_leaf_texture(species, params.color, rank**1.5, rng))

    # The unit rosette is scaled so its horizontal radius is the canopy radius.
    front = np.concatenate(fronts)
    front *= canopy_radius_mm(params) / 1000 / np.hypot(front[:, 0], front[:, 1]).max()
    back = front - np.concatenate(normals) * LEAF_THICKNESS_M
    back[:, 2] = np.maximum(back[:, 2], 0.0)
    front[:, 2] = np.maximum(front[:, 2], back[:, 2] + 1e-5)

    quads = np.arange((nu - 1) * nv).reshape(nu - 1, nv)[:, :-1].ravel()
    leaf_faces = np.concatenate(
        [np.stack([quads, quads + nv, quads + nv + 1], -1), np.stack([quads, quads + nv + 1, quads + 1], -1)]
    )
    per_leaf = nu * nv
    front_faces = np.concatenate([leaf_faces + i * per_leaf for i in range(n_leaves)])
    n_front = len(front)
    back_faces = front_faces[:, ::-1] + n_front
    if detail.gantry_only:
        corners = front[front_faces]
        normal_z = _unit_normals(corners)[:, 2]
        limit = math.sin(math.radians(GANTRY_MAX_RAY_ANGLE_DEG))
        front_faces, back_faces = front_faces[normal_z > -limit], back_faces[normal_z < limit]
    faces = np.concatenate([front_faces, back_faces]).astype(np.int32)
    uv = np.concatenate(uvs)
    texture = np.concatenate(bands)  # MuJoCo samples image row 0 at texture v = 0
    return PlantMesh(
        vertices=np.concatenate([front, back]).astype(np.float32),
        faces=faces,
        texcoords=np.concatenate([uv, uv]).astype(np.float32),
        texture=(texture * 255).round().astype(np.uint8),
        leaf_count=n_leaves,
    )
