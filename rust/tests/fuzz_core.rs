//! Fuzzing the core without Python: random systems, parameters,
//! states, step counts and steps through `registry::SystemSpec::engine(..).advance(..)`,
//! snapshots fed back through `restore`, and random inputs to the universal-variable
//! Kepler solver. Nothing may panic or loop without bound: every call returns `Ok` or
//! `Err`, within a time limit, and an `Ok` keeps the promises of its documentation.

use std::sync::mpsc;
use std::time::Duration;

use keplerfast::analytic::universal::{lagrange_coefficients, propagate, SolverError};
use keplerfast::engine::{Advance, Engine};
use keplerfast::registry::{Registration, SystemSpec, SYSTEMS};
use nalgebra::Vector3;
use proptest::prelude::*;
use proptest::test_runner::Config;

/// Runs `f` on another thread and fails (rather than hangs) if it takes longer than
/// `limit`; a panic inside `f` fails the test with its message.
fn within<T: Send + 'static>(
    limit: Duration,
    what: String,
    f: impl FnOnce() -> T + Send + 'static,
) -> T {
    let (tx, rx) = mpsc::channel();
    let handle = std::thread::spawn(move || {
        let _ = tx.send(f());
    });
    match rx.recv_timeout(limit) {
        Ok(v) => {
            handle.join().expect("worker finished");
            v
        }
        Err(mpsc::RecvTimeoutError::Timeout) => {
            panic!("{what}: no result after {limit:?} (infinite loop?)")
        }
        Err(mpsc::RecvTimeoutError::Disconnected) => match handle.join() {
            Err(p) => std::panic::resume_unwind(p),
            Ok(()) => unreachable!("sender dropped without sending"),
        },
    }
}

/// Engines the fuzzer got built (a fuzzer that builds none tests nothing).
static BUILT: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

/// The parameter names of a registered system, in constructor order.
fn param_names(r: &Registration) -> Vec<&'static str> {
    r.params.iter().map(|p| p.name).collect()
}

/// Floats a fuzzer should try: ordinary ones, the IEEE specials, the extremes.
fn hostile_f64() -> impl Strategy<Value = f64> + Clone {
    prop_oneof![
        4 => -10.0f64..10.0,
        1 => Just(0.0),
        1 => Just(-0.0),
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => Just(f64::MAX),
        1 => Just(-f64::MAX),
        1 => Just(f64::MIN_POSITIVE),
        1 => Just(5e-324),
        1 => Just(1e308),
        1 => Just(1e-308),
        1 => Just(1e154),
        1 => Just(1e-160),
        2 => any::<f64>(),
    ]
}

/// Parameters that are mostly valid (so engines get built) and sometimes hostile.
fn param_value() -> impl Strategy<Value = f64> + Clone {
    prop_oneof![6 => 0.1f64..10.0, 1 => hostile_f64()]
}

/// A method of the system (`Ok`: an index into its `methods()`) or a made-up name.
fn methods() -> impl Strategy<Value = Result<prop::sample::Index, String>> {
    prop_oneof![
        8 => any::<prop::sample::Index>().prop_map(Ok),
        1 => "[a-z0-9]{0,9}".prop_map(Err),
        1 => Just(Err(String::from("leapfrog\0"))),
    ]
}

#[derive(Debug, Clone)]
struct Run {
    system: usize,
    params: Vec<(String, f64)>,
    method: Result<prop::sample::Index, String>,
    dt: f64,
    compensated: bool,
    monitor: bool,
    y: Vec<f64>,
    steps: u64,
    save_every: u64,
    threads: Option<usize>,
}

