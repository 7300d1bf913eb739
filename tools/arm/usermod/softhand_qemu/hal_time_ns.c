// The qemu port has no wall clock, but VfsLfs2 stamps files with mp_hal_time_ns(). Give it the
// ticks clock (time since reset) so the board's own filesystem type, littlefs v2, can be built in.
#include "py/mphal.h"

uint64_t mp_hal_time_ns(void) {
    return (uint64_t)mp_hal_ticks_us() * 1000;
}
