"""Events and chosen output times: located on the method's own trajectory, never
changing the run, the same in a batch as alone, across chunking and checkpoints; bad
input refused before any work."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import keplerfast as kf
from keplerfast import checkpoint

KEPLER = kf.Kepler()
APSIDES = [kf.Event("pericentre"), kf.Event("apocentre")]


def orbits(n: int = 37) -> np.ndarray:
    rng = np.random.default_rng(3)
    e = rng.uniform(0.05, 0.8, n)
    return kf.state_from_elements(
        1.0, rng.uniform(0.7, 1.5, n), e, rng.uniform(0, np.pi, n), rng.uniform(0, 6, n), rng.uniform(0, 6, n),
        rng.uniform(-3, 3, n),
    )


def same_events(a: kf.Events, b: kf.Events) -> bool:
    return all(np.array_equal(getattr(a, k), getattr(b, k)) for k in ("orbit", "event", "t", "y"))


@pytest.mark.parametrize("method", ["leapfrog", "yoshida6", "rk4", "wh", "kepler"])
def test_events_leave_the_run_alone_and_a_batch_finds_each_orbits_solo_events(method: str) -> None:
    y0 = orbits()
    dt, steps = 0.01, 2_500
    plain = kf.integrate(KEPLER, y0, dt, steps, method=method)
    traj = kf.integrate(KEPLER, y0, dt, steps, method=method, events=APSIDES, threads=2)
    assert np.array_equal(plain.final, traj.final)
    assert np.array_equal(plain.y, traj.y)
    ev = traj.events
    assert np.all(np.diff(ev.orbit) >= 0) and len(ev) > 2 * len(y0)
    one_thread = kf.integrate(KEPLER, y0, dt, steps, method=method, events=APSIDES, threads=1)
    assert same_events(ev, one_thread.events)
    for i in (0, 11, 36):
        alone = kf.integrate(KEPLER, y0[i], dt, steps, method=method, events=APSIDES).events
        mine = ev.select(orbit=i)
        assert np.array_equal(alone.event, mine.event) and np.array_equal(alone.t, mine.t)
        assert np.array_equal(alone.y, mine.y) and np.all(alone.orbit == 0)


def test_events_do_not_depend_on_how_the_run_is_stepped() -> None:
    y0 = orbits(9)
    whole = kf.integrate(KEPLER, y0, 0.01, 3_000, method="yoshida4", events=APSIDES).events
    sim = kf.Simulation(KEPLER, y0, 0.01, "yoshida4", events=APSIDES)
    for n in (1, 7, 992, 1, 999, 1_000):
        sim.step(n)
    assert sim.steps_done == 3_000
    assert same_events(sim.events, whole)


def test_the_apsides_are_where_r_dot_v_vanishes_and_alternate() -> None:
    traj = kf.integrate(KEPLER, orbits(5), 0.005, 4_000, method="yoshida8", events=APSIDES)
    ev = traj.events
    r, v = ev.y[:, :3], ev.y[:, 3:]
    assert np.all(np.abs(np.sum(r * v, axis=1)) < 1e-10 * np.linalg.norm(r, axis=1) * np.linalg.norm(v, axis=1))
    for i in range(5):
        kinds = ev.select(orbit=i).event
        assert np.all(np.diff(kinds) != 0)
    # Pericentre inside apocentre.
    peri, apo = ev.select(event=0), ev.select(event=1)
    assert np.all(np.linalg.norm(peri.y[:, :3], axis=1).max() < np.linalg.norm(apo.y[:, :3], axis=1).min() + 1.0)


def test_apsides_of_two_body_and_radial_kepler_match_the_kepler_problem() -> None:
    gm = 1.0
    y0 = kf.state_from_elements(gm, 1.0, 0.4, 0.0, 0.0, 0.0, 1.0)  # planar, past pericentre
    ref = kf.integrate(kf.Kepler(gm), y0, 0.002, 10_000, method="yoshida8", events=APSIDES).events
    two = kf.TwoBody(m1=0.25, m2=0.75)
    rel = two.from_relative(np.zeros(3), np.array([0.01, 0.0, 0.0]), y0[:3], y0[3:])
    tb = kf.integrate(two, rel, 0.002, 10_000, method="yoshida8", events=APSIDES).events
    r = np.hypot(y0[0], y0[1])
    polar = [r, np.arctan2(y0[1], y0[0]), (y0[:2] @ y0[3:5]) / r, (y0[0] * y0[4] - y0[1] * y0[3]) / r**2]
    rk = kf.integrate(kf.RadialKepler(gm), polar, 0.002, 10_000, method="yoshida8", events=APSIDES).events
    assert np.array_equal(ref.event, tb.event) and np.array_equal(ref.event, rk.event)
    assert np.allclose(tb.t, ref.t, atol=1e-9) and np.allclose(rk.t, ref.t, atol=1e-9)
    # The apsidal angles of a Newtonian orbit: no advance.
    for ev in (ref, tb, rk):
        assert np.all(np.abs(ev.apsidal_advance(0)) < 1e-9)


def test_a_time_transformed_method_reports_events_in_physical_time() -> None:
    y0 = kf.state_from_elements(1.0, 1.0, 0.9)  # at pericentre
    traj = kf.integrate(KEPLER, y0, 0.01, 5_000, method="logh4", events=[kf.Event("pericentre")])
    t = traj.events.t
    assert t.size >= 5
    assert np.allclose(t, 2 * np.pi * np.arange(1, t.size + 1), rtol=0, atol=1e-6)
    with pytest.raises(ValueError, match="t_eval"):
        kf.integrate(KEPLER, y0, 0.01, 5_000, method="logh4", t_eval=[1.0])


def test_a_terminal_event_stops_that_orbit_only() -> None:
    y0 = orbits(6)
    free = kf.integrate(KEPLER, y0, 0.01, 400, method="yoshida4", save_every=100)
    first_apo = kf.integrate(KEPLER, y0, 0.01, 400, method="yoshida4", events=APSIDES)
    traj = kf.integrate(KEPLER, y0, 0.01, 400, method="yoshida4", save_every=100,
                        events=[kf.Event("pericentre"), kf.Event("apocentre", terminal=True)])
    for i in range(6):
        apo = first_apo.events.select(orbit=i, event=1)
        mine = traj.events.select(orbit=i)
        if apo.t.size == 0:
            assert traj.status[i] == "ok" and np.array_equal(traj.final[i], free.final[i])
            continue
        assert traj.status[i] == "event"
        assert mine.event[-1] == 1 and mine.t[-1] == apo.t[0]
        assert np.array_equal(traj.final[i], apo.y[0]) and np.array_equal(traj.y[i, -1], apo.y[0])
        assert traj.stop_step[i] * 0.01 <= apo.t[0] <= (traj.stop_step[i] + 1) * 0.01
    assert set(traj.status) == {"ok", "event"}


def test_a_resumed_run_has_the_events_of_an_uninterrupted_one(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "run.ckpt"
    copies: list[bytes] = []
    write = checkpoint.write_file

    def keep_copy(*args: object, **kwargs: object) -> None:
        write(*args, **kwargs)  # type: ignore[arg-type]
        copies.append(path.read_bytes())

    monkeypatch.setattr(checkpoint, "write_file", keep_copy)
    y0, times = orbits(8), np.linspace(0.0, 30.0, 17)
    kwargs = dict(method="yoshida6", events=APSIDES + [kf.Event.crossing(0, 0.0, -1, terminal=True)], t_eval=times)
    whole = kf.integrate(KEPLER, y0, 0.01, 3_000, **kwargs, checkpoint=path, checkpoint_every=700)
    monkeypatch.undo()
    plain = kf.integrate(KEPLER, y0, 0.01, 3_000, **kwargs)
    assert same_events(whole.events, plain.events)
    assert len(copies) == 1 + 3_000 // 700
    for data in copies:
        path.write_bytes(data)
        resumed = kf.resume(path)
        assert same_events(resumed.events, plain.events)
        assert np.array_equal(resumed.y, plain.y, equal_nan=True)
        assert np.array_equal(resumed.final, plain.final)
        assert list(resumed.status) == list(plain.status)


@pytest.mark.parametrize("method", ["yoshida8", "rk4", "kepler"])
def test_t_eval_states_are_sub_steps_and_the_run_is_undisturbed(method: str) -> None:
    y0 = orbits(5)
    dt, steps = 0.01, 1_000
    times = np.array([0.0, 0.004, 0.01, 0.5, 3.14159, 7.0, 9.999, 10.0])
    traj = kf.integrate(KEPLER, y0, dt, steps, method=method, t_eval=times)
    plain = kf.integrate(KEPLER, y0, dt, steps, method=method, save_every=100)
    assert np.array_equal(traj.t, times) and traj.y.shape == (5, times.size, 6)
    assert np.array_equal(traj.final, plain.final)
    # On the grid: the run's own states.
    assert np.array_equal(traj.y[:, 0], y0)
    assert np.array_equal(traj.y[:, 5], plain.y[:, 7]) and np.array_equal(traj.y[:, -1], plain.final)
    # Off it: the method's accuracy, against the exact solution.
    exact = kf.propagate_kepler(1.0, y0, times)
    tolerance = {"yoshida8": 1e-9, "rk4": 1e-5, "kepler": 1e-12}[method]
    assert np.max(np.abs(traj.y - exact)) < tolerance
    # Backwards: the same times from the end, decreasing.
    back = kf.integrate(KEPLER, plain.final, -dt, steps, method=method, t_eval=-times)
    assert np.max(np.abs(back.y[:, -1] - y0)) < 10 * tolerance


def test_t_eval_after_a_stop_is_nan() -> None:
    y0 = orbits(3)
    traj = kf.integrate(KEPLER, y0, 0.01, 1_000, method="leapfrog", t_eval=np.linspace(0, 10, 11),
                        events=[kf.Event("apocentre", terminal=True)])
    for i in range(3):
        if traj.status[i] == "event":
            t_stop = traj.events.select(orbit=i).t[-1]
            assert np.all(np.isnan(traj.y[i, traj.t > t_stop]))
            assert np.all(np.isfinite(traj.y[i, traj.t <= t_stop]))


def test_crossings_of_the_spherical_pendulum_and_of_a_batch_shape() -> None:
    p = kf.SphericalPendulum(length=1.0, g=9.81)
    y0 = np.array([[[0.8, 0.0, 0.0, 1.5], [1.2, 0.5, 0.3, 2.0]]])  # batch shape (1, 2)
    traj = kf.integrate(p, y0, 1e-3, 5_000, method="yoshida4", save_every=1,
                        events=[kf.Event.crossing(2, 0.0, direction=-1)])  # θ̇ falls through 0: θ at its top
    ev = traj.events
    assert ev.batch_shape == (1, 2) and set(ev.orbit) == {0, 1}
    assert np.all(np.abs(ev.y[:, 2]) < 1e-9)
    # Each is a turning point of θ between the saved steps around it.
    for orbit, t, theta in zip(ev.orbit, ev.t, ev.y[:, 0]):
        k = int(t / 1e-3)
        saved = traj.y[0, orbit, k : k + 2, 0]
        assert theta >= saved.max() - 1e-12
    assert ev.periods().shape[:2] == (1, 2)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(events=[kf.Event("pericentre")], system=kf.SimplePendulum()), "events"),
        (dict(events=[kf.Event.crossing(6, 0.0)]), "events: crossing index 6"),
        (dict(events=["perihelion"]), "events: unknown event kind"),
        (dict(events=[42]), "events"),
        (dict(t_eval=[0.0, 2.0, 1.0]), "t_eval: times must be monotonic"),
        (dict(t_eval=[0.0, 11.0]), "t_eval: times must lie within"),
        (dict(t_eval=[-0.5]), "t_eval: times must lie within"),
        (dict(t_eval=[[1.0]]), "t_eval: expected a 1-D"),
        (dict(t_eval=[np.nan]), "t_eval: every time must be finite"),
        (dict(t_eval=[1.0], save_every=10), "save_every"),
    ],
)
def test_bad_events_and_times_are_refused_before_any_work(kwargs: dict, match: str) -> None:
    system = kwargs.pop("system", KEPLER)
    y0 = np.zeros(system.dim)
    y0[0] = 1.0
    if system is KEPLER:
        y0[4] = 1.0
    with pytest.raises((ValueError, TypeError), match=match):
        kf.integrate(system, y0, 0.01, 1_000, **kwargs)


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: kf.Event.crossing(0, float("inf")), "crossing value"),
        (lambda: kf.Event.crossing(0, 0.0, 2), "crossing direction"),
        (lambda: kf.Event.crossing(-1, 0.0), "crossing index"),
        (lambda: kf.Event("apsis"), "unknown event kind"),
    ],
)
def test_bad_event_specifications_are_refused(make, match: str) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ValueError, match=match):
        make()


def test_dask_gathers_the_events_of_every_chunk_with_global_orbit_indices() -> None:
    da = pytest.importorskip("dask.array")
    import keplerfast.dask as kfd

    y0 = orbits(23)
    kwargs = dict(method="yoshida4", events=APSIDES + [kf.Event("apocentre", terminal=True)], t_eval=[0.0, 1.5, 12.0])
    local = kf.integrate(KEPLER, y0, 0.01, 1_200, **kwargs)
    lazy = kfd.integrate(KEPLER, da.from_array(y0, chunks=7), 0.01, 1_200, **kwargs)
    assert np.array_equal(lazy.t, local.t)
    got = lazy.compute(scheduler="synchronous")
    assert same_events(got.events, local.events)
    assert np.array_equal(got.y, local.y, equal_nan=True) and np.array_equal(got.final, local.final)
    assert list(got.status) == list(local.status)


def test_the_command_line_records_events_and_chosen_times(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from keplerfast import cli, runfile

    out = tmp_path / "run.npz"
    argv = ["run", "kepler", "--gm", "1", "--elements", "1,0.6,0.1,0,0,0", "--dt", "1e-3", "--steps", "2e4",
            "--event", "pericentre", "--event", "crossing:1:0:-1", "--t-eval", "0,1.5,19.5", "-o", str(out)]
    assert cli.main(argv) == 0
    assert "events (pericentre, crossing:1:0:down)" in capsys.readouterr().out
    traj, meta = runfile.read(out)
    direct = kf.integrate(kf.Kepler(), kf.state_from_elements(1.0, 1.0, 0.6, 0.1), 1e-3, 20_000, t_eval=[0, 1.5, 19.5],
                          events=[kf.Event("pericentre"), kf.Event.crossing(1, 0.0, -1)])
    assert same_events(traj.events, direct.events) and np.array_equal(traj.y, direct.y)
    assert [e["kind"] for e in meta["events"]] == ["pericentre", "crossing"]
    for bad in (["--event", "perihelion"], ["--event", "crossing:x"], ["--event", "crossing:9"],
                ["--t-eval", "0,30"], ["--t-eval", "1", "--save-every", "10"]):
        code = cli.main(argv[:10] + bad + ["-o", str(tmp_path / "bad.npz")])
        assert code == 2
        err = capsys.readouterr().err
        assert err.startswith("keplerfast: error:") and ("--event" in err or "--t-eval" in err or "--save-every" in err), err
    pytest.importorskip("matplotlib")
    assert cli.main(["plot", str(out), "-o", str(tmp_path / "orbit.png")]) == 0
    assert (tmp_path / "orbit.png").stat().st_size > 0


def grazing_pendulums() -> tuple[kf.System, np.ndarray, float, float, float]:
    """A pendulum of amplitude A from the bottom and a crossing value just below A: near
    each turning point the angle passes the value up and back down within 0.3 of a step
    of T/200, so most such pairs fall inside one step, with the angle below the value at
    both of its ends."""
    pendulum = kf.SimplePendulum(length=1.0, g=1.0)
    amplitude = 1.0
    period = float(kf.pendulum_period(1.0, 1.0, amplitude))
    dt = period / 200.37   # incommensurate: the turning points fall at every phase of a step
    # θ ≈ A − ½ sin(A)·τ² about a turning point: the pair lasts 2·sqrt(2(A − c)/sin A).
    half_width = 0.15 * dt
    value = amplitude - np.sin(amplitude) * half_width**2 / 2
    y0 = np.array([[0.0, 2 * np.sin(amplitude / 2)]])   # at the bottom, moving up (g = l = 1)
    return pendulum, y0, dt, value, period


# Methods whose own amplitude is within the pair's half-width of A at this step (a
# coarser method's pendulum turns back elsewhere), one of them a processed method.
@pytest.mark.parametrize("method", ["yoshida8", "yoshida6", "bcm8p"])
def test_two_crossings_inside_one_step_are_both_found(method: str) -> None:
    pendulum, y0, dt, value, period = grazing_pendulums()
    steps = int(40 * period / dt)
    up_and_down = [kf.Event.crossing(0, value), kf.Event.crossing(0, value, +1), kf.Event.crossing(0, value, -1)]
    ev = kf.integrate(pendulum, y0, dt, steps, method=method, events=up_and_down).events
    # Each turning point at the top is one upward crossing and one downward one, 40 of each.
    assert len(ev.select(event=1)) == len(ev.select(event=2)) == 40
    both = ev.select(event=0)
    assert len(both) == 80 and np.all(np.diff(both.t) > 0)
    t_up, t_down = ev.select(event=1).t, ev.select(event=2).t
    assert np.array_equal(both.t[0::2], t_up) and np.array_equal(both.t[1::2], t_down)
    steps_of = np.floor(both.t / dt)
    inside_one_step = np.count_nonzero(steps_of[0::2] == steps_of[1::2])
    assert inside_one_step > 20, "most pairs fall inside one step (the case a sign test misses)"
    # Where the method's own trajectory is at the value...
    assert np.all(np.abs(both.y[:, 0] - value) < 1e-12)
    # ...and where a run at a sixteenth of the step, which sees each pair as two sign
    # changes, finds them (both runs within the method's accuracy of the true times).
    fine = kf.integrate(pendulum, y0, dt / 16, 16 * steps, method=method, events=up_and_down[:1]).events
    assert len(fine) == 80
    # (Near a turning point a crossing's time is sensitive to the amplitude's error.)
    assert np.max(np.abs(both.t - fine.t)) < 1e-8


def test_grazing_passes_are_found_alike_in_a_batch_alone_and_in_pieces() -> None:
    pendulum, y0, dt, value, period = grazing_pendulums()
    batch = np.concatenate([y0 * (1 + 1e-3 * k) for k in range(-20, 20)])
    events = [kf.Event.crossing(0, value)]
    steps = int(10 * period / dt)
    whole = kf.integrate(pendulum, batch, dt, steps, method="yoshida4", events=events, threads=2).events
    assert len(whole) > len(batch)
    sim = kf.Simulation(pendulum, batch, dt, "yoshida4", events=events)
    for n in (1, 3, steps // 2, steps - steps // 2 - 4):
        sim.step(n, threads=1)
    assert same_events(sim.events, whole)
    for i in (0, 20, 39):
        alone = kf.integrate(pendulum, batch[i], dt, steps, method="yoshida4", events=events).events
        mine = whole.select(orbit=i)
        assert np.array_equal(alone.t, mine.t) and np.array_equal(alone.y, mine.y)
