/* Host harness for navtool_controller.c: batch calls for tests (ctypes) and a timing loop.
   Not part of the firmware. */
#define _POSIX_C_SOURCE 199309L
#include <time.h>

#include <math.h>

#include "navtool_controller.h"

int navtool_harness_state_dim(void);
int navtool_harness_input_dim(void);
int navtool_harness_num_legs(void);
void navtool_harness_batch(int n, const float *q, int *leg, float *u, int *status);
double navtool_harness_bench(int n, const float *q, int leg0, int reps);
double navtool_harness_baseline(int n, const float *q, int reps);

int navtool_harness_state_dim(void) { return NAVTOOL_STATE_DIM; }
int navtool_harness_input_dim(void) { return NAVTOOL_INPUT_DIM; }
int navtool_harness_num_legs(void) { return NAVTOOL_NUM_LEGS; }

/* status[i] = navtool_step(leg[i], q[i]) and leg[i] updated, for n states. */
void navtool_harness_batch(int n, const float *q, int *leg, float *u, int *status)
{
    int i;
    for (i = 0; i < n; ++i) {
        navtool_state s;
        s.leg = leg[i];
        status[i] = navtool_step(&s, q + (long)i * NAVTOOL_STATE_DIM, u + (long)i * NAVTOOL_INPUT_DIM);
        leg[i] = s.leg;
    }
}

/* Mean CPU-time nanoseconds (this thread) per navtool_step over reps passes through n
   states: CPU time, not wall time, so other processes on a loaded machine do not count. */
double navtool_harness_bench(int n, const float *q, int leg0, int reps)
{
    volatile float sink = 0.0f;
    struct timespec a, b;
    float u[NAVTOOL_INPUT_DIM];
    int r, i;
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &a);
    for (r = 0; r < reps; ++r) {
        for (i = 0; i < n; ++i) {
            navtool_state s;
            s.leg = leg0;
            navtool_step(&s, q + (long)i * NAVTOOL_STATE_DIM, u);
            sink += u[0];
        }
    }
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &b);
    (void)sink;
    return ((double)(b.tv_sec - a.tv_sec) * 1e9 + (double)(b.tv_nsec - a.tv_nsec))
        / ((double)n * (double)reps);
}

/* Baseline for the timing: the bare minimum of a 2-D controller step (bilinear lookup
   of two fields on a 129 x 129 grid, a gain and a norm clip), in the same loop as
   navtool_harness_bench, so the two figures can be compared side by side. */
static float navtool_baseline_table[129 * 129 * 2];

double navtool_harness_baseline(int n, const float *q, int reps)
{
    volatile float sink = 0.0f;
    struct timespec a, b;
    int r, i;
    for (i = 0; i < 129 * 129 * 2; ++i) {
        navtool_baseline_table[i] = (float)(i % 97) * 0.01f;
    }
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &a);
    for (r = 0; r < reps; ++r) {
        for (i = 0; i < n; ++i) {
            const float *p = q + (long)i * NAVTOOL_STATE_DIM;
            float x = (p[0] + 1.5f) * 42.6666f;
            float y = (p[NAVTOOL_STATE_DIM > 1 ? 1 : 0] + 1.5f) * 42.6666f;
            int ix, iy, k;
            float wx, wy, u0, u1, n2;
            const float *t;
            x = x < 0.0f ? 0.0f : (x > 127.0f ? 127.0f : x);
            y = y < 0.0f ? 0.0f : (y > 127.0f ? 127.0f : y);
            ix = (int)x;
            iy = (int)y;
            wx = x - (float)ix;
            wy = y - (float)iy;
            k = (ix * 129 + iy) * 2;
            t = navtool_baseline_table + k;
            u0 = (1.0f - wx) * ((1.0f - wy) * t[0] + wy * t[2])
                + wx * ((1.0f - wy) * t[258] + wy * t[260]);
            u1 = (1.0f - wx) * ((1.0f - wy) * t[1] + wy * t[3])
                + wx * ((1.0f - wy) * t[259] + wy * t[261]);
            u0 *= 0.25f;
            u1 *= 0.25f;
            n2 = u0 * u0 + u1 * u1;
            if (n2 > 1.0f) {
                float f = 1.0f / sqrtf(n2);
                u0 *= f;
                u1 *= f;
            }
            sink += u0 + u1;
        }
    }
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &b);
    (void)sink;
    return ((double)(b.tv_sec - a.tv_sec) * 1e9 + (double)(b.tv_nsec - a.tv_nsec))
        / ((double)n * (double)reps);
}
