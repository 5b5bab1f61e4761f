/* Build-time tool: writes the modelDescription.xml of the model it is linked with. */
#include <stdio.h>

#include "../fmu.h"

int main(int argc, char **argv)
{
    if (argc != 2) {
        fprintf(stderr, "usage: %s OUTPUT.xml\n", argv[0]);
        return 2;
    }
    return fmu_write_model_description(argv[1]);
}
