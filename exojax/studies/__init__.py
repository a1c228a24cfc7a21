"""Studies over the simulation: the four-case study, design objectives, optimization, sweeps."""

CASES = ("noexo", "passive", "mic", "mac")   # the paper's four cases, in its order
