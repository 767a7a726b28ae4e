"""The scene's MuJoCo model: an MJCF file read (with the package's assets found by name), its
robot's file swapped in for the scenes' `p3dx.xml`, the robot made planar when asked,
compiled with the control step's physics timestep."""

from __future__ import annotations

from pathlib import Path
from xml.etree import ElementTree

import mujoco

from irm_nav.envs import robot
from irm_nav.typed_config import ConfigError

ASSETS = Path(__file__).resolve().parents[2] / "assets"
SCENES = ASSETS / "scenes"
NUSERDATA = 8  # the userdata slots every scene has (irm_nav/envs/nav_env.py); scenes add theirs after
ROBOT_INCLUDE = robot.P3DX.mjcf  # the robot file the scenes include; config.robot's file replaces it


def load_model(config, edit=None) -> mujoco.MjModel:
    """Compiles the scene for the chosen dynamics mode, after `edit(spec)` (bodies a scene adds
    in code); errors name the file and MuJoCo's message."""
    path = config.mjcf_path()
    chosen = robot.get(config.robot)
    try:
        spec = read_spec(path, chosen.mjcf)
        spec.nuserdata = NUSERDATA
        if edit is not None:
            edit(spec)
        if config.dynamics == "planar":
            robot.make_planar(spec, chosen)
        model = spec.compile()
    except ConfigError:  # a scene's own check in `edit`: already one line
        raise
    except ValueError as error:
        raise ConfigError(f"scene file {path} could not be loaded: {error}") from error
    model.opt.timestep = config.control_dt / config.resolved_substeps()
    return model


def read_spec(path: Path, robot_file: str = ROBOT_INCLUDE) -> mujoco.MjSpec:
    """The scene file's spec, with `robot_file` (a robot's file among the package's assets)
    included where the scene includes `p3dx.xml`. An `<include>` that is not found next to
    the file is looked up among the package's assets by its name (`arena.xml`, `p3dx.xml`),
    so that a scene written anywhere can include them as `<include file="arena.xml"/>`
    (docs/ENVIRONMENT.md)."""
    try:
        root = ElementTree.parse(path).getroot()
    except ElementTree.ParseError as error:
        raise ConfigError(f"scene file {path} could not be loaded: XML parse error: {error}") from error
    includes = list(root.iter("include"))
    if robot_file != ROBOT_INCLUDE:
        robots = [inc for inc in includes if Path(inc.get("file", "")).name == ROBOT_INCLUDE]
        if not robots:
            raise ConfigError(f"scene file {path} includes no {ROBOT_INCLUDE}, which the robot's file {robot_file} would replace")
        for inc in robots:
            inc.set("file", robot_file)
    elif all((path.parent / inc.get("file", "")).is_file() for inc in includes):
        return mujoco.MjSpec.from_file(str(path))
    for inc in includes:
        name = inc.get("file", "")
        for candidate in (path.parent / name, ASSETS / Path(name).name):
            if candidate.is_file():
                inc.set("file", str(candidate.resolve()))
                break
        else:
            choices = ", ".join(sorted(p.name for p in ASSETS.glob("*.xml")))
            raise ConfigError(f"scene file {path}: include {name!r} is neither next to it nor one of the package's assets ({choices})")
    return mujoco.MjSpec.from_string(ElementTree.tostring(root, encoding="unicode"))
