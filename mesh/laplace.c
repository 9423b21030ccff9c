#include "laplace.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include <cholmod.h>

void laplace_defaults(laplace_params *p, laplace_method method)
{
    p->method = method;
    p->iterations = 1;
    p->lambda = method == LAPLACE_TAUBIN ? 0.5 : 1.0;
    p->mu = -0.53;
}

int laplace_method_parse(const char *s, laplace_method *out)
{
    if (strcmp(s, "explicit") == 0)
        *out = LAPLACE_EXPLICIT;
    else if (strcmp(s, "taubin") == 0)
        *out = LAPLACE_TAUBIN;
    else if (strcmp(s, "implicit") == 0)
        *out = LAPLACE_IMPLICIT;
    else
        return -1;
    return 0;
}

const char *laplace_method_name(laplace_method m)
{
    switch (m) {
    case LAPLACE_EXPLICIT: return "explicit";
    case LAPLACE_TAUBIN: return "taubin";
    case LAPLACE_IMPLICIT: return "implicit";
    }
    return "?";
}

/* eq. 3.21 with a step factor: x_i + lambda * (mean of neighbours - x_i) */
void laplace_step(const mesh_rings *r, const double *restrict src, double *restrict dst, double lambda)
{
    const size_t nv = r->nv;
    const size_t *restrict start = r->start;
    const uint32_t *restrict nbr = r->nbr;
    for (size_t i = 0; i < nv; i++) {
        size_t b = start[i], e = start[i + 1];
        const double *xi = src + 3 * i;
        double *yi = dst + 3 * i;
        if (e == b) {
            yi[0] = xi[0];
            yi[1] = xi[1];
            yi[2] = xi[2];
            continue;
        }
        double sx = 0, sy = 0, sz = 0;
        for (size_t k = b; k < e; k++) {
            const double *xj = src + 3 * (size_t)nbr[k];
            sx += xj[0];
            sy += xj[1];
            sz += xj[2];
        }
        double inv = 1.0 / (double)(e - b);
        yi[0] = xi[0] + lambda * (sx * inv - xi[0]);
        yi[1] = xi[1] + lambda * (sy * inv - xi[1]);
        yi[2] = xi[2] + lambda * (sz * inv - xi[2]);
    }
}

static sd_status check_params(const laplace_params *p, sd_error *err)
{
    if (p->iterations < 0)
        return sd_fail(err, SD_EUSAGE, "laplace: iterations must be >= 0 (got %d)", p->iterations);
    if (!isfinite(p->lambda) || !isfinite(p->mu))
        return sd_fail(err, SD_EUSAGE, "laplace: lambda and mu must be finite");
    switch (p->method) {
    case LAPLACE_EXPLICIT:
        if (!(p->lambda > 0 && p->lambda <= 1))
            return sd_fail(err, SD_EUSAGE, "laplace: explicit lambda must be in (0, 1] (got %g)", p->lambda);
        break;
    case LAPLACE_TAUBIN:
        if (!(p->lambda > 0 && p->lambda <= 1))
            return sd_fail(err, SD_EUSAGE, "laplace: taubin lambda must be in (0, 1] (got %g)", p->lambda);
        if (!(p->mu < 0 && p->mu >= -1))
            return sd_fail(err, SD_EUSAGE, "laplace: taubin mu must be in [-1, 0) (got %g)", p->mu);
        break;
    case LAPLACE_IMPLICIT:
        if (!(p->lambda > 0))
            return sd_fail(err, SD_EUSAGE, "laplace: implicit lambda must be > 0 (got %g)", p->lambda);
        break;
    default:
        return sd_fail(err, SD_EUSAGE, "laplace: unknown method %d", (int)p->method);
    }
    return SD_OK;
}

static void quiet_handler(int status, const char *file, int line, const char *message)
{
    (void)status;
    (void)file;
    (void)line;
    (void)message;
}

