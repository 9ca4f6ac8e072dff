"""Gantry-core benchmark: render frames/s through the project vs bare mujoco.Renderer, physics speed.

Run alone with ``python scripts/bench_gantry.py`` or through ``scripts/bench.py``.
"""

from __future__ import annotations

import time

import numpy as np
from bench_common import print_rows

from lettuce_mj.beds.bed import load_scene
from lettuce_mj.sim._gl import import_mujoco
from lettuce_mj.sim.gantry import Gantry, GantryConfig

mujoco = import_mujoco()


def _rate(function, frames: int) -> float:
    function()  # warm-up: context creation and first upload
    start = time.perf_counter()
    for _ in range(frames):
        function()
    return frames / (time.perf_counter() - start)


def run(quick: bool = False) -> list[dict]:
    frames = 200 if quick else 1000
    scene = load_scene()
    gantry = Gantry(scene, GantryConfig())
    gantry.teleport(375.0, 375.0)
    model, data, camera = scene.model, gantry.data, gantry.camera
    cases = {
        "gray 64x64": ((64, 64), None, lambda: camera.gray(data, 64, 64)),
        "rgb 256x256": ((256, 256), None, lambda: camera.rgb(data, 256, 256)),
        "depth 64x64": ((64, 64), "depth", lambda: camera.depth(data, 64, 64)),
        "segmentation 64x64": ((64, 64), "segmentation", lambda: camera.segmentation(data, 64, 64)),
    }
    rows = []
    for name, ((height, width), mode, project_call) in cases.items():
        bare = mujoco.Renderer(model, height, width)
        if mode == "depth":
            bare.enable_depth_rendering()
        elif mode == "segmentation":
            bare.enable_segmentation_rendering()

        def bare_call(renderer=bare):
            renderer.update_scene(data, camera=scene.camera_id)
            return renderer.render()

        # interleaved rounds, best of each: load spikes from other processes hit both alike
        project_fps, bare_fps = [], []
        for _ in range(5):
            project_fps.append(_rate(project_call, frames // 5))
            bare_fps.append(_rate(bare_call, frames // 5))
        bare.close()
        project, reference = max(project_fps), max(bare_fps)
        rows.append({"benchmark": f"render {name} (project)", "value": project, "unit": "frames/s"})
        rows.append(
            {"benchmark": f"render {name} (bare mujoco.Renderer)", "value": reference, "unit": "frames/s"}
        )
        rows.append(
            {"benchmark": f"render {name} project/bare", "value": project / reference, "unit": "ratio"}
        )

    culled = Gantry(scene, GantryConfig(cull=True))
    full = Gantry(scene, GantryConfig(cull=False))
    positions = np.random.default_rng(0).uniform(0, 750, (frames // 2, 2))
    for name, gantry_under_test in (("view culling on", culled), ("view culling off", full)):
        gantry_under_test.render_at(0.0, 0.0)  # warm-up: GL context creation
        start = time.perf_counter()
        for position in positions:
            gantry_under_test.render_at(*position)
        rows.append(
            {
                "benchmark": f"Gantry.render_at gray 64x64, random positions, {name}",
                "value": len(positions) / (time.perf_counter() - start),
                "unit": "frames/s",
            }
        )
    culled.close()
    full.close()

    physics_data = mujoco.MjData(model)
    physics_data.ctrl[:] = 0.3
    steps = 5000 if quick else 20000
    start = time.perf_counter()
    for _ in range(steps):
        mujoco.mj_step(model, physics_data)
    rows.append(
        {"benchmark": "physics steps", "value": steps / (time.perf_counter() - start), "unit": "steps/s"}
    )

    mover = Gantry(scene, GantryConfig(mode="physics"))
    start = time.perf_counter()
    samples = mover.move_to(300.0, 0.0)
    rows.append(
        {"benchmark": "300 mm physics move (wall)", "value": time.perf_counter() - start, "unit": "s"}
    )
    rows.append(
        {"benchmark": "300 mm physics move (simulated)", "value": float(samples.times_s[-1]), "unit": "s"}
    )
    rows.append(
        {"benchmark": "300 mm physics move (samples)", "value": float(len(samples)), "unit": "samples"}
    )
    mover.close()
    gantry.close()
    return rows


if __name__ == "__main__":
    print_rows(run())
