"""C sources and README of ``scanvib export-c`` (the logic is :mod:`scanvib.export.c`).

The step of ``scanvib_ctrl.c`` performs the operations of
:func:`scanvib.discrete.sampled.controller_step` and ``_is_fault`` in the same order,
so in double precision it returns Python's bits. Departures: the health
counters are ``uint32_t`` saturating at 2³² − 1 (Python: float64, the same
below 2³² samples, 49 days at 1 kHz); ``scanvib_ctrl_calibrate`` sums in order
where NumPy's mean sums pairwise (last bits only).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from string import Template

import numpy as np

from scanvib.discrete.sampled import N_CTRL, N_MEAS, DiscreteDesign

HEADER, SOURCE, TEST_PROGRAM = "scanvib_ctrl.h", "scanvib_ctrl.c", "test_vectors.c"
#: The error of u that the vector test bounds, per sample (u_ref: Python, float64).
ERROR_DEFINITION = "|u_C - u_ref| / max(|u_ref|, u_floor)"
#: Multiply-adds of one step on its longest path: the output row, then A_d | B_d.
MULTIPLY_ADDS = N_CTRL + N_MEAS + N_CTRL * (N_CTRL + N_MEAS)


@dataclass(frozen=True)
class Precision:
    """One flavour of the export: flag ``name``, C type, accepted error of u, u_floor / u_max."""

    name: str
    ctype: str
    tolerance: float
    floor: float


def literal(value: float, single: bool) -> str:
    """C literal: ``%.17g`` (double) or the float32 value (``%.9g``, = ``(float)value``) + f."""
    value = float(value)
    if math.isinf(value):
        return "INFINITY" if value > 0 else "(-INFINITY)"
    if math.isnan(value):
        raise ValueError("a design constant is NaN")
    text = f"{float(np.float32(value)):.9g}" if single else f"{value:.17g}"
    return text + ("" if any(ch in text for ch in ".e") else ".0") + ("f" if single else "")


def _table(name: str, values: np.ndarray, single: bool, comment: str) -> str:
    values = np.asarray(values, dtype=float)
    rows = ["{" + ", ".join(literal(v, single) for v in r) + "}" for r in np.atleast_2d(values)]
    body = rows[0][1:-1] if values.ndim == 1 else ",\n    ".join(rows)
    shape = "".join(f"[{n}]" for n in values.shape)
    return f"/* {comment} */\nstatic const scanvib_real {name}{shape} = {{\n    {body}}};\n"


HEADER_TEXT = Template("""\
/* scanvib_ctrl.h: scanvib sampled controller, scanvib $version export-c ($precision), design
 * id $design_id; do not edit, re-export (manifest.json). C99, no dynamic memory, no global
 * state. Units, call order and timing: README.md. */
#ifndef SCANVIB_CTRL_H
#define SCANVIB_CTRL_H

#include <stddef.h>
#include <stdint.h>

typedef $ctype scanvib_real; /* every signal and constant ($precision export) */

#define SCANVIB_CTRL_SAMPLE_RATE_HZ $rate
#define SCANVIB_CTRL_PERIOD_S $period
#define SCANVIB_CTRL_DESIGN_ID "$design_id"

/* Controller state: set it up with scanvib_ctrl_init, then treat it as opaque. */
typedef struct {
    scanvib_real c[$n_ctrl];      /* q1, q2, u_c, v_td, dv_td, offset tracker */
    scanvib_real u_prev;    /* previous output (rate limit) */
    scanvib_real offset[2]; /* accelerometer offsets: drive, head [m/s^2] */
    scanvib_real good[3];   /* last good drive_vel, drive_acc, head_acc */
    scanvib_real raw[2];    /* previous raw drive_acc, head_acc */
    scanvib_real command;   /* last finite speed command [m/s] */
    uint32_t same[2];       /* samples drive_acc, head_acc repeated exactly */
    uint32_t ok, bad;       /* healthy / faulty samples in a row */
    int fault;              /* 1 while the sensor-fault fallback is active */
    int seen;               /* 1 once a sample has been read (the first is the reference) */
} scanvib_ctrl_state;