/* Backward Euler: M x' = D x with M = D + lambda (D - A) (see laplace.h). */
static sd_status smooth_implicit(mesh *m, const mesh_rings *r, double lambda, int iterations, sd_error *err)
{
    const size_t nv = m->nv;
    if (nv > (size_t)INT32_MAX / 8)
        return sd_fail(err, SD_EDATA, "laplace: mesh too large for the implicit solver (%zu vertices)", nv);
    cholmod_common cc;
    cholmod_start(&cc);
    cc.print = 0;
    cc.error_handler = quiet_handler;
    /* CHOLMOD's default ordering strategy (AMD, then METIS when AMD fills
     * in badly): on a 200k-vertex surface METIS wins (lnz 1.1e7 vs 1.3e7,
     * half the flops); the factorisation then takes about 3.5 s */
    sd_status s = SD_OK;
    cholmod_sparse *M = NULL;
    cholmod_factor *L = NULL;
    cholmod_dense *B = NULL, *X = NULL, *Y = NULL, *E = NULL;

    /* upper triangle, column by column: neighbours i < j, then the diagonal */
    size_t nnz = nv;
    for (size_t j = 0; j < nv; j++)
        for (size_t k = r->start[j]; k < r->start[j + 1]; k++)
            if (r->nbr[k] < j)
                nnz++;
    M = cholmod_allocate_sparse(nv, nv, nnz, 1, 1, 1, CHOLMOD_REAL, &cc);
    B = cholmod_allocate_dense(nv, 3, nv, CHOLMOD_REAL, &cc);
    if (!M || !B) {
        s = sd_fail(err, SD_EFAIL, "laplace: out of memory for the implicit solver");
        goto done;
    }
    int *Mp = M->p, *Mi = M->i;
    double *Mx = M->x;
    size_t q = 0;
    for (size_t j = 0; j < nv; j++) {
        Mp[j] = (int)q;
        size_t d = r->start[j + 1] - r->start[j];
        for (size_t k = r->start[j]; k < r->start[j + 1]; k++)
            if (r->nbr[k] < j) {
                Mi[q] = (int)r->nbr[k];
                Mx[q] = -lambda;
                q++;
            }
        Mi[q] = (int)j;
        Mx[q] = d ? (1.0 + lambda) * (double)d : 1.0;
        q++;
    }
    Mp[nv] = (int)q;
    L = cholmod_analyze(M, &cc);
    if (!L || !cholmod_factorize(M, L, &cc) || cc.status != CHOLMOD_OK) {
        s = sd_fail(err, SD_EFAIL, "laplace: CHOLMOD factorisation failed (status %d)", cc.status);
        goto done;
    }
    double *Bx = B->x;
    for (int it = 0; it < iterations; it++) {
        for (size_t i = 0; i < nv; i++) {
            size_t d = r->start[i + 1] - r->start[i];
            double w = d ? (double)d : 1.0;
            for (int a = 0; a < 3; a++)
                Bx[i + (size_t)a * nv] = w * m->v[3 * i + a];
        }
        if (!cholmod_solve2(CHOLMOD_A, L, B, NULL, &X, NULL, &Y, &E, &cc) || cc.status != CHOLMOD_OK) {
            s = sd_fail(err, SD_EFAIL, "laplace: CHOLMOD solve failed (status %d)", cc.status);
            goto done;
        }
        const double *Xx = X->x;
        for (size_t i = 0; i < nv; i++)
            for (int a = 0; a < 3; a++)
                m->v[3 * i + a] = Xx[i + (size_t)a * X->d];
    }
done:
    cholmod_free_dense(&B, &cc);
    cholmod_free_dense(&X, &cc);
    cholmod_free_dense(&Y, &cc);
    cholmod_free_dense(&E, &cc);
    cholmod_free_factor(&L, &cc);
    cholmod_free_sparse(&M, &cc);
    cholmod_finish(&cc);
    return s;
}

sd_status laplace_smooth(mesh *m, const mesh_rings *rings, const laplace_params *p, sd_error *err)
{
    sd_status s = check_params(p, err);
    if (s)
        return s;
    mesh_rings own = {0};
    const mesh_rings *r = rings;
    if (!r) {
        if ((s = mesh_rings_build(m, &own, err)))
            return s;
        r = &own;
    }
    if (r->nv != m->nv) {
        mesh_rings_free(&own);
        return sd_fail(err, SD_EFAIL, "laplace: rings are for %zu vertices, mesh has %zu", r->nv, m->nv);
    }
    if (p->iterations > 0 && m->nv > 0) {
        if (p->method == LAPLACE_IMPLICIT) {
            s = smooth_implicit(m, r, p->lambda, p->iterations, err);
        } else {
            double *tmp = malloc(3 * m->nv * sizeof *tmp);
            if (!tmp) {
                s = sd_fail(err, SD_EFAIL, "laplace: out of memory");
            } else {
                /* ping-pong between m->v and tmp; an even number of steps
                 * ends in m->v */
                double *a = m->v, *b = tmp;
                int steps = p->method == LAPLACE_TAUBIN ? 2 * p->iterations : p->iterations;
                for (int k = 0; k < steps; k++) {
                    double f = p->method == LAPLACE_TAUBIN && (k & 1) ? p->mu : p->lambda;
                    laplace_step(r, a, b, f);
                    double *t = a;
                    a = b;
                    b = t;
                }
                if (a != m->v)
                    memcpy(m->v, a, 3 * m->nv * sizeof *tmp);
                free(tmp);
            }
        }
    }
    mesh_rings_free(&own);
    if (!s && (m->vn || m->fn || m->farea))
        s = mesh_compute_normals(m, err);
    return s;
}
