"""Plant benchmark: mesh generation per species, default-bed scene build (cold and warm
mesh cache), and render frames/s over the default bed.

Run alone with ``python scripts/bench_plants.py [--quick]`` or through ``scripts/bench.py``.
"""

from __future__ import annotations

import os
import sys
import tempfile
import time

import numpy as np
from bench_common import print_rows

from lettuce_mj.beds.bed import load_scene
from lettuce_mj.beds.plants import DEFAULT_LOD, PlantParams, generate_plant
from lettuce_mj.beds.species import SPECIES
from lettuce_mj.sim.gantry import Gantry


def _seconds(function, repeats: int) -> float:
    """Median wall time of ``function`` over ``repeats`` calls."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def _frames_per_s(render, frames: int) -> tuple[float, float]:
    """Frames per wall-clock second and per CPU second of this process (all its threads).

    On a shared machine the CPU-time rate is what an idle machine would give (at 64x64
    llvmpipe rasterises on one thread), the wall-clock rate what this run got.
    """
    render()  # warm-up: context creation and mesh upload
    wall, cpu = time.perf_counter(), time.process_time()
    for _ in range(frames):
        render()
    return frames / (time.perf_counter() - wall), frames / (time.process_time() - cpu)


def run(quick: bool = False) -> list[dict]:
    rows = []
    repeats = 3 if quick else 10
    for name in SPECIES:
        params = PlantParams(name, seed=1, age_days=40.0)
        milliseconds = 1000 * _seconds(lambda p=params: generate_plant(p, DEFAULT_LOD), repeats)
        rows.append({"benchmark": f"mesh generation {name} (40 days)", "value": milliseconds, "unit": "ms"})

    previous = os.environ.get("LETTUCE_MJ_CACHE")
    with tempfile.TemporaryDirectory() as cache:
        os.environ["LETTUCE_MJ_CACHE"] = cache
        try:
            start = time.perf_counter()
            scene = load_scene()
            cold = time.perf_counter() - start
            warm = _seconds(load_scene, 2 if quick else 5)
        finally:
            if previous is None:
                del os.environ["LETTUCE_MJ_CACHE"]
            else:
                os.environ["LETTUCE_MJ_CACHE"] = previous
    rows.append({"benchmark": "default bed scene build (cold cache)", "value": cold, "unit": "s"})
    rows.append({"benchmark": "default bed scene build (warm cache)", "value": warm, "unit": "s"})
    plants, triangles = float(len(scene.object_names)), float(scene.metadata["triangles"])
    rows.append({"benchmark": "default bed plants", "value": plants, "unit": "plants"})
    rows.append({"benchmark": "default bed triangles", "value": triangles, "unit": "triangles"})

    frames = 200 if quick else 1000
    with Gantry(scene) as gantry:
        gantry.teleport(375.0, 375.0)
        camera, data = gantry.camera, gantry.data
        cases = {
            "gray 64x64": lambda: camera.gray(data, 64, 64),
            "rgb 256x256": lambda: camera.rgb(data, 256, 256),
        }
        for name, render in cases.items():
            # The median of three runs, so that a burst of load elsewhere counts less.
            wall, cpu = np.median([_frames_per_s(render, frames // 3) for _ in range(3)], axis=0)
            label = f"default bed render {name}"
            rows.append({"benchmark": label, "value": float(wall), "unit": "frames/s"})
            rows.append({"benchmark": f"{label} per CPU second", "value": float(cpu), "unit": "frames/s"})
    return rows


if __name__ == "__main__":
    print_rows(run(quick="--quick" in sys.argv))
