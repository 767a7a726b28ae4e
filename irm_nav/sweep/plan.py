"""The sweep's grid: which cells, grouped into which programs, each with its checked config.

A cell is one method x scene x reward mode x list values, with all its seeds. The seeds of
a cell, and cells that differ only in traced fields (`Traced` fields, irm_nav/typed_config.py:
learning rates, discount, tau, noises, intrinsic weights), train in ONE compiled program
(`jax.vmap` over runs). Methods, scenes, reward modes and shape-changing fields are
separate programs. A METHODS entry `method:field=value;field=value` is an arm of a method
with fields of its own (td3:agent.policy_delay=1); planner, dwa and random are reference rows
(irm_nav.evaluation.baselines) with nothing to train. The methods are the algorithms of the
registry (irm_nav.agents); a field set for the whole sweep applies to the methods that have
it (`agent.batch_size` to the off-policy ones), and a field no method has is an error.
"""

from __future__ import annotations

import dataclasses
import itertools
import re
import typing
from typing import NamedTuple

import jax

from irm_nav import agents, envs
from irm_nav.evaluation import baselines
from irm_nav.typed_config import ConfigError, require, traced_fields
from irm_nav.training.config import TrainConfig, make_config

RewardMode = typing.get_type_hints(envs.NavConfig)["reward_mode"]  # the env's choices
# The GPU sweep's runs (docs/SWEEP.md, sizing): 1,024 environments per seed, 12M env steps;
# the agent fields apply to the algorithms that have them.
GPU_SIZING = {
    "num_envs": 1024, "total_env_steps": 12_000_000,
    "agent.batch_size": 1024, "agent.buffer_size": 1_000_000, "agent.learning_starts": 100_000, "agent.expl_noise_decay_steps": 6_000_000,
}
# --quick: the test preset's networks and 4 calls of 50 iterations of 16 envs.
QUICK_SIZING = {"total_env_steps": 3_200, "eval.episodes": 100}
QUICK = dict(name="quick", seeds=2, reward_modes=("dense",), bootstrap_reps=2_000)
# fields the sweep's own options set
OWNED = {"algo": "METHODS", "env_name": "SCENES", "env.reward_mode": "REWARDS", "devices": "DEVICES and PARALLEL=envs"}


def default_methods() -> tuple[str, ...]:
    """Every registered algorithm, in the registry's order (the paper's Table 1 first)."""
    return tuple(agents.names())


def method_choices() -> tuple[str, ...]:
    return (*agents.names(), *baselines.NAMES)


