/*
 * Benchmark baseline: scanvib's sampled rig loop as plain C, single thread.
 *
 * The continuous plant [x_t, x_t', x~_s, x~_s'] (Eqs. 1-3: drive, strip, dead
 * zone or Karnopp friction, surface disturbance looked up at x_t + x~_s) is
 * integrated with classical RK4 sub-steps dt = h / n_sub under the input held
 * since the last controller sample (zero-order hold), as
 * scanvib.sim.hybrid.hybrid_kernel does. At each sample k the sensors are read
 * (accelerometers under the input held over the last interval: scale, bias,
 * counter-based noise of scanvib.rig.noise, clip, LSB; the encoder velocity
 * quantized), then one controller step (scanvib.discrete.controller:
 * fault monitor, u = Cu c + Du m, saturation, rate limit, anti-windup
 * back-calculation, c = Ad c + Bd m). The relative acceleration's sum of
 * squares and peak over the scan window are accumulated every sub-step, as
 * the Python batch accumulates its metrics. Fault injection is not modelled
 * (the benchmark runs are fault-free); the fault monitor runs.
 *
 * Hand-written for bench/run.py (bench/sampled.py writes the input file), not
 * product code. Everything comes from the input file so that the compiler
 * cannot fold the model away.
 *
 * usage: loop_sampled INPUT REPEATS [TRAJECTORY_OUT]
 *   INPUT: whitespace-separated blocks "name count v0 v1 ..." in the order
 *   read by main() below (seeds are unsigned 64-bit integers).
 *   TRAJECTORY_OUT: x~_s at every sample and at the end, for the first seed.
 * prints: line 1 "seconds_best_all_runs n_runs"; then one line per run:
 *   "seed vib_rms vib_peak final_x~_s final_x_t' fail_sample"
 */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

enum { X_T, V_T, XS, VS, NP };                      /* plant states */
enum { CQ1, CQ2, CU, CVTD, CATD, CBIAS, NC };       /* controller states */
enum { M_VEL, M_ACC, M_HEAD, M_CMD, NM };           /* measurements */
enum { DEADZONE, COULOMB, VISCOUS_COULOMB };        /* friction laws */

typedef struct {
    double bt, ct, ks, cs, d, f_static, f_kinetic, f_viscous, v_stick;
    int law, linear;
} Plant;

typedef struct {
    double Ad[NC][NC], Bd[NC][NM], Cu[NC], Du[NM], Fu[NC], clip[2];
    double h, u_max, rate_max, spike, initial_u;
    long stuck, recover;
    int anti_windup, monitor, delay;
} Design;

typedef struct {
    int enabled;
    double bias[2], scale[2], lsb[2], range[2], period[2], sigma[2], encoder;
    long n_cal[2];
} Sensors;

typedef struct {
    double x0, dx;
    long n;
    double *a;
} Surface;

typedef struct {
    double good[3], raw[2], cmd;
    long same[2], ok, bad;
    int fault, seen;
} Health;

typedef struct {
    double window_start, bound;
    long n, n_sub;
    double *command;
} Run;

/* ---- counter-based noise (scanvib.rig.noise) ---- */
static const uint64_t GAMMA = 0x9E3779B97F4A7C15ULL;

static uint64_t mix64(uint64_t z) {
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
    return z ^ (z >> 31);
}

static uint64_t stream_key(uint64_t seed, uint64_t stream) {
    return mix64(mix64(seed) + (stream + 1) * GAMMA);
}

static double standard_normal(uint64_t key, uint64_t j) {
    uint64_t a = mix64(key + (2 * j + 1) * GAMMA), b = mix64(key + (2 * j + 2) * GAMMA);
    double u1 = (double)((a >> 11) + 1) * 0x1p-53, u2 = (double)(b >> 11) * 0x1p-53;
    return sqrt(-2.0 * log(u1)) * cos(2.0 * M_PI * u2);
}

