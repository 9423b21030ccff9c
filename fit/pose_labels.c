#include "pose_labels.h"

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "rotation_average.h"

#define MIN_VOXELS 100

void label_fit_defaults(label_fit_params *p)
{
    p->tau_start = 0.6;
    p->tau_end = 0.01875;
    p->cut = 0.2;
    p->reach = 2.0;
    p->border = 2;
    p->max_steps = 40;
}

/* The boundary voxels' centres (detail mm), sides (-1 bone, +1 not) and
 * weights: the number of their 6-neighbours of the other kind, so that each
 * face between a bone voxel and another counts once on either side (by
 * voxels, a convex stretch of the surface has more voxels outside than
 * inside to push it in; on test_pose_parts.c's bumpy bone the faces give
 * 0.072 deg, the voxels 0.079, with tau down to 0.075 voxel). */
typedef struct {
    double *c;
    signed char *y;
    unsigned char *w;
    size_t n;
    vec3 centroid;
} boundary;

static int is_label(const volume *v, int label, size_t i, size_t j, size_t k)
{
    return ((const uint16_t *)v->data)[volume_index(v, i, j, k)] == label;
}

static sd_status boundary_collect(const volume *v, int label, int border, boundary *b, sd_error *err)
{
    memset(b, 0, sizeof *b);
    size_t bd = border < 1 ? 1 : (size_t)border;
    if (v->dim[0] <= 2 * bd || v->dim[1] <= 2 * bd || v->dim[2] <= 2 * bd)
        return sd_fail(err, SD_EDATA, "label refinement: the image is too small");
    size_t cap = 0;
    for (int pass = 0; pass < 2; pass++) {
        size_t n = 0;
        for (size_t k = bd; k < v->dim[2] - bd; k++)
            for (size_t j = bd; j < v->dim[1] - bd; j++)
                for (size_t i = bd; i < v->dim[0] - bd; i++) {
                    int in = is_label(v, label, i, j, k);
                    int w = (is_label(v, label, i - 1, j, k) != in) + (is_label(v, label, i + 1, j, k) != in) +
                            (is_label(v, label, i, j - 1, k) != in) + (is_label(v, label, i, j + 1, k) != in) +
                            (is_label(v, label, i, j, k - 1) != in) + (is_label(v, label, i, j, k + 1) != in);
                    if (!w)
                        continue;
                    if (pass) {
                        volume_to_mm(v, (double)i, (double)j, (double)k, b->c + 3 * n);
                        b->y[n] = in ? -1 : 1;
                        b->w[n] = (unsigned char)w;
                    }
                    n++;
                }
        if (!pass) {
            cap = n;
            b->c = malloc((cap ? cap : 1) * 3 * sizeof *b->c);
            b->y = malloc(cap ? cap : 1);
            b->w = malloc(cap ? cap : 1);
            if (!b->c || !b->y || !b->w) {
                free(b->c);
                free(b->y);
                free(b->w);
                return sd_fail(err, SD_EFAIL, "label refinement: out of memory");
            }
        }
        b->n = n;
    }
    vec3 s = {0, 0, 0};
    for (size_t q = 0; q < b->n; q++)
        s = vec3_add(s, vec3_make(b->c[3 * q], b->c[3 * q + 1], b->c[3 * q + 2]));
    b->centroid = b->n ? vec3_scale(s, 1.0 / (double)b->n) : s;
    return SD_OK;
}

/* tau log(1 + exp(m / tau)), without overflow */
static double softplus_tau(double m, double tau)
{
    double z = m / tau;
    return tau * (z > 0 ? z + log1p(exp(-z)) : log1p(exp(z)));
}

typedef struct {
    double loss, H[6][6], g[6];
    size_t used, wrong, outliers;
} label_eval;

/* The loss at (R, T) and its Newton system in (rotation x rho about cbar,
 * translation). Each centre's nearest reference vertex: exact from the grid
 * when `exact`, else by walking over the mesh from its last one (the poses
 * of successive steps are micrometres apart); near[q] keeps it (SIZE_MAX:
 * none within reach). */
