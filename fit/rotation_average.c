#include "rotation_average.h"

#include <math.h>

#define ROTAVG_MAX_ITER 1000
#define ROTAVG_TOL 1e-13        /* radians: step size at convergence */
#define ROTAVG_COINCIDE 1e-12   /* radians: an input at the current median */

vec3 rot_log(mat3 r)
{
    quat q = quat_from_mat3(r);             /* w >= 0 */
    double s = sqrt(q.x * q.x + q.y * q.y + q.z * q.z);
    if (s == 0.0)
        return vec3_make(0.0, 0.0, 0.0);
    double angle = 2.0 * atan2(s, q.w);     /* in [0, pi] */
    return vec3_scale(vec3_make(q.x, q.y, q.z), angle / s);
}

mat3 rot_exp(vec3 w)
{
    double a = vec3_norm(w);
    if (a == 0.0)
        return mat3_identity();
    return quat_to_mat3(quat_from_axis_angle(w, a));
}

double rotavg_cost(const mat3 *r, const double *w, size_t n, mat3 m)
{
    double c = 0.0;
    for (size_t i = 0; i < n; i++)
        c += (w ? w[i] : 1.0) * rot_angdist(m, r[i]);
    return c;
}

mat3 rotavg_chordal_mean(const mat3 *r, const double *w, size_t n)
{
    mat3 s = {{{0}}};
    for (size_t i = 0; i < n; i++)
        for (int a = 0; a < 3; a++)
            for (int b = 0; b < 3; b++)
                s.m[a][b] += (w ? w[i] : 1.0) * r[i].m[a][b];
    return mat3_orthonormalize(s);
}

/* Inputs farther than this from m are left out of the fallback step. */
#define ROTAVG_FAR (3.14159265358979323846 - 0.05)

/* The Weiszfeld step at m from the inputs closer than `far`: 1 if an input
 * sits at m and outweighs the pull of the others (m is the minimum), -1 if
 * no input contributes, else 0 with *step. */
static int weiszfeld_step(const mat3 *r, const double *w, size_t n, mat3 m, double far, vec3 *step)
{
    vec3 num = {0, 0, 0};
    double den = 0.0, wcoincide = 0.0;
    for (size_t i = 0; i < n; i++) {
        double wi = w ? w[i] : 1.0;
        vec3 v = rot_log(mat3_mul(r[i], mat3_transpose(m)));
        double d = vec3_norm(v);
        if (d < ROTAVG_COINCIDE) {
            wcoincide += wi;
            continue;
        }
        if (d > far)
            continue;
        num = vec3_axpy(wi / d, v, num);
        den += wi / d;
    }
    if (den == 0.0)
        return wcoincide > 0.0 ? 1 : -1;
    *step = vec3_scale(num, 1.0 / den);
    if (wcoincide > 0.0) {
        /* Modified Weiszfeld (Vardi and Zhang 2000): the subgradient pull
         * |num| against the weight sitting at m. */
        double pull = vec3_norm(num);
        if (pull <= wcoincide)
            return 1;
        *step = vec3_scale(*step, 1.0 - wcoincide / pull);
    }
    return 0;
}

/* Whether input k is the L1 median: the unit pulls of the others at r_k,
 * Σ w_i v_i / |v_i|, are no stronger than its own weight. */
static int input_is_median(const mat3 *r, const double *w, size_t n, size_t k)
{
    vec3 num = {0, 0, 0};
    double wk = 0.0;
    for (size_t i = 0; i < n; i++) {
        double wi = w ? w[i] : 1.0;
        vec3 v = rot_log(mat3_mul(r[i], mat3_transpose(r[k])));
        double d = vec3_norm(v);
        if (d < ROTAVG_COINCIDE)
            wk += wi;
        else
            num = vec3_axpy(wi / d, v, num);
    }
    return vec3_norm(num) <= wk;
}

sd_status rotavg_l1_median(const mat3 *r, const double *w, size_t n, mat3 *out, rotavg_info *info,
                           sd_error *err)
{
    rotavg_info dummy;
    if (!info)
        info = &dummy;
    info->iterations = 0;
    info->converged = 0;
    info->cost = NAN;
    if (n == 0)
        return sd_fail(err, SD_EDATA, "rotation average: no rotations");
    for (size_t i = 0; w && i < n; i++)
        if (!(w[i] > 0.0) || !isfinite(w[i]))
            return sd_fail(err, SD_EDATA, "rotation average: weight %zu is %g, not positive", i, w[i]);

    /* Start at the medoid: O(n^2), n is the number of runs (~100). */
    size_t best = 0;
    double best_cost = INFINITY;
    for (size_t i = 0; i < n; i++) {
        double c = rotavg_cost(r, w, n, r[i]);
        if (c < best_cost) {
            best_cost = c;
            best = i;
        }
    }
    mat3 m = r[best];
    double cost = best_cost;

    for (int it = 0; it < ROTAVG_MAX_ITER; it++) {
        info->iterations = it + 1;
        /* An input next to m may be the minimum itself (where Weiszfeld
         * only creeps): test it exactly. */
        size_t near = 0;
        double dnear = INFINITY;
        for (size_t i = 0; i < n; i++) {
            double d = rot_angdist(m, r[i]);
            if (d < dnear) {
                dnear = d;
                near = i;
            }
        }
        if (dnear > 0.0 && dnear < 1e-2 && input_is_median(r, w, n, near)) {
            double c = rotavg_cost(r, w, n, r[near]);
            if (c <= cost) {
                m = r[near];
                cost = c;
                info->converged = 1;
                break;
            }
        }
        /* The Weiszfeld step, and, when some input is near the cut locus
         * (angle ~ pi, where its pull flips), also the step without such
         * inputs; the better of the two after halving until the cost falls. */
        int moved = 0, at_min = 0, far_inputs = 0;
        for (size_t i = 0; i < n; i++)
            far_inputs += rot_angdist(m, r[i]) > ROTAVG_FAR;
        mat3 best_m = m;
        double best_c = cost, best_len = 0.0;
        for (int pass = 0; pass < (far_inputs ? 2 : 1); pass++) {
            vec3 step;
            int st = weiszfeld_step(r, w, n, m, pass ? ROTAVG_FAR : INFINITY, &step);
            if (st == 1 && pass == 0) { /* the subgradient test says m is the minimum */
                at_min = 1;
                break;
            }
            if (st != 0)
                continue;
            vec3 s = step;
            for (int h = 0; h < 50; h++) {
                mat3 cand = mat3_mul(rot_exp(s), m);
                double c = rotavg_cost(r, w, n, cand);
                if (c < cost) {
                    if (c < best_c) {
                        best_c = c;
                        best_m = cand;
                        best_len = vec3_norm(s);
                    }
                    moved = 1;
                    break;
                }
                s = vec3_scale(s, 0.5);
            }
        }
        if (moved && !at_min) {
            m = best_m;
            cost = best_c;
            if (best_len < ROTAVG_TOL)
                at_min = 1;
        }
        if (at_min || !moved) {     /* no descent left: at the minimum */
            info->converged = 1;
            break;
        }
    }
    *out = mat3_orthonormalize(m);
    info->cost = rotavg_cost(r, w, n, *out);
    return SD_OK;
}
