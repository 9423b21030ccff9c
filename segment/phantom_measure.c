#include "phantom_measure.h"

#include <math.h>
#include <stdlib.h>

#include "phantom_rng.h"
#include "phantom_shapes.h"

void phantom_measure_default(phantom_measure_params *mp)
{
    mp->coarse = 0.6;
    mp->refine = 3;
    mp->jitter = 2;
}

typedef struct {
    vec3 ref;               /* moments are taken about this point */
    double area, vol;
    double s1[3], s2[3][3];
    size_t triangles;
} accum;

/* One triangle of the surface, oriented by the caller (normal outwards). */
static void add_triangle(accum *a, vec3 p, vec3 q, vec3 r)
{
    p = vec3_sub(p, a->ref);
    q = vec3_sub(q, a->ref);
    r = vec3_sub(r, a->ref);
    vec3 n = vec3_cross(vec3_sub(q, p), vec3_sub(r, p));
    double area = 0.5 * vec3_norm(n);
    a->vol += vec3_dot(p, vec3_cross(q, r)) / 6.0;
    if (area == 0.0)
        return;
    a->triangles++;
    a->area += area;
    double v[3][3] = {{p.x, p.y, p.z}, {q.x, q.y, q.z}, {r.x, r.y, r.z}};
    double sum[3] = {p.x + q.x + r.x, p.y + q.y + r.y, p.z + q.z + r.z};
    /* int x dA = A (p+q+r)/3; int x x^T dA = A/12 (sum_i v_i v_i^T + s s^T) */
    for (int i = 0; i < 3; i++) {
        a->s1[i] += area * sum[i] / 3.0;
        for (int j = 0; j < 3; j++) {
            double s = sum[i] * sum[j];
            for (int k = 0; k < 3; k++)
                s += v[k][i] * v[k][j];
            a->s2[i][j] += area * s / 12.0;
        }
    }
}

static vec3 crossing(vec3 a, double fa, vec3 b, double fb)
{
    double t = fa / (fa - fb);
    return vec3_add(a, vec3_scale(vec3_sub(b, a), t));
}

/* Emit (p, q, r) with its normal pointing along `out`. */
static void add_oriented(accum *a, vec3 p, vec3 q, vec3 r, vec3 out)
{
    vec3 n = vec3_cross(vec3_sub(q, p), vec3_sub(r, p));
    if (vec3_dot(n, out) < 0.0)
        add_triangle(a, p, r, q);
    else
        add_triangle(a, p, q, r);
}

/* Marching tetrahedra on one tetrahedron: inside is f < 0. */
static void tetra(accum *a, const vec3 p[4], const double f[4])
{
    int neg[4], pos[4], nn = 0, np = 0;
    for (int i = 0; i < 4; i++) {
        if (f[i] < 0.0)
            neg[nn++] = i;
        else
            pos[np++] = i;
    }
    if (nn == 0 || np == 0)
        return;
    vec3 cn = vec3_make(0, 0, 0), cp = vec3_make(0, 0, 0);
    for (int i = 0; i < nn; i++)
        cn = vec3_add(cn, vec3_scale(p[neg[i]], 1.0 / nn));
    for (int i = 0; i < np; i++)
        cp = vec3_add(cp, vec3_scale(p[pos[i]], 1.0 / np));
    vec3 out = vec3_sub(cp, cn);    /* the linear interpolant grows along it */
    if (nn == 1 || np == 1) {
        int c = nn == 1 ? neg[0] : pos[0];
        vec3 e[3];
        for (int i = 0, k = 0; i < 4; i++)
            if (i != c)
                e[k++] = crossing(p[c], f[c], p[i], f[i]);
        add_oriented(a, e[0], e[1], e[2], out);
    } else {
        vec3 e00 = crossing(p[neg[0]], f[neg[0]], p[pos[0]], f[pos[0]]);
        vec3 e01 = crossing(p[neg[0]], f[neg[0]], p[pos[1]], f[pos[1]]);
        vec3 e11 = crossing(p[neg[1]], f[neg[1]], p[pos[1]], f[pos[1]]);
        vec3 e10 = crossing(p[neg[1]], f[neg[1]], p[pos[0]], f[pos[0]]);
        add_oriented(a, e00, e01, e11, out);
        add_oriented(a, e00, e11, e10, out);
    }
}

