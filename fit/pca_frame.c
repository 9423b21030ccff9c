#include "pca_frame.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

static vec3 vertex_mean(const mesh *m)
{
    /* two passes (mean, then the mean of the deviations) so that
     * far-from-origin coordinates lose no digits */
    vec3 c = vec3_make(0, 0, 0);
    if (!m->nv)
        return c;
    for (size_t i = 0; i < m->nv; i++)
        c = vec3_add(c, vec3_make(m->v[3 * i], m->v[3 * i + 1], m->v[3 * i + 2]));
    c = vec3_scale(c, 1.0 / (double)m->nv);
    vec3 d = vec3_make(0, 0, 0);
    for (size_t i = 0; i < m->nv; i++)
        d = vec3_add(d, vec3_sub(vec3_make(m->v[3 * i], m->v[3 * i + 1], m->v[3 * i + 2]), c));
    return vec3_axpy(1.0 / (double)m->nv, d, c);
}

/* Mean and covariance (eq. 3.22-3.23, divided by the total weight), about
 * the vertex mean as a reference point for accuracy. Returns the total
 * weight (area or vertex count). */
static double moments(const mesh *m, pca_weighting w, vec3 *mean, mat3 *cov)
{
    vec3 ref = vertex_mean(m);
    double tot = 0.0, s1[3] = {0, 0, 0}, s2[3][3] = {{0}};
    if (w == PCA_VERTICES) {
        for (size_t i = 0; i < m->nv; i++) {
            double d[3] = {m->v[3 * i] - ref.x, m->v[3 * i + 1] - ref.y, m->v[3 * i + 2] - ref.z};
            for (int r = 0; r < 3; r++) {
                s1[r] += d[r];
                for (int k = 0; k < 3; k++)
                    s2[r][k] += d[r] * d[k];
            }
        }
        tot = (double)m->nv;
    } else {
        for (size_t t = 0; t < m->nf; t++) {
            double p[3][3];
            for (int j = 0; j < 3; j++) {
                const double *v = m->v + 3 * m->f[3 * t + j];
                p[j][0] = v[0] - ref.x;
                p[j][1] = v[1] - ref.y;
                p[j][2] = v[2] - ref.z;
            }
            double u[3] = {p[1][0] - p[0][0], p[1][1] - p[0][1], p[1][2] - p[0][2]};
            double q[3] = {p[2][0] - p[0][0], p[2][1] - p[0][1], p[2][2] - p[0][2]};
            double cx = u[1] * q[2] - u[2] * q[1], cy = u[2] * q[0] - u[0] * q[2], cz = u[0] * q[1] - u[1] * q[0];
            double a = 0.5 * sqrt(cx * cx + cy * cy + cz * cz);
            if (!(a > 0.0))
                continue;
            double s[3] = {p[0][0] + p[1][0] + p[2][0], p[0][1] + p[1][1] + p[2][1], p[0][2] + p[1][2] + p[2][2]};
            for (int r = 0; r < 3; r++) {
                s1[r] += a * s[r] / 3.0;
                for (int k = 0; k < 3; k++)
                    s2[r][k] += a * (p[0][r] * p[0][k] + p[1][r] * p[1][k] + p[2][r] * p[2][k] + s[r] * s[k]) / 12.0;
            }
            tot += a;
        }
    }
    if (!(tot > 0.0)) {
        *mean = ref;
        memset(cov, 0, sizeof *cov);
        return 0.0;
    }
    double c[3] = {s1[0] / tot, s1[1] / tot, s1[2] / tot};
    for (int r = 0; r < 3; r++)
        for (int k = 0; k < 3; k++)
            cov->m[r][k] = s2[r][k] / tot - c[r] * c[k];
    *mean = vec3_add(ref, vec3_make(c[0], c[1], c[2]));
    return tot;
}

vec3 pca_centroid(const mesh *m, pca_weighting w)
{
    vec3 c;
    mat3 cov;
    moments(m, w, &c, &cov);
    return c;
}

