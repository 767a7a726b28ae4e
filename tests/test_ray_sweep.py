"""python -m experiments.sweep --ray: a 2-cell quick sweep on a local Ray instance writes the
cells of a local run of the same cells, though a worker dies in its task; a rerun keeps them."""

import json
from pathlib import Path

import jax
import pytest
import ray

from irm_nav.sweep import ray_cluster as ray_sweep
from experiments import sweep
from tests.conftest import SMALL_SWEEP, SMALL_SWEEP_CELLS as IDS
from tests.test_sweep import FILES

# Ray starts its processes with fork + exec, which JAX warns about (there is no deadlock:
# exec follows at once)
pytestmark = [pytest.mark.filterwarnings("ignore:os.fork\\(\\) was called:RuntimeWarning"), pytest.mark.slow]  # a local Ray instance

# The sweep of tests/test_sweep.py (one program of two cells, two actor learning rates, x 2
# seeds): its local run, the `small_sweep` fixture, is the reference, and the Ray workers
# load its compiled programs from the compilation cache of tests/conftest.py.
NAME = sweep.parse_args(SMALL_SWEEP)[0].name  # the folder under OUT
ROOT = Path(__file__).resolve().parents[1]


def read_cells(out: Path) -> dict:
    return {i: json.loads((out / NAME / "cells" / f"{i}.json").read_text()) for i in IDS}


def results(cell: dict) -> dict:
    """What a cell says about training and testing: all but timings and the machine."""
    return {k: v for k, v in cell.items() if k not in ("program", "device", "versions")}


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """A local Ray instance of 2 CPUs whose first worker to start a program dies before
    training it; yields the file in which that worker left its cell ids."""
    died = tmp_path_factory.mktemp("hook") / "died"
    env_vars = {
        "JAX_PLATFORMS": "cpu",
        "PYTHONPATH": str(ROOT),
        "JAX_COMPILATION_CACHE_DIR": jax.config.jax_compilation_cache_dir,
        "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": str(jax.config.jax_persistent_cache_min_compile_time_secs),
        ray_sweep.DIE_ONCE: str(died),
    }
    # workers at the driver's priority: niced, as Ray starts them by default, they would wait
    # for whatever else runs, such as the other pytest-xdist worker of `make test`
    ray.init(num_cpus=2, include_dashboard=False, runtime_env={"env_vars": env_vars}, _system_config={"worker_niceness": 0})
    yield died
    ray.shutdown()


@pytest.fixture(scope="module")
def ray_out(small_sweep, cluster, tmp_path_factory):
    """(OUT, result) of the Ray run; after the local one, so that its workers find its compiled programs."""
    out = tmp_path_factory.mktemp("ray")
    result = sweep.main([*SMALL_SWEEP, f"OUT={out}", "--ray"])
    return out, result


def test_ray_sweep_writes_the_cells_of_a_local_run_though_a_worker_dies(small_sweep, cluster, ray_out):
    out, result = ray_out
    assert small_sweep.result["trained"] == IDS
    assert (result["trained"], result["skipped"], result["left"]) == (IDS, [], [])
    assert cluster.read_text().split() == IDS  # the worker exited in the task; Ray ran the task again
    cells = read_cells(out)
    for i in IDS:
        assert results(cells[i]) == results(small_sweep.cells[i]), i
        assert cells[i]["program"]["cells"] == IDS and cells[i]["program"]["runs"] == 4
    for name in FILES:
        assert (out / NAME / name).stat().st_size > 0, name


def test_a_ray_rerun_keeps_the_saved_cells_and_sends_nothing(ray_out, capsys):
    out, _ = ray_out
    folder = out / NAME / "cells"
    saved = {path.name: path.stat().st_mtime_ns for path in folder.iterdir()}
    capsys.readouterr()
    again = sweep.main([*SMALL_SWEEP, f"OUT={out}", "--ray"])
    assert (again["trained"], again["skipped"]) == ([], IDS)
    printed = capsys.readouterr().out
    assert "done before, skipped" in printed and "sent 0 programs to Ray" in printed
    assert {path.name: path.stat().st_mtime_ns for path in folder.iterdir()} == saved


class FakeRay:
    def __init__(self, gpus: int, node_cpus: list[int]):
        self.gpus, self.node_cpus = gpus, node_cpus

    def cluster_resources(self):
        return {"GPU": self.gpus, "CPU": sum(self.node_cpus)}

    def nodes(self):
        return [{"Alive": True, "Resources": {"CPU": c}} for c in self.node_cpus] + [{"Alive": False, "Resources": {"CPU": 1}}]


def test_tasks_ask_for_gpus_where_there_are_some_else_for_a_whole_node():
    assert ray_sweep.task_resources(FakeRay(gpus=8, node_cpus=[32, 32]), devices=1) == {"num_gpus": 1}
    assert ray_sweep.task_resources(FakeRay(gpus=8, node_cpus=[32, 32]), devices=4) == {"num_gpus": 4}
    assert ray_sweep.task_resources(FakeRay(gpus=0, node_cpus=[0, 16, 8]), devices=1) == {"num_cpus": 8}  # a head without CPUs runs no task


def test_ray_flag_and_its_errors(capsys):
    assert sweep.parse_args(["--quick", "--ray", "10.0.0.1:6379", "SEEDS=2"])[1] == {"--quick": None, "--ray": "10.0.0.1:6379"}
    assert sweep.parse_args(["--ray", "SEEDS=2"])[1] == {"--ray": None}
    assert sweep.parse_args(["SEEDS=2"])[1] == {}
    with pytest.raises(SystemExit) as exit_info:
        sweep.main(["--quick", "BUDGET_S=60", "--ray"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip()
    assert "BUDGET_S does not apply with --ray" in err and "\n" not in err