static void evaluate(const boundary *b, const icp_target *ref, mat3 R, vec3 T, vec3 cbar, double rho, double tau,
                     double cut, double reach, int exact, size_t *near, label_eval *e)
{
    memset(e, 0, sizeof *e);
    const double capped = softplus_tau(cut, tau);
    for (size_t q = 0; q < b->n; q++) {
        vec3 x = vec3_add(mat3_apply(R, vec3_make(b->c[3 * q], b->c[3 * q + 1], b->c[3 * q + 2])), T);
        double xa[3] = {x.x, x.y, x.z}, d2;
        size_t j;
        if (exact) {
            j = near[q] = sgrid_nearest_point(&ref->grid, xa, reach, &d2);
        } else if (near[q] != SIZE_MAX) {
            j = near[q] = icp_target_walk(ref, xa, near[q], &d2);
            if (d2 > reach * reach)
                continue;
        } else
            continue;
        if (j == SIZE_MAX)
            continue;
        const double *p = ref->v + 3 * j, *n = ref->n + 3 * j;
        double s = (x.x - p[0]) * n[0] + (x.y - p[1]) * n[1] + (x.z - p[2]) * n[2];
        double m = -b->y[q] * s;        /* > 0: on the wrong side */
        e->used++;
        e->wrong += m > 0;
        double w = b->w[q];
        if (m > cut) {
            e->outliers++;
            e->loss += w * capped;
            continue;
        }
        e->loss += w * softplus_tau(m, tau);
        double sig = 1.0 / (1.0 + exp(-m / tau));
        double ds = -b->y[q] * w * sig, h = w * sig * (1.0 - sig) / tau;
        double rx = x.x - cbar.x, ry = x.y - cbar.y, rz = x.z - cbar.z;
        double J[6] = {(ry * n[2] - rz * n[1]) / rho, (rz * n[0] - rx * n[2]) / rho, (rx * n[1] - ry * n[0]) / rho,
                       n[0], n[1], n[2]};
        for (int a = 0; a < 6; a++) {
            e->g[a] += ds * J[a];
            for (int c = 0; c <= a; c++)
                e->H[a][c] += h * J[a] * J[c];
        }
    }
    for (int a = 0; a < 6; a++)
        for (int c = a + 1; c < 6; c++)
            e->H[a][c] = e->H[c][a];
}

/* One scale of the refinement: an exact evaluation, then Newton steps
 * (limited to step_max, halved while the loss rises) until a step is below
 * 1e-9 or max_steps are spent. */
typedef struct {
    const boundary *b;
    const icp_target *ref;
    size_t *near;
    double rho, cut, reach, step_max;
    int max_steps;
} label_stage;

static sd_status stage_run(const label_stage *sg, double tau, mat3 *R, vec3 *T, label_eval *e, int *steps,
                           int *converged, int label, sd_error *err)
{
    const boundary *b = sg->b;
    vec3 cbar = vec3_add(mat3_apply(*R, b->centroid), *T);
    evaluate(b, sg->ref, *R, *T, cbar, sg->rho, tau, sg->cut, sg->reach, 1, sg->near, e);
    *converged = 0;
    for (int k = 0; k < sg->max_steps; k++) {
        if (e->used < MIN_VOXELS)
            return sd_fail(err, SD_EDATA, "label refinement: %zu boundary voxels of label %d near the reference "
                           "surface (need %d)", e->used, label, MIN_VOXELS);
        double A[6][6], mg[6], x[6];
        memcpy(A, e->H, sizeof A);
        for (int a = 0; a < 6; a++)
            mg[a] = -e->g[a];
        if (!icp_solve6(A, mg, x))
            return sd_fail(err, SD_EDATA, "label refinement: singular Newton system (%zu voxels)", e->used);
        double move = sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2]) + sqrt(x[3] * x[3] + x[4] * x[4] + x[5] * x[5]);
        double scale = move > sg->step_max ? sg->step_max / move : 1.0, taken = 0;
        for (int half = 0; half < 8 && !taken; half++) {
            vec3 w = vec3_make(scale * x[0] / sg->rho, scale * x[1] / sg->rho, scale * x[2] / sg->rho);
            vec3 v = vec3_make(scale * x[3], scale * x[4], scale * x[5]);
            mat3 dR = rot_exp(w);
            mat3 Rn = mat3_orthonormalize(mat3_mul(dR, *R));
            vec3 Tn = vec3_add(vec3_add(mat3_apply(dR, vec3_sub(*T, cbar)), cbar), v);
            vec3 cn = vec3_add(mat3_apply(Rn, b->centroid), Tn);
            label_eval en;
            evaluate(b, sg->ref, Rn, Tn, cn, sg->rho, tau, sg->cut, sg->reach, 0, sg->near, &en);
            if (en.loss <= e->loss * (1 + 1e-12) || scale * move < 1e-9) {
                *R = Rn;
                *T = Tn;
                cbar = cn;
                *e = en;
                taken = scale * move;
            } else
                scale *= 0.5;
        }
        ++*steps;
        if (!(taken >= 1e-9)) {
            *converged = 1;
            break;
        }
    }
    return SD_OK;
}

