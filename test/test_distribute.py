"""Robust fitness on a real Dask cluster (two worker processes) against the in-process
run: the same figures, bit for bit; and the in-process path never imports Dask."""

from __future__ import annotations

import math
import subprocess
import sys
import warnings

import numpy as np
import pytest

from adrc_controller.config import ControllerConfig
from pso_tuner import distribute, pso, robust, scenario
from pso_tuner.scenario import RobustScoring

pytestmark = pytest.mark.timeout(240)  # two worker processes start and load the kernels

REF = np.full(300, math.radians(0.4))
NTSM = ControllerConfig(law="ntsm")
PARAMS = ("beta1", "beta2", "beta3")
POS = np.array([[60.0, 600.0, 6000.0], [100.0, 1000.0, 10000.0], [150.0, 3000.0, 500.0],
                [31.2358, 141.5187, 6579.2368], [5.0, 50.0, 500.0]])  # fmt: skip


@pytest.fixture(scope="module")
def plants():
    sc = scenario.load("S4_robust")
    return sc.spread.variations(sc.plant, 4)


@pytest.fixture(scope="module")
def cluster(plants):
    from dask.distributed import LocalCluster

    # the kernels run here first, so the workers load them from numba's cache
    robust.evaluate(NTSM, plants, REF)
    robust.evaluate(NTSM, plants, REF, scoring=RobustScoring(voltage_penalty=1e-3))
    c = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
    try:
        yield c
    finally:
        c.close()


def campaign(plants, backend, scoring=None):
    """Three calls of one fitness: no bound, then bounds that stop some episodes."""
    vs = robust.VariationSet(plants, REF, NTSM)
    fit = robust.RobustFitness(vs, PARAMS, NTSM, scoring, backend)
    first = fit(POS)
    calls = [first, fit(POS, first * [1.01, 0.99, 1.0, 0.5, 2.0]), fit(POS[::-1], first[::-1])]
    return np.array(calls), fit.last_scores, (fit.simulated, fit.samples, fit.pruned, fit.cut)


@pytest.mark.parametrize("scoring", [None, RobustScoring(voltage_penalty=1e-3)])
def test_two_workers_give_the_in_process_fitness_bit_for_bit(plants, cluster, scoring):
    here = campaign(plants, distribute.InProcess(), scoring)
    with distribute.backend(cluster.scheduler_address) as be:
        assert len(be.client.nthreads()) == 2
        there = campaign(plants, be, scoring)
    np.testing.assert_array_equal(there[0], here[0])
    np.testing.assert_array_equal(there[1], here[1])
    assert there[2] == here[2]  # the same episodes ran, to the same length
    assert np.isinf(here[0][1]).any() and np.isfinite(here[0][0]).all()


def test_robust_tuning_on_the_cluster_is_the_in_process_run(plants, cluster):
    from dask.distributed import Client

    s = pso.PSOSettings(iterations=4, particles=6, seed=5)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        here = robust.robust_tune(plants, NTSM, REF, s, progress=False)
        with Client(cluster.scheduler_address) as client:
            be = distribute.DaskCluster(client, chunks=3)  # the caller's client
            there = robust.robust_tune(plants, NTSM, REF, s, progress=False, backend=be)
            be.close()
            assert client.status == "running"  # not the backend's to close
    np.testing.assert_array_equal(there.positions, here.positions)
    np.testing.assert_array_equal(there.fitness, here.fitness)
    np.testing.assert_array_equal(there.info["scores"], here.info["scores"])


def test_the_in_process_path_imports_no_dask():
    code = (
        "import sys, numpy as np, math\n"
        "from pso_tuner import robust, scenario\n"
        "from adrc_controller.config import ControllerConfig\n"
        "sc = scenario.load('S4_robust')\n"
        "plants = sc.spread.variations(sc.plant, 2)\n"
        "robust.evaluate(ControllerConfig(law='ntsm'), plants, np.full(50, 0.007))\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] in ('dask', 'distributed')))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


def test_the_paper_plant_fit_on_the_cluster_is_the_in_process_fit(cluster, tmp_path):
    """``theodolite-paper-plant --dask``: the same fit, its neighbourhood too."""
    import json

    from theodolite_report import paper_plant_page as page

    argv = ["--readings", "--quick", "--popsize", "1", "--maxiter", "2", "--restarts", "1",
            "--only", "R4 driver"]  # fmt: skip
    fits = []
    for where, extra in (("here", []), ("there", ["--dask", cluster.scheduler_address])):
        assert page.main(["--out", str(tmp_path / where), *argv, *extra]) == 0
        data = json.loads((tmp_path / where / "paper_readings.json").read_text())
        fit = data["readings"][0]["fit"]
        fits.append({k: v for k, v in fit.items() if k != "wall_time"})
    assert fits[1] == fits[0]
    assert fits[0]["evaluations"] > 0 and len(fits[0]["around"]) == 2
