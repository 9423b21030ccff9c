#include "articular.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "spatial_grid.h"

void artic_defaults(artic_params *p)
{
    memset(p, 0, sizeof *p);
    p->mode = ARTIC_DISTANCE;
    p->distance = NAN;
    p->extra = 2.0;
}

void artic_free(artic_patch *p)
{
    if (!p)
        return;
    free(p->index);
    free(p->p);
    free(p->nrm);
    free(p->f);
    free(p->loop);
    memset(p, 0, sizeof *p);
}

typedef struct {
    uint32_t a, b;      /* a < b for undirected use; directed otherwise */
    uint32_t face;
} edge_rec;

static int edge_cmp(const void *x, const void *y)
{
    const edge_rec *p = x, *q = y;
    if (p->a != q->a)
        return p->a < q->a ? -1 : 1;
    if (p->b != q->b)
        return p->b < q->b ? -1 : 1;
    return p->face < q->face ? -1 : p->face > q->face;
}

static double face_area(const double *v, const uint32_t *f)
{
    const double *a = v + 3 * f[0], *b = v + 3 * f[1], *c = v + 3 * f[2];
    double u[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
    double w[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
    double x = u[1] * w[2] - u[2] * w[1], y = u[2] * w[0] - u[0] * w[2], z = u[0] * w[1] - u[1] * w[0];
    return 0.5 * sqrt(x * x + y * y + z * z);
}

/* keep[t]: faces with all three vertices selected; reduced in place to the
 * largest edge-connected component by area. */
static sd_status largest_patch(const mesh *m, unsigned char *keep, size_t *components, sd_error *err)
{
    double *area = malloc((m->nf ? m->nf : 1) * sizeof *area);
    if (!area)
        return sd_fail(err, SD_EFAIL, "articular: out of memory");
    for (size_t t = 0; t < m->nf; t++)
        area[t] = face_area(m->v, m->f + 3 * t);
    sd_status s = mesh_keep_largest_patch(m, keep, area, components, err);
    free(area);
    return s;
}

/* Boundary loops of the patch (directed edges whose reverse is not in the
 * patch); the outer loop is the longest one. */
static sd_status boundary_loops(artic_patch *pt, sd_error *err)
{
    size_t ne = 3 * pt->nf;
    edge_rec *e = malloc((ne ? ne : 1) * sizeof *e);
    edge_rec *b = malloc((ne ? ne : 1) * sizeof *b);
    unsigned char *used = NULL;
    uint32_t *cur = NULL, *best = NULL;
    if (!e || !b)
        goto oom;
    for (size_t t = 0; t < pt->nf; t++)
        for (int k = 0; k < 3; k++) {
            e[3 * t + k].a = pt->f[3 * t + k];
            e[3 * t + k].b = pt->f[3 * t + (k + 1) % 3];
            e[3 * t + k].face = 0;
        }
    qsort(e, ne, sizeof *e, edge_cmp);
    size_t nb = 0;
    for (size_t i = 0; i < ne; i++) {
        edge_rec key = {e[i].b, e[i].a, 0};
        if (!bsearch(&key, e, ne, sizeof *e, edge_cmp))
            b[nb++] = e[i];
    }
    /* b is sorted by (a, b): the outgoing boundary edges of vertex a are
     * contiguous. */
    used = calloc(nb ? nb : 1, 1);
    cur = malloc((nb ? nb : 1) * sizeof *cur);
    best = malloc((nb ? nb : 1) * sizeof *best);
    if (!used || !cur || !best)
        goto oom;
    size_t nbest = 0, loops = 0;
    double best_len = -1.0;
    for (size_t s = 0; s < nb; s++) {
        if (used[s])
            continue;
        size_t nc = 0, i = s;
        double len = 0.0;
        for (;;) {
            used[i] = 1;
            cur[nc++] = b[i].a;
            const double *p0 = pt->p + 3 * b[i].a, *p1 = pt->p + 3 * b[i].b;
            len += sqrt((p1[0] - p0[0]) * (p1[0] - p0[0]) + (p1[1] - p0[1]) * (p1[1] - p0[1]) +
                        (p1[2] - p0[2]) * (p1[2] - p0[2]));
            uint32_t next = b[i].b;
            /* first unused outgoing boundary edge of `next` */
            size_t lo = 0, hi = nb;
            while (lo < hi) {
                size_t mid = (lo + hi) / 2;
                if (b[mid].a < next)
                    lo = mid + 1;
                else
                    hi = mid;
            }
            size_t j = lo;
            while (j < nb && b[j].a == next && used[j])
                j++;
            if (j >= nb || b[j].a != next)
                break;      /* back at the start (or an open chain on a non-manifold patch) */
            i = j;
        }
        loops++;
        if (len > best_len) {
            best_len = len;
            nbest = nc;
            memcpy(best, cur, nc * sizeof *cur);
        }
    }
    pt->loops = loops;
    pt->nloop = nbest;
    pt->loop = nbest ? best : NULL;
    if (!nbest)
        free(best);
    free(e);
    free(b);
    free(used);
    free(cur);
    return SD_OK;
oom:
    free(e);
    free(b);
    free(used);
    free(cur);
    free(best);
    return sd_fail(err, SD_EFAIL, "articular: out of memory");
}

/* Build the patch from the kept faces of m (normals vn of the whole mesh). */
static sd_status extract(const mesh *m, const double *vn, const unsigned char *keep, artic_patch *pt, sd_error *err)
{
    uint32_t *map = malloc((m->nv ? m->nv : 1) * sizeof *map);
    if (!map)
        return sd_fail(err, SD_EFAIL, "articular: out of memory");
    size_t n, nf;
    mesh_patch_vertex_map(m, keep, map, &n, &nf);
    pt->n = n;
    pt->nf = nf;
    pt->index = malloc((n ? n : 1) * sizeof *pt->index);
    pt->p = malloc((n ? n : 1) * 3 * sizeof *pt->p);
    pt->nrm = malloc((n ? n : 1) * 3 * sizeof *pt->nrm);
    pt->f = malloc((nf ? nf : 1) * 3 * sizeof *pt->f);
    if (!pt->index || !pt->p || !pt->nrm || !pt->f) {
        free(map);
        artic_free(pt);
        return sd_fail(err, SD_EFAIL, "articular: out of memory");
    }
    for (size_t i = 0; i < m->nv; i++)
        if (map[i] != UINT32_MAX) {
            size_t j = map[i];
            pt->index[j] = (uint32_t)i;
            memcpy(pt->p + 3 * j, m->v + 3 * i, 3 * sizeof(double));
            memcpy(pt->nrm + 3 * j, vn + 3 * i, 3 * sizeof(double));
        }
    size_t q = 0;
    pt->area = 0.0;
    for (size_t t = 0; t < m->nf; t++)
        if (keep[t]) {
            for (int k = 0; k < 3; k++)
                pt->f[3 * q + k] = map[m->f[3 * t + k]];
            pt->area += face_area(m->v, m->f + 3 * t);
            q++;
        }
    free(map);
    sd_status s = boundary_loops(pt, err);
    if (s)
        artic_free(pt);
    return s;
}

static sd_status with_normals(const mesh *m, mesh *copy, const double **vn, sd_error *err)
{
    memset(copy, 0, sizeof *copy);
    if (m->vn) {
        *vn = m->vn;
        return SD_OK;
    }
    sd_status s = mesh_copy(m, copy, err);
    if (!s)
        s = mesh_compute_normals(copy, err);
    if (s) {
        mesh_free(copy);
        return s;
    }
    *vn = copy->vn;
    return SD_OK;
}

sd_status artic_from_mesh(const mesh *m, artic_patch *out, sd_error *err)
{
    memset(out, 0, sizeof *out);
    mesh copy;
    const double *vn;
    sd_status s = with_normals(m, &copy, &vn, err);
    if (s)
        return s;
    unsigned char *keep = malloc(m->nf ? m->nf : 1);
    if (!keep) {
        mesh_free(&copy);
        return sd_fail(err, SD_EFAIL, "articular: out of memory");
    }
    memset(keep, 1, m->nf);
    out->candidates = m->nv;
    out->components = 1;
    s = extract(m, vn, keep, out, err);
    free(keep);
    mesh_free(&copy);
    return s;
}

/* A lower bound of the distance from every vertex of `a` to the surface
 * `b`: b's triangles are rasterised (by their bounding boxes) into a grid of
 * cells of edge h, and a breadth-first search gives each cell its Chebyshev
 * distance k (in cells) to the nearest occupied cell; every point of a
 * cell at distance k is at least (k - 1) h from b. */
static sd_status coarse_lower_bound(const mesh *a, const mesh *b, double *lb, sd_error *err)
{
    double lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    const mesh *ms[2] = {a, b};
    for (int k = 0; k < 2; k++)
        for (size_t i = 0; i < ms[k]->nv; i++)
            for (int c = 0; c < 3; c++) {
                lo[c] = fmin(lo[c], ms[k]->v[3 * i + c]);
                hi[c] = fmax(hi[c], ms[k]->v[3 * i + c]);
            }
    double ext = fmax(hi[0] - lo[0], fmax(hi[1] - lo[1], hi[2] - lo[2]));
    double h = fmax(ext / 96.0, 1e-6);
    size_t n[3];
    for (int c = 0; c < 3; c++)
        n[c] = (size_t)floor((hi[c] - lo[c]) / h) + 1;
    size_t ncell = n[0] * n[1] * n[2];
    int *k = malloc(ncell * sizeof *k);
    size_t *queue = malloc(ncell * sizeof *queue);
    if (!k || !queue) {
        free(k);
        free(queue);
        return sd_fail(err, SD_EFAIL, "articular: out of memory");
    }
    for (size_t i = 0; i < ncell; i++)
        k[i] = -1;
    size_t qh = 0, qt = 0;
    for (size_t t = 0; t < b->nf; t++) {
        size_t c0[3], c1[3];
        for (int c = 0; c < 3; c++) {
            double tl = INFINITY, th = -INFINITY;
            for (int j = 0; j < 3; j++) {
                double x = b->v[3 * b->f[3 * t + j] + c];
                tl = fmin(tl, x);
                th = fmax(th, x);
            }
            c0[c] = (size_t)floor((tl - lo[c]) / h);
            c1[c] = (size_t)floor((th - lo[c]) / h);
            if (c1[c] >= n[c])
                c1[c] = n[c] - 1;
        }
        for (size_t i = c0[0]; i <= c1[0]; i++)
            for (size_t j = c0[1]; j <= c1[1]; j++)
                for (size_t l = c0[2]; l <= c1[2]; l++) {
                    size_t id = (i * n[1] + j) * n[2] + l;
                    if (k[id] < 0) {
                        k[id] = 0;
                        queue[qt++] = id;
                    }
                }
    }
    while (qh < qt) {
        size_t id = queue[qh++];
        size_t l = id % n[2], j = (id / n[2]) % n[1], i = id / (n[1] * n[2]);
        for (int di = -1; di <= 1; di++)
            for (int dj = -1; dj <= 1; dj++)
                for (int dl = -1; dl <= 1; dl++) {
                    if ((di < 0 && i == 0) || (dj < 0 && j == 0) || (dl < 0 && l == 0))
                        continue;
                    size_t ii = i + (size_t)(long)di, jj = j + (size_t)(long)dj, ll = l + (size_t)(long)dl;
                    if (ii >= n[0] || jj >= n[1] || ll >= n[2])
                        continue;
                    size_t nid = (ii * n[1] + jj) * n[2] + ll;
                    if (k[nid] < 0) {
                        k[nid] = k[id] + 1;
                        queue[qt++] = nid;
                    }
                }
    }
    for (size_t v = 0; v < a->nv; v++) {
        size_t c[3];
        for (int d = 0; d < 3; d++) {
            c[d] = (size_t)floor((a->v[3 * v + d] - lo[d]) / h);
            if (c[d] >= n[d])
                c[d] = n[d] - 1;
        }
        int kk = k[(c[0] * n[1] + c[1]) * n[2] + c[2]];
        lb[v] = kk <= 1 ? 0.0 : (double)(kk - 1) * h;
    }
    free(k);
    free(queue);
    return SD_OK;
}

sd_status artic_select(const mesh *tz, const mesh *mc1, const artic_params *p, artic_patch *out, sd_error *err)
{
    memset(out, 0, sizeof *out);
    out->min_distance = NAN;
    out->distance_used = NAN;
    if (p->mode == ARTIC_DISTANCE && (!mc1 || !mc1->nf))
        return sd_fail(err, SD_EDATA, "articular: the MC1 surface is needed for the distance selection");
    mesh copy;
    const double *vn;
    sd_status s = with_normals(tz, &copy, &vn, err);
    if (s)
        return s;
    unsigned char *sel = calloc(tz->nv ? tz->nv : 1, 1);
    unsigned char *keep = calloc(tz->nf ? tz->nf : 1, 1);
    double *dist = NULL, *towards = NULL;
    sgrid g = {0};
    if (!sel || !keep) {
        s = sd_fail(err, SD_EFAIL, "articular: out of memory");
        goto done;
    }
    if (p->mode == ARTIC_DISTANCE) {
        dist = malloc((tz->nv ? tz->nv : 1) * sizeof *dist);
        towards = malloc((tz->nv ? tz->nv : 1) * sizeof *towards);
        if (!dist || !towards) {
            s = sd_fail(err, SD_EFAIL, "articular: out of memory");
            goto done;
        }
        if ((s = sgrid_build_triangles(&g, mc1->v, mc1->nv, mc1->f, mc1->nf, err)))
            goto done;
        /* Exact distances are needed only up to the select distance, and
         * unbounded queries from the far side of TZ are what is slow: a
         * coarse lower bound (coarse_lower_bound) culls the vertices that
         * cannot be within the bound, the rest get the exact distance;
         * the bound is widened until it holds the select distance. */
        double *lb = malloc((tz->nv ? tz->nv : 1) * sizeof *lb);
        if (!lb) {
            s = sd_fail(err, SD_EFAIL, "articular: out of memory");
            goto done;
        }
        if ((s = coarse_lower_bound(tz, mc1, lb, err))) {
            free(lb);
            goto done;
        }
        double bound = 1.0, dmin = INFINITY, lim = 0.0, done_to = -1.0;
        for (size_t i = 0; i < tz->nv; i++) {
            dist[i] = INFINITY;
            towards[i] = 0.0;
        }
        for (;;) {
            for (size_t i = 0; i < tz->nv; i++) {
                double c[3], d;
                const double *v = tz->v + 3 * i, *n = vn + 3 * i;
                if (lb[i] > bound || isfinite(dist[i]))
                    continue;
                if (sgrid_nearest_triangle(&g, v, bound, &d, c) == SIZE_MAX)
                    continue;
                dist[i] = d;
                towards[i] = n[0] * (c[0] - v[0]) + n[1] * (c[1] - v[1]) + n[2] * (c[2] - v[2]);
                if (d < dmin)
                    dmin = d;
            }
            done_to = bound;
            lim = isnan(p->distance) ? dmin + p->extra : p->distance;
            if (isfinite(dmin) && lim <= done_to)
                break;
            if (!isfinite(bound))
                break;
            bound = isfinite(dmin) ? lim : 2.0 * bound;
            if (bound > 1e6)
                bound = INFINITY;
        }
        free(lb);
        out->min_distance = dmin;
        out->distance_used = lim;
        for (size_t i = 0; i < tz->nv; i++)
            sel[i] = dist[i] <= lim && towards[i] > 0.0;
    } else if (p->mode == ARTIC_SPHERE) {
        for (size_t i = 0; i < tz->nv; i++) {
            const double *v = tz->v + 3 * i;
            double dx = v[0] - p->sphere[0], dy = v[1] - p->sphere[1], dz = v[2] - p->sphere[2];
            sel[i] = dx * dx + dy * dy + dz * dz <= p->sphere[3] * p->sphere[3];
        }
    } else {
        for (size_t k = 0; k < p->nvertices; k++) {
            if (p->vertices[k] >= tz->nv) {
                s = sd_fail(err, SD_EDATA, "articular: vertex index %lu out of range (the TZ surface has %lu vertices)",
                            (unsigned long)p->vertices[k], (unsigned long)tz->nv);
                goto done;
            }
            sel[p->vertices[k]] = 1;
        }
    }
    for (size_t i = 0; i < tz->nv; i++)
        out->candidates += sel[i];
    size_t nkeep = 0;
    for (size_t t = 0; t < tz->nf; t++) {
        const uint32_t *f = tz->f + 3 * t;
        keep[t] = sel[f[0]] && sel[f[1]] && sel[f[2]];
        nkeep += keep[t];
    }
    if (!nkeep) {
        s = sd_fail(err, SD_EDATA, "articular: no TZ face has all three vertices selected (%lu vertices selected)",
                    (unsigned long)out->candidates);
        goto done;
    }
    size_t comps, cand = out->candidates;
    double md = out->min_distance, du = out->distance_used;
    if ((s = largest_patch(tz, keep, &comps, err)))
        goto done;
    if ((s = extract(tz, vn, keep, out, err)))
        goto done;
    out->candidates = cand;
    out->components = comps;
    out->min_distance = md;
    out->distance_used = du;
done:
    sgrid_free(&g);
    free(sel);
    free(keep);
    free(dist);
    free(towards);
    mesh_free(&copy);
    return s;
}