sd_status label_fit_refine(const volume *labels, int label, const icp_target *ref, xform start,
                           const label_fit_params *p, label_fit_result *out, sd_error *err)
{
    memset(out, 0, sizeof *out);
    out->pose = start;
    if (labels->type != VOLUME_LABEL)
        return sd_fail(err, SD_EDATA, "label refinement: the volume holds no labels");
    boundary b;
    sd_status st = boundary_collect(labels, label, p->border, &b, err);
    if (st)
        return st;
    out->boundary_voxels = b.n;
    double h = fmin(labels->voxel[0], fmin(labels->voxel[1], labels->voxel[2]));
    double cut = p->cut * h, step_max = 0.1 * h;
    out->cut_mm = cut;
    mat3 R = xform_rot(start);
    vec3 T = xform_trans(start);
    /* the lever of the rotation: RMS radius of the centres about their centroid */
    double r2 = 0;
    for (size_t q = 0; q < b.n; q++) {
        vec3 d = vec3_sub(vec3_make(b.c[3 * q], b.c[3 * q + 1], b.c[3 * q + 2]), b.centroid);
        r2 += vec3_dot(d, d);
    }
    double rho = b.n ? sqrt(r2 / (double)b.n) : 1.0;
    if (!(rho > 0))
        rho = 1.0;
    size_t *near = malloc((b.n ? b.n : 1) * sizeof *near);
    if (!near) {
        free(b.c);
        free(b.y);
        free(b.w);
        return sd_fail(err, SD_EFAIL, "label refinement: out of memory");
    }
    label_stage sg = {&b, ref, near, rho, cut, p->reach, step_max, p->max_steps};
    label_eval e;
    int converged = 0;
    for (double tau = p->tau_start * h;; tau *= 0.5) {
        int last = tau <= p->tau_end * h * (1 + 1e-9);
        out->tau_mm = tau;
        if ((st = stage_run(&sg, tau, &R, &T, &e, &out->steps, &converged, label, err)) || last)
            break;
    }
    /* the walks found local nearest vertices: the last scale again from
     * exact ones, until a stage needs no step */
    for (int k = 0; k < 3 && !st; k++) {
        int before = out->steps;
        st = stage_run(&sg, out->tau_mm, &R, &T, &e, &out->steps, &converged, label, err);
        if (out->steps - before <= 1)
            break;
    }
    free(near);
    free(b.c);
    free(b.y);
    free(b.w);
    if (st)
        return st;
    out->pose = xform_make(R, T);
    out->used = e.used;
    out->wrong_side = e.wrong;
    out->outliers = e.outliers;
    out->converged = converged;
    out->moved_deg = deg_from_rad(rot_angdist(R, xform_rot(start)));
    vec3 c0 = vec3_add(mat3_apply(xform_rot(start), b.centroid), xform_trans(start));
    out->moved_mm = vec3_dist(vec3_add(mat3_apply(R, b.centroid), T), c0);
    return SD_OK;
}
