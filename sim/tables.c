#include "tables.h"

#include <stdlib.h>
#include <string.h>

#include "csvio.h"
#include "jsonio.h"

#ifndef SADDLE_DATA_DIR
#define SADDLE_DATA_DIR "data"
#endif

const char *tables_data_dir(void)
{
    const char *d = getenv("SADDLE_DATA");
    return d && *d ? d : SADDLE_DATA_DIR;
}

static sd_status copy_name(char *dst, size_t size, const char *src, const char *where, size_t row, sd_error *err)
{
    if (strlen(src) >= size)
        return sd_fail(err, SD_EDATA, "%s: data row %zu: name \"%s\" is too long", where, row + 1, src);
    strcpy(dst, src);
    return SD_OK;
}

static sd_status read_points(const csv_table *t, const char *path, size_t r, double prox[3], double dist[3], sd_error *err)
{
    static const char *cols[6] = {"prox_x_mm", "prox_y_mm", "prox_z_mm", "dist_x_mm", "dist_y_mm", "dist_z_mm"};
    for (int k = 0; k < 6; k++) {
        sd_status s = csv_number(t, path, r, cols[k], k < 3 ? &prox[k] : &dist[k - 3], err);
        if (s)
            return s;
    }
    return SD_OK;
}

static sd_status check_unique(const char *path, const char *names, size_t stride, size_t n, sd_error *err)
{
    for (size_t i = 0; i < n; i++)
        for (size_t j = 0; j < i; j++)
            if (strcmp(names + i * stride, names + j * stride) == 0)
                return sd_fail(err, SD_EDATA, "%s: string \"%s\" appears twice", path, names + i * stride);
    return SD_OK;
}

sd_status ligament_table_read(const char *path, ligament_row **rows, size_t *n, sd_error *err)
{
    csv_table t;
    *rows = NULL;
    *n = 0;
    sd_status s = csv_read(path, &t, err);
    if (s)
        return s;
    ligament_row *out = calloc(t.nrows ? t.nrows : 1, sizeof *out);
    if (!out) {
        csv_free(&t);
        return sd_fail(err, SD_EFAIL, "%s: out of memory", path);
    }
    for (size_t r = 0; r < t.nrows && !s; r++) {
        const char *name, *group;
        double strings;
        ligament_row *L = &out[r];
        if ((s = csv_string(&t, path, r, "name", &name, err)) || (s = copy_name(L->name, sizeof L->name, name, path, r, err)) ||
            (s = csv_string(&t, path, r, "group", &group, err)) || (s = copy_name(L->group, sizeof L->group, group, path, r, err)) ||
            (s = csv_number(&t, path, r, "strings", &strings, err)) || (s = read_points(&t, path, r, L->prox, L->dist, err)) ||
            (s = csv_number(&t, path, r, "csa_mm2", &L->csa, err)))
            break;
        if (strings != 1 && strings != 2)
            s = sd_fail(err, SD_EDATA, "%s: %s: strings must be 1 or 2", path, L->name);
        else if (!(L->csa > 0))
            s = sd_fail(err, SD_EDATA, "%s: %s: csa_mm2 must be positive", path, L->name);
        L->strings = (int)strings;
    }
    if (!s && t.nrows == 0)
        s = sd_fail(err, SD_EDATA, "%s: no ligaments", path);
    if (!s)
        s = check_unique(path, out[0].name, sizeof *out, t.nrows, err);
    if (!s) {   /* a group's string count must match its rows */
        for (size_t i = 0; i < t.nrows && !s; i++) {
            int count = 0;
            for (size_t j = 0; j < t.nrows; j++)
                count += strcmp(out[i].group, out[j].group) == 0;
            if (count != out[i].strings)
                s = sd_fail(err, SD_EDATA, "%s: ligament %s has %d strings listed, %d declared", path, out[i].group,
                            count, out[i].strings);
        }
    }
    if (s) {
        free(out);
    } else {
        *rows = out;
        *n = t.nrows;
    }
    csv_free(&t);
    return s;
}