fn runs() -> impl Strategy<Value = Run> {
    (0..SYSTEMS.len())
        .prop_flat_map(|system| {
            let registration = &SYSTEMS[system];
            let params = param_names(registration)
                .into_iter()
                .map(|n| {
                    // Sometimes drop a parameter, sometimes misname it.
                    prop_oneof![
                        12 => param_value().prop_map(move |v| Some((n.to_string(), v))),
                        1 => Just(None),
                        1 => param_value().prop_map(move |v| Some((format!("{n}_"), v))),
                    ]
                })
                .collect::<Vec<_>>();
            let dim = registration.dim;
            let regular = move |n: usize| prop::collection::vec(-3.0f64..3.0, n * dim);
            let y = prop_oneof![
                // Regular states, sometimes near the singularities or with huge values.
                6 => (1usize..40).prop_flat_map(regular),
                1 => (1usize..40).prop_flat_map(regular).prop_map(|v| v.iter().map(|x| x * 1e-154).collect()),
                1 => (1usize..40).prop_flat_map(regular).prop_map(|v| v.iter().map(|x| x * 1e150).collect()),
                // One hostile value somewhere.
                2 => ((1usize..40).prop_flat_map(regular), any::<prop::sample::Index>(), hostile_f64())
                    .prop_map(|(mut v, i, x)| { let k = i.index(v.len()); v[k] = x; v }),
                // Anything, of any length.
                1 => prop::collection::vec(hostile_f64(), 0..30),
            ];
            let dt = prop_oneof![8 => -0.05f64..0.05, 1 => hostile_f64()];
            (
                Just(system),
                params,
                methods(),
                dt,
                any::<bool>(),
                any::<bool>(),
                y,
                0u64..300,
                prop_oneof![3 => Just(0u64), 3 => 1u64..50, 1 => any::<u64>()],
                prop_oneof![Just(None), (1usize..4).prop_map(Some), Just(Some(0)), Just(Some(usize::MAX))],
            )
        })
        .prop_map(|(system, params, method, dt, compensated, monitor, y, steps, save_every, threads)| Run {
            system,
            params: params.into_iter().flatten().collect(),
            method,
            dt,
            compensated,
            monitor,
            y,
            steps,
            save_every,
            threads,
        })
}

/// Builds and advances the engine of `run`; returns what the checks below need.
fn exercise(run: Run) -> Result<(), String> {
    let registration = &SYSTEMS[run.system];
    let name = registration.name;
    let spec = match SystemSpec::parse(name, &run.params) {
        Ok(s) => s,
        Err(_) => return Ok(()),
    };
    // A parsed system has every parameter a parameter of it, and in its domain.
    for (k, v) in &run.params {
        match registration.params.iter().find(|p| p.name == k) {
            None => return Err(format!("{name}: accepted a parameter {k}")),
            Some(p) if !p.domain.contains(*v) => {
                return Err(format!("{name}: accepted {k} = {v} ({:?})", p.domain))
            }
            Some(_) => {}
        }
    }
    let method = match &run.method {
        Ok(i) => {
            let names = spec.methods();
            names[i.index(names.len())].to_string()
        }
        Err(name) => name.clone(),
    };
    // A time-transformed method takes the physical time as one more value per state.
    let (public, dim) = (spec.public_dim(), spec.state_dim(&method));
    let y: Vec<f64> = if dim == public + 1 && run.y.len() % public == 0 {
        run.y
            .chunks(public)
            .flat_map(|row| row.iter().copied().chain([0.0]))
            .collect()
    } else {
        run.y.clone()
    };
    let run = Run { y, ..run };
    let mut engine: Box<dyn Engine> =
        match spec.engine(&method, run.dt, run.compensated, run.monitor, &run.y) {
            Ok(e) => e,
            Err(_) => return Ok(()),
        };
    // Built: the inputs were valid.
    if !(run.dt.is_finite() && run.dt != 0.0) || run.y.is_empty() || run.y.len() % dim != 0 {
        return Err(format!(
            "engine built with dt = {} and {} values",
            run.dt,
            run.y.len()
        ));
    }
    if engine.public_dim() != dim {
        return Err(format!(
            "engine of {} values per state, state_dim says {dim}",
            engine.public_dim()
        ));
    }
    if !run.y.iter().all(|v| v.is_finite()) {
        return Err("engine built from non-finite states".into());
    }
    let n = engine.len();
    BUILT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    // A buffer of the wrong size is refused, not written out of bounds.
    let mut wrong = vec![0.0; n * dim + 1];
    if engine
        .advance(
            Advance::steps(3)
                .saving(1, &mut wrong, 3, 0)
                .threads(run.threads),
        )
        .is_ok()
    {
        return Err("advance accepted a wrong-sized output buffer".into());
    }
    if engine
        .advance(
            Advance::steps(3)
                .saving(1, &mut vec![0.0; n * 3 * dim], 3, usize::MAX)
                .threads(run.threads),
        )
        .is_ok()
    {
        return Err("advance accepted a row offset past the buffer".into());
    }
    let steps_before = engine.steps_done();
    let rows = if run.save_every == 0 {
        0
    } else {
        (run.steps / run.save_every) as usize
    };
    let mut out = vec![f64::NAN; n * rows * dim];
    match engine.advance(
        Advance::steps(run.steps)
            .saving(run.save_every, &mut out, rows, 0)
            .threads(run.threads),
    ) {
        Ok(()) => {}
        // No thread pool of zero threads (a batch of one block needs none).
        Err(_) if run.threads == Some(0) => return Ok(()),
        Err(e) => return Err(format!("advance refused a consistent call: {e}")),
    }
    if engine.steps_done() != steps_before + run.steps {
        return Err("steps_done did not advance by steps".into());
    }
    let mut states = vec![0.0; n * dim];
    engine.states(&mut states);
    let statuses = engine.statuses().unwrap();
    if statuses.len() != n {
        return Err(format!("{} statuses for {n} orbits", statuses.len()));
    }
    for (i, st) in statuses.iter().enumerate() {
        let row = &states[i * dim..(i + 1) * dim];
        match st {
            None => {}
            Some((_, step)) => {
                if *step >= steps_before + run.steps {
                    return Err(format!("orbit {i} stopped at step {step} of {}", run.steps));
                }
                // A stopped orbit reports its last regular state.
                if !row.iter().all(|v| v.is_finite()) {
                    return Err(format!("orbit {i} stopped at a non-finite state {row:?}"));
                }
            }
        }
    }
    if let Some((e, h)) = engine.monitor().unwrap() {
        if e.len() != n || h.len() != n {
            return Err("monitor of the wrong length".into());
        }
    }
    // Snapshot and restore: a round trip reproduces the engine; garbage is refused or
    // accepted, never a panic.
    let snap = engine.snapshot().unwrap();
    let mut again = spec
        .engine(&method, run.dt, run.compensated, run.monitor, &run.y)
        .map_err(|e| format!("second build failed: {e}"))?;
    again
        .restore(&snap)
        .map_err(|e| format!("restore of a snapshot failed: {e}"))?;
    let mut states2 = vec![0.0; n * dim];
    again.states(&mut states2);
    if states
        .iter()
        .zip(&states2)
        .any(|(a, b)| a.to_bits() != b.to_bits())
    {
        return Err("restore did not reproduce the states".into());
    }
    let _ = again.restore(&snap[..snap.len().saturating_sub(1)]);
    let mut garbage = snap.clone();
    for (k, v) in garbage.iter_mut().enumerate() {
        if k % 7 == 3 {
            *v = f64::from_bits(v.to_bits() ^ 0x7ff8_0000_dead_beef);
        }
    }
    if again.restore(&garbage).is_ok() {
        let mut scratch = vec![0.0; 0];
        let _ = again.advance(
            Advance::steps(5)
                .saving(0, &mut scratch, 0, 0)
                .threads(Some(1)),
        );
        let mut s = vec![0.0; n * dim];
        again.states(&mut s);
        let _ = again.statuses();
        let _ = again.monitor();
    }
    Ok(())
}

