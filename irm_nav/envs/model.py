"""The scene's MuJoCo model: an MJCF file read (with the package's assets found by name),
the robot made planar when asked, compiled with the control step's physics timestep."""

from __future__ import annotations

from pathlib import Path
from xml.etree import ElementTree

import mujoco

from irm_nav.envs import robot
from irm_nav.typed_config import ConfigError

ASSETS = Path(__file__).resolve().parents[2] / "assets"
SCENES = ASSETS / "scenes"
NUSERDATA = 8  # the userdata slots every scene has (irm_nav/envs/nav_env.py); scenes add theirs after


def load_model(config, edit=None) -> mujoco.MjModel:
    """Compiles the scene for the chosen dynamics mode, after `edit(spec)` (bodies a scene adds
    in code); errors name the file and MuJoCo's message."""
    path = config.mjcf_path()
    try:
        spec = read_spec(path)
        spec.nuserdata = NUSERDATA
        if edit is not None:
            edit(spec)
        if config.dynamics == "planar":
            robot.make_planar(spec)
        model = spec.compile()
    except ConfigError:  # a scene's own check in `edit`: already one line
        raise
    except ValueError as error:
        raise ConfigError(f"scene file {path} could not be loaded: {error}") from error
    model.opt.timestep = config.control_dt / config.resolved_substeps()
    return model


def read_spec(path: Path) -> mujoco.MjSpec:
    """The scene file's spec. An `<include>` that is not found next to the file is looked up
    among the package's assets by its name (`arena.xml`, `p3dx.xml`), so that a scene written
    anywhere can include them as `<include file="arena.xml"/>` (docs/ENVIRONMENT.md)."""
    try:
        root = ElementTree.parse(path).getroot()
    except ElementTree.ParseError as error:
        raise ConfigError(f"scene file {path} could not be loaded: XML parse error: {error}") from error
    includes = list(root.iter("include"))
    if all((path.parent / inc.get("file", "")).is_file() for inc in includes):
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