/* ---- sensors (scanvib.rig.sensors) ---- */
static double quantize(double v, double step) {
    return step > 0.0 ? step * floor(v / step + 0.5) : v;
}

static double read_accel(const Sensors *s, int i, double true_acc, double noise) {
    double v = (1.0 + s->scale[i]) * true_acc + s->bias[i] + noise;
    v = fmin(fmax(v, -s->range[i]), s->range[i]);
    return quantize(v, s->lsb[i]);
}

static void calibrate(const Sensors *s, uint64_t seed, double *offsets) {
    for (int i = 0; i < 2; i++) {
        uint64_t key = stream_key(seed, 2 + (uint64_t)i);
        double sum = 0.0;
        for (long j = 0; j < s->n_cal[i]; j++)
            sum += read_accel(s, i, 0.0, s->sigma[i] * standard_normal(key, (uint64_t)j));
        offsets[i] = s->n_cal[i] > 0 ? sum / (double)s->n_cal[i] : 0.0;
    }
}

/* ---- plant (scanvib.model.plant, model.loop, rig.surface, sim.hybrid) ---- */
static double deadzone(double g, double d) {
    if (g > d) return g - d;
    if (g < -d) return g + d;
    return 0.0;
}

static double lookup(double x, const Surface *sf) {
    long last = sf->n - 1;
    double s = (x - sf->x0) / sf->dx;
    if (s > 0.0) {
        if (s < (double)last) {
            long i = (long)s;
            return sf->a[i] + (s - (double)i) * (sf->a[i + 1] - sf->a[i]);
        }
        return sf->a[last];
    }
    if (s <= 0.0) return sf->a[0];
    return NAN;
}

static double friction(const Plant *p, double applied, double head_vel) {
    if (p->law == DEADZONE) return deadzone(applied, p->d);
    if (fabs(head_vel) < p->v_stick) return deadzone(applied, p->f_static);
    double f = applied - p->f_kinetic * (head_vel > 0.0 ? 1.0 : -1.0);
    if (p->law == VISCOUS_COULOMB) f -= p->f_viscous * head_vel;
    return f;
}

/* dy/dt of the plant under input u; returns the relative acceleration. */
static double plant_rates(const double *y, double u, const Plant *p, const Surface *sf,
                          double *dy) {
    double acc = -p->ct * y[V_T] + p->bt * u;
    double a_d = lookup(y[X_T] + y[XS], sf);
    double applied = (-p->cs * y[VS] - p->ks * y[XS]) + a_d;
    double f = p->linear ? applied : friction(p, applied, y[V_T] + y[VS]);
    double rel = f - acc;
    dy[X_T] = y[V_T];
    dy[V_T] = acc;
    dy[XS] = y[VS];
    dy[VS] = rel;
    return rel;
}

static void rk4(double *y, double u, double dt, const Plant *p, const Surface *sf) {
    double k1[NP], k2[NP], k3[NP], k4[NP], tmp[NP];
    plant_rates(y, u, p, sf, k1);
    for (int m = 0; m < NP; m++) tmp[m] = y[m] + 0.5 * dt * k1[m];
    plant_rates(tmp, u, p, sf, k2);
    for (int m = 0; m < NP; m++) tmp[m] = y[m] + 0.5 * dt * k2[m];
    plant_rates(tmp, u, p, sf, k3);
    for (int m = 0; m < NP; m++) tmp[m] = y[m] + dt * k3[m];
    plant_rates(tmp, u, p, sf, k4);
    for (int m = 0; m < NP; m++)
        y[m] += dt / 6.0 * (k1[m] + 2.0 * k2[m] + 2.0 * k3[m] + k4[m]);
}

