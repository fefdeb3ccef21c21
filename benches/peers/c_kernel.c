/*
 * Plain-C reference kernels for the Kepler problem (the "hardware limit" peer).
 *
 * Units: G*M = gm (1 in the harness); acceleration a = -gm r / |r|^3.
 * State of one orbit: [x, y, z, vx, vy, vz] of the relative coordinate.
 *
 * Integrators
 *   leapfrog : kick(h/2) drift(h) kick(h/2), kick-drift-kick Stormer-Verlet.
 *              The force at the end of a step is cached and used for the first
 *              half-kick of the next one: ONE force evaluation per step. The two
 *              half-kicks are NOT merged into a full kick (the state after every
 *              step is synchronised, as a user of the library sees it).
 *   yoshida4 : the triple jump, three such KDK leapfrogs of h*w1, h*w0, h*w1,
 *              w1 = 1/(2 - 2^(1/3)), w0 = -2^(1/3)/(2 - 2^(1/3)); each stage
 *              reuses the cached force: THREE force evaluations per step.
 *
 * Layouts
 *   *_soa    : structure of arrays (x[n], y[n], ..., vz[n]), orbits processed in
 *              blocks of KF_BLOCK that stay in L1; the inner loop runs over the
 *              orbits of a block so the compiler vectorises it (sqrt and division
 *              are IEEE-exact vector instructions; no fast-math is needed). One
 *              pass over the block per KDK stage (Yoshida-4: three passes a step).
 *   *_scalar : one orbit at a time (array of structures, n x 6), every step in
 *              registers; this is the latency-bound single-orbit speed.
 *
 * Threads: blocks (SoA) or orbits (scalar) are split statically over `threads`
 * threads with OpenMP when compiled with -fopenmp, else with pthreads.
 * Results never depend on the thread count (each orbit is independent).
 *
 * Every entry point returns the wall time of the kernel in nanoseconds
 * (CLOCK_MONOTONIC), or a negative number on failure.
 *
 * Build (done by c_peer.py at run time):
 *   cc -O3 -march=native -shared -fPIC -fno-math-errno -ffp-contract=off \
 *      [-fopenmp | -pthread] c_kernel.c -o libkfpeer.so -lm
 * -fno-math-errno and -ffp-contract=off change no result bits relative to strict
 * IEEE evaluation of the source (the first only drops the errno side effect of
 * sqrt so the loop can vectorise; the second forbids fusing a*b+c into an FMA,
 * matching Rust's semantics). Pass fp_contract=True in c_peer.build() to allow
 * FMA contraction.
 */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stddef.h>
#include <stdlib.h>
#include <time.h>
#ifdef _OPENMP
#include <omp.h>
#else
#include <pthread.h>
#endif

#ifndef KF_BLOCK
#define KF_BLOCK 256
#endif

static double now_ns(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e9 + (double)ts.tv_nsec;
}

/* w1, w0 of the triple jump, computed once at load time in the same way as the
   Python side (cbrt is correctly rounded enough for the benchmark; the values are
   also exported so the Python side can check them). */
static double yoshida_w1(void) { return 1.0 / (2.0 - cbrt(2.0)); }
static double yoshida_w0(void) { return -cbrt(2.0) / (2.0 - cbrt(2.0)); }

double kf_yoshida_w1(void) { return yoshida_w1(); }
double kf_yoshida_w0(void) { return yoshida_w0(); }

int kf_has_openmp(void) {
#ifdef _OPENMP
    return 1;
#else
    return 0;
#endif
}

int kf_block_size(void) { return KF_BLOCK; }

/* ------------------------------------------------------------------------- */
/* Parallel-for over [0, nitems) in static contiguous chunks.                 */

typedef void (*item_fn)(void *ctx, long lo, long hi);

#ifndef _OPENMP
typedef struct {
    item_fn fn;
    void *ctx;
    long lo, hi;
} pt_job;

static void *pt_run(void *arg) {
    pt_job *j = (pt_job *)arg;
    if (j->hi > j->lo) j->fn(j->ctx, j->lo, j->hi);
    return NULL;
}
#endif

