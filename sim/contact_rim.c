#include "contact_rim.h"

#include <math.h>
#include <stdint.h>
#include <stdlib.h>

static int cmp_u64(const void *a, const void *b)
{
    uint64_t x = *(const uint64_t *)a, y = *(const uint64_t *)b;
    return (x > y) - (x < y);
}

/* Distance from p to the segment a-b. */
static double segment_distance(const double *p, const double *a, const double *b)
{
    double e[3], q[3], ee = 0, qe = 0;
    for (int k = 0; k < 3; k++) {
        e[k] = b[k] - a[k];
        q[k] = p[k] - a[k];
        ee += e[k] * e[k];
        qe += q[k] * e[k];
    }
    double t = ee > 0 ? qe / ee : 0;
    t = t < 0 ? 0 : t > 1 ? 1 : t;
    double d2 = 0;
    for (int k = 0; k < 3; k++) {
        double r = q[k] - t * e[k];
        d2 += r * r;
    }
    return sqrt(d2);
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
            double d = segment_distance(m->v + 3 * v, m->v + 3 * (size_t)(key[k] >> 32),
                                        m->v + 3 * (size_t)(key[k] & 0xffffffffu));
            best = d < best ? d : best;
        }
        dist[v] = best;
    }
    free(key);
    return SD_OK;
}
