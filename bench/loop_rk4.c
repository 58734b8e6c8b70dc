/*
 * Benchmark baseline: the scanvib closed loop (docs/model.md, Eqs. 1-3, 10, 11,
 * 17) as plain C, integrated with the same classical RK4 and the same output
 * rows as scanvib.simulate.rk4_kernel (one 12-column row per saved step).
 *
 * Hand-written for bench/run.py, not product code. The parameter vector has
 * the layout of scanvib.loop.pack (read from argv so the compiler cannot fold
 * the model away); the friction law is the paper's dead zone or the linear
 * plant, the branches the default run takes.
 *
 * usage: loop_rk4 dt n_steps repeats p0 p1 ... p(N-1)
 * prints: seconds_per_run final_rel_pos final_drive_vel
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

enum { X_T, V_T, XS, VS, Q1, Q2, UC, VTD, ATD, NS };
enum {
    P_BT, P_CT, P_KS, P_CS, P_D, P_LINEAR, P_ALPHA, P_BETA, P_T, P_FF, P_PASSIVE, P_UPASS,
    P_OMEGA, P_XI, P_VD, NP_MIN
};
#define N_OUT 12
#define MAX_P 64

static double P[MAX_P];

static double deadzone(double g, double d) {
    if (g > d) return g - d;
    if (g < -d) return g + d;
    return 0.0;
}

/* u, drive acc, rel acc, err_vel, err_acc at state y (loop.signals). */
static void signals(const double *y, double *u, double *acc, double *rel, double *ev,
                    double *ea) {
    double uu = y[UC];
    if (P[P_FF] != 0.0 && P[P_PASSIVE] == 0.0) uu += (y[ATD] + P[P_CT] * y[VTD]) / P[P_BT];
    double a = -P[P_CT] * y[V_T] + P[P_BT] * uu;
    double applied = -P[P_CS] * y[VS] - P[P_KS] * y[XS] + 0.0;
    double f = P[P_LINEAR] != 0.0 ? applied : deadzone(applied, P[P_D]);
    *u = uu;
    *acc = a;
    *rel = f - a;
    *ea = a - P[P_ALPHA] * (y[Q1] - y[Q2]) - y[ATD];
    *ev = y[V_T] - P[P_ALPHA] * P[P_T] * y[Q2] - y[VTD];
}

static void rhs(const double *y, double *dy) {
    double u, acc, rel, ev, ea;
    signals(y, &u, &acc, &rel, &ev, &ea);
    dy[X_T] = y[V_T];
    dy[V_T] = acc;
    dy[XS] = y[VS];
    dy[VS] = rel;
    dy[Q1] = rel - y[Q1] / P[P_T];
    dy[Q2] = (y[Q1] - y[Q2]) / P[P_T];
    if (P[P_PASSIVE] != 0.0)
        dy[UC] = 0.0;
    else
        dy[UC] = -P[P_BETA] * y[UC] -
                 (P[P_BETA] * P[P_BETA] * ev + 2.0 * P[P_BETA] * ea) / P[P_BT];
    dy[VTD] = y[ATD];
    dy[ATD] = P[P_OMEGA] * P[P_OMEGA] * (P[P_VD] - y[VTD]) - 2.0 * P[P_XI] * P[P_OMEGA] * y[ATD];
}

static void output_row(double t, const double *y, double *row) {
    double u, acc, rel, ev, ea;
    signals(y, &u, &acc, &rel, &ev, &ea);
    row[0] = t; row[1] = y[X_T]; row[2] = y[V_T]; row[3] = acc; row[4] = y[XS];
    row[5] = y[VS]; row[6] = rel; row[7] = u; row[8] = y[VTD]; row[9] = y[ATD];
    row[10] = ev; row[11] = ea;
}

/* One run; returns -1 or the failing step, like rk4_kernel. */
static long run(double dt, long n, double *out, double *y) {
    double k1[NS], k2[NS], k3[NS], k4[NS], tmp[NS];
    memset(y, 0, NS * sizeof(double));
    if (P[P_PASSIVE] != 0.0) y[UC] = P[P_UPASS];
    output_row(0.0, y, out);
    for (long i = 0; i < n; i++) {
        rhs(y, k1);
        for (int m = 0; m < NS; m++) tmp[m] = y[m] + 0.5 * dt * k1[m];
        rhs(tmp, k2);
        for (int m = 0; m < NS; m++) tmp[m] = y[m] + 0.5 * dt * k2[m];
        rhs(tmp, k3);
        for (int m = 0; m < NS; m++) tmp[m] = y[m] + dt * k3[m];
        rhs(tmp, k4);
        for (int m = 0; m < NS; m++) {
            y[m] += dt / 6.0 * (k1[m] + 2.0 * k2[m] + 2.0 * k3[m] + k4[m]);
            if (!(fabs(y[m]) <= 1e6)) return i + 1;
        }
        output_row((i + 1) * dt, y, out + (i + 1) * N_OUT);
    }
    return -1;
}

int main(int argc, char **argv) {
    if (argc < 4 + NP_MIN) {
        fprintf(stderr, "usage: %s dt n_steps repeats p0 .. p%d\n", argv[0], NP_MIN - 1);
        return 2;
    }
    double dt = atof(argv[1]);
    long n = atol(argv[2]), repeats = atol(argv[3]);
    for (int i = 4; i < argc && i - 4 < MAX_P; i++) P[i - 4] = atof(argv[i]);
    double *out = malloc((size_t)(n + 1) * N_OUT * sizeof(double));
    double y[NS];
    struct timespec a, b;
    double best = 1e300;
    for (long r = 0; r < repeats; r++) {
        clock_gettime(CLOCK_MONOTONIC, &a);
        if (run(dt, n, out, y) >= 0) return 3;
        clock_gettime(CLOCK_MONOTONIC, &b);
        double s = (double)(b.tv_sec - a.tv_sec) + 1e-9 * (double)(b.tv_nsec - a.tv_nsec);
        if (s < best) best = s;
    }
    printf("%.9e %.17g %.17g\n", best, out[n * N_OUT + 4], out[n * N_OUT + 2]);
    free(out);
    return 0;
}
