#include "spatial_grid.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

/* Cells per object aimed at and hard limits on the grid size. */
#define SGRID_MAX_AXIS 2048
#define SGRID_MAX_CELLS_PER_OBJECT 4.0

static void bbox_of(const double *p, size_t n, const uint32_t *idx, size_t nidx, double lo[3], double hi[3])
{
    for (int a = 0; a < 3; a++) {
        lo[a] = INFINITY;
        hi[a] = -INFINITY;
    }
    size_t m = idx ? nidx : n;
    for (size_t k = 0; k < m; k++) {
        size_t i = idx ? idx[k] : k;
        for (int a = 0; a < 3; a++) {
            double x = p[3 * i + a];
            if (x < lo[a])
                lo[a] = x;
            if (x > hi[a])
                hi[a] = x;
        }
    }
}

/* Choose the cell size for `objects` objects in the box lo..hi whose typical
 * size is `feature` (0 for points), and set origin and counts. */
static void grid_layout(sgrid *g, const double lo[3], const double hi[3], size_t objects, double feature)
{
    double ext[3], emax = 0;
    for (int a = 0; a < 3; a++) {
        ext[a] = hi[a] - lo[a];
        if (ext[a] > emax)
            emax = ext[a];
    }
    if (!(emax > 0))
        emax = 1.0;
    double vol = 1;
    for (int a = 0; a < 3; a++)
        vol *= fmax(ext[a], 1e-3 * emax);
    double h = cbrt(vol / (double)(objects ? objects : 1));
    /* Surfaces fill few cells of their box: aim a little finer, but not
     * finer than the objects themselves. */
    h = fmax(0.5 * h, feature);
    if (!(h > 0))
        h = emax;
    for (;;) {
        double cells = 1;
        int ok = 1;
        for (int a = 0; a < 3; a++) {
            double na = floor(ext[a] / h) + 1;
            if (na > SGRID_MAX_AXIS)
                ok = 0;
            cells *= na;
        }
        if (ok && cells <= SGRID_MAX_CELLS_PER_OBJECT * (double)objects + 64)
            break;
        h *= 1.25;
    }
    g->cell = h;
    for (int a = 0; a < 3; a++) {
        g->n[a] = (size_t)(floor(ext[a] / h) + 1);
        /* centre the grid on the box */
        g->origin[a] = lo[a] - 0.5 * ((double)g->n[a] * h - ext[a]);
    }
}

static size_t cell_coord(const sgrid *g, int a, double x)
{
    double c = floor((x - g->origin[a]) / g->cell);
    if (!(c >= 0))
        return 0;
    if (c >= (double)g->n[a])
        return g->n[a] - 1;
    return (size_t)c;
}

static size_t cell_id(const sgrid *g, size_t i, size_t j, size_t k)
{
    return i + g->n[0] * (j + g->n[1] * k);
}

static sd_status finite_check(const double *v, size_t n, sd_error *err)
{
    for (size_t i = 0; i < 3 * n; i++)
        if (!isfinite(v[i]))
            return sd_fail(err, SD_EDATA, "spatial_grid: coordinate %zu of point %zu is not finite", i % 3, i / 3);
    return SD_OK;
}

sd_status sgrid_build_points(sgrid *g, const double *pts, size_t n, sd_error *err)
{
    memset(g, 0, sizeof *g);
    if (n > UINT32_MAX)
        return sd_fail(err, SD_EDATA, "spatial_grid: too many points (%zu)", n);
    sd_status s = finite_check(pts, n, err);
    if (s)
        return s;
    double lo[3] = {0, 0, 0}, hi[3] = {0, 0, 0};
    if (n)
        bbox_of(pts, n, NULL, 0, lo, hi);
    grid_layout(g, lo, hi, n, 0);
    size_t ncell = g->n[0] * g->n[1] * g->n[2];
    g->start = calloc(ncell + 1, sizeof *g->start);
    g->item = malloc((n ? n : 1) * sizeof *g->item);
    size_t *cellof = malloc((n ? n : 1) * sizeof *cellof);
    if (!g->start || !g->item || !cellof) {
        free(cellof);
        sgrid_free(g);
        return sd_fail(err, SD_EFAIL, "spatial_grid: out of memory");
    }
    for (size_t p = 0; p < n; p++) {
        const double *x = pts + 3 * p;
        size_t c = cell_id(g, cell_coord(g, 0, x[0]), cell_coord(g, 1, x[1]), cell_coord(g, 2, x[2]));
        cellof[p] = c;
        g->start[c + 1]++;
    }
    for (size_t c = 0; c < ncell; c++)
        g->start[c + 1] += g->start[c];
    size_t *fill = malloc((ncell + 1) * sizeof *fill);
    if (!fill) {
        free(cellof);
        sgrid_free(g);
        return sd_fail(err, SD_EFAIL, "spatial_grid: out of memory");
    }
    memcpy(fill, g->start, (ncell + 1) * sizeof *fill);
    for (size_t p = 0; p < n; p++)
        g->item[fill[cellof[p]]++] = (uint32_t)p;
    free(fill);
    free(cellof);
    g->count = n;
    g->v = pts;
    g->f = NULL;
    return SD_OK;
}