static int parallel_for(item_fn fn, void *ctx, long nitems, int threads) {
    if (threads < 1) threads = 1;
    if (threads > nitems) threads = (int)(nitems > 0 ? nitems : 1);
    if (threads == 1) {
        fn(ctx, 0, nitems);
        return 0;
    }
#ifdef _OPENMP
#pragma omp parallel num_threads(threads)
    {
        int t = omp_get_thread_num();
        int nt = omp_get_num_threads();
        long lo = nitems * t / nt;
        long hi = nitems * (t + 1) / nt;
        if (hi > lo) fn(ctx, lo, hi);
    }
    return 0;
#else
    pthread_t *tid = (pthread_t *)malloc(sizeof(pthread_t) * (size_t)threads);
    pt_job *jobs = (pt_job *)malloc(sizeof(pt_job) * (size_t)threads);
    if (!tid || !jobs) {
        free(tid);
        free(jobs);
        return -1;
    }
    for (int t = 0; t < threads; t++) {
        jobs[t].fn = fn;
        jobs[t].ctx = ctx;
        jobs[t].lo = nitems * t / threads;
        jobs[t].hi = nitems * (t + 1) / threads;
    }
    int started = 0; /* threads 1..started are running */
    for (int t = 1; t < threads; t++) {
        if (pthread_create(&tid[t], NULL, pt_run, &jobs[t]) != 0) break;
        started = t;
    }
    pt_run(&jobs[0]);
    /* the share of any thread that failed to start runs here */
    for (int t = started + 1; t < threads; t++) pt_run(&jobs[t]);
    for (int t = 1; t <= started; t++) pthread_join(tid[t], NULL);
    free(tid);
    free(jobs);
    return 0;
#endif
}

/* ------------------------------------------------------------------------- */
/* SoA kernels                                                                */

typedef struct {
    double *x, *y, *z, *vx, *vy, *vz;
    long n;
    long steps;
    double h;
    double gm;
} soa_ctx;

static inline void soa_force(int m, const double *restrict x, const double *restrict y,
                             const double *restrict z, double *restrict ax,
                             double *restrict ay, double *restrict az, double gm) {
    for (int i = 0; i < m; i++) {
        double r2 = x[i] * x[i] + y[i] * y[i] + z[i] * z[i];
        double s = gm / (r2 * sqrt(r2));
        ax[i] = -s * x[i];
        ay[i] = -s * y[i];
        az[i] = -s * z[i];
    }
}

/* One KDK stage of length h over the m orbits of a block, force cached in a*.  */
static inline void soa_kdk(int m, double *restrict x, double *restrict y, double *restrict z,
                           double *restrict vx, double *restrict vy, double *restrict vz,
                           double *restrict ax, double *restrict ay, double *restrict az,
                           double h, double gm) {
    const double hh = 0.5 * h;
    for (int i = 0; i < m; i++) {
        double ux = vx[i] + hh * ax[i];
        double uy = vy[i] + hh * ay[i];
        double uz = vz[i] + hh * az[i];
        double qx = x[i] + h * ux;
        double qy = y[i] + h * uy;
        double qz = z[i] + h * uz;
        double r2 = qx * qx + qy * qy + qz * qz;
        double s = gm / (r2 * sqrt(r2));
        double bx = -s * qx;
        double by = -s * qy;
        double bz = -s * qz;
        x[i] = qx;
        y[i] = qy;
        z[i] = qz;
        vx[i] = ux + hh * bx;
        vy[i] = uy + hh * by;
        vz[i] = uz + hh * bz;
        ax[i] = bx;
        ay[i] = by;
        az[i] = bz;
    }
}

/* The three KDK stages of a Yoshida-4 step, fused into one pass over the block
   (same operations, same order per orbit as three soa_kdk calls, so the same
   bits). Used only when compiled with -DKF_Y4_FUSED: it is slower. */
static inline void soa_y4(int m, double *restrict x, double *restrict y, double *restrict z,
                          double *restrict vx, double *restrict vy, double *restrict vz,
                          double *restrict ax, double *restrict ay, double *restrict az,
                          double h1, double h0, double gm) {
    const double hh1 = 0.5 * h1, hh0 = 0.5 * h0;
    for (int i = 0; i < m; i++) {
        double px = x[i], py = y[i], pz = z[i];
        double ux = vx[i], uy = vy[i], uz = vz[i];
        double bx = ax[i], by = ay[i], bz = az[i];
        double r2, s;
        /* stage 1: h1 */
        ux += hh1 * bx; uy += hh1 * by; uz += hh1 * bz;
        px += h1 * ux; py += h1 * uy; pz += h1 * uz;
        r2 = px * px + py * py + pz * pz;
        s = gm / (r2 * sqrt(r2));
        bx = -s * px; by = -s * py; bz = -s * pz;
        ux += hh1 * bx; uy += hh1 * by; uz += hh1 * bz;
        /* stage 2: h0 (negative) */
        ux += hh0 * bx; uy += hh0 * by; uz += hh0 * bz;
        px += h0 * ux; py += h0 * uy; pz += h0 * uz;
        r2 = px * px + py * py + pz * pz;
        s = gm / (r2 * sqrt(r2));
        bx = -s * px; by = -s * py; bz = -s * pz;
        ux += hh0 * bx; uy += hh0 * by; uz += hh0 * bz;
        /* stage 3: h1 */
        ux += hh1 * bx; uy += hh1 * by; uz += hh1 * bz;
        px += h1 * ux; py += h1 * uy; pz += h1 * uz;
        r2 = px * px + py * py + pz * pz;
        s = gm / (r2 * sqrt(r2));
        bx = -s * px; by = -s * py; bz = -s * pz;
        ux += hh1 * bx; uy += hh1 * by; uz += hh1 * bz;
        x[i] = px; y[i] = py; z[i] = pz;
        vx[i] = ux; vy[i] = uy; vz[i] = uz;
        ax[i] = bx; ay[i] = by; az[i] = bz;
    }
}

