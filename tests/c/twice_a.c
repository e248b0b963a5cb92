/* Two translation units include the header and link into one program (no duplicate symbols);
 * this one also includes it twice (the include guard). */
#include "dfinenet.h"
#include "dfinenet.h"

#include <stdio.h>

int twice_b_abi(void);

int main(void) {
    if ((unsigned)twice_b_abi() != dfn_abi_version()) {
        return 1;
    }
    printf("%s\n", dfn_version());
    return 0;
}
