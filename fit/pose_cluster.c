#include "pose_cluster.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

void cluster_work_free(cluster_work *w)
{
    free(w->q);
    free(w->c);
    free(w->code);
    free(w->sel);
    free(w->slot_code);
    free(w->slot_count);
    memset(w, 0, sizeof *w);
}

static int work_reserve(cluster_work *w, size_t n)
{
    if (w->cap >= n && w->q)
        return 0;
    cluster_work_free(w);
    w->cap = n;
    w->q = malloc(4 * n * sizeof *w->q);
    w->c = malloc(3 * n * sizeof *w->c);
    w->code = malloc(n * sizeof *w->code);
    w->sel = malloc(n * sizeof *w->sel);
    w->nslots = 1024;
    while (w->nslots < 2 * n)
        w->nslots *= 2;
    w->slot_code = malloc(w->nslots * sizeof *w->slot_code);
    w->slot_count = malloc(w->nslots * sizeof *w->slot_count);
    if (!w->q || !w->c || !w->code || !w->sel || !w->slot_code || !w->slot_count) {
        cluster_work_free(w);
        return -1;
    }
    return 0;
}

/* ------------------------------------------------------------ Kabsch */

static void sub3(const double *a, const double *b, double *o)
{
    o[0] = a[0] - b[0];
    o[1] = a[1] - b[1];
    o[2] = a[2] - b[2];
}

static void cross3(const double *a, const double *b, double *o)
{
    o[0] = a[1] * b[2] - a[2] * b[1];
    o[1] = a[2] * b[0] - a[0] * b[2];
    o[2] = a[0] * b[1] - a[1] * b[0];
}

