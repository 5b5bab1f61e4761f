/* Replays recorded controller inputs through the core, as the ECU would run it: parameters set by
 * name, checked (error code and row), abs_init on the first sample, then one abs_step per sample.
 * Built twice from this file: for the host in double, and for the Cortex-M4F in float (run under
 * QEMU with semihosting file I/O). Files in the working directory, binary abs_real throughout:
 *   params.bin   records of char name[ECU_NAME_LEN] and one abs_real value
 *   inputs.bin   ECU_NIN values per tick: omega[4] a_x p[4] p_master yaw_rate a_y steer
 *   outputs.bin  ECU_NOUT values per tick: u_valve[4] v_ref slip[4] p_ref[4] active[4] s_tgt[4]
 * Prints "ecu_replay: N ticks" on success (the host checks it: QEMU's exit status is not the program's). */
#include <stdio.h>
#include <string.h>

#include "abs_core.h"

#if defined(__arm__) && !defined(__linux__)
/* Stack high-water mark of the controller calls: paint the stack below main's frame, and after the
 * run find the deepest word that changed (measured, libm included). */
#define ECU_PAINT_BYTES 8192u
#define ECU_PAINT 0xA5C3A5C3u
static unsigned long paint_top;
static __attribute__((noinline)) void stack_paint(void)
{
    unsigned long sp;
    volatile unsigned long *w;
    __asm volatile("mov %0, sp" : "=r"(sp));
    paint_top = sp - 64u; /* below this function's own frame */
    for (w = (volatile unsigned long *)(paint_top - ECU_PAINT_BYTES); w < (volatile unsigned long *)paint_top; w++)
        *w = ECU_PAINT;
}
static __attribute__((noinline)) unsigned long stack_used(void)
{
    const volatile unsigned long *w = (const volatile unsigned long *)(paint_top - ECU_PAINT_BYTES);
    while (w < (const volatile unsigned long *)paint_top && *w == ECU_PAINT) w++;
    return paint_top - (unsigned long)w;
}
#endif

#define ECU_NAME_LEN 48
#define ECU_NIN 13
#define ECU_NOUT 21

#define ECU_MAX_TICKS 20000 /* 20 s at 1 ms: every recorded case */

static abs_real inputs[ECU_MAX_TICKS][ECU_NIN], outputs[ECU_MAX_TICKS][ECU_NOUT];

int main(void)
{
    static AbsParams par;
    static AbsState st;
    AbsInputs in;
    AbsOutputs out;
    AbsParamError err;
    char name[ECU_NAME_LEN];
    abs_real v;
    long n = 0, k;
    int i;
    FILE *fp = fopen("params.bin", "rb"), *fi = fopen("inputs.bin", "rb"), *fo;
    if (!fp || !fi) {
        printf("ecu_replay: cannot open params.bin or inputs.bin\n");
        return 2;
    }
    abs_default_params(&par);
    while (fread(name, 1, sizeof name, fp) == sizeof name && fread(&v, sizeof v, 1, fp) == 1) {
        name[ECU_NAME_LEN - 1] = '\0';
        if (abs_param_set(&par, name, v) != 0) {
            printf("ecu_replay: cannot set parameter %s\n", name);
            return 2;
        }
    }
    if (abs_params_validate(&par, &err) != ABS_PERR_NONE) {
        printf("ecu_replay: parameter error %d at %s\n", (int)err.code, abs_param_row(err.row)->name);
        return 2;
    }
    /* all file I/O outside the measured run: newlib's stdio has a stack of its own */
    while (n < ECU_MAX_TICKS && fread(inputs[n], sizeof inputs[n][0], ECU_NIN, fi) == ECU_NIN) n++;
#ifdef ECU_PAINT
    stack_paint();
#endif
    for (k = 0; k < n; k++) {
        const abs_real *row = inputs[k];
        abs_real *res = outputs[k];
        for (i = 0; i < ABS_NW; i++) {
            in.omega[i] = row[i];
            in.p[i] = row[5 + i];
        }
        in.a_x = row[4];
        in.p_master = row[9];
        in.yaw_rate = row[10];
        in.a_y = row[11];
        in.steer = row[12];
        if (k == 0) abs_init(&par, &st, &in, &out);
        abs_step(&par, &st, &in, &out);
        for (i = 0; i < ABS_NW; i++) {
            res[i] = out.u_valve[i];
            res[5 + i] = out.slip[i];
            res[9 + i] = out.p_ref[i];
            res[13 + i] = (abs_real)out.active[i];
            res[17 + i] = out.s_tgt[i];
        }
        res[4] = out.v_ref;
    }
#ifdef ECU_PAINT
    /* stack_used's frame is the size of stack_paint's, which the margin of 64 bytes covers */
    printf("ecu_replay: stack below main's frame at most %lu bytes\n", stack_used());
#endif
    fo = fopen("outputs.bin", "wb");
    if (!fo || fwrite(outputs, sizeof outputs[0], (size_t)n, fo) != (size_t)n) {
        printf("ecu_replay: cannot write outputs.bin\n");
        return 2;
    }
    fclose(fo);
    printf("ecu_replay: %ld ticks\n", n);
    return 0;
}
