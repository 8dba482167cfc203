/* Sanitizer driver for the generated controller (tests/test_firmware.py).
   Reads records from argv[1]: int32 leg, then NAVTOOL_STATE_DIM float32 (native order);
   writes to argv[2] per record: int32 status, int32 leg after, NAVTOOL_INPUT_DIM float32.
   Built with -fsanitize=address,undefined -fno-sanitize-recover=all: any report aborts. */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "navtool_controller.h"

int main(int argc, char **argv)
{
    FILE *in;
    FILE *out;
    unsigned char rec[4 + 4 * NAVTOOL_STATE_DIM];
    long count = 0;
    if (argc != 3) {
        fprintf(stderr, "usage: fuzz_driver IN OUT\n");
        return 2;
    }
    in = fopen(argv[1], "rb");
    out = fopen(argv[2], "wb");
    if (in == NULL || out == NULL) {
        return 2;
    }
    while (fread(rec, sizeof rec, 1, in) == 1) {
        int32_t leg32;
        int32_t res[2];
        float *q = malloc(sizeof(float) * NAVTOOL_STATE_DIM); /* heap copy: ASan sees overreads */
        float *u = malloc(sizeof(float) * NAVTOOL_INPUT_DIM);
        navtool_state s;
        if (q == NULL || u == NULL) {
            return 2;
        }
        memcpy(&leg32, rec, 4);
        memcpy(q, rec + 4, sizeof(float) * NAVTOOL_STATE_DIM);
        s.leg = (int)leg32;
        res[0] = navtool_step(&s, q, u);
        res[1] = s.leg;
        fwrite(res, sizeof res, 1, out);
        fwrite(u, sizeof(float), NAVTOOL_INPUT_DIM, out);
        free(q);
        free(u);
        ++count;
    }
    /* null pointers must be refused, not dereferenced */
    {
        navtool_state s;
        float q[NAVTOOL_STATE_DIM] = {0};
        float u[NAVTOOL_INPUT_DIM];
        navtool_init(&s);
        navtool_init(NULL);
        if (navtool_step(NULL, q, u) != NAVTOOL_FAULT || navtool_step(&s, NULL, u) != NAVTOOL_FAULT
            || navtool_step(&s, q, NULL) != NAVTOOL_FAULT) {
            fprintf(stderr, "null pointer not refused\n");
            return 3;
        }
    }
    fclose(in);
    fclose(out);
    printf("records %ld\n", count);
    return 0;
}
