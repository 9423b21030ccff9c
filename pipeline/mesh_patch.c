/* The largest edge-connected patch of a face selection (crop, articular
 * selection): union-find over the shared edges of the selected faces. */
#include <stdint.h>
#include <stdlib.h>

#include "mesh.h"

typedef struct {
    uint32_t a, b, face;        /* undirected edge a < b of a face */
} patch_edge;

static int patch_edge_cmp(const void *x, const void *y)
{
    const patch_edge *p = x, *q = y;
    if (p->a != q->a)
        return p->a < q->a ? -1 : 1;
    if (p->b != q->b)
        return p->b < q->b ? -1 : 1;
    return (p->face > q->face) - (p->face < q->face);
}

static uint32_t find_root(uint32_t *parent, uint32_t x)
{
    while (parent[x] != x) {
        parent[x] = parent[parent[x]];
        x = parent[x];
    }
    return x;
}

static void join(uint32_t *parent, uint32_t x, uint32_t y)
{
    x = find_root(parent, x);
    y = find_root(parent, y);
    if (x < y)
        parent[y] = x;      /* the root is the lowest face of its component */
    else if (y < x)
        parent[x] = y;
}

sd_status mesh_keep_largest_patch(const mesh *m, unsigned char *keep, const double *weight, size_t *components,
                                  sd_error *err)
{
    size_t nf = m->nf, ne = 0;
    *components = 0;
    for (size_t t = 0; t < nf; t++)
        if (keep[t])
            ne += 3;
    uint32_t *parent = malloc((nf ? nf : 1) * sizeof *parent);
    double *total = calloc(nf ? nf : 1, sizeof *total);
    patch_edge *e = malloc((ne ? ne : 1) * sizeof *e);
    if (!parent || !total || !e) {
        free(parent);
        free(total);
        free(e);
        return sd_fail(err, SD_EFAIL, "largest patch: out of memory");
    }
    size_t q = 0;
    for (size_t t = 0; t < nf; t++) {
        parent[t] = (uint32_t)t;
        if (!keep[t])
            continue;
        for (int k = 0; k < 3; k++) {
            uint32_t u = m->f[3 * t + k], v = m->f[3 * t + (k + 1) % 3];
            e[q++] = (patch_edge){u < v ? u : v, u < v ? v : u, (uint32_t)t};
        }
    }
    qsort(e, ne, sizeof *e, patch_edge_cmp);
    for (size_t i = 1; i < ne; i++)
        if (e[i].a == e[i - 1].a && e[i].b == e[i - 1].b)
            join(parent, e[i].face, e[i - 1].face);
    free(e);
    for (size_t t = 0; t < nf; t++)
        if (keep[t]) {
            uint32_t r = find_root(parent, (uint32_t)t);
            if (r == t)
                (*components)++;
            total[r] += weight ? weight[t] : 1.0;
        }
    size_t best = SIZE_MAX;
    for (size_t t = 0; t < nf; t++)
        if (keep[t] && parent[t] == t && (best == SIZE_MAX || total[t] > total[best]))
            best = t;
    for (size_t t = 0; t < nf; t++)
        if (keep[t])
            keep[t] = find_root(parent, (uint32_t)t) == best;
    free(parent);
    free(total);
    return SD_OK;
}

void mesh_patch_vertex_map(const mesh *m, const unsigned char *keep, uint32_t *map, size_t *nv, size_t *nf)
{
    for (size_t i = 0; i < m->nv; i++)
        map[i] = UINT32_MAX;
    *nf = 0;
    for (size_t t = 0; t < m->nf; t++)
        if (keep[t]) {
            (*nf)++;
            for (int k = 0; k < 3; k++)
                map[m->f[3 * t + k]] = 0;
        }
    *nv = 0;
    for (size_t i = 0; i < m->nv; i++)
        if (map[i] == 0)
            map[i] = (uint32_t)(*nv)++;
}
