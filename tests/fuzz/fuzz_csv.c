/* libFuzzer target: the CSV reader of the data tables. */
#include <stddef.h>
#include <stdint.h>

#include "csvio.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    csv_table t;
    sd_error err;
    if (csv_parse("fuzz.csv", (const char *)data, size, &t, &err) != SD_OK)
        return 0;
    double x;
    for (size_t r = 0; r < t.nrows; r++)
        csv_number(&t, "fuzz.csv", r, "x", &x, &err);
    csv_free(&t);
    return 0;
}
