#include "correct.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "spatial_grid.h"

static void index_to_mm(const double *A, double i, double j, double k, double out[3])
{
    for (int r = 0; r < 3; r++)
        out[r] = A[4 * r + 0] * i + A[4 * r + 1] * j + A[4 * r + 2] * k + A[4 * r + 3];
}

typedef struct {
    double *p;
    size_t n, cap;
} ptbuf;

static int ptbuf_push(ptbuf *b, const double x[3])
{
    if (b->n == b->cap) {
        size_t cap = b->cap ? 2 * b->cap : 4096;
        double *p = realloc(b->p, 3 * cap * sizeof *p);
        if (!p)
            return -1;
        b->p = p;
        b->cap = cap;
    }
    memcpy(b->p + 3 * b->n, x, 3 * sizeof *x);
    b->n++;
    return 0;
}

sd_status correct_boundary_points(const volume *labels, int label, correct_reference ref, const char *name,
                                  double **pts, size_t *n, sd_error *err)
{
    *pts = NULL;
    *n = 0;
    if (labels->type != VOLUME_LABEL)
        return sd_fail(err, SD_EDATA, "%s: not a label volume", name);
    if (label < 1 || label > 65535)
        return sd_fail(err, SD_EUSAGE, "%s: label %d out of range 1..65535", name, label);
    const uint16_t *d = labels->data;
    const size_t *dim = labels->dim;
    const double *A = labels->affine;
    const uint16_t L = (uint16_t)label;
    size_t total = dim[0] * dim[1] * dim[2];
    unsigned char *seen = NULL;
    if (ref == CORRECT_REF_CENTRES) {
        seen = calloc(total ? total : 1, 1);
        if (!seen)
            return sd_fail(err, SD_EFAIL, "%s: out of memory", name);
    }
    ptbuf b = {0};
    int oom = 0;
    /* lines along axis a; (u, w) are the other two axes */
    for (int a = 0; a < 3 && !oom; a++) {
        int u = (a + 1) % 3, w = (a + 2) % 3;
        size_t stride[3] = {1, dim[0], dim[0] * dim[1]};
        for (size_t iw = 0; iw < dim[w] && !oom; iw++)
            for (size_t iu = 0; iu < dim[u] && !oom; iu++) {
                size_t base = iu * stride[u] + iw * stride[w];
                size_t first = SIZE_MAX, last = 0;
                for (size_t t = 0; t < dim[a]; t++)
                    if (d[base + t * stride[a]] == L) {
                        if (first == SIZE_MAX)
                            first = t;
                        last = t;
                    }
                if (first == SIZE_MAX)
                    continue;
                for (int side = 0; side < 2; side++) {
                    size_t t = side ? last : first;
                    double idx[3];
                    idx[a] = (double)t;
                    idx[u] = (double)iu;
                    idx[w] = (double)iw;
                    if (ref == CORRECT_REF_FACES) {
                        idx[a] += side ? 0.5 : -0.5;      /* outer face along this line */
                    } else {
                        size_t vox = base + t * stride[a];
                        if (seen[vox])
                            continue;
                        seen[vox] = 1;
                    }
                    double x[3];
                    index_to_mm(A, idx[0], idx[1], idx[2], x);
                    if (ptbuf_push(&b, x)) {
                        oom = 1;
                        break;
                    }
                }
            }
    }
    free(seen);
    if (oom) {
        free(b.p);
        return sd_fail(err, SD_EFAIL, "%s: out of memory", name);
    }
    if (b.n == 0) {
        free(b.p);
        return sd_fail(err, SD_EDATA, "%s: label %d is absent (no voxel)", name, label);
    }
    *pts = b.p;
    *n = b.n;
    return SD_OK;
}

static sd_status need_normals(const mesh *m, sd_error *err)
{
    if (!m->vn)
        return sd_fail(err, SD_EFAIL, "correct: mesh has no vertex normals");
    return SD_OK;
}

