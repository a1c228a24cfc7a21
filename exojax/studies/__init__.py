"""Studies over the simulation: the four-case study, design objectives, optimization, sweeps."""

from exojax.exo.controllers import CONTROLLERS

CASES = ("noexo",) + CONTROLLERS   # the paper's four cases, in its order
