"""TOML pieces shared by the study tests (one place for the small model they all run), and two
helpers: write a study folder, read its manifest's stages."""
import json
from pathlib import Path


# The single gear pair with parametric stiffness: p'' + 0.1 p' + (1 + 0.2 cos(Lambda t)) g(p) = 0.1.
GEAR_PAIR_MODEL = """[model]
stiffness = [[1.0]]
damping = [[0.1]]
force = [0.1]
backlash = [1.0]
mesh1_stiffness = [[0.2, 0.0]]
"""

# The paper's two-mesh train as the README's minimal explicit model (dimensionless Eq. 6).
TWO_MESH_MODEL = """[model]
stiffness = [[1.0, 0.3053], [0.6106, 3.4045]]
damping   = [[0.0537, 0.0164], [0.0328, 0.1827]]
force     = [0.0463, 0.1863]
backlash  = [1.0, 1.0]
mesh1_stiffness = [[0.3, 0.0]]
mesh2_stiffness = [[0.3, 0.0]]
"""


# The paper's Table 1 train as dimensional gear data (the [gears] table); no [model] convention.
TABLE1_GEARS = """[gears]
base_radius = [0.10, 0.05, 0.10, 0.05]
inertia = [0.074, 0.0046, 0.0375, 0.0023]
mesh_stiffness = [5e8, 2.5e8]
mesh_damping = [2721.0, 1360.0]
torque = 100.0
characteristic_length = 30e-6
backlash = [30e-6, 30e-6]
mesh1_stiffness = [[0.3, 0.0]]
mesh2_stiffness = [[0.3, 0.0]]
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


def write(d: Path, text: str) -> Path:
    """A study folder `d` holding `text` as its study.toml."""
    d.mkdir(parents=True, exist_ok=True)
    (d / "study.toml").write_text(text)
    return d


def stages(d: Path) -> dict:
    """The stage records of the folder's manifest.json."""
    return json.loads((d / "manifest.json").read_text())["stages"]
