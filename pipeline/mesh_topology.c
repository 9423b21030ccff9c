/* Mesh topology: closedness, orientation, manifoldness (edges and vertex
 * fans), connected components, genus from the Euler characteristic, signed
 * enclosed volume and area. */
#include "mesh.h"

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

typedef struct {
    uint32_t lo, hi;    /* undirected edge, lo <= hi */
    uint32_t forward;   /* 1 if the face uses it as lo -> hi */
} half_edge;

static int cmp_half_edge(const void *a, const void *b)
{
    const half_edge *x = a, *y = b;
    if (x->lo != y->lo)
        return x->lo < y->lo ? -1 : 1;
    if (x->hi != y->hi)
        return x->hi < y->hi ? -1 : 1;
    return (x->forward > y->forward) - (x->forward < y->forward);
}

static size_t uf_find(size_t *p, size_t x)
{
    while (p[x] != x) {
        p[x] = p[p[x]];
        x = p[x];
    }
    return x;
}

static void uf_union(size_t *p, size_t a, size_t b)
{
    a = uf_find(p, a);
    b = uf_find(p, b);
    if (a == b)
        return;
    if (a < b)
        p[b] = a;
    else
        p[a] = b;
}

typedef struct {
    uint32_t other;     /* the vertex across the edge (centre, other) */
    uint32_t slot;      /* local index of the face around the centre */
} fan_entry;

static int cmp_fan(const void *a, const void *b)
{
    const fan_entry *x = a, *y = b;
    if (x->other != y->other)
        return x->other < y->other ? -1 : 1;
    return (x->slot > y->slot) - (x->slot < y->slot);
}

/* Number of edges (undirected) incident to a face, looked up by binary
 * search in the sorted half-edge array: how many faces use edge (a, b). */
static size_t edge_faces(const half_edge *he, size_t n, uint32_t a, uint32_t b)
{
    uint32_t lo = a < b ? a : b, hi = a < b ? b : a;
    size_t l = 0, r = n;
    while (l < r) {
        size_t mid = l + (r - l) / 2;
        if (he[mid].lo < lo || (he[mid].lo == lo && he[mid].hi < hi))
            l = mid + 1;
        else
            r = mid;
    }
    size_t c = 0;
    while (l + c < n && he[l + c].lo == lo && he[l + c].hi == hi)
        c++;
    return c;
}