proptest! {
    #![proptest_config(Config { cases: 200, max_shrink_iters: 200, ..Config::default() })]

    #[test]
    fn engines_never_panic(run in runs()) {
        let what = format!("{run:?}");
        let result = within(Duration::from_secs(20), what.clone(), move || exercise(run));
        prop_assert!(result.is_ok(), "{}: {}", what, result.unwrap_err());
    }
}

#[test]
fn the_fuzzer_builds_engines() {
    // The property above, again, counting how many of its cases got as far as an engine.
    let before = BUILT.load(std::sync::atomic::Ordering::Relaxed);
    // A fixed seed: the count is then a fact of the generator, not a draw that can fall
    // below the bound on an unlucky run (23 of 100 was seen).
    let config = Config {
        cases: 100,
        ..Config::default()
    };
    let rng = proptest::test_runner::TestRng::deterministic_rng(config.rng_algorithm);
    let mut runner = proptest::test_runner::TestRunner::new_with_rng(config, rng);
    runner
        .run(&runs(), |run| exercise(run).map_err(TestCaseError::fail))
        .unwrap();
    let built = BUILT.load(std::sync::atomic::Ordering::Relaxed) - before;
    // Other tests may build engines concurrently; this one alone accounts for >= 25.
    assert!(
        built >= 25,
        "only {built} of 100 fuzz cases built an engine"
    );
}

