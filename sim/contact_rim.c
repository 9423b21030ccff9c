#include "contact_rim.h"

#include "geom.h"

#include <math.h>
#include <stdint.h>
#include <stdlib.h>

static int cmp_u64(const void *a, const void *b)
{
    uint64_t x = *(const uint64_t *)a, y = *(const uint64_t *)b;
    return (x > y) - (x < y);
}

sd_status contact_rim_distance(const mesh *m, const char *name, double *dist, sd_error *err)
{
    size_t ne = 3 * m->nf;
    uint64_t *key = malloc((ne ? ne : 1) * sizeof *key);
    if (!key)
        return sd_fail(err, SD_EFAIL, "%s: out of memory", name);
    for (size_t f = 0; f < m->nf; f++)
        for (int j = 0; j < 3; j++) {
            uint64_t a = m->f[3 * f + j], b = m->f[3 * f + (j + 1) % 3];
            key[3 * f + j] = a < b ? a << 32 | b : b << 32 | a;
        }
    qsort(key, ne, sizeof *key, cmp_u64);
    /* the edges met once, compacted to the front */
    size_t nb = 0;
    for (size_t i = 0; i < ne;) {
        size_t j = i + 1;
        while (j < ne && key[j] == key[i])
            j++;
        if (j - i == 1)
            key[nb++] = key[i];
        i = j;
    }
    for (size_t v = 0; v < m->nv; v++) {
        double best = INFINITY;
        for (size_t k = 0; k < nb; k++) {
            const double *p = m->v + 3 * v, *a = m->v + 3 * (size_t)(key[k] >> 32),
                         *b = m->v + 3 * (size_t)(key[k] & 0xffffffffu);
            double d = vec3_segment_dist(vec3_make(p[0], p[1], p[2]), vec3_make(a[0], a[1], a[2]),
                                         vec3_make(b[0], b[1], b[2]));
            best = d < best ? d : best;
        }
        dist[v] = best;
    }
    free(key);
    return SD_OK;
}