/* ---- controller (scanvib.discrete.controller) ---- */
static int is_fault(const double *m, Health *hl, const Design *d) {
    if (!hl->seen) {
        for (int i = 0; i < 3; i++)
            if (isfinite(m[i])) hl->good[i] = m[i];
        hl->seen = 1;
    }
    int bad = !isfinite(m[M_CMD]);
    for (int i = 0; i < 3; i++)
        if (!isfinite(m[i])) bad = 1;
    double reach = d->spike * d->h * ((double)hl->bad + 1.0);
    if (isfinite(m[M_VEL]) && fabs(m[M_VEL] - hl->good[M_VEL]) > reach) bad = 1;
    for (int i = 1; i < 3; i++) {
        double x = m[i];
        if (isfinite(x) && fabs(x - hl->good[i]) > d->spike) bad = 1;
        if (x == hl->raw[i - 1] && fabs(x) < d->clip[i - 1])
            hl->same[i - 1] += 1;
        else
            hl->same[i - 1] = 0;
        hl->raw[i - 1] = x;
        if (d->stuck > 0 && hl->same[i - 1] >= d->stuck) bad = 1;
    }
    return bad;
}

static double controller_step(const Design *d, double *c, Health *hl, const double *offsets,
                              const double *m, double u_prev) {
    double mc[NM], tmp[NC];
    if (d->monitor && is_fault(m, hl, d)) {
        hl->ok = 0;
        hl->bad += 1;
        hl->fault = 1;
    } else {
        hl->ok += 1;
        hl->bad = 0;
        for (int i = 0; i < 3; i++) hl->good[i] = m[i];
        if (hl->fault && hl->ok >= d->recover) hl->fault = 0;
    }
    int faulted = hl->fault;
    for (int j = 0; j < 3; j++) {
        mc[j] = faulted ? hl->good[j] : m[j];
        if (!(d->monitor || isfinite(mc[j]))) mc[j] = 0.0;
    }
    mc[M_ACC] -= offsets[0];
    mc[M_HEAD] -= offsets[1];
    if (isfinite(m[M_CMD])) hl->cmd = m[M_CMD];
    mc[M_CMD] = hl->cmd;
    double u_law = 0.0;
    for (int i = 0; i < NC; i++) u_law += d->Cu[i] * c[i];
    for (int j = 0; j < NM; j++) u_law += d->Du[j] * mc[j];
    double u_free = u_law;
    if (faulted) {
        u_free = 0.0;
        for (int i = 0; i < NC; i++) u_free += d->Fu[i] * c[i];
    }
    double u = u_free < -d->u_max ? -d->u_max : u_free;
    if (u > d->u_max) u = d->u_max;
    double du = d->rate_max * d->h;
    if (u < u_prev - du) u = u_prev - du;
    if (u > u_prev + du) u = u_prev + du;
    if (faulted || (d->anti_windup && u != u_free)) c[CU] += u - u_law;
    for (int i = 0; i < NC; i++) {
        if (faulted && i != CVTD && i != CATD) {
            tmp[i] = c[i];
            continue;
        }
        double acc = 0.0;
        for (int j = 0; j < NC; j++) acc += d->Ad[i][j] * c[j];
        for (int j = 0; j < NM; j++) {
            if (faulted && j != M_CMD) continue;
            acc += d->Bd[i][j] * mc[j];
        }
        tmp[i] = acc;
    }
    memcpy(c, tmp, sizeof tmp);
    return u;
}

/* ---- one run (scanvib.sim.hybrid.hybrid_kernel without fault injection) ---- */
typedef struct {
    double sum_sq, peak, xs, vt;
    long n_win, fail;
} Outcome;