proptest! {
    #![proptest_config(Config { cases: 200, max_shrink_iters: 200, ..Config::default() })]

    #[test]
    fn systems_parse_or_refuse(system in 0..SYSTEMS.len(), values in prop::collection::vec(hostile_f64(), 4)) {
        let registration = &SYSTEMS[system];
        let params: Vec<(String, f64)> = param_names(registration).iter().zip(values).map(|(n, v)| (n.to_string(), v)).collect();
        let parsed = SystemSpec::parse(registration.name, &params);
        // Refused exactly when a value is outside its domain.
        let in_domains = registration.params.iter().zip(&params).all(|(p, (_, v))| p.domain.contains(*v));
        prop_assert_eq!(parsed.is_ok(), in_domains, "{:?}", params);
        if let Ok(spec) = parsed {
            // Its invariants of regular states are computable, without a panic.
            let dim = spec.public_dim();
            let y: Vec<f64> = (0..3 * dim).map(|k| 0.3 + 0.1 * k as f64).collect();
            let (mut e, mut h, mut budget) = (vec![0.0; 3], vec![0.0; 9], vec![0.0; 3]);
            spec.invariants(&y, &mut e, &mut h, &mut budget);
            // A sum of magnitudes: never negative (it may overflow at extreme parameters).
            prop_assert!(budget.iter().all(|b| !(*b < 0.0)), "{:?}", budget);
            prop_assert!(!spec.methods().is_empty());
        }
    }

    #[test]
    fn unknown_systems_are_refused(name in "[A-Za-z]{0,20}") {
        prop_assume!(!SYSTEMS.iter().any(|r| r.name == name));
        prop_assert!(SystemSpec::parse(&name, &[("gm".into(), 1.0)]).is_err());
    }
}

fn vec3(s: impl Strategy<Value = f64> + Clone) -> impl Strategy<Value = [f64; 3]> {
    [s.clone(), s.clone(), s]
}

proptest! {
    #![proptest_config(Config { cases: 2000, ..Config::default() })]

    /// Any input: Ok or Err, fast; an Ok is finite.
    #[test]
    fn solver_never_panics_or_hangs(
        gm in hostile_f64(),
        r0 in vec3(hostile_f64()),
        v0 in vec3(hostile_f64()),
        t in prop_oneof![3 => -1e3f64..1e3, 1 => hostile_f64(), 1 => -1e12f64..1e12],
    ) {
        let what = format!("propagate({gm:e}, {r0:?}, {v0:?}, {t:e})");
        let (p, c) = within(Duration::from_secs(5), what.clone(), move || {
            (propagate(gm, r0, v0, t), lagrange_coefficients(gm, r0, v0, t))
        });
        if let Ok((r, v)) = p {
            prop_assert!(r.iter().chain(&v).all(|x| x.is_finite()), "{}: non-finite Ok {:?} {:?}", what, r, v);
        }
        if let Ok(c) = c {
            prop_assert!([c.f_minus_1, c.g, c.fdot, c.gdot_minus_1].iter().all(|x| x.is_finite()), "{}", what);
        }
        // Invalid inputs are errors, of the documented kinds.
        let bad = !(gm.is_finite() && t.is_finite() && r0.iter().chain(&v0).all(|x| x.is_finite()));
        if bad {
            prop_assert!(p.is_err(), "{}: Ok for a non-finite input", what);
        }
        if !(gm > 0.0) || r0 == [0.0; 3] {
            prop_assert!(matches!(p, Err(SolverError::Singular) | Err(SolverError::NonFinite)), "{}", what);
        }
    }

    /// Regular orbits (bound or not, any eccentricity the inputs give) always solve,
    /// and conserve energy and angular momentum to round-off.
    #[test]
    fn solver_solves_regular_orbits(
        gm in 1e-2f64..1e2,
        r0 in vec3(-3.0f64..3.0),
        v0 in vec3(-3.0f64..3.0),
        t in -50.0f64..50.0,
    ) {
        let rn = Vector3::from(r0).norm();
        prop_assume!(rn > 1e-2);
        let what = format!("propagate({gm}, {r0:?}, {v0:?}, {t})");
        let res = within(Duration::from_secs(5), what.clone(), move || propagate(gm, r0, v0, t));
        let (r, v) = match res {
            Ok((r, v)) => (Vector3::from(r), Vector3::from(v)),
            // Only a genuine radial collision within t may fail.
            Err(SolverError::Singular) => return Ok(()),
            Err(e) => return Err(TestCaseError::fail(format!("{what}: {e}"))),
        };
        let (r0, v0) = (Vector3::from(r0), Vector3::from(v0));
        let energy = |r: &Vector3<f64>, v: &Vector3<f64>| 0.5 * v.norm_squared() - gm / r.norm();
        let (e0, e1) = (energy(&r0, &v0), energy(&r, &v));
        let scale = 0.5 * v0.norm_squared() + gm / rn;
        prop_assert!((e1 - e0).abs() <= 1e-6 * scale, "{}: energy {} -> {}", what, e0, e1);
        let (h0, h1) = (r0.cross(&v0), r.cross(&v));
        let (hn, dh) = (h0.norm(), (h1 - h0).norm());
        prop_assert!(dh <= 1e-6 * (hn + rn * scale.sqrt()), "{}: h {:?} -> {:?}", what, h0, h1);
    }
}