sd_status pca_frame_compute(const mesh *m, pca_weighting w, vec3 tz_centroid, vec3 x_ref, double ambiguity,
                            pca_frame *out, sd_error *err)
{
    memset(out, 0, sizeof *out);
    if (m->nv < 4)
        return sd_fail(err, SD_EDATA, "pca: %lu vertices; a principal-component frame needs at least 4",
                       (unsigned long)m->nv);
    vec3 c;
    mat3 cov;
    if (!(moments(m, w, &c, &cov) > 0.0))
        return sd_fail(err, SD_EDATA, "pca: the surface has no area");
    double ev[3];
    mat3 vecs;
    mat3_sym_eigen(cov, ev, &vecs);     /* eq. 3.24-3.25, descending */
    if (!(ev[1] > 0.0) || !isfinite(ev[0]))
        return sd_fail(err, SD_EDATA, "pca: the surface is degenerate (eigenvalues %.6g, %.6g, %.6g mm^2)", ev[0],
                       ev[1], ev[2]);
    vec3 e1 = mat3_col(vecs, 0), e3 = mat3_col(vecs, 2);
    /* eq. 3.26: y = e1, x = e3; y away from the carpus */
    double smin = INFINITY, smax = -INFINITY;
    for (size_t i = 0; i < m->nv; i++) {
        double s = vec3_dot(vec3_sub(vec3_make(m->v[3 * i], m->v[3 * i + 1], m->v[3 * i + 2]), c), e1);
        smin = fmin(smin, s);
        smax = fmax(smax, s);
    }
    vec3 end_plus = vec3_axpy(smax, e1, c), end_minus = vec3_axpy(smin, e1, c);
    vec3 y = e1;
    if (vec3_dist(end_plus, tz_centroid) < vec3_dist(end_minus, tz_centroid))
        y = vec3_scale(e1, -1.0);
    vec3 x = e3;
    if (vec3_dot(x, x_ref) < 0.0)
        x = vec3_scale(x, -1.0);
    vec3 z = vec3_cross(x, y);          /* = +-e2 */
    out->origin = c;
    out->x = x;
    out->y = y;
    out->z = z;
    memcpy(out->eig, ev, sizeof ev);
    out->length = smax - smin;
    out->n = m->nv;
    /* near-symmetric shapes: the axes of a pair of (nearly) equal
     * eigenvalues are not determined by the shape */
    double g12 = (ev[0] - ev[1]) / ev[0], g23 = ev[1] > 0.0 ? (ev[1] - ev[2]) / ev[1] : 0.0;
    size_t len = 0;
    if (g12 < ambiguity) {
        out->ambiguous = 1;
        len += (size_t)snprintf(out->why + len, sizeof out->why - len,
                                "eigenvalues e1 = %.4g and e2 = %.4g mm^2 differ by %.2f %% (< %.3g %%): the long axis y "
                                "and z are not determined by the shape (near-symmetric)",
                                ev[0], ev[1], 100.0 * g12, 100.0 * ambiguity);
    }
    if (g23 < ambiguity && len < sizeof out->why) {
        out->ambiguous = 1;
        snprintf(out->why + len, sizeof out->why - len,
                 "%seigenvalues e2 = %.4g and e3 = %.4g mm^2 differ by %.2f %% (< %.3g %%): x and z are not determined "
                 "by the shape (near-symmetric about the long axis)",
                 len ? "; " : "", ev[1], ev[2], 100.0 * g23, 100.0 * ambiguity);
    }
    if (fabs(vec3_dot(x, x_ref)) < 0.1 * vec3_norm(x_ref) && len + 1 < sizeof out->why) {
        /* the sign rule is decided by a nearly perpendicular reference */
        size_t l2 = strlen(out->why);
        snprintf(out->why + l2, sizeof out->why - l2,
                 "%sthe sign of x is decided by a reference nearly perpendicular to it (|cos| = %.3f)", l2 ? "; " : "",
                 fabs(vec3_dot(x, x_ref)) / fmax(vec3_norm(x_ref), 1e-300));
        out->ambiguous = 1;
    }
    return SD_OK;
}
