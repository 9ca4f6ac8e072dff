"""A Grbl v1.1 emulator of the simulated X-Carve: the gantry as its firmware shows it.

Modules, one job each: ``codes`` (error and alarm numbers), ``lines`` (bytes to cleaned
lines), ``gcode`` (lines to blocks and the parser's modal state), ``settings`` (``$$``),
``motion`` (planned moves driving the MuJoCo actuators), ``machine`` (Grbl's states, commands
and reports), ``protocol`` (bytes in, real-time commands, the 128-byte receive buffer),
``transport`` (the pseudo-terminal and TCP), ``camera`` (the HTTP image side channel),
``view`` (the camera's renders, off the simulation's thread) and ``server`` (the loop that
runs them in simulated time).
"""
