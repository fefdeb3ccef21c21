"""`keplerfast.dask.integrate` on a real two-process `dask.distributed` cluster gives
bit for bit the local result; systems (sent to the workers) pickle by value."""

from __future__ import annotations

import pickle
from typing import Iterator

import numpy as np
import pytest

import keplerfast as kf
from keplerfast import _catalog

import dask.array as da  # noqa: E402  (the test extra installs dask)
import distributed  # noqa: E402
import keplerfast.dask as kd  # noqa: E402

FIELDS = ("t", "y", "final", "status", "stop_step", "max_energy_error", "max_angular_momentum_error")


def bits(a: object) -> np.ndarray:
    arr = np.asarray(a)
    return arr.view(np.uint64) if arr.dtype == np.float64 else arr


def assert_bit_identical(got: kf.Trajectory, want: kf.Trajectory) -> None:
    for name in FIELDS:
        g, w = getattr(got, name), getattr(want, name)
        if w is None:
            assert g is None, name
            continue
        assert np.asarray(g).shape == np.asarray(w).shape and np.asarray(g).dtype == np.asarray(w).dtype, name
        assert np.array_equal(bits(g), bits(w)), name
    assert got.steps == want.steps and got.system == want.system and got.method == want.method


@pytest.fixture(scope="module")
def client() -> Iterator[object]:
    with distributed.LocalCluster(
        n_workers=2, processes=True, threads_per_worker=1, dashboard_address=None
    ) as cluster, distributed.Client(cluster) as c:
        yield c


def states(n: int, seed: int) -> np.ndarray:
    """Bound orbits of many shapes; every 17th falls onto the centre (stops early)."""
    rng = np.random.default_rng(seed)
    y = kf.state_from_elements(
        1.0, rng.uniform(0.5, 2.0, n), rng.uniform(0.0, 0.9, n), rng.uniform(0, np.pi, n),
        rng.uniform(0, 2 * np.pi, n), rng.uniform(0, 2 * np.pi, n), rng.uniform(0, 2 * np.pi, n),
    )
    y[::17, 3:] = 0.0
    return y


def test_distributed_result_is_bit_identical_to_local(client: object) -> None:
    system = kf.Kepler(collision_radius=1e-2)
    y = states(90, seed=1)
    # Uneven chunks along the orbits, and the state axis split too (it is rechunked).
    y0 = da.from_array(y, chunks=((7, 40, 43), (4, 2)))
    kwargs = dict(method="yoshida6", save_every=97, monitor=True)
    local = kf.integrate(system, y, 2e-3, 3_000, **kwargs)
    remote = kd.integrate(system, y0, 2e-3, 3_000, **kwargs)
    assert remote.y.shape == local.y.shape and remote.y.numblocks[0] == 3
    assert isinstance(remote.t, np.ndarray)
    assert "collision" in local.status.tolist()
    assert_bit_identical(remote.compute(), local)
    # The Dask arrays on their own give the same numbers.
    assert np.array_equal(bits(remote.final.compute()), bits(local.final))
    assert remote.status.compute().tolist() == local.status.tolist()


def test_pendulums_unmonitored_without_save_every(client: object) -> None:
    system = kf.SphericalPendulum(length=2.0)
    y = np.column_stack([np.linspace(0.2, 2.8, 50), np.zeros(50), np.zeros(50), np.linspace(-1, 1, 50)])
    local = kf.integrate(system, y, 1e-3, 2_000, "leapfrog")
    remote = kd.integrate(system, da.from_array(y, chunks=(13, 4)), 1e-3, 2_000, "leapfrog")
    assert remote.max_energy_error is None
    assert_bit_identical(remote.compute(), local)


def test_runs_without_a_cluster_on_the_local_scheduler() -> None:
    y = states(20, seed=2)
    local = kf.integrate(kf.Kepler(), y, 1e-3, 500, save_every=100)
    remote = kd.integrate(kf.Kepler(), da.from_array(y, chunks=(6, 6)), 1e-3, 500, save_every=100)
    assert_bit_identical(remote.compute(scheduler="sync"), local)


@pytest.mark.parametrize(
    "args, kwargs, error, match",
    [
        ((kf.Kepler(), np.zeros((4, 5)), 1e-3, 10), {}, ValueError, r"\(n, 6\)"),
        ((kf.Kepler(), np.zeros(6), 1e-3, 10), {}, ValueError, r"\(n, 6\)"),
        ((kf.Kepler(), np.ones((4, 6)), 0.0, 10), {}, ValueError, "dt"),
        ((kf.Kepler(), np.ones((4, 6)), 1e-3, -1), {}, ValueError, "steps"),
        ((kf.Kepler(), np.ones((4, 6)), 1e-3, 10), {"method": "euler"}, ValueError, "method"),
        ((kf.Kepler(), np.ones((4, 6)), 1e-3, 10), {"save_every": 0}, ValueError, "save_every"),
        ((kf.Kepler(), np.ones((4, 6)), 1e-3, 10), {"progress": True}, ValueError, "progress"),
        (("kepler", np.ones((4, 6)), 1e-3, 10), {}, TypeError, "system"),
        ((kf.Kepler(), np.ones((4, 6), dtype=bool), 1e-3, 10), {}, TypeError, "y0"),
    ],
)
def test_bad_input_is_refused_before_any_work(args: tuple, kwargs: dict, error: type, match: str) -> None:
    with pytest.raises(error, match=match):
        kd.integrate(*args, **kwargs)


def test_unknown_chunk_sizes_are_refused() -> None:
    y = da.from_array(np.ones((10, 6)), chunks=(5, 6))
    with pytest.raises(ValueError, match="compute_chunk_sizes"):
        kd.integrate(kf.Kepler(), y[y[:, 0] > 0], 1e-3, 10)


def exported_systems() -> list[kf.System]:
    """One instance of every exported system, with non-default values where it takes them."""
    made = []
    for cls in _catalog.system_classes().values():
        import dataclasses

        values = {f.name: 0.75 for f in dataclasses.fields(cls) if f.init and f.default is dataclasses.MISSING}
        made.append(cls(**values))
    return made


@pytest.mark.parametrize("system", exported_systems(), ids=lambda s: type(s).__name__)
def test_every_exported_system_pickles_by_value(system: kf.System) -> None:
    back = pickle.loads(pickle.dumps(system))
    assert back == system and type(back) is type(system) and hash(back) == hash(system)
    y = np.full(system.dim, 0.3)
    assert np.array_equal(back.energy(y), system.energy(y))


def test_every_system_class_is_covered() -> None:
    names = {type(s).__name__ for s in exported_systems()}
    assert {"Kepler", "SimplePendulum", "SphericalPendulum", "RadialKepler", "TwoBody"} <= names


def test_time_transformed_method_gives_each_orbit_its_times() -> None:
    y = states(12, seed=3)
    y[::17, 3:] = [0.0, 1.0, 0.0]  # no plunging orbit: this test is about the times
    local = kf.integrate(kf.Kepler(), y, 1e-2, 400, "logh", save_every=50)
    remote = kd.integrate(kf.Kepler(), da.from_array(y, chunks=(5, 6)), 1e-2, 400, "logh", save_every=50)
    assert remote.t.shape == local.t.shape == (12, 9)
    assert_bit_identical(remote.compute(scheduler="sync"), local)
