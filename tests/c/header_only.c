/* The header on its own: compiles as C11 and C++17 with nothing else included first. */
#include "dfinenet.h"

int dfn_header_only_probe(void);
int dfn_header_only_probe(void) {
    dfn_status s = DFN_STATUS_OK;
    dfn_config c;
    c.struct_size = (uint32_t)sizeof(dfn_config);
    return (int)s + (int)(c.struct_size == 0);
}