/* Zero the offsets, then reset. */
void scanvib_ctrl_init(scanvib_ctrl_state *s);
/* Zero the filters, the reference and the fault monitor; keep the offsets. */
void scanvib_ctrl_reset(scanvib_ctrl_state *s);
/* Offsets := mean of the finite ones of n readings per accelerometer at standstill
 * [m/s^2]; a channel without a finite reading keeps its offset. */
void scanvib_ctrl_calibrate(scanvib_ctrl_state *s, const scanvib_real *drive_acc,
                            const scanvib_real *head_acc, size_t n);
/* Set the offsets directly (e.g. a stored calibration) [m/s^2]. */
void scanvib_ctrl_set_offsets(scanvib_ctrl_state *s, scanvib_real drive_acc,
                              scanvib_real head_acc);
/* One sample: raw readings [m/s, m/s^2, m/s^2; NaN = missing] and speed command [m/s]
 * in, motor input u out (saturated, rate-limited; finite for a finite command). */
scanvib_real scanvib_ctrl_step(scanvib_ctrl_state *s, scanvib_real drive_vel,
                               scanvib_real drive_acc, scanvib_real head_acc,
                               scanvib_real command);
/* 1 while the sensor-fault fallback is active, else 0. */
int scanvib_ctrl_fault(const scanvib_ctrl_state *s);

#endif /* SCANVIB_CTRL_H */
""")

SOURCE_TEXT = Template("""\
/* scanvib_ctrl.c: scanvib $version export-c ($precision), design id $design_id. The step
 * does scanvib.discrete.sampled.controller_step's operations in its order: in double, Python's bits
 * (no -ffast-math, no FMA contraction: -ffp-contract=off, the default of gcc -std=c99).
 * Health counters saturate at 2^32-1 (Python: float64); calibrate sums in order. */
#include "scanvib_ctrl.h"

#include <math.h>

#if defined(__clang__)
#pragma STDC FP_CONTRACT OFF
#endif

#define N_CTRL $n_ctrl
#define N_MEAS $n_meas
#define CU 2    /* u_c, the state of Eq. (17); 3, 4: the reference v_td, dv_td */
#define M_CMD 3 /* the speed command among the inputs */
#define ZERO $zero
#define ONE $one
#define FABS(x) $fabs(x)

$tables
/* |u| <= U_MAX [input units]; |u - u_prev| <= RATE_STEP = rate_max h. */
static const scanvib_real U_MAX = $u_max;
static const scanvib_real RATE_STEP = $rate_step;
static const int ANTI_WINDUP = $anti_windup; /* back-calculation on u_c */
/* A fault: an accelerometer jump > SPIKE [m/s^2] from the last good reading, a velocity
 * jump > SPIKE_STEP = spike h per sample since it, or STUCK equal readings (0: off). */
static const scanvib_real SPIKE = $spike;
static const scanvib_real SPIKE_STEP = $spike_step;
static const uint32_t STUCK = ${stuck}u;
/* |reading| of drive_acc, head_acc at full scale: a clipped reading repeats, it is not stuck */
static const scanvib_real CLIP[2] = {$clip};
static const uint32_t RECOVER = ${recover}u; /* healthy samples that end the fallback */
static const int MONITOR = $monitor; /* check the readings (0: a passive design reads none) */
static const scanvib_real INITIAL_U = $initial_u; /* u_c and u after a reset */

static void count(uint32_t *n) { *n += *n < UINT32_MAX; }

