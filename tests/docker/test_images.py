"""The images: the worker carries no FastAPI, scipy or matplotlib; both load the DEM kernels from
the numba cache written at build time instead of compiling them at start."""
from __future__ import annotations

import pytest

pytestmark = [pytest.mark.docker, pytest.mark.timeout(900)]

NO_COMPILE = """
import femdem_rve, femdem_rve.engine
femdem_rve.warmup()
from numba.core.registry import CPUDispatcher
import sys
ds = [o for m in list(sys.modules.values()) if (getattr(m, '__name__', '') or '').startswith('femdem_rve')
      for o in vars(m).values() if isinstance(o, CPUDispatcher)]
misses = {d.py_func.__qualname__: dict(d.stats.cache_misses) for d in ds if d.stats.cache_misses}
hits = sum(sum(d.stats.cache_hits.values()) for d in ds)
print(len(ds), hits, misses)
assert ds and hits > 0 and not misses, misses
"""


@pytest.mark.parametrize("module", ["fastapi", "scipy", "matplotlib", "femdem_macro"])
def test_worker_image_has_no_api_or_plotting_packages(docker_engine, images, module) -> None:
    import docker

    with pytest.raises(docker.errors.ContainerError) as err:
        docker_engine.containers.run("femdem/rve-worker:0.1.0", ["python", "-c", f"import {module}"],
                                     remove=True, network_mode="none")
    assert b"ModuleNotFoundError" in err.value.stderr, err.value.stderr


@pytest.mark.parametrize("image", ["femdem/rve-worker:0.1.0", "femdem/api:0.1.0"])
def test_kernels_load_from_the_image_cache_without_compiling(docker_engine, images, image) -> None:
    out = docker_engine.containers.run(image, ["python", "-c", NO_COMPILE], remove=True, network_mode="none")
    n, hits, misses = out.decode().split(maxsplit=2)
    assert int(n) > 0 and int(hits) > 0 and misses.strip() == "{}", out


def test_worker_image_runs_the_worker_cli(docker_engine, images) -> None:
    out = docker_engine.containers.run("femdem/rve-worker:0.1.0", ["femdem", "worker", "--help"], remove=True,
                                       network_mode="none")
    assert b"--broker" in out
