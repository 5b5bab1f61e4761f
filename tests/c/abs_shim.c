/* Test shim for the ABS core: struct sizes so the Python ctypes mirrors can
 * be checked against the compiler's layout. Compiled only into test libraries. */
#include <stddef.h>

#include "abs_core.h"

size_t abs_shim_sizeof(int which)
{
    switch (which) {
    case 0: return sizeof(AbsParams);
    case 1: return sizeof(AbsState);
    case 2: return sizeof(AbsInputs);
    case 3: return sizeof(AbsOutputs);
    case 4: return sizeof(AbsInnerState);
    case 5: return sizeof(AbsWheelState);
    default: return 0;
    }
}