/* The 6 tetrahedra of a cube around its main diagonal 0-7 (corner bit 1 =
 * +x, 2 = +y, 4 = +z): every face is split along the diagonal through its
 * lowest corner, so neighbouring cubes agree. */
static const int kuhn[6][4] = {{0, 1, 3, 7}, {0, 1, 5, 7}, {0, 2, 3, 7}, {0, 2, 6, 7}, {0, 4, 5, 7}, {0, 4, 6, 7}};

sd_status phantom_measure(phantom_implicit f, const void *ctx, vec3 lo, vec3 hi, const phantom_measure_params *mp,
                          phantom_moments *out, sd_error *err)
{
    if (!(mp->coarse > 0 && mp->refine >= 1 && mp->refine <= 64 && mp->jitter >= 1 && mp->jitter <= 16) ||
        !(hi.x > lo.x && hi.y > lo.y && hi.z > lo.z))
        return sd_fail(err, SD_EUSAGE, "phantom: invalid measure parameters");
    const double hc = mp->coarse;
    const int r = mp->refine, jt = mp->jitter;
    const double hf = hc / r, hs = hf / jt;
    const double tau = PHANTOM_GRADIENT_BOUND * 0.5 * sqrt(3.0) * hc;
    /* grid origin offset by an odd fraction of a cell so that no grid plane
     * falls on a flat face of a bone by construction */
    vec3 o = vec3_sub(lo, vec3_make(0.3183 * hc, 0.2718 * hc, 0.1414 * hc));
    size_t n[3] = {(size_t)ceil((hi.x - o.x) / hc) + 1, (size_t)ceil((hi.y - o.y) / hc) + 1,
                   (size_t)ceil((hi.z - o.z) / hc) + 1};
    size_t r1 = (size_t)r + 1;
    double *fc = malloc(r1 * r1 * r1 * sizeof *fc);
    if (!fc)
        return sd_fail(err, SD_EFAIL, "phantom: out of memory");

    accum a = {0};
    a.ref = vec3_scale(vec3_add(lo, hi), 0.5);
    double vol_whole = 0.0;     /* counted in coarse cells */
    double vol_fine = 0.0;      /* counted in fine cells */
    double vol_sub = 0.0;       /* counted in sub-cells */
    size_t sampled = 0;
    for (size_t ck = 0; ck < n[2]; ck++)
        for (size_t cj = 0; cj < n[1]; cj++)
            for (size_t ci = 0; ci < n[0]; ci++) {
                vec3 c = vec3_make(o.x + ((double)ci + 0.5) * hc, o.y + ((double)cj + 0.5) * hc,
                                   o.z + ((double)ck + 0.5) * hc);
                double v = f(ctx, c);
                if (v >= tau)
                    continue;
                if (v <= -tau) {
                    vol_whole += 1.0;
                    continue;
                }
                /* fine corners by integer index so shared corners agree bitwise */
                for (size_t c3 = 0; c3 < r1; c3++)
                    for (size_t c2 = 0; c2 < r1; c2++)
                        for (size_t c1 = 0; c1 < r1; c1++) {
                            vec3 p = vec3_make(o.x + (double)(ci * r + c1) * hf, o.y + (double)(cj * r + c2) * hf,
                                               o.z + (double)(ck * r + c3) * hf);
                            fc[c1 + r1 * (c2 + r1 * c3)] = f(ctx, p);
                        }
                for (size_t c3 = 0; c3 < (size_t)r; c3++)
                    for (size_t c2 = 0; c2 < (size_t)r; c2++)
                        for (size_t c1 = 0; c1 < (size_t)r; c1++) {
                            double cv[8];
                            vec3 cp[8];
                            int negs = 0;
                            for (int b = 0; b < 8; b++) {
                                size_t d1 = c1 + (b & 1), d2 = c2 + ((b >> 1) & 1), d3 = c3 + ((b >> 2) & 1);
                                cv[b] = fc[d1 + r1 * (d2 + r1 * d3)];
                                cp[b] = vec3_make(o.x + (double)(ci * r + d1) * hf, o.y + (double)(cj * r + d2) * hf,
                                                  o.z + (double)(ck * r + d3) * hf);
                                negs += cv[b] < 0.0;
                            }
                            if (negs == 8) {
                                vol_fine += 1.0;
                                continue;
                            }
                            if (negs == 0)
                                continue;
                            sampled++;
                            for (int t = 0; t < 6; t++) {
                                vec3 tp[4];
                                double tf[4];
                                for (int q = 0; q < 4; q++) {
                                    tp[q] = cp[kuhn[t][q]];
                                    tf[q] = cv[kuhn[t][q]];
                                }
                                tetra(&a, tp, tf);
                            }
                            /* jittered stratified volume sampling, seeded by
                             * the fine cell's global index */
                            uint64_t gi = (uint64_t)(ci * r + c1) +
                                          (uint64_t)(n[0] * r) * ((uint64_t)(cj * r + c2) +
                                                                  (uint64_t)(n[1] * r) * (uint64_t)(ck * r + c3));
                            phantom_rng rng = phantom_rng_stream(0x5ADD1E, gi);
                            for (int s3 = 0; s3 < jt; s3++)
                                for (int s2 = 0; s2 < jt; s2++)
                                    for (int s1 = 0; s1 < jt; s1++) {
                                        vec3 p = vec3_make(cp[0].x + (s1 + phantom_rng_uniform(&rng)) * hs,
                                                           cp[0].y + (s2 + phantom_rng_uniform(&rng)) * hs,
                                                           cp[0].z + (s3 + phantom_rng_uniform(&rng)) * hs);
                                        if (f(ctx, p) < 0.0)
                                            vol_sub += 1.0;
                                    }
                        }
            }
    free(fc);
    out->volume = vol_whole * hc * hc * hc + vol_fine * hf * hf * hf + vol_sub * hs * hs * hs;
    out->mesh_volume = a.vol;
    out->area = a.area;
    out->triangles = a.triangles;
    out->sampled_cells = sampled;
    if (a.area <= 0.0) {
        out->centroid = a.ref;
        out->covariance = mat3_identity();
        return sd_fail(err, SD_EFAIL, "phantom: the solid has no surface in the measured box");
    }
    vec3 m = vec3_make(a.s1[0] / a.area, a.s1[1] / a.area, a.s1[2] / a.area);
    double mm[3] = {m.x, m.y, m.z};
    out->centroid = vec3_add(a.ref, m);
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            out->covariance.m[i][j] = a.s2[i][j] / a.area - mm[i] * mm[j];
    return SD_OK;
}

xform phantom_pca_frame(const phantom_moments *m, vec3 toward_minus_y, vec3 x_ref, double eigenvalues[3])
{
    double ev[3];
    mat3 vecs;
    mat3_sym_eigen(m->covariance, ev, &vecs);
    vec3 y = vec3_unit(mat3_col(vecs, 0));
    vec3 x = vec3_unit(mat3_col(vecs, 2));
    if (vec3_dot(y, vec3_sub(toward_minus_y, m->centroid)) > 0.0)
        y = vec3_scale(y, -1.0);
    if (vec3_dot(x, x_ref) < 0.0)
        x = vec3_scale(x, -1.0);
    vec3 z = vec3_cross(x, y);
    if (eigenvalues)
        for (int i = 0; i < 3; i++)
            eigenvalues[i] = ev[i];
    return xform_make(mat3_from_cols(x, y, z), m->centroid);
}
