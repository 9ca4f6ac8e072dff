"""lettuce_mj: a MuJoCo simulation of the LettuceThink camera gantry over a plant bed.

Importing a submodule that renders selects the offscreen GL backend first (see
:mod:`lettuce_mj.sim._gl`); this package's root imports nothing heavy.
"""

__version__ = "0.1.0"
