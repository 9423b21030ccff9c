#include "frame.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "jsonio.h"
#include "patch_mirror.h"

void frame_defaults(frame_params *p)
{
    memset(p, 0, sizeof *p);
    artic_defaults(&p->select);
    parab_defaults(&p->parab);
    p->radius = FRAME_RADIUS_CIRCLE;
    p->pca = PCA_SURFACE;
    p->ambiguity = 0.05;
    p->min_vertices = 100;
    p->restart_check = 1;
    p->complete = 0;
    p->complete_bin = 0.5;
    p->complete_tol = 0.5;
}

void frame_result_free(frame_result *r)
{
    if (!r)
        return;
    artic_free(&r->tz.patch);
    artic_free(&r->tz.completed);
    parab_free(&r->tz.fit);
}

xform bone_frame_matrix(const bone_frame *f)
{
    return xform_make(mat3_from_cols(f->x, f->y, f->z), f->origin);
}

static void tz_warn(tz_frame *t, int ambiguous, const char *fmt, ...) SD_PRINTF(3, 4);
static void tz_warn(tz_frame *t, int ambiguous, const char *fmt, ...)
{
    if (ambiguous)
        t->ambiguous = 1;
    if (t->nwarn >= FRAME_MAX_WARN)
        return;
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(t->warn[t->nwarn++], sizeof t->warn[0], fmt, ap);
    va_end(ap);
}

/* The fit again on V_S completed mirror-symmetric (patch_mirror.h),
 * from the fit on V_S. The convex circle is still fitted to V_S itself,
 * in the new frame: the completion adds the far rim of the concave
 * valley, where the bone rounds off and its convex profile is no longer
 * the joint's (on the phantom the circle fitted to the completed patch
 * is 0.15 mm small). */
static sd_status tz_complete(const mesh *tz, const frame_params *p, tz_frame *t, sd_error *err)
{
    uint32_t *idx;
    size_t n;
    sd_status s = patch_mirror_complete(tz, &t->patch, &t->fit, p->complete_bin, p->complete_tol, &idx, &n, err);
    if (s)
        return s;
    artic_params ap;
    artic_defaults(&ap);
    ap.mode = ARTIC_VERTICES;
    ap.vertices = idx;
    ap.nvertices = n;
    s = artic_select(tz, NULL, &ap, &t->completed, err);
    free(idx);
    if (s)
        return s;
    vec3 o = t->fit.origin;
    mat3 a = mat3_from_rows(t->fit.x, t->fit.y, t->fit.z);
    parab_fit g;
    if ((s = parab_fit_patch(&t->completed, &p->parab, &o, &a, &g, err)))
        return s;
    parab_free(&t->fit);
    t->fit = g;
    return SD_OK;
}