/* NaN/inf, spike or stuck reading (scanvib.discrete.sampled._is_fault). */
static int is_fault(scanvib_ctrl_state *s, const scanvib_real m[N_MEAS]) {
    int bad = !isfinite(m[M_CMD]), i;
    scanvib_real reach;
    if (!s->seen) { /* nothing to jump from: the first finite readings are the last good */
        for (i = 0; i < 3; ++i)
            if (isfinite(m[i])) s->good[i] = m[i];
        s->seen = 1;
    }
    for (i = 0; i < 3; ++i)
        if (!isfinite(m[i])) bad = 1;
    reach = SPIKE_STEP * ((scanvib_real)s->bad + ONE);
    if (isfinite(m[0]) && FABS(m[0] - s->good[0]) > reach) bad = 1;
    for (i = 1; i < 3; ++i) {
        scanvib_real x = m[i];
        if (isfinite(x) && FABS(x - s->good[i]) > SPIKE) bad = 1;
        if (x == s->raw[i - 1] && FABS(x) < CLIP[i - 1]) count(&s->same[i - 1]);
        else s->same[i - 1] = 0u;
        s->raw[i - 1] = x;
        if (STUCK > 0u && s->same[i - 1] >= STUCK) bad = 1;
    }
    return bad;
}

void scanvib_ctrl_reset(scanvib_ctrl_state *s) {
    int i;
    for (i = 0; i < N_CTRL; ++i) s->c[i] = ZERO;
    for (i = 0; i < 3; ++i) s->good[i] = ZERO;
    for (i = 0; i < 2; ++i) s->raw[i] = ZERO;
    s->command = ZERO;
    s->c[CU] = s->u_prev = INITIAL_U;
    s->same[0] = s->same[1] = s->ok = s->bad = 0u;
    s->fault = 0;
    s->seen = 0;
}

void scanvib_ctrl_set_offsets(scanvib_ctrl_state *s, scanvib_real drive_acc,
                              scanvib_real head_acc) {
    s->offset[0] = drive_acc;
    s->offset[1] = head_acc;
}

void scanvib_ctrl_init(scanvib_ctrl_state *s) {
    scanvib_ctrl_set_offsets(s, ZERO, ZERO);
    scanvib_ctrl_reset(s);
}

static void mean_finite(scanvib_real *offset, const scanvib_real *x, size_t n) {
    scanvib_real sum = ZERO;
    size_t k, used = 0u;
    for (k = 0u; k < n; ++k)
        if (isfinite(x[k])) {
            sum += x[k];
            ++used;
        }
    if (used > 0u) *offset = sum / (scanvib_real)used;
}

void scanvib_ctrl_calibrate(scanvib_ctrl_state *s, const scanvib_real *drive_acc,
                            const scanvib_real *head_acc, size_t n) {
    mean_finite(&s->offset[0], drive_acc, n);
    mean_finite(&s->offset[1], head_acc, n);
}

int scanvib_ctrl_fault(const scanvib_ctrl_state *s) { return s->fault; }

