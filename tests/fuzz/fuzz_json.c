/* libFuzzer target: the JSON reader and the typed getters every stage uses
 * on subject.json, truth.json, motions and constants. */
#include <stddef.h>
#include <stdint.h>

#include "jsonio.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    json_t *root;
    sd_error err;
    if (jsonio_parse("fuzz.json", (const char *)data, size, &root, &err) != SD_OK)
        return 0;
    double m[16], x;
    const char *s;
    jsonio_matrix4(root, "matrix", m, "fuzz.json", &err);
    jsonio_number(root, "value", &x, "fuzz.json", &err);
    jsonio_string(root, "unit", &s, "fuzz.json", &err);
    double v[3];
    jsonio_vector(json_object_get(root, "origin"), v, 3, "origin", "fuzz.json", &err);
    json_decref(root);
    return 0;
}