static void soa_leapfrog_blocks(void *vctx, long blo, long bhi) {
    soa_ctx *c = (soa_ctx *)vctx;
    double ax[KF_BLOCK] __attribute__((aligned(64)));
    double ay[KF_BLOCK] __attribute__((aligned(64)));
    double az[KF_BLOCK] __attribute__((aligned(64)));
    for (long b = blo; b < bhi; b++) {
        long off = b * KF_BLOCK;
        int m = (int)((c->n - off) < KF_BLOCK ? (c->n - off) : KF_BLOCK);
        double *x = c->x + off, *y = c->y + off, *z = c->z + off;
        double *vx = c->vx + off, *vy = c->vy + off, *vz = c->vz + off;
        soa_force(m, x, y, z, ax, ay, az, c->gm);
        for (long s = 0; s < c->steps; s++)
            soa_kdk(m, x, y, z, vx, vy, vz, ax, ay, az, c->h, c->gm);
    }
}

static void soa_yoshida4_blocks(void *vctx, long blo, long bhi) {
    soa_ctx *c = (soa_ctx *)vctx;
    double ax[KF_BLOCK] __attribute__((aligned(64)));
    double ay[KF_BLOCK] __attribute__((aligned(64)));
    double az[KF_BLOCK] __attribute__((aligned(64)));
    const double h1 = yoshida_w1() * c->h, h0 = yoshida_w0() * c->h;
    for (long b = blo; b < bhi; b++) {
        long off = b * KF_BLOCK;
        int m = (int)((c->n - off) < KF_BLOCK ? (c->n - off) : KF_BLOCK);
        double *x = c->x + off, *y = c->y + off, *z = c->z + off;
        double *vx = c->vx + off, *vy = c->vy + off, *vz = c->vz + off;
        soa_force(m, x, y, z, ax, ay, az, c->gm);
#ifdef KF_Y4_FUSED
        for (long s = 0; s < c->steps; s++)
            soa_y4(m, x, y, z, vx, vy, vz, ax, ay, az, h1, h0, c->gm);
#else
        /* three vectorised passes over the L1-resident block: measured ~1.8x faster
           than the fused single pass (soa_y4) with GCC 12 on AVX-512 hardware */
        for (long s = 0; s < c->steps; s++) {
            soa_kdk(m, x, y, z, vx, vy, vz, ax, ay, az, h1, c->gm);
            soa_kdk(m, x, y, z, vx, vy, vz, ax, ay, az, h0, c->gm);
            soa_kdk(m, x, y, z, vx, vy, vz, ax, ay, az, h1, c->gm);
        }
#endif
    }
}

static double run_soa(item_fn fn, double *x, double *y, double *z, double *vx, double *vy,
                      double *vz, long n, long steps, double h, double gm, int threads) {
    if (n < 0 || steps < 0) return -1.0;
    soa_ctx c = {x, y, z, vx, vy, vz, n, steps, h, gm};
    long nblocks = (n + KF_BLOCK - 1) / KF_BLOCK;
    double t0 = now_ns();
    if (parallel_for(fn, &c, nblocks, threads) != 0) return -1.0;
    return now_ns() - t0;
}

double kf_leapfrog_soa(double *x, double *y, double *z, double *vx, double *vy, double *vz,
                       long n, long steps, double h, double gm, int threads) {
    return run_soa(soa_leapfrog_blocks, x, y, z, vx, vy, vz, n, steps, h, gm, threads);
}

double kf_yoshida4_soa(double *x, double *y, double *z, double *vx, double *vy, double *vz,
                       long n, long steps, double h, double gm, int threads) {
    return run_soa(soa_yoshida4_blocks, x, y, z, vx, vy, vz, n, steps, h, gm, threads);
}