scanvib_real scanvib_ctrl_step(scanvib_ctrl_state *s, scanvib_real drive_vel,
                               scanvib_real drive_acc, scanvib_real head_acc,
                               scanvib_real command) {
    scanvib_real m[N_MEAS], mc[N_MEAS], next[N_CTRL], u_law, u_free, u, limit;
    int i, j, faulted;
    m[0] = drive_vel;
    m[1] = drive_acc;
    m[2] = head_acc;
    m[3] = command;
    if (MONITOR && is_fault(s, m)) {
        s->ok = 0u;
        count(&s->bad);
        s->fault = 1;
    } else {
        count(&s->ok);
        s->bad = 0u;
        for (i = 0; i < 3; ++i) s->good[i] = m[i];
        if (s->fault && s->ok >= RECOVER) s->fault = 0;
    }
    faulted = s->fault;
    for (j = 0; j < 3; ++j) {
        mc[j] = faulted ? s->good[j] : m[j]; /* never a bad reading */
        if (!(MONITOR || isfinite(mc[j]))) mc[j] = ZERO; /* unmonitored (passive) */
    }
    mc[1] -= s->offset[0];
    mc[2] -= s->offset[1];
    if (isfinite(m[3])) s->command = m[3]; /* a non-finite command holds the last one */
    mc[3] = s->command;
    u_law = ZERO;
    for (i = 0; i < N_CTRL; ++i) u_law += CU_ROW[i] * s->c[i];
    for (j = 0; j < N_MEAS; ++j) u_law += DU_ROW[j] * mc[j];
    u_free = u_law;
    if (faulted) {
        u_free = ZERO;
        for (i = 0; i < N_CTRL; ++i) u_free += FU_ROW[i] * s->c[i];
    }
    /* Saturation, then the rate limit, as Python's min(max(u, lo), hi). */
    u = u_free;
    if (-U_MAX > u) u = -U_MAX;
    if (U_MAX < u) u = U_MAX;
    limit = s->u_prev - RATE_STEP;
    if (limit > u) u = limit;
    limit = s->u_prev + RATE_STEP;
    if (limit < u) u = limit;
    if (faulted || (ANTI_WINDUP && u != u_free)) s->c[CU] += u - u_law; /* back-calculation */
    for (i = 0; i < N_CTRL; ++i) {
        scanvib_real acc = ZERO;
        if (faulted && i != 3 && i != 4) { /* hold all but the reference */
            next[i] = s->c[i];
            continue;
        }
        for (j = 0; j < N_CTRL; ++j) acc += AD[i][j] * s->c[j];
        for (j = 0; j < N_MEAS; ++j)
            if (!faulted || j == M_CMD) acc += BD[i][j] * mc[j];
        next[i] = acc;
    }
    for (i = 0; i < N_CTRL; ++i) s->c[i] = next[i];
    s->u_prev = u;
    return u;
}
""")

TEST_TEXT = Template("""\
/* test_vectors.c: replay vectors.csv through scanvib_ctrl_step (scanvib $version, $precision).
 *   cc -std=c99 -O2 -o test_vectors test_vectors.c scanvib_ctrl.c -lm
 *   ./test_vectors [vectors.csv] [timing passes]
 * Exit 0 if every u is within TOL of Python's and every fault flag matches, else 1 (2: no
 * vectors). Error: $error, u_floor = U_FLOOR. With a pass count it also times the
 * replays and prints ns per step. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "scanvib_ctrl.h"

#define TOL $tolerance
#define U_FLOOR $u_floor
#define COLS 8 /* t, drive_vel, drive_acc, head_acc, command, u, fault, saturated */

static double off[2]; /* the offsets of the vectors */

static size_t load(FILE *f, double **out, char id[32]) {
    char line[1024], *p, *end;
    size_t n = 0u, cap = 0u;
    int k, names = 0;
    while (fgets(line, sizeof line, f) != NULL) {
        if (line[0] == '#') {
            sscanf(line, "# offsets drive_acc=%lf head_acc=%lf", &off[0], &off[1]);
            sscanf(line, "# design_id %31s", id);
            continue;
        }
        if (!names++) continue; /* the column names */
        if (n == cap) {
            double *grown = (double *)realloc(*out, (cap += 4096u) * COLS * sizeof **out);
            if (grown == NULL) return 0u;
            *out = grown;
        }
        for (k = 0, p = line; k < COLS; ++k, p = end + (*end == ',')) {
            (*out)[n * COLS + k] = strtod(p, &end);
            if (end == p) break;
        }
        n += k == COLS; /* a blank or short line is skipped */
    }
    return n;
}

/* Replay from init; err (or NULL): max relative error, max |du|, its t, flag mismatches. */
static scanvib_real replay(const double *v, size_t n, double *err) {
    scanvib_ctrl_state s;
    scanvib_real u, sum = 0;
    double diff, rel;
    size_t k;
    scanvib_ctrl_init(&s);
    scanvib_ctrl_set_offsets(&s, (scanvib_real)off[0], (scanvib_real)off[1]);
    for (k = 0u; k < n; ++k, v += COLS) {
        u = scanvib_ctrl_step(&s, (scanvib_real)v[1], (scanvib_real)v[2], (scanvib_real)v[3],
                              (scanvib_real)v[4]);
        sum += u;
        if (err == NULL) continue;
        diff = fabs((double)u - v[5]);
        rel = diff / (fabs(v[5]) > U_FLOOR ? fabs(v[5]) : U_FLOOR);
        if (!(rel <= err[0])) { /* also catches NaN */
            err[0] = rel;
            err[2] = v[0];
        }
        if (diff > err[1]) err[1] = diff;
        err[3] += scanvib_ctrl_fault(&s) != (v[6] != 0.0);
    }
    return sum;
}