sd_status correct_accuracy_eval(const mesh *m, const double *pts, size_t npts, correct_accuracy *acc,
                                double *D, uint32_t *nearest, sd_error *err)
{
    memset(acc, 0, sizeof *acc);
    sd_status s = need_normals(m, err);
    if (s)
        return s;
    if (m->nv == 0)
        return sd_fail(err, SD_EDATA, "correct: mesh has no vertices");
    sgrid g;
    s = sgrid_build_points(&g, m->v, m->nv, err);
    if (s)
        return s;
    /* Welford running means and sums of squared deviations */
    double ma = 0, m2a = 0, ms = 0, m2s = 0, mx = 0;
    for (size_t k = 0; k < npts; k++) {
        const double *p = pts + 3 * k;
        double d2;
        size_t vi = sgrid_nearest_point(&g, p, INFINITY, &d2);
        const double *v = m->v + 3 * vi, *nv = m->vn + 3 * vi;
        double Dk = (v[0] - p[0]) * nv[0] + (v[1] - p[1]) * nv[1] + (v[2] - p[2]) * nv[2];  /* eq. 3.11 */
        if (D)
            D[k] = Dk;
        if (nearest)
            nearest[k] = (uint32_t)vi;
        double a = fabs(Dk), nn = (double)(k + 1);
        double da = a - ma;
        ma += da / nn;
        m2a += da * (a - ma);
        double ds = Dk - ms;
        ms += ds / nn;
        m2s += ds * (Dk - ms);
        if (a > mx)
            mx = a;
    }
    sgrid_free(&g);
    acc->points = npts;
    acc->mean_abs = ma;
    acc->signed_mean = ms;
    acc->max_abs = mx;
    if (npts > 1) {
        acc->sd_abs = sqrt(m2a / (double)(npts - 1));
        acc->sd_signed = sqrt(m2s / (double)(npts - 1));
    }
    return SD_OK;
}

void correct_defaults(correct_params *p, const volume *labels)
{
    double h = 0;
    for (int a = 0; a < 3; a++)
        if (labels->voxel[a] > h)
            h = labels->voxel[a];
    p->rings = CORRECT_RINGS_AUTO;
    p->sigma = CORRECT_SIGMA_VOXELS * h;
}

static double dist2(const double *a, const double *b)
{
    double dx = a[0] - b[0], dy = a[1] - b[1], dz = a[2] - b[2];
    return dx * dx + dy * dy + dz * dz;
}

