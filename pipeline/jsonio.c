#include "jsonio.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "atomic.h"

static sd_status check_object(const char *name, json_t *root, json_t **out, sd_error *err)
{
    if (!json_is_object(root)) {
        json_decref(root);
        return sd_fail(err, SD_EDATA, "%s: top level is not a JSON object", name);
    }
    *out = root;
    return SD_OK;
}

sd_status jsonio_read(const char *path, json_t **out, sd_error *err)
{
    json_error_t je;
    *out = NULL;
    json_t *root = json_load_file(path, JSON_REJECT_DUPLICATES, &je);
    if (!root)
        return sd_fail(err, je.line < 0 ? SD_EFAIL : SD_EDATA, "%s: line %d: %s", path, je.line, je.text);
    return check_object(path, root, out, err);
}

sd_status jsonio_parse(const char *name, const char *text, size_t len, json_t **out, sd_error *err)
{
    json_error_t je;
    *out = NULL;
    json_t *root = json_loadb(text, len, JSON_REJECT_DUPLICATES, &je);
    if (!root)
        return sd_fail(err, SD_EDATA, "%s: line %d: %s", name, je.line, je.text);
    return check_object(name, root, out, err);
}

sd_status jsonio_write(const char *path, const json_t *root, sd_error *err)
{
    char *text = json_dumps(root, JSON_INDENT(2) | JSON_PRESERVE_ORDER | JSON_REAL_PRECISION(17));
    if (!text)
        return sd_fail(err, SD_EFAIL, "%s: cannot encode JSON (non-finite number?)", path);
    size_t n = strlen(text);
    text[n] = '\0';
    char *buf = malloc(n + 2);
    if (!buf) {
        free(text);
        return sd_fail(err, SD_EFAIL, "%s: out of memory", path);
    }
    memcpy(buf, text, n);
    buf[n] = '\n';
    free(text);
    sd_status s = atomic_write(path, buf, n + 1, err);
    free(buf);
    return s;
}

static sd_status get_number(const json_t *v, double *out, const char *what, const char *where, sd_error *err)
{
    if (!json_is_number(v))
        return sd_fail(err, SD_EDATA, "%s: %s is not a number", where, what);
    double x = json_number_value(v);
    if (!isfinite(x))
        return sd_fail(err, SD_EDATA, "%s: %s is not finite", where, what);
    *out = x;
    return SD_OK;
}

sd_status jsonio_number(const json_t *obj, const char *key, double *out, const char *where, sd_error *err)
{
    const json_t *v = json_object_get(obj, key);
    if (!v)
        return sd_fail(err, SD_EDATA, "%s: missing \"%s\"", where, key);
    return get_number(v, out, key, where, err);
}

sd_status jsonio_number_opt(const json_t *obj, const char *key, double *out, const char *where, sd_error *err)
{
    const json_t *v = json_object_get(obj, key);
    return v ? get_number(v, out, key, where, err) : SD_OK;
}

sd_status jsonio_string(const json_t *obj, const char *key, const char **out, const char *where, sd_error *err)
{
    const json_t *v = json_object_get(obj, key);
    if (!json_is_string(v))
        return sd_fail(err, SD_EDATA, "%s: \"%s\" is missing or not a string", where, key);
    *out = json_string_value(v);
    return SD_OK;
}

sd_status jsonio_vector(const json_t *arr, double *out, size_t n, const char *what, const char *where, sd_error *err)
{
    if (!json_is_array(arr) || json_array_size(arr) != n)
        return sd_fail(err, SD_EDATA, "%s: %s is not an array of %zu numbers", where, what, n);
    for (size_t i = 0; i < n; i++) {
        sd_status s = get_number(json_array_get(arr, i), &out[i], what, where, err);
        if (s)
            return s;
    }
    return SD_OK;
}

sd_status jsonio_matrix4(const json_t *obj, const char *key, double m[16], const char *where, sd_error *err)
{
    const json_t *rows = json_object_get(obj, key);
    if (!json_is_array(rows) || json_array_size(rows) != 4)
        return sd_fail(err, SD_EDATA, "%s: \"%s\" is not a 4x4 matrix (4 rows)", where, key);
    for (size_t r = 0; r < 4; r++) {
        sd_status s = jsonio_vector(json_array_get(rows, r), m + 4 * r, 4, key, where, err);
        if (s)
            return s;
    }
    return SD_OK;
}

json_t *jsonio_from_vector(const double *v, size_t n)
{
    json_t *a = json_array();
    for (size_t i = 0; i < n; i++)
        json_array_append_new(a, json_real(v[i]));
    return a;
}

json_t *jsonio_from_matrix4(const double m[16])
{
    json_t *rows = json_array();
    for (int r = 0; r < 4; r++)
        json_array_append_new(rows, jsonio_from_vector(m + 4 * r, 4));
    return rows;
}
