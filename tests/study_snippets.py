"""TOML pieces shared by the study tests (one place for the small model they all run)."""

# The single gear pair with parametric stiffness: p'' + 0.1 p' + (1 + 0.2 cos(Lambda t)) g(p) = 0.1.
GEAR_PAIR_MODEL = """[model]
stiffness = [[1.0]]
damping = [[0.1]]
force = [0.1]
backlash = [1.0]
mesh1_stiffness = [[0.2, 0.0]]
"""


def coarse_numerics(stop: float = 1.5) -> str:
    """[hbm], [continuation] (Lambda 0.5 to `stop`) and [stability] coarse enough for a test."""
    return f"""
[hbm]
harmonics = 2
time_points = 64

[continuation]
start = 0.5
stop = {stop}
ds = 0.05
ds_max = 0.1

[stability]
steps = 64
jit = false
"""