sd_status sgrid_build_triangles(sgrid *g, const double *v, size_t nv, const uint32_t *f, size_t nf,
                                sd_error *err)
{
    memset(g, 0, sizeof *g);
    if (nf > UINT32_MAX)
        return sd_fail(err, SD_EDATA, "spatial_grid: too many triangles (%zu)", nf);
    for (size_t i = 0; i < 3 * nf; i++)
        if (f[i] >= nv)
            return sd_fail(err, SD_EDATA, "spatial_grid: triangle %zu refers to vertex %u of %zu", i / 3,
                           (unsigned)f[i], nv);
    sd_status s = finite_check(v, nv, err);
    if (s)
        return s;
    double lo[3] = {0, 0, 0}, hi[3] = {0, 0, 0};
    double feature = 0;
    if (nf) {
        bbox_of(v, nv, f, 3 * nf, lo, hi);
        /* mean triangle bounding-box extent */
        double sum = 0;
        for (size_t t = 0; t < nf; t++) {
            double tl[3], th[3];
            bbox_of(v, nv, f + 3 * t, 3, tl, th);
            sum += fmax(th[0] - tl[0], fmax(th[1] - tl[1], th[2] - tl[2]));
        }
        feature = sum / (double)nf;
    }
    grid_layout(g, lo, hi, nf, feature);
    size_t ncell = g->n[0] * g->n[1] * g->n[2];
    g->start = calloc(ncell + 1, sizeof *g->start);
    if (!g->start) {
        sgrid_free(g);
        return sd_fail(err, SD_EFAIL, "spatial_grid: out of memory");
    }
    /* two passes: count, then fill */
    for (int pass = 0; pass < 2; pass++) {
        size_t *fill = NULL;
        if (pass == 1) {
            for (size_t c = 0; c < ncell; c++)
                g->start[c + 1] += g->start[c];
            g->item = malloc((g->start[ncell] ? g->start[ncell] : 1) * sizeof *g->item);
            fill = malloc((ncell + 1) * sizeof *fill);
            if (!g->item || !fill) {
                free(fill);
                sgrid_free(g);
                return sd_fail(err, SD_EFAIL, "spatial_grid: out of memory");
            }
            memcpy(fill, g->start, (ncell + 1) * sizeof *fill);
        }
        for (size_t t = 0; t < nf; t++) {
            double tl[3], th[3];
            bbox_of(v, nv, f + 3 * t, 3, tl, th);
            size_t c0[3], c1[3];
            for (int a = 0; a < 3; a++) {
                c0[a] = cell_coord(g, a, tl[a]);
                c1[a] = cell_coord(g, a, th[a]);
            }
            for (size_t k = c0[2]; k <= c1[2]; k++)
                for (size_t j = c0[1]; j <= c1[1]; j++)
                    for (size_t i = c0[0]; i <= c1[0]; i++) {
                        size_t c = cell_id(g, i, j, k);
                        if (pass == 0)
                            g->start[c + 1]++;
                        else
                            g->item[fill[c]++] = (uint32_t)t;
                    }
        }
        free(fill);
    }
    g->count = nf;
    g->v = v;
    g->f = f;
    return SD_OK;
}

void sgrid_free(sgrid *g)
{
    free(g->start);
    free(g->item);
    memset(g, 0, sizeof *g);
}

/* Distance from q to the nearest cell outside the block of cells within
 * Chebyshev radius r of cell c; INFINITY when the block covers the grid. */