/* SPEC §4 TZ steps 1-4. */
static sd_status tz_compute(const mesh *tz, const mesh *mc1, vec3 palmar, const frame_params *p, tz_frame *t,
                            sd_error *err)
{
    sd_status s = artic_select(tz, mc1, &p->select, &t->patch, err);
    if (s)
        return s;
    if (t->patch.n < p->min_vertices)
        tz_warn(t, 1, "only %lu articular vertices (fewer than %lu): the paraboloid frame rests on a small patch",
                (unsigned long)t->patch.n, (unsigned long)p->min_vertices);
    if ((s = parab_fit_patch(&t->patch, &p->parab, NULL, NULL, &t->fit, err)))
        return s;
    const artic_patch *fitted = &t->patch;
    if (p->complete) {
        if ((s = tz_complete(tz, p, t, err)))
            return s;
        fitted = &t->completed;
    }
    parab_fit *f = &t->fit;
    if (f->window_note[0])
        tz_warn(t, 0, "%s", f->window_note);
    if (!f->converged)
        tz_warn(t, 1, "the axis search of the paraboloid stopped at its bound (%.3g rad from its start)",
                p->parab.max_tilt);
    if (f->vertex_inside_mm < 0.0)
        tz_warn(t, 1, "the paraboloid's vertex lies %.3g mm outside the articular patch: the frame extrapolates the fit",
                -f->vertex_inside_mm);
    if (f->degenerate)
        tz_warn(t, 1, "a principal coefficient of the quadric is nearly 0 (p_a = %.4g, p_c = %.4g 1/mm): the vertex is "
                      "not determined along that direction",
                f->q[0], f->q[2]);
    if (f->axis_sd_deg > 5.0)
        tz_warn(t, 1, "the axis z_P is poorly determined by the patch's shape (sd about %.3g deg if the residuals were "
                      "independent noise)",
                f->axis_sd_deg);
    /* step 3: saddle? */
    t->saddle = f->saddle;
    if (!f->saddle) {
        if (f->q[0] < 0.0 && f->q[2] < 0.0)
            snprintf(t->saddle_why, sizeof t->saddle_why,
                     "p_a = %.5g and p_c = %.5g 1/mm are both negative: the patch is convex in both directions (a dome, "
                     "p_a*p_c >= 0)",
                     f->q[0], f->q[2]);
        else if (f->q[0] > 0.0 && f->q[2] > 0.0)
            snprintf(t->saddle_why, sizeof t->saddle_why,
                     "p_a = %.5g and p_c = %.5g 1/mm are both positive: the patch is concave in both directions (a cup, "
                     "p_a*p_c >= 0)",
                     f->q[0], f->q[2]);
        else
            snprintf(t->saddle_why, sizeof t->saddle_why,
                     "p_a = %.5g, p_c = %.5g 1/mm: one principal direction is flat (p_a*p_c = 0)", f->q[0], f->q[2]);
        tz_warn(t, 1, "not a saddle: %s", t->saddle_why);
        if (fabs(f->q[0] - f->q[2]) < p->ambiguity * fmax(fabs(f->q[0]), fabs(f->q[2])))
            tz_warn(t, 1, "p_a and p_c are within %.3g %% of each other: the principal directions x_P, y_P are not "
                          "determined (a near-spherical patch)",
                    100.0 * p->ambiguity);
    }
    /* the convex circle: eq. 3.32, or fitted */
    t->r_paraboloid = f->r;
    t->r_circle = NAN;
    t->circle_centre = vec3_make(NAN, NAN, NAN);
    int use_circle = p->radius == FRAME_RADIUS_CIRCLE;
    if (f->q[0] < 0.0) {
        sd_error e2;
        double rc;
        vec3 cc;
        if (!parab_circle(&t->patch, f, &rc, &cc, &e2)) {
            t->r_circle = rc;
            t->circle_centre = cc;
        } else if (use_circle) {
            tz_warn(t, 1, "no convex circle (%s): r and the origin from eq. 3.32 instead", e2.msg);
            use_circle = 0;
        }
    } else if (use_circle) {
        tz_warn(t, 1, "the articular patch is convex in no direction: r and the origin from eq. 3.32 instead");
        use_circle = 0;
    }
    /* step 4 */
    vec3 origin;
    if (use_circle) {
        t->r = t->r_circle;
        origin = t->circle_centre;
    } else {
        t->r = t->r_paraboloid;
        origin = vec3_axpy(-t->r, f->z, f->origin);
    }
    t->radius_used = use_circle ? FRAME_RADIUS_CIRCLE : FRAME_RADIUS_PARABOLOID;
    vec3 x = f->x, y = f->z;
    if (vec3_dot(x, palmar) < 0.0)
        x = vec3_scale(x, -1.0);
    vec3 z = vec3_cross(x, y);
    t->f.origin = origin;
    t->f.x = x;
    t->f.y = y;
    t->f.z = z;
    if (fabs(vec3_dot(x, palmar)) < 0.1)
        tz_warn(t, 1, "x_TZ is nearly perpendicular to the palmar helper p (cos = %.3f): its sign is uncertain",
                vec3_dot(x, palmar));
    /* convergence check: the same search from a perturbed start */
    t->restart_move_mm = NAN;
    t->restart_turn_rad = NAN;
    if (p->restart_check) {
        mat3 a = mat3_from_rows(f->x, f->y, f->z);
        mat3 turn = mat3_axis_angle(vec3_make(0.6, -0.8, 0.3), rad_from_deg(3.0));
        mat3 a2 = mat3_mul(turn, a);
        vec3 o2 = vec3_axpy(0.2, f->z, vec3_axpy(-0.5, f->y, vec3_axpy(0.7, f->x, f->origin)));
        parab_fit g;
        sd_error e2;
        if (parab_fit_patch(fitted, &p->parab, &o2, &a2, &g, &e2)) {
            tz_warn(t, 1, "the search from a perturbed start failed: %s", e2.msg);
        } else {
            t->restart_move_mm = vec3_dist(g.origin, f->origin);
            t->restart_turn_rad = rot_angdist(mat3_from_cols(g.x, g.y, g.z), mat3_from_cols(f->x, f->y, f->z));
            if (t->restart_move_mm > 1e-6 || t->restart_turn_rad > 1e-6)
                tz_warn(t, 1,
                        "from a start 0.9 mm and 3 deg away the paraboloid search ends %.3g mm and %.3g deg from this "
                        "result: the fixed point is not unique to 1e-6",
                        t->restart_move_mm, deg_from_rad(t->restart_turn_rad));
            parab_free(&g);
        }
    }
    return SD_OK;
}

