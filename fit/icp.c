#include "icp.h"

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "rotation_average.h"

void icp_defaults(icp_params *p)
{
    p->start_dist = 3.0;
    p->min_dist = 0.8;
    p->max_normal_deg = 60.0;
    p->max_iterations = 60;
    p->tol = 1e-6;
    p->exact_finish = 1;
}

sd_status icp_target_build(icp_target *t, const mesh *m, sd_error *err)
{
    memset(t, 0, sizeof *t);
    if (!m->vn)
        return sd_fail(err, SD_EFAIL, "icp: the reference mesh has no vertex normals");
    t->v = m->v;
    t->n = m->vn;
    t->nv = m->nv;
    sd_status st = sgrid_build_points(&t->grid, m->v, m->nv, err);
    if (!st && (st = mesh_rings_build(m, &t->rings, err)))
        sgrid_free(&t->grid);
    return st;
}

size_t icp_target_walk(const icp_target *t, const double q[3], size_t start, double *d2out)
{
    size_t cur = start;
    const double *v = t->v + 3 * cur;
    double best = (v[0] - q[0]) * (v[0] - q[0]) + (v[1] - q[1]) * (v[1] - q[1]) + (v[2] - q[2]) * (v[2] - q[2]);
    for (int steps = 0; steps < 1000; steps++) {
        size_t next = cur;
        for (size_t k = t->rings.start[cur]; k < t->rings.start[cur + 1]; k++) {
            uint32_t j = t->rings.nbr[k];
            const double *w = t->v + 3 * (size_t)j;
            double d2 = (w[0] - q[0]) * (w[0] - q[0]) + (w[1] - q[1]) * (w[1] - q[1]) + (w[2] - q[2]) * (w[2] - q[2]);
            if (d2 < best || (d2 == best && j < next)) {
                best = d2;
                next = j;
            }
        }
        if (next == cur)
            break;
        cur = next;
    }
    *d2out = best;
    return cur;
}

void icp_target_free(icp_target *t)
{
    sgrid_free(&t->grid);
    mesh_rings_free(&t->rings);
    memset(t, 0, sizeof *t);
}

void icp_sym_eigen(int n, double a[6][6], double w[6], double v[6][6])
{
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++)
            v[i][j] = i == j;
    for (int sweep = 0; sweep < 100; sweep++) {
        double off = 0, diag = 0;
        for (int i = 0; i < n; i++) {
            diag += a[i][i] * a[i][i];
            for (int j = i + 1; j < n; j++)
                off += a[i][j] * a[i][j];
        }
        if (off <= 1e-30 * (diag > 0 ? diag : 1))
            break;
        for (int p = 0; p < n; p++)
            for (int q = p + 1; q < n; q++) {
                if (a[p][q] == 0)
                    continue;
                double th = 0.5 * (a[q][q] - a[p][p]) / a[p][q];
                double t = (th >= 0 ? 1.0 : -1.0) / (fabs(th) + sqrt(th * th + 1.0));
                double c = 1.0 / sqrt(t * t + 1.0), s = t * c;
                for (int k = 0; k < n; k++) {
                    double akp = a[k][p], akq = a[k][q];
                    a[k][p] = c * akp - s * akq;
                    a[k][q] = s * akp + c * akq;
                }
                for (int k = 0; k < n; k++) {
                    double apk = a[p][k], aqk = a[q][k];
                    a[p][k] = c * apk - s * aqk;
                    a[q][k] = s * apk + c * aqk;
                }
                for (int k = 0; k < n; k++) {
                    double vkp = v[k][p], vkq = v[k][q];
                    v[k][p] = c * vkp - s * vkq;
                    v[k][q] = s * vkp + c * vkq;
                }
            }
    }
    int idx[6];
    for (int i = 0; i < n; i++)
        idx[i] = i;
    for (int i = 0; i < n; i++)         /* ascending */
        for (int j = i + 1; j < n; j++)
            if (a[idx[j]][idx[j]] < a[idx[i]][idx[i]]) {
                int t = idx[i];
                idx[i] = idx[j];
                idx[j] = t;
            }
    double vv[6][6];
    for (int i = 0; i < n; i++) {
        w[i] = a[idx[i]][idx[i]];
        for (int k = 0; k < n; k++)
            vv[k][i] = v[k][idx[i]];
    }
    memcpy(v, vv, sizeof vv);
}

int icp_solve6(double a[6][6], const double b[6], double x[6])
{
    double tr = 0;
    for (int i = 0; i < 6; i++)
        tr += a[i][i];
    if (!(tr > 0))
        return 0;
    for (int i = 0; i < 6; i++)
        a[i][i] += 1e-9 * tr;
    double L[6][6] = {{0}};
    for (int i = 0; i < 6; i++)
        for (int j = 0; j <= i; j++) {
            double s = a[i][j];
            for (int k = 0; k < j; k++)
                s -= L[i][k] * L[j][k];
            if (i == j) {
                if (!(s > 0))
                    return 0;
                L[i][i] = sqrt(s);
            } else
                L[i][j] = s / L[j][j];
        }
    double y[6];
    for (int i = 0; i < 6; i++) {
        double s = b[i];
        for (int k = 0; k < i; k++)
            s -= L[i][k] * y[k];
        y[i] = s / L[i][i];
    }
    for (int i = 5; i >= 0; i--) {
        double s = y[i];
        for (int k = i + 1; k < 6; k++)
            s -= L[k][i] * x[k];
        x[i] = s / L[i][i];
    }
    return 1;
}

