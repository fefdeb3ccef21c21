//! The engine without Python: batch = solo bit for bit, thread-count independence,
//! reversibility, convergence against the universal-variable solution, fault isolation.

use keplerfast::analytic::universal;
use keplerfast::engine::Advance;
use keplerfast::registry::SystemSpec;

fn kepler_with_collision_radius(radius: f64) -> SystemSpec {
    SystemSpec::parse(
        "Kepler",
        &[("gm".into(), 1.0), ("collision_radius".into(), radius)],
    )
    .unwrap()
}

fn kepler() -> SystemSpec {
    kepler_with_collision_radius(0.0)
}

/// A bound orbit of eccentricity e starting at pericentre, a = 1, tilted by `tilt`.
fn orbit(e: f64, tilt: f64) -> [f64; 6] {
    let rp = 1.0 - e;
    let vp = ((1.0 + e) / rp).sqrt();
    [rp, 0.0, 0.0, 0.0, vp * tilt.cos(), vp * tilt.sin()]
}

fn batch(n: usize) -> Vec<f64> {
    (0..n)
        .flat_map(|i| orbit(0.7 * i as f64 / n as f64, 0.1 * i as f64))
        .collect()
}

fn run(method: &str, y: &[f64], dt: f64, steps: u64, threads: Option<usize>) -> Vec<f64> {
    let mut e = kepler().engine(method, dt, true, false, y).unwrap();
    e.advance(Advance::steps(steps).threads(threads)).unwrap();
    let mut out = vec![0.0; y.len()];
    e.states(&mut out);
    out
}

#[test]
fn batch_equals_solo_bit_for_bit_at_any_thread_count() {
    let y = batch(45);
    for method in ["leapfrog", "yoshida4", "yoshida8", "rk4"] {
        let together = run(method, &y, 0.01, 700, Some(2));
        assert_eq!(together, run(method, &y, 0.01, 700, Some(1)), "{method}");
        for i in [0, 13, 44] {
            let alone = run(method, &y[6 * i..6 * i + 6], 0.01, 700, None);
            assert_eq!(
                &together[6 * i..6 * i + 6],
                &alone[..],
                "{method} orbit {i}"
            );
        }
    }
}

#[test]
fn symmetric_methods_are_reversible() {
    let y = batch(8);
    for method in ["leapfrog", "yoshida4", "yoshida6", "yoshida8"] {
        let there = run(method, &y, 0.004, 2500, None);
        let back = run(method, &there, -0.004, 2500, None);
        let worst = y
            .iter()
            .zip(&back)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(worst < 1e-11, "{method}: {worst}");
    }
}

#[test]
fn leapfrog_converges_at_second_order_to_the_exact_solution() {
    let y = orbit(0.3, 0.2);
    let t = 2.0 * std::f64::consts::PI;
    let (r, _) = universal::propagate(1.0, [y[0], y[1], y[2]], [y[3], y[4], y[5]], t).unwrap();
    let err = |n: u64| {
        let f = run("leapfrog", &y, t / n as f64, n, None);
        ((f[0] - r[0]).powi(2) + (f[1] - r[1]).powi(2) + (f[2] - r[2]).powi(2)).sqrt()
    };
    let order = (err(1000) / err(2000)).log2();
    assert!((order - 2.0).abs() < 0.1, "order {order}");
}

#[test]
fn a_plunging_orbit_stops_alone_and_the_others_are_untouched() {
    // Radial infall from rest at r = 1 reaches r = 0 at t = π/(2√2) ≈ 1.11. The
    // collision radius is checked at every force evaluation, so the step must resolve
    // it: at r = 0.01 the infall covers 1.4e-3 per step of 1e-4.
    let mut y = batch(10);
    y[18..24].copy_from_slice(&[1.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
    let spec = kepler_with_collision_radius(1e-2);
    let mut e = spec.engine("leapfrog", 1e-4, true, false, &y).unwrap();
    e.advance(Advance::steps(20_000)).unwrap();
    let status = e.statuses();
    assert!(status[3].is_some(), "the plunging orbit must stop");
    let (_, step) = status[3].unwrap();
    assert!(
        (10_000..11_200).contains(&step),
        "stopped after {step} steps"
    );
    let mut out = vec![0.0; y.len()];
    e.states(&mut out);
    assert!(out[18..24].iter().all(|v| v.is_finite()));
    for i in [0, 2, 4, 9] {
        assert!(status[i].is_none());
        let mut alone = spec
            .engine("leapfrog", 1e-4, true, false, &y[6 * i..6 * i + 6])
            .unwrap();
        alone.advance(Advance::steps(20_000)).unwrap();
        let mut solo = [0.0; 6];
        alone.states(&mut solo);
        assert_eq!(&out[6 * i..6 * i + 6], &solo[..]);
    }
}

#[test]
fn snapshot_and_restore_continue_bit_for_bit() {
    let y = batch(11);
    let mut a = kepler().engine("yoshida4", 0.01, true, true, &y).unwrap();
    a.advance(Advance::steps(300)).unwrap();
    let mut b = kepler().engine("yoshida4", 0.01, true, true, &y).unwrap();
    b.restore(&a.snapshot()).unwrap();
    a.advance(Advance::steps(200)).unwrap();
    b.advance(Advance::steps(200)).unwrap();
    assert_eq!(a.snapshot(), b.snapshot());
    assert!(b.restore(&a.snapshot()[1..]).is_err());
}