sd_status frame_compute(const mesh *tz, const mesh *mc1, const mesh *mc2, const mesh *mc3, const frame_params *p,
                        frame_result *out, sd_error *err)
{
    memset(out, 0, sizeof *out);
    out->failed_bone = -1;
    const mesh *bones[4] = {tz, mc1, mc2, mc3};
    static const char *names[4] = {"TZ", "MC1", "MC2", "MC3"};
    for (int b = 0; b < 4; b++) {
        if (bones[b]->nv < 4) {
            out->failed_bone = b;
            return sd_fail(err, SD_EDATA, "%s: %lu vertices; not a bone surface", names[b], (unsigned long)bones[b]->nv);
        }
        out->centroid[b] = pca_centroid(bones[b], p->pca);
    }
    /* anatomical helpers (SPEC §4) */
    vec3 dd = vec3_sub(out->centroid[1], out->centroid[0]), uu = vec3_sub(out->centroid[2], out->centroid[1]);
    if (vec3_norm(dd) < 1e-9 || vec3_norm(uu) < 1e-9)
        return sd_fail(err, SD_EDATA, "the bone centroids coincide (TZ-MC1 %.3g mm, MC1-MC2 %.3g mm)", vec3_norm(dd),
                       vec3_norm(uu));
    out->d = vec3_unit(dd);
    out->u = vec3_unit(uu);
    vec3 pp = vec3_cross(out->d, out->u);
    if (vec3_norm(pp) < 1e-3)
        return sd_fail(err, SD_EDATA, "the distal (TZ->MC1) and ulnar (MC1->MC2) directions are parallel; no palmar axis");
    out->p = vec3_unit(pp);

    sd_status s = tz_compute(tz, mc1, out->p, p, &out->tz, err);
    if (s) {
        out->failed_bone = 0;
        frame_result_free(out);
        return s;
    }
    for (int b = 1; b < 4; b++) {
        vec3 ref = b == 1 ? out->tz.f.x : out->p;
        if ((s = pca_frame_compute(bones[b], p->pca, out->centroid[0], ref, p->ambiguity, &out->mc[b - 1], err))) {
            char msg[sizeof err->msg];
            snprintf(msg, sizeof msg, "%s: %.1000s", names[b], err->msg);
            sd_fail(err, s, "%s", msg);
            out->failed_bone = b;
            frame_result_free(out);
            return s;
        }
    }
    return SD_OK;
}

/* ------------------------------------------------------------------ JSON */

static json_t *vec_json(vec3 v)
{
    double a[3] = {v.x, v.y, v.z};
    return jsonio_from_vector(a, 3);
}

static json_t *num(double v)
{
    return isfinite(v) ? json_real(v) : json_null();
}

static json_t *frame_json(const bone_frame *f)
{
    json_t *o = json_object();
    json_object_set_new(o, "origin", vec_json(f->origin));
    json_t *ax = json_array();
    json_array_append_new(ax, vec_json(f->x));
    json_array_append_new(ax, vec_json(f->y));
    json_array_append_new(ax, vec_json(f->z));
    json_object_set_new(o, "axes", ax);
    xform m = bone_frame_matrix(f);
    double a[16];
    xform_to_array(m, a);
    json_object_set_new(o, "matrix", jsonio_from_matrix4(a));
    euler_xyz e = euler_from_mat3(xform_rot(m));
    json_t *eu = json_object();
    json_object_set_new(eu, "alpha", json_real(deg_from_rad(e.alpha)));
    json_object_set_new(eu, "beta", json_real(deg_from_rad(e.beta)));
    json_object_set_new(eu, "gamma", json_real(deg_from_rad(e.gamma)));
    json_object_set_new(o, "euler_deg", eu);
    json_object_set_new(o, "det", json_real(mat3_det(xform_rot(m))));
    return o;
}

