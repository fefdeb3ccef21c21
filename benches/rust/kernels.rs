//! Criterion benchmarks of keplerfast's Rust core, without Python.
//!
//! The engine as the bindings drive it: `SystemSpec::parse("Kepler", ..)` →
//! `.engine(method, dt, compensated, monitor, &y)` →
//! `.advance(Advance::steps(steps).threads(Some(threads)))`, for leapfrog and yoshida4, plain and compensated (monitor off), on
//!
//! - `ensemble`: 1024 orbits × 100 steps, on 1 and 2 threads (2 only if the machine has 2+
//!   cores), and
//! - `single`: 1 orbit × 10^4 steps, 1 thread.
//!
//! Throughput is in elements = orbit-steps, so criterion's "thrpt" line reads directly as
//! orbit-steps per second (1 Gelem/s = 1 ns per orbit-step). Orbits: G·M = 1, a = 1,
//! e = 0.5, random orientation and phase (a fixed seed), dt = P/1000. An engine is built
//! once per benchmark and advanced again on every iteration: the orbits are bound, so a
//! longer integration costs the same per step.
//!
//!     cargo bench --bench kernels                 # full
//!     cargo bench --bench kernels -- --quick      # short
//!     cargo bench --bench kernels -- single       # a filter on the benchmark names

use std::f64::consts::PI;
use std::hint::black_box;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use keplerfast::engine::Advance;
use keplerfast::registry::SystemSpec;

const E: f64 = 0.5;
const DT: f64 = 2.0 * PI / 1000.0; // P/1000 for a = 1, G·M = 1
const METHODS: [&str; 2] = ["leapfrog", "yoshida4"];

fn kepler() -> SystemSpec {
    SystemSpec::parse(
        "Kepler",
        &[("gm".into(), 1.0), ("collision_radius".into(), 0.0)],
    )
    .expect("Kepler system")
}

/// xorshift64*: a reproducible uniform in [0, 1) without a dependency.
struct Rng(u64);

impl Rng {
    fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// `n` orbits of a = 1, eccentricity E, uniform orientation and mean anomaly, flattened (n·6).
fn orbits(n: usize, seed: u64) -> Vec<f64> {
    let mut rng = Rng(seed | 1);
    let b = (1.0 - E * E).sqrt();
    let mut y = Vec::with_capacity(6 * n);
    for _ in 0..n {
        let inc = (2.0 * rng.uniform() - 1.0).acos();
        let raan = 2.0 * PI * rng.uniform();
        let argp = 2.0 * PI * rng.uniform();
        let mean = 2.0 * PI * rng.uniform();
        let mut ecc = mean;
        for _ in 0..50 {
            ecc -= (ecc - E * ecc.sin() - mean) / (1.0 - E * ecc.cos());
        }
        let (se, ce) = ecc.sin_cos();
        let r = 1.0 - E * ce;
        let (xp, yp) = (ce - E, b * se);
        let (vxp, vyp) = (-se / r, b * ce / r);
        let (so, co) = raan.sin_cos();
        let (si, ci) = inc.sin_cos();
        let (sw, cw) = argp.sin_cos();
        let p = [co * cw - so * sw * ci, so * cw + co * sw * ci, sw * si];
        let q = [-co * sw - so * cw * ci, -so * sw + co * cw * ci, cw * si];
        for k in 0..3 {
            y.push(xp * p[k] + yp * q[k]);
        }
        for k in 0..3 {
            y.push(vxp * p[k] + vyp * q[k]);
        }
    }
    y
}

fn thread_counts() -> Vec<usize> {
    let cores = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1);
    if cores >= 2 {
        vec![1, 2]
    } else {
        vec![1]
    }
}

fn bench_case(c: &mut Criterion, group_name: &str, n: usize, steps: u64, threads: &[usize]) {
    let system = kepler();
    let y = orbits(n, 0x6b65_706c_6572);
    let mut group = c.benchmark_group(group_name);
    group.throughput(Throughput::Elements(n as u64 * steps));
    group.warm_up_time(Duration::from_millis(500));
    group.measurement_time(Duration::from_secs(2));
    group.sample_size(20);
    for method in METHODS {
        for compensated in [false, true] {
            for &t in threads {
                let kind = if compensated { "compensated" } else { "plain" };
                let id = BenchmarkId::new(format!("{method}/{kind}"), format!("{t}t"));
                let mut engine = system
                    .engine(method, DT, compensated, false, &y)
                    .expect("engine");
                group.bench_function(id, |bch| {
                    bch.iter(|| {
                        engine
                            .advance(Advance::steps(black_box(steps)).threads(Some(t)))
                            .expect("advance")
                    })
                });
                let mut state = vec![0.0; y.len()];
                engine.states(&mut state);
                assert!(
                    state.iter().all(|v| v.is_finite()),
                    "{method}: non-finite state"
                );
            }
        }
    }
    group.finish();
}

fn ensemble(c: &mut Criterion) {
    bench_case(c, "ensemble_1024x100", 1024, 100, &thread_counts());
}

fn single(c: &mut Criterion) {
    bench_case(c, "single_1x10000", 1, 10_000, &[1]);
}

criterion_group!(benches, ensemble, single);
criterion_main!(benches);
