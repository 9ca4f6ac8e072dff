"""Procedural plants: determinism, double-sided leaves, sizes in the documented ranges."""

import subprocess
import sys

import numpy as np
import pytest

from lettuce_mj.beds.plants import (
    GANTRY_MAX_RAY_ANGLE_DEG,
    LEAF_COUNT_RANGE,
    LODS,
    SPECIES,
    PlantParams,
    canopy_radius_mm,
    generate_plant,
    params_key,
)

STAGES_DAYS = (15.0, 35.0, 70.0)


def test_mesh_hash_is_stable_across_processes():
    params = PlantParams("oakleaf", seed=11, age_days=40.0, ruffle=0.4)
    code = (
        "from lettuce_mj.beds.plants import PlantParams, generate_plant;"
        "print(generate_plant(PlantParams('oakleaf', seed=11, age_days=40.0, ruffle=0.4)).digest())"
    )
    other = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert other.stdout.strip() == generate_plant(params).digest()


def test_seed_and_parameters_change_the_mesh():
    base = generate_plant(PlantParams("butterhead", seed=1)).digest()
    assert generate_plant(PlantParams("butterhead", seed=2)).digest() != base
    assert generate_plant(PlantParams("butterhead", seed=1, ruffle=0.5)).digest() != base
    keys = {params_key(PlantParams("butterhead", seed=seed), "low") for seed in (1, 2)}
    assert len(keys) == 2


def assert_double_sided(mesh):
    """The second half of the faces is the first half, reversed, on the back sheet."""
    half_faces, half_vertices = len(mesh.faces) // 2, len(mesh.vertices) // 2
    np.testing.assert_array_equal(mesh.faces[half_faces:], mesh.faces[:half_faces, ::-1] + half_vertices)
    normals = mesh.to_trimesh().face_normals
    facing = np.einsum("ij,ij->i", normals[:half_faces], normals[half_faces:])
    assert np.median(facing) < -0.9


def assert_double_sided_for_the_gantry_camera(mesh):
    """Every side of every leaf triangle that a ray of the top-down camera can hit is drawn."""
    half_vertices = len(mesh.vertices) // 2
    front = [tuple(f) for f in mesh.faces if f.max() < half_vertices]
    drawn = {tuple(f) for f in mesh.faces}
    normals_z = mesh.to_trimesh().face_normals[: len(front), 2]
    limit = np.sin(np.radians(GANTRY_MAX_RAY_ANGLE_DEG))
    for (a, b, c), normal_z in zip(front, normals_z, strict=True):
        if normal_z < limit:  # the underside can face the camera
            assert (c + half_vertices, b + half_vertices, a + half_vertices) in drawn
    assert len(mesh.faces) < 2 * len(front)


@pytest.mark.parametrize("species", list(SPECIES))
@pytest.mark.parametrize("age_days", STAGES_DAYS)
def test_every_species_builds_at_three_growth_stages(species, age_days):
    params = PlantParams(species, seed=5, age_days=age_days)
    mesh = generate_plant(params)
    vertices, faces = mesh.vertices, mesh.faces

    assert np.isfinite(vertices).all() and np.isfinite(mesh.texcoords).all()
    assert faces.min() >= 0 and faces.max() < len(vertices)
    assert ((mesh.texcoords >= 0) & (mesh.texcoords <= 1)).all()
    assert mesh.texture.dtype == np.uint8 and mesh.texture.ndim == 3

    assert_double_sided(generate_plant(params, "low"))
    assert_double_sided_for_the_gantry_camera(mesh)

    # Sizes: the canopy radius is the documented one; the plant stands on the bed.
    species_info = SPECIES[species]
    assert mesh.bounding_radius_m * 1000 == pytest.approx(canopy_radius_mm(params), rel=1e-4)
    assert mesh.bounding_radius_m * 1000 <= species_info.max_diameter_mm / 2
    assert vertices[:, 2].min() >= 0
    assert 0 < mesh.height_m * 1000 <= species_info.max_diameter_mm
    assert LEAF_COUNT_RANGE[0] <= mesh.leaf_count <= species_info.max_leaves


def test_older_plants_are_bigger_with_more_leaves():
    meshes = [generate_plant(PlantParams("romaine", seed=3, age_days=age)) for age in STAGES_DAYS]
    radii = [m.bounding_radius_m for m in meshes]
    leaves = [m.leaf_count for m in meshes]
    assert radii == sorted(radii) and leaves == sorted(leaves) and leaves[0] < leaves[-1]


def test_explicit_leaf_count_size_and_colour():
    mesh = generate_plant(PlantParams("brassica", leaf_count=7, size=1.5, color=(0.8, 0.1, 0.1)))
    assert mesh.leaf_count == 7
    default = generate_plant(PlantParams("brassica", leaf_count=7))
    assert mesh.bounding_radius_m == pytest.approx(1.5 * default.bounding_radius_m, rel=1e-4)
    red = mesh.texture[..., 0].astype(int) - mesh.texture[..., 1]
    assert red.mean() > default.texture[..., 0].astype(int).mean() - default.texture[..., 1].mean()


def test_levels_of_detail_order_triangle_counts():
    counts = [len(generate_plant(PlantParams("butterhead"), lod).faces) for lod in LODS]
    assert counts == sorted(counts) and len(set(counts)) == len(counts)


def test_bad_parameters_are_rejected():
    with pytest.raises(ValueError, match="unknown species 'kale'"):
        generate_plant(PlantParams("kale"))
    with pytest.raises(ValueError, match="level of detail"):
        generate_plant(PlantParams("romaine"), lod="ultra")