static double shell_bound(const sgrid *g, const double q[3], const size_t c[3], size_t r)
{
    double b = INFINITY;
    for (int a = 0; a < 3; a++) {
        if (c[a] >= r + 1) {                 /* cells remain below */
            double lo = g->origin[a] + (double)(c[a] - r) * g->cell;
            b = fmin(b, q[a] - lo);
        }
        if (c[a] + r + 1 < g->n[a]) {        /* cells remain above */
            double hi = g->origin[a] + (double)(c[a] + r + 1) * g->cell;
            b = fmin(b, hi - q[a]);
        }
    }
    return b;
}

typedef struct {
    const sgrid *g;
    const double *q;
    size_t best;
    double best_d2;         /* squared distance of best */
    double closest[3];
} query;

static void test_object(query *Q, uint32_t o)
{
    const sgrid *g = Q->g;
    double d2, cl[3];
    if (!g->f) {
        const double *p = g->v + 3 * (size_t)o;
        double dx = p[0] - Q->q[0], dy = p[1] - Q->q[1], dz = p[2] - Q->q[2];
        d2 = dx * dx + dy * dy + dz * dz;
        cl[0] = p[0];
        cl[1] = p[1];
        cl[2] = p[2];
    } else {
        const uint32_t *t = g->f + 3 * (size_t)o;
        d2 = point_triangle_dist2(Q->q, g->v + 3 * (size_t)t[0], g->v + 3 * (size_t)t[1], g->v + 3 * (size_t)t[2],
                                  cl);
    }
    if (d2 < Q->best_d2 || (d2 == Q->best_d2 && o < Q->best)) {
        Q->best_d2 = d2;
        Q->best = o;
        memcpy(Q->closest, cl, sizeof cl);
    }
}

static void visit_cell(query *Q, size_t i, size_t j, size_t k)
{
    const sgrid *g = Q->g;
    size_t c = cell_id(g, i, j, k);
    for (size_t s = g->start[c]; s < g->start[c + 1]; s++)
        test_object(Q, g->item[s]);
}

static void run_query(query *Q, double max_dist)
{
    const sgrid *g = Q->g;
    Q->best = SIZE_MAX;
    Q->best_d2 = INFINITY;
    if (g->count == 0 || !g->start)
        return;
    size_t c[3];
    for (int a = 0; a < 3; a++)
        c[a] = cell_coord(g, a, Q->q[a]);
    double max2 = max_dist * max_dist;
    for (size_t r = 0;; r++) {
        /* cells at Chebyshev distance exactly r, clipped to the grid */
        size_t lo[3], hi[3];
        for (int a = 0; a < 3; a++) {
            lo[a] = c[a] >= r ? c[a] - r : 0;
            hi[a] = c[a] + r < g->n[a] ? c[a] + r : g->n[a] - 1;
        }
        for (size_t k = lo[2]; k <= hi[2]; k++) {
            int kb = (k + r == c[2]) || (k == c[2] + r);
            for (size_t j = lo[1]; j <= hi[1]; j++) {
                int jb = kb || (j + r == c[1]) || (j == c[1] + r);
                if (jb) {
                    for (size_t i = lo[0]; i <= hi[0]; i++)
                        visit_cell(Q, i, j, k);
                } else {
                    if (c[0] >= r)
                        visit_cell(Q, c[0] - r, j, k);
                    if (r > 0 && c[0] + r < g->n[0])
                        visit_cell(Q, c[0] + r, j, k);
                }
            }
        }
        double b = shell_bound(g, Q->q, c, r);
        if (b == INFINITY)
            break;                           /* the whole grid was visited */
        if (Q->best_d2 <= b * b)
            break;                           /* nothing unvisited is nearer */
        if (b > max_dist)
            break;                           /* nothing unvisited is within range */
    }
    if (Q->best_d2 > max2) {
        Q->best = SIZE_MAX;
        Q->best_d2 = INFINITY;
    }
}

size_t sgrid_nearest_point(const sgrid *g, const double q[3], double max_dist, double *dist2)
{
    query Q = {.g = g, .q = q};
    run_query(&Q, max_dist);
    if (dist2)
        *dist2 = Q.best_d2;
    return Q.best;
}