/* The k-th smallest of a[0 .. n-1] (Hoare's selection; a is reordered). */
static double select_kth(double *a, size_t n, size_t k)
{
    size_t lo = 0, hi = n - 1;
    while (lo < hi) {
        double pivot = a[lo + (hi - lo) / 2];
        size_t i = lo, j = hi;
        while (i <= j) {
            while (a[i] < pivot)
                i++;
            while (a[j] > pivot)
                j--;
            if (i <= j) {
                double t = a[i];
                a[i] = a[j];
                a[j] = t;
                i++;
                if (j == 0)
                    break;
                j--;
            }
        }
        if (k <= j)
            hi = j;
        else if (k >= i)
            lo = i;
        else
            break;
    }
    return a[k];
}

/* A start vertex near q from the grid's cell of q (and, if empty, its
 * neighbours), SIZE_MAX if there is none there. */
static size_t grid_start(const sgrid *g, const double q[3])
{
    long c[3];
    for (int a = 0; a < 3; a++) {
        double x = floor((q[a] - g->origin[a]) / g->cell);
        if (!(x >= 0) || x >= (double)g->n[a])
            return SIZE_MAX;
        c[a] = (long)x;
    }
    for (int r = 0; r <= 1; r++)
        for (long z = c[2] - r; z <= c[2] + r; z++)
            for (long y = c[1] - r; y <= c[1] + r; y++)
                for (long x = c[0] - r; x <= c[0] + r; x++) {
                    if (x < 0 || y < 0 || z < 0 || x >= (long)g->n[0] || y >= (long)g->n[1] || z >= (long)g->n[2])
                        continue;
                    size_t cell = (size_t)x + g->n[0] * ((size_t)y + g->n[1] * (size_t)z);
                    if (g->start[cell] < g->start[cell + 1])
                        return g->item[g->start[cell]];
                }
    return SIZE_MAX;
}