static double dot3(const double *a, const double *b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

/* Triangle frame: columns u (centroid -> corner 0), v = N x u, N; corners
 * relative to the centroid in a[]. */
static int tri_frame(const double *p0, const double *p1, const double *p2, double F[3][3], double a[3][3],
                     double cen[3])
{
    const double *p[3] = {p0, p1, p2};
    for (int k = 0; k < 3; k++)
        cen[k] = (p0[k] + p1[k] + p2[k]) / 3.0;
    for (int j = 0; j < 3; j++)
        sub3(p[j], cen, a[j]);
    double e1[3], e2[3], N[3], v[3];
    sub3(p1, p0, e1);
    sub3(p2, p0, e2);
    cross3(e1, e2, N);
    double nn = sqrt(dot3(N, N)), un = sqrt(dot3(a[0], a[0]));
    if (!(nn > 0) || !(un > 0))
        return 0;
    double u[3] = {a[0][0] / un, a[0][1] / un, a[0][2] / un};
    for (int k = 0; k < 3; k++)
        N[k] /= nn;
    cross3(N, u, v);
    for (int k = 0; k < 3; k++) {
        F[k][0] = u[k];
        F[k][1] = v[k];
        F[k][2] = N[k];
    }
    return 1;
}

/* A triangle's frame and its corners in that frame (x, y; z = 0). */
typedef struct {
    double F[3][3];
    double x[3], y[3];
    double cen[3];
} kabsch_side;

static int kabsch_prepare(const double *p0, const double *p1, const double *p2, kabsch_side *k)
{
    double a[3][3];
    if (!tri_frame(p0, p1, p2, k->F, a, k->cen))
        return 0;
    for (int j = 0; j < 3; j++) {
        k->x[j] = a[j][0] * k->F[0][0] + a[j][1] * k->F[1][0] + a[j][2] * k->F[2][0];
        k->y[j] = a[j][0] * k->F[0][1] + a[j][1] * k->F[1][1] + a[j][2] * k->F[2][1];
    }
    return 1;
}

/* R = Fq Rz(theta) Fp^T with the optimal in-plane angle theta. */
static void kabsch_solve(const kabsch_side *P, const kabsch_side *Q, mat3 *r, vec3 *t)
{
    double S = 0, C = 0;
    for (int j = 0; j < 3; j++) {
        S += P->x[j] * Q->x[j] + P->y[j] * Q->y[j];
        C += P->x[j] * Q->y[j] - P->y[j] * Q->x[j];
    }
    double h = sqrt(S * S + C * C);
    double cs = h > 0 ? S / h : 1.0, sn = h > 0 ? C / h : 0.0;
    double M[3][3];
    for (int j = 0; j < 3; j++) {
        M[0][j] = cs * P->F[j][0] - sn * P->F[j][1];
        M[1][j] = sn * P->F[j][0] + cs * P->F[j][1];
        M[2][j] = P->F[j][2];
    }
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            r->m[i][j] = Q->F[i][0] * M[0][j] + Q->F[i][1] * M[1][j] + Q->F[i][2] * M[2][j];
    double rc[3];
    for (int i = 0; i < 3; i++)
        rc[i] = r->m[i][0] * P->cen[0] + r->m[i][1] * P->cen[1] + r->m[i][2] * P->cen[2];
    *t = vec3_make(Q->cen[0] - rc[0], Q->cen[1] - rc[1], Q->cen[2] - rc[2]);
}

int kabsch_triple(const double *p0, const double *p1, const double *p2, const double *q0, const double *q1,
                  const double *q2, mat3 *r, vec3 *t)
{
    kabsch_side P, Q;
    if (!kabsch_prepare(p0, p1, p2, &P) || !kabsch_prepare(q0, q1, q2, &Q))
        return 0;
    kabsch_solve(&P, &Q, r, t);
    return 1;
}

/* Unit quaternion (w >= 0) of a rotation matrix, Shepperd's method
 * without the final normalisation (the samples are stored as floats). */
static void quat_of(const mat3 *r, float q[4])
{
    const double(*m)[3] = r->m;
    double tr = m[0][0] + m[1][1] + m[2][2], w, x, y, z;
    if (tr >= m[0][0] && tr >= m[1][1] && tr >= m[2][2]) {
        double s = 2.0 * sqrt(fmax(1.0 + tr, 1e-300)), is = 1.0 / s;
        w = 0.25 * s;
        x = (m[2][1] - m[1][2]) * is;
        y = (m[0][2] - m[2][0]) * is;
        z = (m[1][0] - m[0][1]) * is;
    } else if (m[0][0] >= m[1][1] && m[0][0] >= m[2][2]) {
        double s = 2.0 * sqrt(fmax(1.0 + 2.0 * m[0][0] - tr, 1e-300)), is = 1.0 / s;
        w = (m[2][1] - m[1][2]) * is;
        x = 0.25 * s;
        y = (m[0][1] + m[1][0]) * is;
        z = (m[0][2] + m[2][0]) * is;
    } else if (m[1][1] >= m[2][2]) {
        double s = 2.0 * sqrt(fmax(1.0 + 2.0 * m[1][1] - tr, 1e-300)), is = 1.0 / s;
        w = (m[0][2] - m[2][0]) * is;
        x = (m[0][1] + m[1][0]) * is;
        y = 0.25 * s;
        z = (m[1][2] + m[2][1]) * is;
    } else {
        double s = 2.0 * sqrt(fmax(1.0 + 2.0 * m[2][2] - tr, 1e-300)), is = 1.0 / s;
        w = (m[1][0] - m[0][1]) * is;
        x = (m[0][2] + m[2][0]) * is;
        y = (m[1][2] + m[2][1]) * is;
        z = 0.25 * s;
    }
    double sg = w < 0 ? -1.0 : 1.0;
    q[0] = (float)(sg * w);
    q[1] = (float)(sg * x);
    q[2] = (float)(sg * y);
    q[3] = (float)(sg * z);
}

/* ------------------------------------------------------------ voting */

static size_t vslot(uint64_t code, size_t nslots)
{
    return (size_t)((code * 0x9e3779b97f4a7c15ULL) >> 20) & (nslots - 1);
}

/* Bin code of a sample: rotation by 4 x its modified Rodrigues parameters
 * v / (1 + w) (w >= 0; length 4 tan(angle/4), the angle itself to within
 * 27 % up to pi, and cheaper than the rotation vector), times rho. */
static uint64_t pose_code(const float *q, const float *c, double lever, double h)
{
    double k = 4.0 / (1.0 + q[0]);
    double x[6] = {k * q[1], k * q[2], k * q[3], c[0], c[1], c[2]};
    double ih = 1.0 / h;
    uint64_t code = 0;
    for (int a = 0; a < 6; a++) {
        double y = (a < 3 ? lever * x[a] : x[a]) * ih + 512.0;
        /* translations beyond +-512 bins share the edge bins */
        int f = y <= 0 ? 0 : (y >= 1023 ? 1023 : (int)y);
        code = (code << 10) | (uint64_t)f;
    }
    return code;
}

/* Squared pose distance (mm^2) of a sample to the mode (qm, cm), with the
 * angle from sin^2(angle/2) = 1 - (q.qm)^2 through angle^2 ~ 4 s^2 (1 + s^2/3)
 * (relative error below 1e-4 for angles under 0.3 rad, an underestimate
 * beyond; only distances below 3h are used). */
static double pose_d2(const float *q, const float *c, const double qm[4], const double cm[3], double lever,
                      double *sign)
{
    double dc = 0;
    for (int a = 0; a < 3; a++)
        dc += (c[a] - cm[a]) * (c[a] - cm[a]);
    double dot = q[0] * qm[0] + q[1] * qm[1] + q[2] * qm[2] + q[3] * qm[3];
    *sign = dot < 0 ? -1.0 : 1.0;
    double s2 = 1.0 - dot * dot;
    if (s2 < 0)
        s2 = 0;
    return dc + lever * lever * 4.0 * s2 * (1.0 + s2 / 3.0);
}

static void mode_from(const double qm[4], const double cm[3], double density, size_t members, cluster_mode *m)
{
    quat q = quat_normalize((quat){qm[0], qm[1], qm[2], qm[3]});
    m->r = quat_to_mat3(q);
    m->c = vec3_make(cm[0], cm[1], cm[2]);
    m->density = density;
    m->members = members;
}

/* Bin codes within one bin of each other in all six fields. */
static int codes_adjacent(uint64_t a, uint64_t b)
{
    for (int f = 0; f < 6; f++) {
        int x = (int)((a >> (10 * f)) & 1023), y = (int)((b >> (10 * f)) & 1023);
        if (x - y > 1 || y - x > 1)
            return 0;
    }
    return 1;
}

/* The samples in the 3^6 bins around `code` into w->sel. */
static size_t collect(const cluster_work *w, size_t n, uint64_t code)
{
    size_t k = 0;
    for (size_t i = 0; i < n; i++)
        if (codes_adjacent(w->code[i], code))
            w->sel[k++] = (uint32_t)i;
    return k;
}

/* Mean shift from the mean of the samples of one bin, over the samples of
 * the bins around it (the kernel is one bin wide, so they hold every
 * sample the kernel can reach while the mode stays within half a kernel of
 * where they were collected; else they are collected again). */
static void mean_shift(const cluster_work *w, size_t n, uint64_t code, const cluster_params *p, cluster_mode *out)
{
    double h = p->kernel, h2 = h * h;
    double qm[4] = {0, 0, 0, 0}, cm[3] = {0, 0, 0};
    const float *q0 = NULL;
    size_t cnt = 0;
    size_t nsel = collect(w, n, code);
    for (size_t k = 0; k < nsel; k++) {
        size_t i = w->sel[k];
        if (w->code[i] != code)
            continue;
        const float *q = w->q + 4 * i;
        if (!q0)
            q0 = q;
        double sg = (q[0] * q0[0] + q[1] * q0[1] + q[2] * q0[2] + q[3] * q0[3]) < 0 ? -1.0 : 1.0;
        for (int a = 0; a < 4; a++)
            qm[a] += sg * q[a];
        for (int a = 0; a < 3; a++)
            cm[a] += w->c[3 * i + a];
        cnt++;
    }
    if (!cnt) {
        memset(out, 0, sizeof *out);
        out->r = mat3_identity();
        return;
    }
    double nq = sqrt(qm[0] * qm[0] + qm[1] * qm[1] + qm[2] * qm[2] + qm[3] * qm[3]);
    for (int a = 0; a < 4; a++)
        qm[a] /= nq;
    for (int a = 0; a < 3; a++)
        cm[a] /= (double)cnt;

    double density = 0;
    size_t members = 0;
    float sel_q[4] = {(float)qm[0], (float)qm[1], (float)qm[2], (float)qm[3]};
    float sel_c[3] = {(float)cm[0], (float)cm[1], (float)cm[2]};
    int again = 0;
    for (int it = 0; it < 40; it++) {
        if (again) {
            again = 0;
            for (int a = 0; a < 4; a++)
                sel_q[a] = (float)qm[a];
            for (int a = 0; a < 3; a++)
                sel_c[a] = (float)cm[a];
            nsel = collect(w, n, pose_code(sel_q, sel_c, p->lever, p->kernel));
        }
        double nq4[4] = {0, 0, 0, 0}, nc[3] = {0, 0, 0}, ws = 0;
        members = 0;
        for (size_t k = 0; k < nsel; k++) {
            uint32_t i = w->sel[k];
            double sg, d2 = pose_d2(w->q + 4 * i, w->c + 3 * i, qm, cm, p->lever, &sg);
            if (d2 >= h2)
                continue;
            double wt = 1.0 - d2 / h2;
            for (int a = 0; a < 4; a++)
                nq4[a] += wt * sg * w->q[4 * i + a];
            for (int a = 0; a < 3; a++)
                nc[a] += wt * w->c[3 * i + a];
            ws += wt;
            members++;
        }
        density = ws;
        if (!(ws > 0))
            break;
        double nn = sqrt(nq4[0] * nq4[0] + nq4[1] * nq4[1] + nq4[2] * nq4[2] + nq4[3] * nq4[3]);
        double shift2 = 0, sg;
        double qn[4], cn[3];
        for (int a = 0; a < 4; a++)
            qn[a] = nq4[a] / nn;
        for (int a = 0; a < 3; a++)
            cn[a] = nc[a] / ws;
        float qf[4] = {(float)qn[0], (float)qn[1], (float)qn[2], (float)qn[3]};
        float cf[3] = {(float)cn[0], (float)cn[1], (float)cn[2]};
        shift2 = pose_d2(qf, cf, qm, cm, p->lever, &sg);
        memcpy(qm, qn, sizeof qm);
        memcpy(cm, cn, sizeof cm);
        if (shift2 < 1e-6 * h2)
            break;
        /* moved away from where the selection was made: collect again */
        if (pose_d2(sel_q, sel_c, qm, cm, p->lever, &sg) > 0.25 * h2)
            again = 1;
    }
    mode_from(qm, cm, density, members, out);
}

sd_status pose_cluster_run(const tri_set *det, const tri_set *ref, const tri_index *ix, const cluster_params *p,
                           vec3 centroid, pose_rng *rng, cluster_work *w, cluster_result *out, sd_error *err)
{
    memset(out, 0, sizeof *out);
    for (int k = 0; k < CLUSTER_MAX_MODES; k++)
        out->mode[k].r = mat3_identity();
    if (work_reserve(w, p->samples ? p->samples : 1))
        return sd_fail(err, SD_EFAIL, "pose clustering: out of memory for %zu samples", p->samples);
    size_t n = 0, tries = 0, max_tries = 20 * p->samples + 1000;
    const double cen[3] = {centroid.x, centroid.y, centroid.z};
    enum { BATCH = 32 };
    tri_triple td[BATCH];
    uint64_t code[BATCH];
    size_t slot[BATCH], first[BATCH], cnt[BATCH], start[BATCH];
    while (n < p->samples && tries < max_tries) {
        /* Each stage issues the loads of the next for the whole batch. */
        size_t m = tri_sample_batch(det, &ix->par, rng, BATCH, td);
        tries += BATCH;
        for (size_t a = 0; a < m; a++) {
            code[a] = tri_index_code(ix, &td[a]);
            slot[a] = tri_index_first_slot(ix, code[a]);
            TRI_PREFETCH(&ix->slot[slot[a]]);
        }
        for (size_t a = 0; a < m; a++) {
            cnt[a] = tri_index_probe(ix, code[a], slot[a], &first[a]);
            if (!cnt[a])
                continue;
            start[a] = pose_rng_below(rng, (uint32_t)cnt[a]);
            TRI_PREFETCH(&ix->key[first[a] + start[a]]);
            TRI_PREFETCH(&ix->key[first[a] + start[a]] + 2);
        }
        for (size_t a = 0; a < m && n < p->samples; a++) {
            if (!cnt[a])
                continue;
            /* every compatible candidate among up to max_candidates, scanned
             * from a random start, is a pose sample */
            size_t k = cnt[a], lim = k < (size_t)p->max_candidates ? k : (size_t)p->max_candidates;
            tri_key qk;
            tri_key_make(&td[a], &qk);
            kabsch_side ks;
            if (!kabsch_prepare(det->p + 3 * td[a].v[0], det->p + 3 * td[a].v[1], det->p + 3 * td[a].v[2], &ks))
                continue;
            for (size_t c = 0, j = start[a]; c < lim && n < p->samples; c++, j = j + 1 == k ? 0 : j + 1) {
                if (!tri_key_compatible(ix, &qk, &ix->key[first[a] + j]))
                    continue;
                const uint32_t *hit = ix->key[first[a] + j].v;
                mat3 r;
                vec3 t;
                kabsch_side kq;
                if (!kabsch_prepare(ref->p + 3 * hit[0], ref->p + 3 * hit[1], ref->p + 3 * hit[2], &kq))
                    continue;
                kabsch_solve(&ks, &kq, &r, &t);
                float *qs = w->q + 4 * n, *cs = w->c + 3 * n;
                quat_of(&r, qs);
                for (int e = 0; e < 3; e++)
                    cs[e] = (float)(r.m[e][0] * cen[0] + r.m[e][1] * cen[1] + r.m[e][2] * cen[2] + (&t.x)[e]);
                n++;
            }
        }
    }
    out->tries = tries;
    out->samples = n;
    if (n == 0)
        return sd_fail(err, SD_EDATA, "pose clustering: no pose sample in %zu tries (no congruent triples)", tries);

    /* Vote. */
    for (size_t s = 0; s < w->nslots; s++)
        w->slot_code[s] = UINT64_MAX;
    for (size_t i = 0; i < n; i++) {
        uint64_t code = pose_code(w->q + 4 * i, w->c + 3 * i, p->lever, p->kernel);
        w->code[i] = code;
        size_t sl = vslot(code, w->nslots);
        while (w->slot_code[sl] != UINT64_MAX && w->slot_code[sl] != code)
            sl = (sl + 1) & (w->nslots - 1);
        if (w->slot_code[sl] == UINT64_MAX) {
            w->slot_code[sl] = code;
            w->slot_count[sl] = 0;
        }
        w->slot_count[sl]++;
    }
    /* The fullest bins (ties: the smaller code, for determinism). */
    enum { MAXSEEDS = 32 };
    int ns = p->seeds < 1 ? 1 : (p->seeds > MAXSEEDS ? MAXSEEDS : p->seeds);
    uint64_t seed_code[MAXSEEDS];
    uint32_t seed_cnt[MAXSEEDS];
    int have = 0;
    for (size_t s = 0; s < w->nslots; s++) {
        if (w->slot_code[s] == UINT64_MAX)
            continue;
        uint32_t c = w->slot_count[s];
        uint64_t code = w->slot_code[s];
        int pos = have;
        while (pos > 0 && (seed_cnt[pos - 1] < c || (seed_cnt[pos - 1] == c && seed_code[pos - 1] > code)))
            pos--;
        if (pos >= ns)
            continue;
        int last = have < ns ? have : ns - 1;
        for (int j = last; j > pos; j--) {
            seed_cnt[j] = seed_cnt[j - 1];
            seed_code[j] = seed_code[j - 1];
        }
        seed_cnt[pos] = c;
        seed_code[pos] = code;
        if (have < ns)
            have++;
    }
    /* Bins next to a fuller seed belong to its cluster: drop them. */
    int kept = 0;
    for (int j = 0; j < have; j++) {
        int adj = 0;
        for (int i = 0; i < kept && !adj; i++)
            adj = codes_adjacent(seed_code[j], seed_code[i]);
        if (!adj)
            seed_code[kept++] = seed_code[j];
    }
    have = kept;
    cluster_mode modes[MAXSEEDS];
    for (int j = 0; j < have; j++)
        mean_shift(w, n, seed_code[j], p, &modes[j]);
    /* Densest first (ties: the seed order), then keep the distinct ones. */
    int order[MAXSEEDS];
    for (int j = 0; j < have; j++)
        order[j] = j;
    for (int i = 0; i < have; i++)
        for (int j = i + 1; j < have; j++)
            if (modes[order[j]].density > modes[order[i]].density) {
                int t = order[i];
                order[i] = order[j];
                order[j] = t;
            }
    double h2 = p->kernel * p->kernel;
    out->nmodes = 0;
    for (int k = 0; k < have && out->nmodes < CLUSTER_MAX_MODES; k++) {
        const cluster_mode *m = &modes[order[k]];
        if (!(m->density > 0))
            continue;
        int distinct = 1;
        for (int i = 0; i < out->nmodes && distinct; i++) {
            double ang = rot_angdist(out->mode[i].r, m->r), sh = vec3_dist(out->mode[i].c, m->c);
            distinct = p->lever * p->lever * ang * ang + sh * sh >= 4.0 * h2;
        }
        if (distinct)
            out->mode[out->nmodes++] = *m;
    }
    return SD_OK;
}
