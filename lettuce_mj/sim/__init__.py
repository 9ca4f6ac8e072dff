"""The simulated gantry: MJCF model, physics, camera, offscreen GL, workspace, scene."""
