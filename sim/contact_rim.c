#include "contact_rim.h"

#include <math.h>
#include <stdint.h>
#include <stdlib.h>

#include "spatial_grid.h"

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
    /* the edges met once, as degenerate triangles (a, b, b): the grid's exact point-to-triangle
     * distance is then the distance to the edge */
    size_t nb = 0;
    uint32_t *seg = malloc((ne ? ne : 1) * sizeof *seg);
    if (!seg) {
        free(key);
        return sd_fail(err, SD_EFAIL, "%s: out of memory", name);
    }
    for (size_t i = 0; i < ne;) {
        size_t j = i + 1;
        while (j < ne && key[j] == key[i])
            j++;
        if (j - i == 1) {
            seg[3 * nb] = (uint32_t)(key[i] >> 32);
            seg[3 * nb + 1] = seg[3 * nb + 2] = (uint32_t)(key[i] & 0xffffffffu);
            nb++;
        }
        i = j;
    }
    free(key);
    if (nb == 0) {
        for (size_t v = 0; v < m->nv; v++)
            dist[v] = INFINITY;
        free(seg);
        return SD_OK;
    }
    sgrid g;
    sd_status s = sgrid_build_triangles(&g, m->v, m->nv, seg, nb, err);
    if (!s)
        for (size_t v = 0; v < m->nv; v++)
            sgrid_nearest_triangle(&g, m->v + 3 * v, INFINITY, &dist[v], NULL);
    if (!s)
        sgrid_free(&g);
    free(seg);
    return s;
}