@dataclasses.dataclass(frozen=True)
class SweepConfig:
    name: str = "table1"  # results go to <out>/<name>/
    methods: tuple[str, ...] = dataclasses.field(default_factory=default_methods)  # the registry's algorithms; method:field=value;... an arm; planner, dwa, random: reference rows
    seeds: int = 5  # seeds seed, seed + 1, ... (the `seed` training field, 0 unless set)
    scenes: tuple[str, ...] = ("static_maze",)
    reward_modes: tuple[RewardMode, ...] = ("dense", "sparse")
    out: str = "results"
    trace_episodes: int = 3  # test episodes per method drawn in trajectories.png
    bootstrap_reps: int = 10_000  # stratified bootstrap resamples of the IQM intervals
    budget_s: float = 0.0  # start no program after this many seconds (0: no limit)
    quick: bool = False  # the smoke-run sizing on the test preset
    preset: typing.Literal["gpu", "cpu"] = "gpu"  # gpu: GPU_SIZING on the gpu preset; cpu: the cpu preset as it is
    report_only: bool = False  # write the outputs of the saved cells, train nothing
    cells_only: bool = False  # save the cells, write no outputs (a machine without rliable and matplotlib; --report writes them)
    devices: int = 0  # devices of this host a program uses (0: all)
    parallel: typing.Literal["seeds", "envs"] = "seeds"  # what is split over them: the runs, or each run's environments
    train_fields: tuple[str, ...] = ()  # "field=value" or "field=v1|v2" (a list: an axis of the grid), dotted names
    eval_scenes: tuple[str, ...] = ()  # scene specs the trained policies are also tested on (name or name:layouts)
    pair_with: str = "td3"  # the reference cell of the paired comparisons: method, or method:field=value,...
    sets: tuple[typing.Literal["validation", "test"], ...] = ("validation", "test")  # the pair sets played after training; validation only for a sweep that makes a choice
    cache: str = ""  # the persistent compilation cache's folder, or off (irm_nav.training.compile_cache); empty: the default

    def check(self) -> None:
        require(re.fullmatch(r"[\w.-]+", self.name) is not None, f"NAME must be letters, digits, '_', '-' or '.', got {self.name!r}")
        for name in ("methods", "scenes", "reward_modes"):
            values = getattr(self, name)
            require(len(values) >= 1 and len(set(values)) == len(values), f"{name} must list distinct values, got {values}")
        for spec in self.methods:
            parse_method(spec)
        for scene in self.scenes:
            require(scene in envs.names(), f"unknown scene {scene!r}; choose one of: {', '.join(envs.names())}")
        require(len(set(self.eval_scenes)) == len(self.eval_scenes), f"eval_scenes lists a scene twice: {self.eval_scenes}")
        for spec in self.eval_scenes:
            envs.parse_spec(spec)
        require(self.seeds >= 1, f"seeds must be >= 1, got {self.seeds}")
        require(len(self.sets) >= 1 and len(set(self.sets)) == len(self.sets), f"sets must list distinct pair sets, got {self.sets}")
        require(self.sets[-1] == "test" or "test" not in self.sets, f"sets lists test last when it plays both, got {','.join(self.sets)}")
        require(self.trace_episodes >= 0, f"trace_episodes must be >= 0, got {self.trace_episodes}")
        require(self.bootstrap_reps >= 100, f"bootstrap_reps must be >= 100, got {self.bootstrap_reps}")
        require(self.budget_s >= 0, f"budget_s must be >= 0, got {self.budget_s}")
        require(self.devices >= 0, f"devices must be >= 0 (0: all of this host's), got {self.devices}")
        require(not (self.report_only and self.cells_only), "--report and --cells-only exclude each other: one writes only the outputs, the other none")
        method, _, values = self.pair_with.partition(":")
        algos = agents.names()
        require(method in algos, f"PAIR_WITH={self.pair_with!r}: unknown method {method!r}; choose one of: {', '.join(algos)}")
        require(all("=" in item for item in values.split(",")) if values else True, f"PAIR_WITH={self.pair_with!r} must be method or method:field=value,...")
        for item in self.train_fields:
            field, sep, value = item.partition("=")
            require(bool(sep) and bool(value), f"field {item!r} must be field=value")
            require(field not in OWNED, f"set {field} with {OWNED.get(field)}, not {field}=")
            values = value.split("|")
            require(len(set(values)) == len(values), f"{field} lists a value twice: {value}")

    def device_count(self) -> int:
        return self.devices or jax.local_device_count()


def parse_method(spec: str) -> tuple[str, dict[str, str]]:
    """(method, its own fields) of a METHODS entry: `name` or `name:field=value;field=value`."""
    name, _, fields = spec.partition(":")
    choices = method_choices()
    require(name in choices, f"methods={name!r} is not valid; choose one of: {', '.join(map(repr, choices))}")
    items = [item for item in fields.split(";") if item] if fields else []
    require(all("=" in item for item in items), f"method {spec!r} must be name or name:field=value;field=value")
    require(not (items and name in baselines.NAMES), f"method {spec!r}: the reference policies take no fields")
    return name, dict(item.split("=", 1) for item in items)


class Cell(NamedTuple):
    id: str  # file stem under cells/
    method: str
    scene: str
    reward_mode: str
    values: tuple[tuple[str, str], ...]  # the cell's own values (its arm's fields, then the list axes), (field, value)
    config: TrainConfig