int main(int argc, char **argv) {
    const char *path = argc > 1 ? argv[1] : "vectors.csv";
    long passes = argc > 2 ? strtol(argv[2], NULL, 10) : 0, r;
    FILE *f = fopen(path, "r");
    double *v = NULL, err[4] = {0.0, 0.0, 0.0, 0.0}, seconds;
    volatile scanvib_real sink = 0;
    char id[32] = "";
    size_t n = f == NULL ? 0u : load(f, &v, id);
    clock_t t0;
    int ok;
    if (f != NULL) fclose(f);
    if (n == 0u) {
        fprintf(stderr, "test_vectors: cannot read vectors from %s\\n", path);
        return 2;
    }
    if (strcmp(id, SCANVIB_CTRL_DESIGN_ID) != 0)
        printf("note: vectors of design '%s', code of design %s\\n", id, SCANVIB_CTRL_DESIGN_ID);
    replay(v, n, err);
    ok = err[0] <= TOL && err[3] == 0.0;
    printf("%s: %lu vectors, max error %.3g (tolerance %.3g, $precision) at t = %.6g s, "
           "max |du| %.3g, fault-flag mismatches %.0f\\n", ok ? "PASS" : "FAIL",
           (unsigned long)n, err[0], TOL, err[2], err[1], err[3]);
    t0 = clock();
    for (r = 0; r < passes; ++r) sink += replay(v, n, NULL);
    seconds = (double)(clock() - t0) / CLOCKS_PER_SEC;
    if (passes > 0)
        printf("step: %.2f ns (%ld x %lu steps in %.3f s)\\n",
               1e9 * seconds / ((double)passes * (double)n), passes, (unsigned long)n, seconds);
    (void)sink;
    free(v);
    return ok ? 0 : 1;
}
""")


def render_c(design: DiscreteDesign, prec: Precision, info: dict[str, str]) -> dict[str, str]:
    """The three C files; ``info``: version, design_id, bt_mt, u_floor (text)."""
    single = prec.ctype == "float"
    tables = "\n".join([
        _table("AD", design.Ad, single, "A_d = e^(A_c h): c[k+1] = AD c[k] + BD m[k]"),
        _table("BD", design.Bd, single, "B_d over [drive_vel, drive_acc, head_acc, command]"),
        _table("CU_ROW", design.Cu, single, "the control law: u = CU_ROW . c + DU_ROW . m"),
        _table("DU_ROW", design.Du, single, "feedthrough of the offset-corrected inputs"),
        _table("FU_ROW", design.Fu, single, "fallback during a fault: u = FU_ROW . c"),
    ])  # fmt: skip
    common = {"precision": prec.name, "n_ctrl": N_CTRL, "version": info["version"],
              "design_id": info["design_id"]}  # fmt: skip
    header = HEADER_TEXT.substitute(
        common, ctype=prec.ctype, bt_mt=info["bt_mt"],
        rate=literal(1.0 / design.period, False), period=literal(design.period, False),
    )  # fmt: skip
    source = SOURCE_TEXT.substitute(
        common, n_meas=N_MEAS, tables=tables, zero=literal(0.0, single),
        one=literal(1.0, single), fabs="fabsf" if single else "fabs",
        u_max=literal(design.u_max, single),
        rate_step=literal(design.rate_max * design.period, single),
        anti_windup=int(design.anti_windup), spike=literal(design.spike, single),
        spike_step=literal(design.spike * design.period, single), stuck=int(design.stuck),
        clip=", ".join(literal(float(x), single) for x in design.clip),
        recover=int(design.recover), initial_u=literal(design.initial_u, single),
        monitor=int(design.monitor),
    )  # fmt: skip
    test = TEST_TEXT.substitute(
        common, error=ERROR_DEFINITION, tolerance=f"{prec.tolerance:.17g}",
        u_floor=info["u_floor"],
    )  # fmt: skip
    return {HEADER: header, SOURCE: source, TEST_PROGRAM: test}
