#include "dfinenet.h"

int twice_b_abi(void);
int twice_b_abi(void) {
    return (int)DFN_ABI_VERSION;
}
