"""TOML pieces shared by the study tests (one place for the small model they all run)."""

# The single gear pair with parametric stiffness: p'' + 0.1 p' + (1 + 0.2 cos(Lambda t)) g(p) = 0.1.
GEAR_PAIR_MODEL = """[model]
stiffness = [[1.0]]
damping = [[0.1]]
force = [0.1]
backlash = [1.0]
mesh1_stiffness = [[0.2, 0.0]]
"""