def plan(sweep: SweepConfig) -> list[list[Cell]]:
    """The cells, grouped into programs (cells that differ only in traced fields). Every
    config is built and checked here, before anything compiles."""
    fixed, axes = {}, {}
    for item in sweep.train_fields:
        field, _, value = item.partition("=")
        if "|" in value:
            axes[field] = value.split("|")
        else:
            fixed[field] = value
    _check_fields_apply(sweep, {**fixed, **axes})
    programs = []
    for scene, reward_mode, spec in itertools.product(sweep.scenes, sweep.reward_modes, sweep.methods):
        method, own = parse_method(spec)
        if method in baselines.NAMES:  # nothing to train: one cell, tested with the sweep's settings
            config = _train_config(sweep, "td3", scene, reward_mode, fixed, {})
            programs.append([Cell(f"{scene}-{reward_mode}-{method}", method, scene, reward_mode, (), config)])
            continue
        mine = _applicable(method, axes)
        traced = traced_fields(make_config("test", algo=method))
        static_axes = {k: v for k, v in mine.items() if k not in traced}
        hyper_axes = {k: v for k, v in mine.items() if k in traced}
        for static in _combinations(static_axes):
            program = []
            for hyper in _combinations(hyper_axes):
                values = tuple(own.items()) + static + hyper
                config = _train_config(sweep, method, scene, reward_mode, {**fixed, **dict(static + hyper)}, own)
                stem = "-".join([scene, reward_mode, method, *(f"{k}={v}" for k, v in values)])
                program.append(Cell(re.sub(r"[^\w.=-]", "_", stem), method, scene, reward_mode, values, config))
            programs.append(program)
    return programs


def _combinations(axes: dict) -> list[tuple[tuple[str, str], ...]]:
    return [tuple(zip(axes, combo)) for combo in itertools.product(*axes.values())]


def _has_field(method: str, dotted: str) -> bool:
    """Whether the config of `method` has the field `dotted` (agent.batch_size, seed, ...)."""
    node = make_config("test", algo=method)
    for part in dotted.split("."):
        if not dataclasses.is_dataclass(node) or part not in {f.name for f in dataclasses.fields(node)}:
            return False
        node = getattr(node, part)
    return True


def _applicable(method: str, fields: dict) -> dict:
    """The fields of `fields` that the config of `method` has."""
    return {k: v for k, v in fields.items() if _has_field(method, k)}


def _check_fields_apply(sweep: SweepConfig, fields: dict) -> None:
    """A sweep field must apply to at least one of its learning methods."""
    learners = [parse_method(spec)[0] for spec in sweep.methods if parse_method(spec)[0] not in baselines.NAMES]
    for field in fields:
        if learners and not any(_has_field(m, field) for m in learners):
            raise ConfigError(f"no method of the sweep ({', '.join(dict.fromkeys(learners))}) has the field {field!r}; `python -m irm_nav.train --help` lists them")


def _train_config(sweep: SweepConfig, method: str, scene: str, reward_mode: str, shared: dict, own: dict) -> TrainConfig:
    """The config of a cell: the sizing and the sweep's fields where `method` has them, then
    the arm's own fields (which must all be its)."""
    sizing = QUICK_SIZING if sweep.quick else GPU_SIZING if sweep.preset == "gpu" else {}
    preset = "test" if sweep.quick else sweep.preset
    split_envs = {"devices": sweep.device_count()} if sweep.parallel == "envs" else {}
    fields = {**_applicable(method, {**sizing, **shared}), **own, **split_envs}
    return make_config(preset, **fields, algo=method, env_name=scene, **{"env.reward_mode": reward_mode})


def seeds_of(sweep: SweepConfig, config: TrainConfig, method: str | None = None) -> list[int]:
    """The cell's seeds; a deterministic reference policy has one run."""
    return [config.seed] if method in baselines.DETERMINISTIC else [config.seed + i for i in range(sweep.seeds)]
