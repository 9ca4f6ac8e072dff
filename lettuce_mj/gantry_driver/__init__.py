"""A driver for a real Grbl v1.1 gantry and its camera: the agent's simulator on the X-Carve.

Modules, one job each: ``config`` (what to connect to, how to sample, the camera's
calibration), ``reports`` (Grbl's status reports and alarm meanings), ``link`` (the serial
line: character-counting streaming, status polls, errors and alarms), ``frames`` (the camera,
read on a thread of its own, every frame timestamped), ``gantry`` (:class:`GrblGantry`, the
agent's ``Simulator`` on the machine) and ``scan`` (a grid scan of the real bed into a scan
store). Nothing here imports MuJoCo: the driver runs on a machine without a GPU or GL.
"""