sd_status muscle_table_read(const char *path, muscle_row **rows, size_t *n, sd_error *err)
{
    csv_table t;
    *rows = NULL;
    *n = 0;
    sd_status s = csv_read(path, &t, err);
    if (s)
        return s;
    muscle_row *out = calloc(t.nrows ? t.nrows : 1, sizeof *out);
    if (!out) {
        csv_free(&t);
        return sd_fail(err, SD_EFAIL, "%s: out of memory", path);
    }
    for (size_t r = 0; r < t.nrows && !s; r++) {
        const char *name, *muscle, *pair;
        muscle_row *M = &out[r];
        if ((s = csv_string(&t, path, r, "name", &name, err)) || (s = copy_name(M->name, sizeof M->name, name, path, r, err)) ||
            (s = csv_string(&t, path, r, "muscle", &muscle, err)) ||
            (s = copy_name(M->muscle, sizeof M->muscle, muscle, path, r, err)) ||
            (s = csv_string(&t, path, r, "pair", &pair, err)) || (s = copy_name(M->pair, sizeof M->pair, pair, path, r, err)) ||
            (s = read_points(&t, path, r, M->prox, M->dist, err)) || (s = csv_number(&t, path, r, "pcsa_mm2", &M->pcsa, err)) ||
            (s = csv_number(&t, path, r, "l0_mm", &M->l0, err)) || (s = csv_number(&t, path, r, "i_a", &M->ia, err)))
            break;
        if (!(M->pcsa > 0) || !(M->l0 > 0))
            s = sd_fail(err, SD_EDATA, "%s: %s: pcsa_mm2 and l0_mm must be positive", path, M->name);
        else if (!(M->ia > 0 && M->ia < 1))
            s = sd_fail(err, SD_EDATA, "%s: %s: i_a must be in (0, 1) (Table B.2's columns swapped?)", path, M->name);
    }
    if (!s && t.nrows == 0)
        s = sd_fail(err, SD_EDATA, "%s: no muscles", path);
    if (!s)
        s = check_unique(path, out[0].name, sizeof *out, t.nrows, err);
    for (size_t i = 0; i < t.nrows && !s; i++) {   /* a pair is exactly two strings of one muscle */
        if (!out[i].pair[0])
            continue;
        int count = 0;
        for (size_t j = 0; j < t.nrows; j++)
            if (strcmp(out[i].pair, out[j].pair) == 0) {
                count++;
                if (strcmp(out[i].muscle, out[j].muscle) != 0)
                    s = sd_fail(err, SD_EDATA, "%s: pair %s joins strings of different muscles", path, out[i].pair);
            }
        if (!s && count != 2)
            s = sd_fail(err, SD_EDATA, "%s: pair %s has %d strings, not 2", path, out[i].pair, count);
    }
    if (s) {
        free(out);
    } else {
        *rows = out;
        *n = t.nrows;
    }
    csv_free(&t);
    return s;
}

sd_status constants_read(const char *path, json_t **root, sd_error *err)
{
    return jsonio_read(path, root, err);
}

sd_status constants_value(const json_t *root, const char *section, const char *key, const char *unit,
                          double *out, const char *where, sd_error *err)
{
    const json_t *sec = json_object_get(root, section);
    const json_t *ent = sec ? json_object_get(sec, key) : NULL;
    if (!json_is_object(ent))
        return sd_fail(err, SD_EDATA, "%s: missing %s.%s", where, section, key);
    const char *u;
    sd_status s = jsonio_string(ent, "unit", &u, where, err);
    if (s)
        return s;
    if (strcmp(u, unit) != 0)
        return sd_fail(err, SD_EDATA, "%s: %s.%s is in \"%s\", expected \"%s\"", where, section, key, u, unit);
    return jsonio_number(ent, "value", out, where, err);
}