/* ------------------------------------------------------------------------- */
/* Scalar (one orbit at a time) kernels, state AoS n x 6.                     */

typedef struct {
    double *s;
    long steps;
    double h;
    double gm;
} aos_ctx;

/* noinline: keeps the compiler from vectorising the loop over orbits, so this
   really is the one-orbit (latency-bound) speed. */
__attribute__((noinline)) static void leapfrog_one(double *restrict st, long steps, double h,
                                                   double gm) {
    const double hh = 0.5 * h;
    double x = st[0], y = st[1], z = st[2], vx = st[3], vy = st[4], vz = st[5];
    double r2 = x * x + y * y + z * z;
    double s = gm / (r2 * sqrt(r2));
    double ax = -s * x, ay = -s * y, az = -s * z;
    for (long k = 0; k < steps; k++) {
        vx += hh * ax; vy += hh * ay; vz += hh * az;
        x += h * vx; y += h * vy; z += h * vz;
        r2 = x * x + y * y + z * z;
        s = gm / (r2 * sqrt(r2));
        ax = -s * x; ay = -s * y; az = -s * z;
        vx += hh * ax; vy += hh * ay; vz += hh * az;
    }
    st[0] = x; st[1] = y; st[2] = z; st[3] = vx; st[4] = vy; st[5] = vz;
}

__attribute__((noinline)) static void yoshida4_one(double *restrict st, long steps, double h,
                                                   double gm) {
    const double h1 = yoshida_w1() * h, h0 = yoshida_w0() * h;
    const double hh1 = 0.5 * h1, hh0 = 0.5 * h0;
    double x = st[0], y = st[1], z = st[2], vx = st[3], vy = st[4], vz = st[5];
    double r2 = x * x + y * y + z * z;
    double s = gm / (r2 * sqrt(r2));
    double ax = -s * x, ay = -s * y, az = -s * z;
    for (long k = 0; k < steps; k++) {
        vx += hh1 * ax; vy += hh1 * ay; vz += hh1 * az;
        x += h1 * vx; y += h1 * vy; z += h1 * vz;
        r2 = x * x + y * y + z * z;
        s = gm / (r2 * sqrt(r2));
        ax = -s * x; ay = -s * y; az = -s * z;
        vx += hh1 * ax; vy += hh1 * ay; vz += hh1 * az;

        vx += hh0 * ax; vy += hh0 * ay; vz += hh0 * az;
        x += h0 * vx; y += h0 * vy; z += h0 * vz;
        r2 = x * x + y * y + z * z;
        s = gm / (r2 * sqrt(r2));
        ax = -s * x; ay = -s * y; az = -s * z;
        vx += hh0 * ax; vy += hh0 * ay; vz += hh0 * az;

        vx += hh1 * ax; vy += hh1 * ay; vz += hh1 * az;
        x += h1 * vx; y += h1 * vy; z += h1 * vz;
        r2 = x * x + y * y + z * z;
        s = gm / (r2 * sqrt(r2));
        ax = -s * x; ay = -s * y; az = -s * z;
        vx += hh1 * ax; vy += hh1 * ay; vz += hh1 * az;
    }
    st[0] = x; st[1] = y; st[2] = z; st[3] = vx; st[4] = vy; st[5] = vz;
}

static void aos_leapfrog_items(void *vctx, long lo, long hi) {
    aos_ctx *c = (aos_ctx *)vctx;
    for (long i = lo; i < hi; i++) leapfrog_one(c->s + 6 * i, c->steps, c->h, c->gm);
}

static void aos_yoshida4_items(void *vctx, long lo, long hi) {
    aos_ctx *c = (aos_ctx *)vctx;
    for (long i = lo; i < hi; i++) yoshida4_one(c->s + 6 * i, c->steps, c->h, c->gm);
}

static double run_aos(item_fn fn, double *state, long n, long steps, double h, double gm,
                      int threads) {
    if (n < 0 || steps < 0) return -1.0;
    aos_ctx c = {state, steps, h, gm};
    double t0 = now_ns();
    if (parallel_for(fn, &c, n, threads) != 0) return -1.0;
    return now_ns() - t0;
}

double kf_leapfrog_scalar(double *state, long n, long steps, double h, double gm, int threads) {
    return run_aos(aos_leapfrog_items, state, n, steps, h, gm, threads);
}

double kf_yoshida4_scalar(double *state, long n, long steps, double h, double gm, int threads) {
    return run_aos(aos_yoshida4_items, state, n, steps, h, gm, threads);
}
