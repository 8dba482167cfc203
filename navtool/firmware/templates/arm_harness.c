/* Cortex-M4F harness: runs navtool_step over the states of navtool_harness_states.h,
   prints every result as hex bit patterns through semihosting, then the SysTick counts
   of a timed pass and of a calibration loop. Not part of the firmware. */
#include <stdint.h>

#include "navtool_controller.h"
#include "navtool_harness_states.h"  /* NAVTOOL_HARNESS_N, navtool_harness_q[], navtool_harness_leg[] */

#define SYST_CSR (*(volatile uint32_t *)0xE000E010u)
#define SYST_RVR (*(volatile uint32_t *)0xE000E014u)
#define SYST_CVR (*(volatile uint32_t *)0xE000E018u)

static int semihost(int op, const void *arg)
{
    register int r0 __asm__("r0") = op;
    register const void *r1 __asm__("r1") = arg;
    __asm__ __volatile__("bkpt 0xAB" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}

void navtool_semihost_exit(int code)
{
    static const char ok[] = "EXIT 0\n";
    static const char bad[] = "EXIT FAIL\n";
    semihost(0x04, code == 0 ? ok : bad);
    semihost(0x18, (const void *)0x20026u); /* ADP_Stopped_ApplicationExit */
    for (;;) {
    }
}

static char buffer[4096];
static unsigned used;

static void flush(void)
{
    buffer[used] = '\0';
    semihost(0x04, buffer);
    used = 0;
}

static void put_hex(uint32_t v)
{
    int k;
    if (used > sizeof buffer - 16) {
        flush();
    }
    for (k = 7; k >= 0; --k) {
        buffer[used++] = "0123456789abcdef"[(v >> (4 * k)) & 0xFu];
    }
    buffer[used++] = ' ';
}

static void put_newline(void)
{
    buffer[used++] = '\n';
}

static uint32_t bits(float f)
{
    union { float f; uint32_t u; } x;
    x.f = f;
    return x.u;
}

static uint32_t elapsed(uint32_t start, uint32_t end)
{
    return (start - end) & 0xFFFFFFu; /* SysTick counts down */
}

int main(void)
{
    int i;
    int r;
    uint32_t t0, t1;
    volatile uint32_t spin;
    float u[NAVTOOL_INPUT_DIM];
    volatile float sink = 0.0f;
    SYST_RVR = 0xFFFFFFu;
    SYST_CVR = 0u;
    SYST_CSR = 5u; /* enable, processor clock */
    for (i = 0; i < NAVTOOL_HARNESS_N; ++i) {
        navtool_state s;
        int status;
        int k;
        s.leg = navtool_harness_leg[i];
        status = navtool_step(&s, &navtool_harness_q[i * NAVTOOL_STATE_DIM], u);
        put_hex((uint32_t)status);
        put_hex((uint32_t)s.leg);
        for (k = 0; k < NAVTOOL_INPUT_DIM; ++k) {
            put_hex(bits(u[k]));
        }
        put_newline();
    }
    flush();
    t0 = SYST_CVR;
    for (r = 0; r < NAVTOOL_HARNESS_REPS; ++r) {
        for (i = 0; i < NAVTOOL_HARNESS_N; ++i) {
            navtool_state s;
            s.leg = navtool_harness_leg[i];
            navtool_step(&s, &navtool_harness_q[i * NAVTOOL_STATE_DIM], u);
            sink += u[0];
        }
    }
    t1 = SYST_CVR;
    buffer[used++] = 'T';
    buffer[used++] = ' ';
    put_hex(elapsed(t0, t1));
    /* calibration: a counted loop of known instruction count (see build.py) */
    t0 = SYST_CVR;
    __asm__ __volatile__(
        "mov r2, %0\n"
        "1: subs r2, r2, #1\n\t"
        "bne 1b\n"
        : : "r"(NAVTOOL_HARNESS_CALIBRATION) : "r2", "cc");
    t1 = SYST_CVR;
    put_hex(elapsed(t0, t1));
    put_newline();
    flush();
    spin = 0u;
    (void)spin;
    (void)sink;
    return 0;
}