sd_status mesh_topology_check(const mesh *m, mesh_topology *t, sd_error *err)
{
    memset(t, 0, sizeof *t);
    t->genus = -1;
    for (size_t i = 0; i < 3 * m->nf; i++)
        if (m->f[i] >= m->nv)
            return sd_fail(err, SD_EDATA, "mesh: face %zu has vertex index %lu out of range (%zu vertices)",
                           i / 3, (unsigned long)m->f[i], m->nv);
    if (m->nf > SIZE_MAX / (3 * sizeof(half_edge)))
        return sd_fail(err, SD_EFAIL, "mesh: too many faces");

    size_t nh = 3 * m->nf;
    half_edge *he = malloc((nh ? nh : 1) * sizeof *he);
    size_t *uf = malloc((m->nv ? m->nv : 1) * sizeof *uf);
    unsigned char *used = calloc(m->nv ? m->nv : 1, 1);
    mesh_rings rings;
    memset(&rings, 0, sizeof rings);
    sd_status s = SD_OK;
    if (!he || !uf || !used) {
        s = sd_fail(err, SD_EFAIL, "mesh: out of memory for topology");
        goto done;
    }

    /* half-edges */
    for (size_t f = 0; f < m->nf; f++)
        for (int c = 0; c < 3; c++) {
            uint32_t a = m->f[3 * f + c], b = m->f[3 * f + (c + 1) % 3];
            half_edge *h = he + 3 * f + c;
            h->lo = a < b ? a : b;
            h->hi = a < b ? b : a;
            h->forward = a < b;
            used[a] = 1;
        }
    qsort(he, nh, sizeof *he, cmp_half_edge);
    size_t boundary_loops_edges = 0;
    int oriented = 1;
    for (size_t i = 0; i < nh;) {
        size_t j = i, fw = 0;
        while (j < nh && he[j].lo == he[i].lo && he[j].hi == he[i].hi) {
            fw += he[j].forward;
            j++;
        }
        size_t uses = j - i;
        t->edges++;
        if (uses == 1)
            t->boundary_edges++;
        else if (uses > 2)
            t->nonmanifold_edges++;
        if (fw > 1 || uses - fw > 1)
            oriented = 0;
        i = j;
    }
    boundary_loops_edges = t->boundary_edges;

    /* components: vertices joined by face edges */
    for (size_t i = 0; i < m->nv; i++)
        uf[i] = i;
    for (size_t f = 0; f < m->nf; f++) {
        uf_union(uf, m->f[3 * f], m->f[3 * f + 1]);
        uf_union(uf, m->f[3 * f], m->f[3 * f + 2]);
    }
    size_t nused = 0;
    for (size_t i = 0; i < m->nv; i++)
        if (used[i]) {
            nused++;
            if (uf_find(uf, i) == i)
                t->components++;
        }

    /* vertex fans: faces around v, joined across edges (v, x) that have
     * exactly two faces; a manifold vertex has exactly one fan */
    s = mesh_rings_build(m, &rings, err);
    if (s)
        goto done;
    size_t maxdeg = 0;
    for (size_t v = 0; v < m->nv; v++) {
        size_t d = rings.fstart[v + 1] - rings.fstart[v];
        if (d > maxdeg)
            maxdeg = d;
    }
    fan_entry *fe = malloc((2 * maxdeg + 1) * sizeof *fe);
    size_t *lp = malloc((maxdeg + 1) * sizeof *lp);
    if (!fe || !lp) {
        free(fe);
        free(lp);
        s = sd_fail(err, SD_EFAIL, "mesh: out of memory for topology");
        goto done;
    }
    for (size_t v = 0; v < m->nv; v++) {
        size_t f0 = rings.fstart[v], deg = rings.fstart[v + 1] - f0;
        if (deg == 0)
            continue;
        size_t ne = 0;
        for (size_t q = 0; q < deg; q++) {
            const uint32_t *tri = m->f + 3 * (size_t)rings.face[f0 + q];
            lp[q] = q;
            for (int c = 0; c < 3; c++)
                if (tri[c] != v && ne < 2 * deg) {
                    fe[ne].other = tri[c];
                    fe[ne].slot = (uint32_t)q;
                    ne++;
                }
        }
        qsort(fe, ne, sizeof *fe, cmp_fan);
        for (size_t i = 0; i < ne;) {
            size_t j = i;
            while (j < ne && fe[j].other == fe[i].other)
                j++;
            if (j - i == 2 && edge_faces(he, nh, (uint32_t)v, fe[i].other) == 2)
                uf_union(lp, fe[i].slot, fe[i + 1].slot);
            i = j;
        }
        size_t fans = 0;
        for (size_t q = 0; q < deg; q++)
            fans += uf_find(lp, q) == q;
        if (fans > 1)
            t->nonmanifold_vertices++;
    }
    free(fe);
    free(lp);

    t->closed = m->nf > 0 && t->boundary_edges == 0 && t->nonmanifold_edges == 0;
    t->oriented = oriented;
    t->manifold = t->nonmanifold_edges == 0 && t->nonmanifold_vertices == 0;

    /* genus per Euler characteristic: chi = V - E + F = sum over components
     * (2 - 2 g - b), b = boundary loops (components of the boundary-edge
     * graph, which for a manifold mesh are simple cycles) */
    if (t->manifold) {
        size_t loops = 0;
        if (boundary_loops_edges) {
            for (size_t i = 0; i < m->nv; i++)
                uf[i] = i;
            unsigned char *onb = used; /* reuse: mark boundary vertices */
            memset(onb, 0, m->nv ? m->nv : 1);
            for (size_t i = 0; i < nh;) {
                size_t j = i;
                while (j < nh && he[j].lo == he[i].lo && he[j].hi == he[i].hi)
                    j++;
                if (j - i == 1) {
                    uf_union(uf, he[i].lo, he[i].hi);
                    onb[he[i].lo] = onb[he[i].hi] = 1;
                }
                i = j;
            }
            for (size_t i = 0; i < m->nv; i++)
                if (onb[i] && uf_find(uf, i) == i)
                    loops++;
        }
        long chi = (long)nused - (long)t->edges + (long)m->nf;
        long twice = 2 * (long)t->components - chi - (long)loops;
        t->genus = (twice >= 0 && twice % 2 == 0) ? twice / 2 : -1;
    }

    /* signed volume (divergence theorem) about the bounding-box centre, to
     * limit cancellation for meshes far from the origin, and area */
    double lo[3] = {0, 0, 0}, hi[3] = {0, 0, 0};
    for (size_t i = 0; i < m->nv; i++)
        for (int c = 0; c < 3; c++) {
            double x = m->v[3 * i + c];
            if (i == 0 || x < lo[c])
                lo[c] = x;
            if (i == 0 || x > hi[c])
                hi[c] = x;
        }
    double ctr[3] = {0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]), 0.5 * (lo[2] + hi[2])};
    double vol = 0.0, area = 0.0;
    for (size_t f = 0; f < m->nf; f++) {
        const double *pa = m->v + 3 * (size_t)m->f[3 * f];
        const double *pb = m->v + 3 * (size_t)m->f[3 * f + 1];
        const double *pc = m->v + 3 * (size_t)m->f[3 * f + 2];
        double a[3], b[3], c[3];
        for (int k = 0; k < 3; k++) {
            a[k] = pa[k] - ctr[k];
            b[k] = pb[k] - ctr[k];
            c[k] = pc[k] - ctr[k];
        }
        double bc[3] = {b[1] * c[2] - b[2] * c[1], b[2] * c[0] - b[0] * c[2], b[0] * c[1] - b[1] * c[0]};
        vol += a[0] * bc[0] + a[1] * bc[1] + a[2] * bc[2];
        double e1[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
        double e2[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
        double x[3] = {e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]};
        area += 0.5 * sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2]);
    }
    t->volume = vol / 6.0;
    t->area = area;

done:
    mesh_rings_free(&rings);
    free(he);
    free(uf);
    free(used);
    return s;
}
