/* Minimal Cortex-M4F start-up for running the navtool harness under
   qemu-system-arm -M mps2-an386 with semihosting (newlib's rdimon start files
   hard-faulted there). Not part of the firmware. */
#include <stdint.h>

extern uint32_t _sidata, _sdata, _edata, _sbss, _ebss, _estack;
int main(void);
void navtool_semihost_exit(int code);

void reset_handler(void)
{
    uint32_t *src = &_sidata;
    uint32_t *dst = &_sdata;
    while (dst < &_edata) {
        *dst++ = *src++;
    }
    for (dst = &_sbss; dst < &_ebss; ) {
        *dst++ = 0u;
    }
    *(volatile uint32_t *)0xE000ED88u |= (0xFu << 20); /* CPACR: enable CP10/CP11 (FPU) */
    __asm__ __volatile__("dsb\n\tisb" ::: "memory");
    navtool_semihost_exit(main());
}

void fault_handler(void)
{
    navtool_semihost_exit(3);
}

__attribute__((section(".isr_vector"), used))
static const uintptr_t vectors[16] = {
    (uintptr_t)&_estack,
    (uintptr_t)reset_handler,
    (uintptr_t)fault_handler, /* NMI */
    (uintptr_t)fault_handler, /* HardFault */
    (uintptr_t)fault_handler, /* MemManage */
    (uintptr_t)fault_handler, /* BusFault */
    (uintptr_t)fault_handler, /* UsageFault */
    0, 0, 0, 0,
    (uintptr_t)fault_handler, /* SVC */
    0, 0,
    (uintptr_t)fault_handler, /* PendSV */
    (uintptr_t)fault_handler, /* SysTick */
};