json_t *frame_result_json(const frame_result *r, const frame_params *p)
{
    json_t *root = json_object();
    json_object_set_new(root, "coordinates",
                        json_string("reference-image mm; matrix: 4x4 row-major frame -> reference mm (columns x, y, z "
                                    "axes, origin); axes: rows x, y, z; euler_deg: R = Rx(alpha) Ry(beta) Rz(gamma) "
                                    "of the matrix's rotation (thesis eq. 3.36), for display"));
    json_t *an = json_object();
    static const char *cn[4] = {"TZ", "MC1", "MC2", "MC3"};
    json_t *cent = json_object();
    for (int b = 0; b < 4; b++)
        json_object_set_new(cent, cn[b], vec_json(r->centroid[b]));
    json_object_set_new(an, "centroids", cent);
    json_object_set_new(an, "distal", vec_json(r->d));
    json_object_set_new(an, "ulnar", vec_json(r->u));
    json_object_set_new(an, "palmar", vec_json(r->p));
    json_object_set_new(root, "anatomical", an);

    /* TZ */
    const tz_frame *t = &r->tz;
    const parab_fit *f = &t->fit;
    json_t *tz = frame_json(&t->f);
    json_object_set_new(tz, "method", json_string("paraboloid"));
    json_object_set_new(tz, "radius_method",
                        json_string(t->radius_used == FRAME_RADIUS_CIRCLE ? "circle" : "paraboloid"));
    json_object_set_new(tz, "r", num(t->r));
    json_object_set_new(tz, "r_paraboloid", num(t->r_paraboloid));
    json_object_set_new(tz, "r_circle", num(t->r_circle));
    json_object_set_new(tz, "saddle", json_boolean(t->saddle));
    if (!t->saddle)
        json_object_set_new(tz, "saddle_why", json_string(t->saddle_why));
    json_t *pa = json_object();
    json_object_set_new(pa, "origin", vec_json(f->origin));
    json_t *pax = json_array();
    json_array_append_new(pax, vec_json(f->x));
    json_array_append_new(pax, vec_json(f->y));
    json_array_append_new(pax, vec_json(f->z));
    json_object_set_new(pa, "axes", pax);
    static const char *qn[6] = {"p_a", "p_b", "p_c", "p_d", "p_e", "p_f"};
    json_t *co = json_object();
    for (int k = 0; k < 6; k++)
        json_object_set_new(co, qn[k], json_real(f->q[k]));
    json_object_set_new(pa, "coefficients", co);
    json_object_set_new(pa, "terms", json_string(f->quartic ? "quartic" : "quadric"));
    static const char *q4n[5] = {"x4", "x3y", "x2y2", "xy3", "y4"};
    json_t *c4 = json_object();
    for (int k = 0; k < 5; k++)
        json_object_set_new(c4, q4n[k], json_real(f->q4[k]));
    json_object_set_new(pa, "quartic_coefficients", c4);
    json_object_set_new(pa, "rms_mm", num(f->rms));
    json_object_set_new(pa, "vertex_inside_patch_mm", num(f->vertex_inside_mm));
    json_object_set_new(pa, "circle_centre", isfinite(t->circle_centre.x) ? vec_json(t->circle_centre) : json_null());
    json_object_set_new(tz, "paraboloid", pa);
    json_t *se = json_object();
    static const char *modes[3] = {"distance", "sphere", "vertices"};
    json_object_set_new(se, "mode", json_string(modes[p->select.mode]));
    json_object_set_new(se, "vertices", json_integer((json_int_t)t->patch.n));
    json_object_set_new(se, "faces", json_integer((json_int_t)t->patch.nf));
    json_object_set_new(se, "area_mm2", json_real(t->patch.area));
    json_object_set_new(se, "candidates", json_integer((json_int_t)t->patch.candidates));
    json_object_set_new(se, "components", json_integer((json_int_t)t->patch.components));
    json_object_set_new(se, "boundary_loops", json_integer((json_int_t)t->patch.loops));
    json_object_set_new(se, "min_distance_mm", num(t->patch.min_distance));
    json_object_set_new(se, "select_distance_mm", num(t->patch.distance_used));
    if (p->select.mode == ARTIC_SPHERE)
        json_object_set_new(se, "sphere", jsonio_from_vector(p->select.sphere, 4));
    json_t *cp = json_object();
    json_object_set_new(cp, "mirror_concave", json_boolean(p->complete));
    if (p->complete) {
        json_object_set_new(cp, "vertices", json_integer((json_int_t)t->completed.n));
        json_object_set_new(cp, "faces", json_integer((json_int_t)t->completed.nf));
        json_object_set_new(cp, "area_mm2", json_real(t->completed.area));
        json_object_set_new(cp, "bin_mm", json_real(p->complete_bin));
        json_object_set_new(cp, "tolerance_mm", json_real(p->complete_tol));
    }
    json_object_set_new(se, "completion", cp);
    json_object_set_new(se, "window", json_boolean(p->parab.window));
    json_object_set_new(se, "window_used", json_boolean(f->window_used));
    json_object_set_new(se, "window_taper_mm", json_real(p->parab.taper));
    json_object_set_new(se, "weighted_vertices", json_integer((json_int_t)f->nweighted));
    json_object_set_new(se, "weight_sum", json_real(f->wsum));
    json_object_set_new(tz, "selection", se);
    json_t *cv = json_object();
    json_object_set_new(cv, "converged", json_boolean(f->converged));
    json_object_set_new(cv, "window_iterations", json_integer(f->iterations));
    json_object_set_new(cv, "last_move_mm", json_real(f->last_move_mm));
    json_object_set_new(cv, "last_turn_rad", json_real(f->last_turn_rad));
    json_object_set_new(cv, "coefficient_residual_mm", json_real(f->coef_residual));
    json_object_set_new(cv, "newton_step_rad", num(f->newton_step_rad));
    json_object_set_new(cv, "gradient_mm2_per_rad", json_real(f->grad));
    json_object_set_new(cv, "hessian_mm2_per_rad2", jsonio_from_vector(f->hess, 2));
    json_object_set_new(cv, "axis_sd_deg_if_noise", num(f->axis_sd_deg));
    json_object_set_new(cv, "restart_move_mm", num(t->restart_move_mm));
    json_object_set_new(cv, "restart_turn_rad", num(t->restart_turn_rad));
    json_object_set_new(cv, "evaluations", json_integer(f->evaluations));
    json_object_set_new(cv, "nlopt_algorithm", json_string("LN_BOBYQA"));
    json_object_set_new(cv, "nlopt_result", json_integer(f->nlopt_code));
    json_object_set_new(tz, "convergence", cv);
    json_object_set_new(tz, "ambiguous", json_boolean(t->ambiguous));
    json_t *wa = json_array();
    char why[FRAME_MAX_WARN * 330] = "";
    size_t wl = 0;
    for (int k = 0; k < t->nwarn; k++) {
        json_array_append_new(wa, json_string(t->warn[k]));
        if (wl < sizeof why)
            wl += (size_t)snprintf(why + wl, sizeof why - wl, "%s%s", k ? "; " : "", t->warn[k]);
    }
    if (t->ambiguous)
        json_object_set_new(tz, "why", json_string(why));
    json_object_set_new(tz, "warnings", wa);
    json_object_set_new(root, "TZ", tz);

    static const char *mn[3] = {"MC1", "MC2", "MC3"};
    for (int b = 0; b < 3; b++) {
        const pca_frame *m = &r->mc[b];
        bone_frame bf = {m->origin, m->x, m->y, m->z};
        json_t *o = frame_json(&bf);
        json_object_set_new(o, "method", json_string(p->pca == PCA_VERTICES ? "pca-vertices" : "pca-surface"));
        json_object_set_new(o, "eigenvalues_mm2", jsonio_from_vector(m->eig, 3));
        json_object_set_new(o, "length_mm", json_real(m->length));
        json_object_set_new(o, "vertices", json_integer((json_int_t)m->n));
        json_object_set_new(o, "x_sign_reference", json_string(b == 0 ? "x_TZ" : "palmar"));
        json_object_set_new(o, "ambiguous", json_boolean(m->ambiguous));
        if (m->ambiguous)
            json_object_set_new(o, "why", json_string(m->why));
        json_t *w = json_array();
        if (m->ambiguous)
            json_array_append_new(w, json_string(m->why));
        json_object_set_new(o, "warnings", w);
        json_object_set_new(root, mn[b], o);
    }
    return root;
}