size_t sgrid_nearest_triangle(const sgrid *g, const double q[3], double max_dist, double *dist,
                              double closest[3])
{
    query Q = {.g = g, .q = q};
    run_query(&Q, max_dist);
    if (dist)
        *dist = sqrt(Q.best_d2);
    if (closest && Q.best != SIZE_MAX)
        memcpy(closest, Q.closest, sizeof Q.closest);
    return Q.best;
}

static double seg_dist2(const double p[3], const double a[3], const double b[3], double out[3])
{
    double ab[3], ap[3], L = 0, t = 0;
    for (int k = 0; k < 3; k++) {
        ab[k] = b[k] - a[k];
        ap[k] = p[k] - a[k];
        L += ab[k] * ab[k];
        t += ap[k] * ab[k];
    }
    t = L > 0 ? t / L : 0;
    if (t < 0)
        t = 0;
    if (t > 1)
        t = 1;
    double d2 = 0;
    for (int k = 0; k < 3; k++) {
        out[k] = a[k] + t * ab[k];
        double d = p[k] - out[k];
        d2 += d * d;
    }
    return d2;
}

static double dot3(const double a[3], const double b[3]) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

static double finish(const double p[3], double out[3], const double q[3])
{
    double d2 = 0;
    for (int k = 0; k < 3; k++) {
        out[k] = q[k];
        double d = p[k] - q[k];
        d2 += d * d;
    }
    return d2;
}

double point_triangle_dist2(const double p[3], const double a[3], const double b[3], const double c[3],
                            double closest[3])
{
    double tmp[3];
    double *out = closest ? closest : tmp;
    double ab[3], ac[3], ap[3], q[3];
    for (int k = 0; k < 3; k++) {
        ab[k] = b[k] - a[k];
        ac[k] = c[k] - a[k];
        ap[k] = p[k] - a[k];
    }
    /* degenerate triangle (collinear or repeated vertices): nearest edge */
    double n[3] = {ab[1] * ac[2] - ab[2] * ac[1], ab[2] * ac[0] - ab[0] * ac[2], ab[0] * ac[1] - ab[1] * ac[0]};
    double scale = dot3(ab, ab) + dot3(ac, ac);
    if (!(dot3(n, n) > 1e-24 * scale * scale)) {
        double e[3], best = seg_dist2(p, a, b, out), d;
        if ((d = seg_dist2(p, b, c, e)) < best) {
            best = d;
            memcpy(out, e, sizeof e);
        }
        if ((d = seg_dist2(p, c, a, e)) < best) {
            best = d;
            memcpy(out, e, sizeof e);
        }
        return best;
    }
    double d1 = dot3(ab, ap), d2 = dot3(ac, ap);
    if (d1 <= 0 && d2 <= 0)
        return finish(p, out, a);
    double bp[3];
    for (int k = 0; k < 3; k++)
        bp[k] = p[k] - b[k];
    double d3 = dot3(ab, bp), d4 = dot3(ac, bp);
    if (d3 >= 0 && d4 <= d3)
        return finish(p, out, b);
    double vc = d1 * d4 - d3 * d2;
    if (vc <= 0 && d1 >= 0 && d3 <= 0) {
        double t = d1 / (d1 - d3);
        for (int k = 0; k < 3; k++)
            q[k] = a[k] + t * ab[k];
        return finish(p, out, q);
    }
    double cp[3];
    for (int k = 0; k < 3; k++)
        cp[k] = p[k] - c[k];
    double d5 = dot3(ab, cp), d6 = dot3(ac, cp);
    if (d6 >= 0 && d5 <= d6)
        return finish(p, out, c);
    double vb = d5 * d2 - d1 * d6;
    if (vb <= 0 && d2 >= 0 && d6 <= 0) {
        double t = d2 / (d2 - d6);
        for (int k = 0; k < 3; k++)
            q[k] = a[k] + t * ac[k];
        return finish(p, out, q);
    }
    double va = d3 * d6 - d5 * d4;
    if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) {
        double t = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        for (int k = 0; k < 3; k++)
            q[k] = b[k] + t * (c[k] - b[k]);
        return finish(p, out, q);
    }
    double denom = 1.0 / (va + vb + vc);
    double v = vb * denom, w = vc * denom;
    for (int k = 0; k < 3; k++)
        q[k] = a[k] + ab[k] * v + ac[k] * w;
    return finish(p, out, q);
}
