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

/* A vertex by its position (ties: its index), for welding. */
typedef struct {
    const double *p;
    uint32_t i;
} vertex_ref;

static int same_position(const double *p, const double *q)
{
    return p[0] == q[0] && p[1] == q[1] && p[2] == q[2];
}

static int cmp_position(const void *a, const void *b)
{
    const vertex_ref *x = a, *y = b;
    for (int k = 0; k < 3; k++)
        if (x->p[k] != y->p[k])
            return x->p[k] < y->p[k] ? -1 : 1;
    return (x->i > y->i) - (x->i < y->i);
}

sd_status contact_rim_distance(const mesh *m, const char *name, double *dist, sd_error *err)
{
    size_t ne = 3 * m->nf;
    uint64_t *key = malloc((ne ? ne : 1) * sizeof *key);
    uint32_t *same = malloc((m->nv ? m->nv : 1) * sizeof *same);
    vertex_ref *ref = malloc((m->nv ? m->nv : 1) * sizeof *ref);
    if (!key || !same || !ref) {
        free(key);
        free(same);
        free(ref);
        return sd_fail(err, SD_EFAIL, "%s: out of memory", name);
    }
    /* vertices at one position count as one (a mesh read as a triangle soup has no rim inside) */
    for (size_t v = 0; v < m->nv; v++)
        ref[v] = (vertex_ref){m->v + 3 * v, (uint32_t)v};
    qsort(ref, m->nv, sizeof *ref, cmp_position);
    for (size_t v = 0; v < m->nv; v++)
        same[ref[v].i] = v > 0 && same_position(ref[v].p, ref[v - 1].p) ? same[ref[v - 1].i] : ref[v].i;
    free(ref);
    for (size_t f = 0; f < m->nf; f++)
        for (int j = 0; j < 3; j++) {
            uint64_t a = same[m->f[3 * f + j]], b = same[m->f[3 * f + (j + 1) % 3]];
            key[3 * f + j] = a == b ? UINT64_MAX : a < b ? a << 32 | b : b << 32 | a;   /* max: no length */
        }
    free(same);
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
        if (j - i == 1 && key[i] != UINT64_MAX) {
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