static Outcome run_one(const Plant *p, const Design *d, const Sensors *sn, const Surface *sf,
                       const Run *run, uint64_t seed, double *traj) {
    double y[NP] = {0}, dy[NP], c[NC] = {0}, offsets[2] = {0}, held[2] = {0}, true_acc[2];
    double m[NM];
    long index[2] = {0, 0};
    uint64_t keys[2] = {stream_key(seed, 0), stream_key(seed, 1)};
    Health hl;
    memset(&hl, 0, sizeof hl);
    Outcome o = {0.0, 0.0, 0.0, 0.0, 0, -1};
    if (sn->enabled) calibrate(sn, seed, offsets);
    c[CU] = d->initial_u;
    double u_applied = d->initial_u, u_prev = d->initial_u, dt = d->h / (double)run->n_sub;
    double rel;
    for (long k = 0; k < run->n; k++) {
        for (long s = 0; s < run->n_sub; s++) {
            double t = (double)(k * run->n_sub + s) * dt;
            rel = plant_rates(y, u_applied, p, sf, dy);
            true_acc[0] = dy[V_T];
            true_acc[1] = dy[V_T] + rel;
            for (int i = 0; i < 2; i++) { /* each accelerometer at its own rate */
                double period = sn->period[i];
                int due = period == 0.0 ? s == 0 : t >= ((double)index[i] - 1e-9) * period;
                if (!due) continue;
                held[i] = sn->enabled ? read_accel(sn, i, true_acc[i],
                                                   sn->sigma[i] * standard_normal(
                                                       keys[i], (uint64_t)index[i]))
                                      : true_acc[i];
                index[i] += 1;
            }
            if (s == 0) {
                if (traj) traj[k] = y[XS];
                m[M_VEL] = sn->enabled ? quantize(y[V_T], sn->encoder) : y[V_T];
                m[M_ACC] = held[0];
                m[M_HEAD] = held[1];
                m[M_CMD] = run->command[k];
                double u_k = controller_step(d, c, &hl, offsets, m, u_prev);
                u_applied = d->delay ? u_prev : u_k;
                u_prev = u_k;
                rel = plant_rates(y, u_applied, p, sf, dy);
            }
            if (t >= run->window_start) {
                o.sum_sq += rel * rel;
                o.peak = fmax(o.peak, fabs(rel));
                o.n_win += 1;
            }
            rk4(y, u_applied, dt, p, sf);
        }
        for (int i = 0; i < NP; i++)
            if (!(fabs(y[i]) <= run->bound)) {
                o.fail = k;
                return o;
            }
    }
    rel = plant_rates(y, u_applied, p, sf, dy);
    if ((double)run->n * d->h >= run->window_start) {
        o.sum_sq += rel * rel;
        o.peak = fmax(o.peak, fabs(rel));
        o.n_win += 1;
    }
    if (traj) traj[run->n] = y[XS];
    o.xs = y[XS];
    o.vt = y[V_T];
    return o;
}

/* ---- input ---- */
static FILE *in;

static long block(const char *name, double *dst, long max) {
    char got[64];
    long n;
    if (fscanf(in, "%63s %ld", got, &n) != 2 || strcmp(got, name) != 0 || n < 0 ||
        (max >= 0 && n > max)) {
        fprintf(stderr, "input: expected block '%s' (got '%s')\n", name, got);
        exit(2);
    }
    for (long i = 0; i < n; i++)
        if (fscanf(in, "%lf", &dst[i]) != 1) {
            fprintf(stderr, "input: block '%s' value %ld unreadable\n", name, i);
            exit(2);
        }
    return n;
}

static double scalar(const char *name) {
    double v;
    block(name, &v, 1);
    return v;
}

static double *array(const char *name, long *n) {
    char got[64];
    if (fscanf(in, "%63s %ld", got, n) != 2 || strcmp(got, name) != 0 || *n < 1) {
        fprintf(stderr, "input: expected array '%s'\n", name);
        exit(2);
    }
    double *a = malloc((size_t)*n * sizeof(double));
    for (long i = 0; i < *n; i++)
        if (fscanf(in, "%lf", &a[i]) != 1) exit(2);
    return a;
}