sd_status correct_mesh(mesh *m, const double *pts, size_t npts, const correct_params *p, correct_report *rep,
                       sd_error *err)
{
    correct_report local;
    if (!rep)
        rep = &local;
    memset(rep, 0, sizeof *rep);
    sd_status s;
    int rings = p->rings;
    if (rings < 0 || rings > 64)
        return sd_fail(err, SD_EUSAGE, "correct: rings must be 0 (Gaussian) or in 1..64 (got %d)", rings);
    if (rings == CORRECT_RINGS_AUTO && !(p->sigma > 0 && isfinite(p->sigma)))
        return sd_fail(err, SD_EUSAGE, "correct: the filter's sigma must be a positive number (got %g)", p->sigma);
    if (m->nv > UINT32_MAX - 1)
        return sd_fail(err, SD_EDATA, "correct: too many vertices (%zu)", m->nv);
    if (!m->vn && (s = mesh_compute_normals(m, err)))
        return s;
    size_t nv = m->nv;
    size_t qcap = 1024;
    /* hop limit of the walk: K for the K-ring; for the Gaussian only the
     * radius stops it (every hop stays inside the ball) */
    int gauss = rings == CORRECT_RINGS_AUTO;
    int hops = gauss ? INT32_MAX : rings;
    double radius = CORRECT_TRUNCATE * p->sigma;
    double r2 = gauss ? radius * radius : INFINITY, inv2s2 = gauss ? 1 / (2 * p->sigma * p->sigma) : 0;
    int walk = rings != 1;
    uint32_t *stamp = walk ? calloc(nv ? nv : 1, sizeof *stamp) : NULL;
    uint32_t *queue = walk ? malloc(qcap * sizeof *queue) : NULL;
    double *D = malloc((npts ? npts : 1) * sizeof *D);
    uint32_t *near = malloc((npts ? npts : 1) * sizeof *near);
    double *Dbar = calloc(nv ? nv : 1, sizeof *Dbar);
    size_t *cnt = calloc(nv ? nv : 1, sizeof *cnt);
    double *Dt = calloc(nv ? nv : 1, sizeof *Dt);
    mesh_rings r = {0};
    if (!D || !near || !Dbar || !cnt || !Dt || (walk && (!stamp || !queue))) {
        s = sd_fail(err, SD_EFAIL, "correct: out of memory");
        goto done;
    }
    if ((s = correct_accuracy_eval(m, pts, npts, &rep->before, D, near, err)))
        goto done;
    /* D-bar: mean over the points whose nearest vertex is v_i */
    for (size_t k = 0; k < npts; k++) {
        Dbar[near[k]] += D[k];
        cnt[near[k]]++;
    }
    for (size_t i = 0; i < nv; i++)
        if (cnt[i]) {
            Dbar[i] /= (double)cnt[i];
            rep->vertices_with_points++;
        }
    if ((s = mesh_rings_build(m, &r, err)))
        goto done;
    /* D-tilde (eq. 3.20): (weighted) mean of D-bar over the neighbours that
     * have one; beyond the 1-ring a breadth-first walk marks the
     * neighbourhood with a stamp: level by level up to `hops` levels, and
     * for the Gaussian only through vertices inside the ball of
     * CORRECT_TRUNCATE sigma (v_i itself takes part with weight 1) */
    double shift_sum = 0, nbr_sum = 0;
    for (size_t i = 0; i < nv; i++) {
        double sum = 0, c = 0;
        size_t members = 0;
        if (gauss && cnt[i]) {
            sum = Dbar[i];
            c = 1;
        }
        members += (size_t)gauss;
        if (!walk) {
            for (size_t e = r.start[i]; e < r.start[i + 1]; e++) {
                uint32_t j = r.nbr[e];
                members++;
                if (cnt[j]) {
                    sum += Dbar[j];
                    c++;
                }
            }
        } else {
            const double *vi = m->v + 3 * i;
            size_t head = 0, tail = 0;
            stamp[i] = (uint32_t)i + 1;
            queue[tail++] = (uint32_t)i;
            for (int k = 0; k < hops && head < tail; k++) {
                size_t level_end = tail;
                for (; head < level_end; head++) {
                    uint32_t u = queue[head];
                    for (size_t e = r.start[u]; e < r.start[u + 1]; e++) {
                        uint32_t j = r.nbr[e];
                        if (stamp[j] == (uint32_t)i + 1)
                            continue;
                        double dj = dist2(m->v + 3 * (size_t)j, vi);
                        if (dj > r2)
                            continue;       /* members lie inside the ball */
                        stamp[j] = (uint32_t)i + 1;
                        if (tail == qcap) {
                            size_t ncap = 2 * qcap;
                            uint32_t *nq = realloc(queue, ncap * sizeof *nq);
                            if (!nq) {
                                s = sd_fail(err, SD_EFAIL, "correct: out of memory");
                                goto done;
                            }
                            queue = nq;
                            qcap = ncap;
                        }
                        queue[tail++] = j;
                        members++;
                        if (cnt[j]) {
                            double w = gauss ? exp(-dj * inv2s2) : 1.0;
                            sum += w * Dbar[j];
                            c += w;
                        }
                    }
                }
            }
        }
        nbr_sum += (double)members;
        Dt[i] = c > 0 ? sum / c : 0.0;
        double a = fabs(Dt[i]);
        shift_sum += a;
        if (a > rep->shift_max)
            rep->shift_max = a;
        if (Dt[i] != 0)
            rep->vertices_moved++;
    }
    rep->shift_mean = nv ? shift_sum / (double)nv : 0;
    rep->neighbours_mean = nv ? nbr_sum / (double)nv : 0;
    for (size_t i = 0; i < nv; i++)
        for (int a = 0; a < 3; a++)
            m->v[3 * i + a] -= Dt[i] * m->vn[3 * i + a];
    if ((s = mesh_compute_normals(m, err)))
        goto done;
    s = correct_accuracy_eval(m, pts, npts, &rep->after, NULL, NULL, err);
done:
    free(stamp);
    free(queue);
    mesh_rings_free(&r);
    free(D);
    free(near);
    free(Dbar);
    free(cnt);
    free(Dt);
    return s;
}