sd_status icp_run(const icp_target *tg, const icp_source *src, const icp_params *p, mat3 r0, vec3 t0,
                  icp_result *out, sd_error *err)
{
    memset(out, 0, sizeof *out);
    out->r = r0;
    out->t = t0;
    size_t np = src->np;
    double *m = malloc((np ? np : 1) * 3 * sizeof *m);
    uint32_t *pair = malloc((np ? np : 1) * 2 * sizeof *pair);  /* (detail, reference) */
    double *res = malloc((np ? np : 1) * 2 * sizeof *res);      /* residual, then |residual| */
    uint32_t *prev = malloc((np ? np : 1) * sizeof *prev);      /* last partner, for the walk */
    if (!m || !pair || !res || !prev) {
        free(m);
        free(pair);
        free(res);
        free(prev);
        return sd_fail(err, SD_EFAIL, "icp: out of memory");
    }
    double cosn = cos(p->max_normal_deg * 3.14159265358979323846 / 180.0);
    mat3 R = r0;
    vec3 T = t0;
    double dist = p->start_dist;
    sd_status st = SD_OK;
    double H[6][6];
    size_t npair = 0;
    vec3 c = {0, 0, 0};
    double rho = 1.0, rms = 0;
    int exact = 0, small = 0;
    for (size_t i = 0; i < np; i++)
        prev[i] = UINT32_MAX;
    for (int it = 0;; it++) {
        /* transform, pair */
        npair = 0;
        double cs[3] = {0, 0, 0};
        for (size_t i = 0; i < np; i++) {
            vec3 x = vec3_add(mat3_apply(R, vec3_make(src->p[3 * i], src->p[3 * i + 1], src->p[3 * i + 2])), T);
            m[3 * i] = x.x;
            m[3 * i + 1] = x.y;
            m[3 * i + 2] = x.z;
            double d2;
            size_t j;
            if (exact) {
                j = sgrid_nearest_point(&tg->grid, m + 3 * i, dist, &d2);
                if (j == SIZE_MAX)
                    continue;
                prev[i] = (uint32_t)j;
            } else {
                if (prev[i] == UINT32_MAX) {
                    /* first look-up: walk from a vertex of the grid cell */
                    size_t s0 = grid_start(&tg->grid, m + 3 * i);
                    if (s0 == SIZE_MAX)
                        s0 = sgrid_nearest_point(&tg->grid, m + 3 * i, dist, &d2);
                    if (s0 == SIZE_MAX)
                        continue;
                    prev[i] = (uint32_t)s0;
                }
                j = icp_target_walk(tg, m + 3 * i, prev[i], &d2);
                prev[i] = (uint32_t)j;
                if (d2 > dist * dist)
                    continue;
            }
            vec3 nd = mat3_apply(R, vec3_make(src->n[3 * i], src->n[3 * i + 1], src->n[3 * i + 2]));
            const double *nq = tg->n + 3 * j;
            if (nd.x * nq[0] + nd.y * nq[1] + nd.z * nq[2] < cosn)
                continue;
            const double *q = tg->v + 3 * j;
            res[npair] = (x.x - q[0]) * nq[0] + (x.y - q[1]) * nq[1] + (x.z - q[2]) * nq[2];
            pair[2 * npair] = (uint32_t)i;
            pair[2 * npair + 1] = (uint32_t)j;
            npair++;
            cs[0] += x.x;
            cs[1] += x.y;
            cs[2] += x.z;
        }
        if (npair < 6) {
            st = sd_fail(err, SD_EDATA, "icp: only %zu point pairs within %g mm", npair, dist);
            break;
        }
        c = vec3_make(cs[0] / npair, cs[1] / npair, cs[2] / npair);
        /* robust scale of the residuals */
        double *ab = res + np;
        for (size_t k = 0; k < npair; k++)
            ab[k] = fabs(res[k]);
        double sigma = 1.4826 * select_kth(ab, npair, npair / 2);
        /* normal equations about c, rotation scaled by rho */
        double r2 = 0;
        for (size_t k = 0; k < npair; k++) {
            const double *x = m + 3 * pair[2 * k];
            r2 += (x[0] - c.x) * (x[0] - c.x) + (x[1] - c.y) * (x[1] - c.y) + (x[2] - c.z) * (x[2] - c.z);
        }
        rho = sqrt(r2 / npair);
        if (!(rho > 0))
            rho = 1.0;
        memset(H, 0, sizeof H);
        double g[6] = {0}, ss = 0;
        for (size_t k = 0; k < npair; k++) {
            const double *x = m + 3 * pair[2 * k];
            const double *nq = tg->n + 3 * pair[2 * k + 1];
            double rx = x[0] - c.x, ry = x[1] - c.y, rz = x[2] - c.z;
            double J[6] = {(ry * nq[2] - rz * nq[1]) / rho, (rz * nq[0] - rx * nq[2]) / rho,
                           (rx * nq[1] - ry * nq[0]) / rho, nq[0], nq[1], nq[2]};
            for (int a = 0; a < 6; a++) {
                g[a] += J[a] * res[k];
                for (int b = 0; b <= a; b++)
                    H[a][b] += J[a] * J[b];
            }
            ss += res[k] * res[k];
        }
        for (int a = 0; a < 6; a++)
            for (int b = a + 1; b < 6; b++)
                H[a][b] = H[b][a];
        rms = sqrt(ss / npair);
        out->iterations = it;
        if (it >= p->max_iterations)
            break;
        double A[6][6], x[6], mg[6];
        memcpy(A, H, sizeof A);
        for (int a = 0; a < 6; a++)
            mg[a] = -g[a];
        if (!icp_solve6(A, mg, x)) {
            st = sd_fail(err, SD_EDATA, "icp: singular normal equations (%zu pairs)", npair);
            break;
        }
        vec3 w = vec3_make(x[0] / rho, x[1] / rho, x[2] / rho), v = vec3_make(x[3], x[4], x[5]);
        mat3 dR = rot_exp(w);
        /* x -> dR (x - c) + c + v */
        R = mat3_orthonormalize(mat3_mul(dR, R));
        T = vec3_add(vec3_add(mat3_apply(dR, vec3_sub(T, c)), c), v);
        double move = vec3_norm(v) + vec3_norm(w) * rho * 3.0;
        double nd = fmax(p->min_dist, fmin(dist, 4.0 * sigma));
        int shrunk = nd < dist - 1e-12;
        dist = nd;
        /* Partners flipping between nearly equidistant vertices can make
         * the pose cycle by ~1e-4 mm: three steps in a row below 1000 x tol
         * (1 micrometre by default) count as converged. */
        small = move < 1000.0 * p->tol && !shrunk ? small + 1 : 0;
        if ((move < p->tol && !shrunk) || small >= 3) {
            small = 0;
            if (!exact && p->exact_finish) {
                exact = 1;          /* confirm with exact partners */
                continue;
            }
            out->converged = 1;
            out->iterations = it + 1;
            break;
        }
    }
    if (!st) {
        /* information matrix per pair */
        double A[6][6];
        for (int a = 0; a < 6; a++)
            for (int b = 0; b < 6; b++)
                A[a][b] = H[a][b] / (double)npair;
        icp_sym_eigen(6, A, out->eig, out->eigvec);
        out->r = R;
        out->t = T;
        out->pairs = npair;
        out->overlap = np ? (double)npair / (double)np : 0;
        out->rms = rms;
        out->dist = dist;
        out->rho = rho;
        out->centre = c;
        double tau2 = p->min_dist * p->min_dist, cost = 0;
        for (size_t k = 0; k < npair; k++)
            cost += fmin(res[k] * res[k], tau2);
        out->cost = np ? (cost + (double)(np - npair) * tau2) / ((double)np * tau2) : 1.0;
    }
    free(m);
    free(pair);
    free(res);
    free(prev);
    return st;
}