int main(int argc, char **argv) {
    if (argc < 3) {
        fprintf(stderr, "usage: %s INPUT REPEATS [TRAJECTORY_OUT]\n", argv[0]);
        return 2;
    }
    in = fopen(argv[1], "r");
    if (!in) return 2;
    long repeats = atol(argv[2]);
    Plant p;
    Design d;
    Sensors sn;
    Surface sf;
    Run run;
    double v[8];
    block("plant", v, 8); /* bt ct ks cs d f_static f_kinetic f_viscous */
    p.bt = v[0], p.ct = v[1], p.ks = v[2], p.cs = v[3], p.d = v[4];
    p.f_static = v[5], p.f_kinetic = v[6], p.f_viscous = v[7];
    p.v_stick = scalar("stick_velocity");
    p.law = (int)scalar("friction");
    p.linear = scalar("linear") != 0.0;
    block("Ad", &d.Ad[0][0], NC * NC);
    block("Bd", &d.Bd[0][0], NC * NM);
    block("Cu", d.Cu, NC);
    block("Du", d.Du, NM);
    block("Fu", d.Fu, NC);
    block("clip", d.clip, 2);
    d.h = scalar("h");
    d.u_max = scalar("u_max");
    d.rate_max = scalar("rate_max");
    d.spike = scalar("spike");
    d.initial_u = scalar("initial_u");
    d.stuck = (long)scalar("stuck");
    d.recover = (long)scalar("recover");
    d.anti_windup = scalar("anti_windup") != 0.0;
    d.monitor = scalar("monitor") != 0.0;
    d.delay = scalar("delay") != 0.0;
    sn.enabled = scalar("sensors") != 0.0;
    block("bias", sn.bias, 2);
    block("scale", sn.scale, 2);
    block("lsb", sn.lsb, 2);
    block("range", sn.range, 2);
    block("period", sn.period, 2);
    block("sigma", sn.sigma, 2);
    block("n_cal", v, 2);
    sn.n_cal[0] = (long)v[0], sn.n_cal[1] = (long)v[1];
    sn.encoder = scalar("encoder_resolution");
    sf.x0 = scalar("x0");
    sf.dx = scalar("dx");
    sf.a = array("surface", &sf.n);
    run.n_sub = (long)scalar("n_sub");
    run.window_start = scalar("window_start");
    run.bound = scalar("bound");
    run.command = array("command", &run.n);
    long n_seeds;
    char got[64];
    if (fscanf(in, "%63s %ld", got, &n_seeds) != 2 || strcmp(got, "seeds") || n_seeds < 1) {
        fprintf(stderr, "input: expected block 'seeds'\n");
        return 2;
    }
    uint64_t *seeds = malloc((size_t)n_seeds * sizeof(uint64_t));
    for (long i = 0; i < n_seeds; i++)
        if (fscanf(in, "%llu", (unsigned long long *)&seeds[i]) != 1) return 2;
    fclose(in);

    Outcome *res = malloc((size_t)n_seeds * sizeof(Outcome));
    double *traj = argc > 3 ? malloc((size_t)(run.n + 1) * sizeof(double)) : NULL;
    double best = 1e300;
    for (long r = 0; r < repeats; r++) {
        struct timespec a, b;
        clock_gettime(CLOCK_MONOTONIC, &a);
        for (long i = 0; i < n_seeds; i++)
            res[i] = run_one(&p, &d, &sn, &sf, &run, seeds[i], i == 0 ? traj : NULL);
        clock_gettime(CLOCK_MONOTONIC, &b);
        double sec = (double)(b.tv_sec - a.tv_sec) + 1e-9 * (double)(b.tv_nsec - a.tv_nsec);
        if (sec < best) best = sec;
    }
    printf("%.9e %ld\n", best, n_seeds);
    for (long i = 0; i < n_seeds; i++) {
        Outcome o = res[i];
        double rms = o.n_win ? sqrt(o.sum_sq / (double)o.n_win) : NAN;
        printf("%llu %.17g %.17g %.17g %.17g %ld\n", (unsigned long long)seeds[i], rms, o.peak,
               o.xs, o.vt, o.fail);
    }
    if (traj) {
        FILE *f = fopen(argv[3], "w");
        if (!f) return 2;
        for (long k = 0; k <= run.n; k++) fprintf(f, "%.17g\n", traj[k]);
        fclose(f);
    }
    return 0;
}
