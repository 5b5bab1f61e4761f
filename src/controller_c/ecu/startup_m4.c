/* Reset code for the QEMU run of the ECU replay (mps2-an386, Cortex-M4F): the vector table, the
 * FPU switched on (CPACR) before any float instruction, then newlib's rdimon start-up (_start:
 * .bss, semihosting stdio, main, exit). A test harness, not part of the controller. */
#include <stdint.h>

extern uint32_t __stack_top;
extern void _start(void);
void reset_handler(void);
static void fault_handler(void);

__attribute__((section(".vectors"), used)) static void (*const vectors[16])(void) = {
    (void (*)(void))(uintptr_t)&__stack_top,
    reset_handler,
    fault_handler,
    fault_handler,
    fault_handler,
    fault_handler,
    fault_handler,
    0,
    0,
    0,
    0,
    fault_handler,
    fault_handler,
    0,
    fault_handler,
    fault_handler,
};

void reset_handler(void)
{
    volatile uint32_t *const cpacr = (volatile uint32_t *)0xE000ED88u;
    *cpacr |= 0xFu << 20; /* CP10, CP11 full access: the single-precision FPU */
    __asm volatile("dsb\n\tisb");
    _start();
    for (;;) {}
}

static void fault_handler(void)
{
    for (;;) {}
}
