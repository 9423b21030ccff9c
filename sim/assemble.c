#include "assemble.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "contact_io.h"
#include "jsonio.h"
#include "spatial_grid.h"
#include "surf_io.h"

#ifndef SADDLE_VERSION
#define SADDLE_VERSION "0"
#endif

static const double ASM_PI = 3.14159265358979323846;

const char *const assemble_bone_names[ASM_BONES] = {"tz", "mc1", "mc2", "mc3"};
const char *const assemble_surface_names[ASSEMBLE_SURFACES] = {"tz.ply", "mc1.ply", "mc2.ply", "mc3.ply",
                                                               "tz-cartilage.ply", "mc1-cartilage.ply"};
static const char *const frame_keys[ASM_BONES] = {"TZ", "MC1", "MC2", "MC3"};

void assemble_cylinder(double rho, double d, double h, double *mass, vec3 *inertia)
{
    double r = d / 2;
    *mass = rho * 1e-12 * ASM_PI * r * r * h;             /* kg/m^3 -> t/mm^3 */
    double axial = *mass * r * r / 2;                   /* eq. 3.66 corrected: about the long axis y */
    double across = *mass * (3 * r * r + h * h) / 12;   /* about x and z */
    *inertia = vec3_make(across, axial, across);
}

/* A rigid 4x4 "matrix" of obj; where names the file (and entry). */
static sd_status read_rigid(const json_t *obj, const char *where, xform *out, sd_error *err)
{
    double a[16];
    sd_status s = jsonio_matrix4(obj, "matrix", a, where, err);
    if (s)
        return s;
    *out = xform_from_array(a);
    double e = xform_rigid_error(*out);
    if (!(e <= ASSEMBLE_RIGID_TOL))
        return sd_fail(err, SD_EDATA, "%s: matrix is not a rigid motion (deviation %.3g from a rotation with last "
                       "row 0 0 0 1, tolerance %g)", where, e, ASSEMBLE_RIGID_TOL);
    if (vec3_norm(xform_trans(*out)) > CONTACT_MAX_EXTENT_MM)
        return sd_fail(err, SD_EDATA, "%s: translation %.6g mm, over 1 m: not in millimetres", where,
                       vec3_norm(xform_trans(*out)));
    return SD_OK;
}

sd_status assemble_read_frames(const char *path, xform frame[ASM_BONES], sd_error *err)
{
    json_t *root = NULL;
    sd_status s = jsonio_read(path, &root, err);
    for (int b = 0; b < ASM_BONES && !s; b++) {
        const json_t *o = json_object_get(root, frame_keys[b]);
        char where[4200];
        snprintf(where, sizeof where, "%s: %s", path, frame_keys[b]);
        if (!json_is_object(o))
            s = sd_fail(err, SD_EDATA, "%s: missing \"%s\" (the %s frame)", path, frame_keys[b], frame_keys[b]);
        else
            s = read_rigid(o, where, &frame[b], err);
    }
    if (root)
        json_decref(root);
    return s;
}

sd_status assemble_read_tz_radius(const char *path, double *r, sd_error *err)
{
    json_t *root = NULL;
    sd_status s = jsonio_read(path, &root, err);
    if (s)
        return s;
    const json_t *v = json_object_get(json_object_get(root, "TZ"), "r");
    if (!json_is_number(v) || !(json_number_value(v) > 0) || !isfinite(json_number_value(v)))
        s = sd_fail(err, SD_EDATA, "%s: TZ: no positive radius \"r\" (the TZ attachment shift \"apex\" needs it)",
                    path);
    else
        *r = json_number_value(v);
    json_decref(root);
    return s;
}

sd_status assemble_read_pose(const char *path, xform *pose, sd_error *err)
{
    json_t *root;
    sd_status s = jsonio_read(path, &root, err);
    if (s)
        return s;
    s = read_rigid(root, path, pose, err);
    json_decref(root);
    return s;
}

sd_status assemble_read_surface(const char *path, xform to_body, mesh *out, sd_error *err)
{
    memset(out, 0, sizeof *out);
    sd_status s = surf_read_mesh(path, out, err);
    if (s)
        return s;
    double lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY}, ext = 0;
    for (size_t i = 0; i < out->nv; i++)
        for (int k = 0; k < 3; k++) {
            lo[k] = fmin(lo[k], out->v[3 * i + k]);
            hi[k] = fmax(hi[k], out->v[3 * i + k]);
        }
    for (int k = 0; k < 3; k++)
        ext = fmax(ext, hi[k] - lo[k]);
    if (ext > CONTACT_MAX_EXTENT_MM)
        s = sd_fail(err, SD_EDATA, "%s: bounding box %.6g mm across, over 1 m: coordinates are not in millimetres",
                    path, ext);
    double a[16];
    xform_to_array(to_body, a);
    if (!s && (s = mesh_transform(out, a, err)))
        surf_error_prefix(err, path);
    if (s)
        mesh_free(out);
    return s;
}

/* One {value, unit} entry of a constants section. */
#define CONST(sec, key, unit, dst) constants_value(constants, sec, key, unit, dst, in->constants, err)

static sd_status load_constants(const assemble_inputs *in, const assemble_options *opt, assemble_model *m,
                                sd_error *err)
{
    json_t *constants = NULL;
    double g;
    integrator_params *ig = &m->integrator;
    sd_status s = constants_read(in->constants, &constants, err);
    if (!s)
        s = contact_params_load(constants, in->constants, &m->contact, err);
    double partial = 0;                 /* optional: the partial-element quadrature (contact.h) */
    if (!s && json_object_get(json_object_get(constants, "contact"), "partial_elements") &&
        !(s = CONST("contact", "partial_elements", "1", &partial)) && partial != 0 && partial != 1)
        s = sd_fail(err, SD_EDATA, "%s: contact: partial_elements must be 0 or 1", in->constants);
    m->contact.partial_elements = partial == 1;
    if (!s)
        s = ligament_params_load(constants, in->constants, &m->ligament, err);
    if (!s)
        s = muscle_params_load(constants, in->constants, &m->muscle, err);
    if (!s && !((s = CONST("body", "mc1_density", "kg/m^3", &m->cylinder[0])) ||
                (s = CONST("body", "mc1_cylinder_diameter", "mm", &m->cylinder[1])) ||
                (s = CONST("body", "mc1_cylinder_height", "mm", &m->cylinder[2])) ||
                (s = CONST("body", "gravity", "mm/s^2", &g)) || (s = CONST("integrator", "rtol", "1", &ig->rtol)) ||
                (s = CONST("integrator", "atol_length", "mm", &ig->atol_length)) ||
                (s = CONST("integrator", "atol_angle", "rad", &ig->atol_angle)) ||
                (s = CONST("integrator", "initial_step", "s", &ig->initial_step)) ||
                (s = CONST("integrator", "max_step", "s", &ig->max_step)) ||
                (s = CONST("integrator", "output_step", "s", &ig->output_step)))) {
        if (!(m->cylinder[0] > 0 && m->cylinder[1] > 0 && m->cylinder[2] > 0))
            s = sd_fail(err, SD_EDATA, "%s: body: the MC1 cylinder needs a positive density, diameter and height",
                        in->constants);
        else if (!(ig->rtol > 0 && ig->atol_length > 0 && ig->atol_angle > 0 && ig->initial_step > 0 &&
                   ig->max_step >= ig->initial_step &&
                   ig->output_step > 0))
            s = sd_fail(err, SD_EDATA, "%s: integrator: tolerances and steps must be positive, "
                        "max_step >= initial_step", in->constants);
    }
    json_decref(constants);
    if (s)
        return s;
    if (!isnan(opt->gravity))
        g = opt->gravity;
    m->cartilage_thickness = opt->cartilage_thickness;
    assemble_cylinder(m->cylinder[0], m->cylinder[1], m->cylinder[2], &m->body.mass, &m->body.inertia);
    m->body.gravity = vec3_make(0, g == 0 ? 0 : -g, 0); /* along -y of the TZ frame (SPEC §5); no -0 */
    return SD_OK;
}
#undef CONST

/* Nearest point of a surface to q: grid of its triangles built by the
 * caller. */
static double nearest_on(const sgrid *g, const double q[3], double out[3])
{
    double d;
    sgrid_nearest_triangle(g, q, INFINITY, &d, out);
    return d;
}

/* Proximal points (TZ frame) against the nearest of TZ, MC2, MC3, each
 * brought into the TZ frame; distal points (MC1 frame) against MC1; with
 * snap, moved there. */
static sd_status locate_ligaments(assemble_model *m, int snap, sd_error *err)
{
    static const int prox_bones[3] = {ASM_TZ, ASM_MC2, ASM_MC3};
    sgrid g[ASM_BONES];                 /* TZ, MC1 in their frames; MC2, MC3 in the TZ frame */
    mesh in_tz[ASM_BONES];
    memset(g, 0, sizeof g);
    memset(in_tz, 0, sizeof in_tz);
    sd_status s = SD_OK;
    m->snap = calloc(m->n_lig ? m->n_lig : 1, sizeof *m->snap);
    if (!m->snap)
        return sd_fail(err, SD_EFAIL, "out of memory snapping the ligaments");
    for (int b = 0; b < ASM_BONES && !s; b++) {
        const mesh *src = &m->bone[b];
        if (b == ASM_MC2 || b == ASM_MC3) {
            double a[16];
            xform_to_array(xform_mul(xform_inverse(m->frame[ASM_TZ]), m->frame[b]), a);
            if ((s = mesh_copy(src, &in_tz[b], err)) || (s = mesh_transform(&in_tz[b], a, err)))
                break;
            src = &in_tz[b];
        }
        s = sgrid_build_triangles(&g[b], src->v, src->nv, src->f, src->nf, err);
    }
    for (size_t i = 0; i < m->n_lig && !s; i++) {
        ligament_row *L = &m->lig[i];
        assemble_snap *sn = &m->snap[i];
        memcpy(sn->prox_from, L->prox, sizeof L->prox);
        memcpy(sn->dist_from, L->dist, sizeof L->dist);
        sn->prox_moved = INFINITY;
        for (int k = 0; k < 3; k++) {
            double c[3], d = nearest_on(&g[prox_bones[k]], sn->prox_from, c);
            if (d < sn->prox_moved) {
                sn->prox_moved = d;
                sn->prox_bone = prox_bones[k];
                memcpy(sn->prox_to, c, sizeof c);
            }
        }
        sn->dist_moved = nearest_on(&g[ASM_MC1], sn->dist_from, sn->dist_to);
        if (snap) {
            memcpy(L->prox, sn->prox_to, sizeof L->prox);
            memcpy(L->dist, sn->dist_to, sizeof L->dist);
        }
    }
    m->snapped = snap;
    for (int b = 0; b < ASM_BONES; b++) {
        sgrid_free(&g[b]);
        mesh_free(&in_tz[b]);
    }
    return s;
}

/* ------------------------------------------------ MC1 attachment shift */

static double l0_rms(const ligament_row *lig, const double *l0, size_t n, xform pose, double shift, size_t *used)
{
    double ss = 0;
    size_t k = 0;
    for (size_t i = 0; i < n; i++) {
        if (isnan(l0[i]))
            continue;
        vec3 d = xform_point(pose, vec3_make(lig[i].dist[0], lig[i].dist[1] + shift, lig[i].dist[2]));
        double r = vec3_dist(d, vec3_make(lig[i].prox[0], lig[i].prox[1], lig[i].prox[2])) - l0[i];
        ss += r * r;
        k++;
    }
    if (used)
        *used = k;
    return k ? sqrt(ss / (double)k) : NAN;
}

double assemble_fit_mc1_shift(const ligament_row *lig, const double *l0, size_t n, xform pose)
{
    /* a scan, then golden sections about its best point: the sum of squares
     * is smooth but need not be convex over the range */
    const double h = 0.25;
    double best = 0, fbest = l0_rms(lig, l0, n, pose, 0, NULL);
    for (double x = -40; x <= 40 + 1e-9; x += h) {
        double f = l0_rms(lig, l0, n, pose, x, NULL);
        if (f < fbest) {
            fbest = f;
            best = x;
        }
    }
    const double g = 0.5 * (sqrt(5.0) - 1);
    double a = best - h, b = best + h, c = b - g * (b - a), d = a + g * (b - a);
    double fc = l0_rms(lig, l0, n, pose, c, NULL), fd = l0_rms(lig, l0, n, pose, d, NULL);
    for (int it = 0; it < 80 && b - a > 1e-10; it++) {
        if (fc < fd) {
            b = d, d = c, fd = fc;
            c = b - g * (b - a);
            fc = l0_rms(lig, l0, n, pose, c, NULL);
        } else {
            a = c, c = d, fc = fd;
            d = a + g * (b - a);
            fd = l0_rms(lig, l0, n, pose, d, NULL);
        }
    }
    double x = 0.5 * (a + b);
    return l0_rms(lig, l0, n, pose, x, NULL) <= fbest ? x : best;
}

/* Table B.1's rest length of each ligament string (NAN where the table has
 * none). */
static sd_status read_thesis_l0(const char *path, const ligament_row *lig, size_t n, double *l0, sd_error *err)
{
    json_error_t je;
    json_t *root = json_load_file(path, 0, &je);
    if (!root)
        return sd_fail(err, SD_EDATA, "%s: not valid JSON (line %d: %s)", path, je.line, je.text);
    json_t *v = json_object_get(json_object_get(root, "ligament_l0_mm"), "values");
    sd_status s = json_is_object(v) ? SD_OK : sd_fail(err, SD_EDATA, "%s: no object ligament_l0_mm.values", path);
    size_t found = 0;
    for (size_t i = 0; i < n && !s; i++) {
        json_t *x = json_object_get(v, lig[i].name);
        l0[i] = NAN;
        if (!x)
            continue;
        if (!json_is_number(x) || !(json_number_value(x) > 0))
            s = sd_fail(err, SD_EDATA, "%s: ligament_l0_mm.values.%s must be a positive length", path, lig[i].name);
        else
            l0[i] = json_number_value(x), found++;
    }
    if (!s && found < 2)
        s = sd_fail(err, SD_EDATA, "%s: ligament_l0_mm.values names %zu of the ligament strings; the fit needs 2",
                    path, found);
    json_decref(root);
    return s;
}

/* ------------------------------------------------ TZ attachment shift */

/* literature.json's tz_joint_level_mm.value: the thesis's apex level, mm */
static sd_status read_tz_level(const char *path, double *level, sd_error *err)
{
    json_error_t je;
    json_t *root = json_load_file(path, 0, &je);
    if (!root)
        return sd_fail(err, SD_EDATA, "%s: not valid JSON (line %d: %s)", path, je.line, je.text);
    const json_t *v = json_object_get(json_object_get(root, "tz_joint_level_mm"), "value");
    sd_status s = SD_OK;
    if (!json_is_number(v) || !(fabs(json_number_value(v)) <= 100))
        s = sd_fail(err, SD_EDATA, "%s: tz_joint_level_mm.value must be a length in [-100, 100] mm", path);
    else
        *level = json_number_value(v);
    json_decref(root);
    return s;
}

static sd_status shift_tz_attachments(assemble_model *m, const assemble_inputs *in, const assemble_options *opt,
                                      sd_error *err)
{
    m->tz_shift = opt->tz_shift;
    m->tz_shift_apex = opt->tz_shift_apex;
    m->tz_r = m->tz_level = NAN;
    if (opt->tz_shift_apex) {
        if (!in->literature)
            return sd_fail(err, SD_EFAIL, "the TZ attachment shift \"apex\" needs the thesis's joint level "
                                          "(literature.json)");
        sd_status s = assemble_read_tz_radius(in->frames, &m->tz_r, err);
        if (!s)
            s = read_tz_level(in->literature, &m->tz_level, err);
        if (s)
            return s;
        m->tz_shift = m->tz_r - m->tz_level;
        if (!(fabs(m->tz_shift) <= 50))
            return sd_fail(err, SD_EDATA, "%s: the TZ attachment shift \"apex\" would move the attachments by %.4g mm "
                                          "(r = %.4g mm against the thesis's %.4g): more than 50 mm; give a shift in mm",
                           in->frames, m->tz_shift, m->tz_r, m->tz_level);
    }
    for (size_t i = 0; i < m->n_lig; i++)
        m->lig[i].prox[1] += m->tz_shift;
    for (size_t i = 0; i < m->n_mus; i++)
        m->mus[i].prox[1] += m->tz_shift;
    return SD_OK;
}

static sd_status shift_mc1_attachments(assemble_model *m, const assemble_inputs *in, const assemble_options *opt,
                                       sd_error *err)
{
    m->mc1_shift = opt->mc1_shift;
    m->mc1_shift_auto = opt->mc1_shift_auto;
    m->l0_rms_before = m->l0_rms_after = NAN;
    m->l0_compared = 0;
    double *l0 = malloc((m->n_lig ? m->n_lig : 1) * sizeof *l0);
    if (!l0)
        return sd_fail(err, SD_EFAIL, "out of memory for the ligament lengths");
    /* the thesis's lengths: needed for "auto", else only compared with in the report */
    sd_error ignored, *e = opt->mc1_shift_auto ? err : &ignored;
    sd_status s = in->literature ? read_thesis_l0(in->literature, m->lig, m->n_lig, l0, e)
                                 : sd_fail(e, SD_EFAIL, "the MC1 attachment shift \"auto\" needs the thesis's "
                                                        "ligament lengths (literature.json)");
    if (!s) {
        if (opt->mc1_shift_auto)
            m->mc1_shift = assemble_fit_mc1_shift(m->lig, l0, m->n_lig, m->reference_pose);
        m->l0_rms_before = l0_rms(m->lig, l0, m->n_lig, m->reference_pose, 0, &m->l0_compared);
        m->l0_rms_after = l0_rms(m->lig, l0, m->n_lig, m->reference_pose, m->mc1_shift, NULL);
    }
    free(l0);
    if (s && opt->mc1_shift_auto)
        return s;
    for (size_t i = 0; i < m->n_lig; i++)
        m->lig[i].dist[1] += m->mc1_shift;
    for (size_t i = 0; i < m->n_mus; i++)
        m->mus[i].dist[1] += m->mc1_shift;
    return SD_OK;
}

sd_status assemble_build(const assemble_inputs *in, const assemble_options *opt, assemble_model *m, sd_error *err)
{
    memset(m, 0, sizeof *m);
    sd_status s = load_constants(in, opt, m, err);
    if (!s)
        s = ligament_table_read(in->ligaments, &m->lig, &m->n_lig, err);
    if (!s)
        s = muscle_table_read(in->muscles, &m->mus, &m->n_mus, err);
    if (!s)
        s = assemble_read_frames(in->frames, m->frame, err);
    for (int b = 0; b < 2 && !s; b++)
        s = assemble_read_pose(in->pose[b], &m->pose[b], err);
    if (!s)
        m->reference_pose = xform_mul(xform_inverse(m->frame[ASM_TZ]), m->frame[ASM_MC1]);
    for (int b = 0; b < 2 && !s; b++)     /* x_B = F_B^-1 P_B x_detail */
        s = assemble_read_surface(in->cartilage[b], xform_mul(xform_inverse(m->frame[b]), m->pose[b]),
                                  &m->cartilage[b], err);
    for (int b = 0; b < ASM_BONES && !s; b++)   /* x_B = F_B^-1 x_ref */
        s = assemble_read_surface(in->bone[b], xform_inverse(m->frame[b]), &m->bone[b], err);
    if (!s)     /* the TZ shift first: the MC1 shift's fit uses the lengths */
        s = shift_tz_attachments(m, in, opt, err);
    if (!s)
        s = shift_mc1_attachments(m, in, opt, err);
    if (!s)
        s = locate_ligaments(m, opt->snap, err);
    if (s)
        assemble_free(m);
    return s;
}

void assemble_free(assemble_model *m)
{
    for (int b = 0; b < 2; b++)
        mesh_free(&m->cartilage[b]);
    for (int b = 0; b < ASM_BONES; b++)
        mesh_free(&m->bone[b]);
    free(m->lig);
    free(m->mus);
    free(m->snap);
    memset(m, 0, sizeof *m);
}

sd_status assemble_reference_contact(const assemble_model *m, contact_result *total, contact_result pass[2],
                                     sd_error *err)
{
    contact_surface *tz = NULL, *mc1 = NULL;
    sd_status s = contact_surface_new(&m->cartilage[ASM_TZ], assemble_surface_names[4], &tz, err);
    if (!s)
        s = contact_surface_new(&m->cartilage[ASM_MC1], assemble_surface_names[5], &mc1, err);
    if (!s) {
        contact_motion mo = {m->reference_pose, vec3_make(0, 0, 0), vec3_make(0, 0, 0)};
        contact_eval(mc1, tz, &m->contact, &mo, NULL, total, pass);
    }
    contact_surface_free(tz);
    contact_surface_free(mc1);
    return s;
}

sd_status assemble_write_surfaces(const assemble_model *m, const char *dir, sd_error *err)
{
    const mesh *ms[ASSEMBLE_SURFACES] = {&m->bone[0], &m->bone[1], &m->bone[2], &m->bone[3], &m->cartilage[0],
                                         &m->cartilage[1]};
    for (int i = 0; i < ASSEMBLE_SURFACES; i++) {
        char path[4096];
        if (snprintf(path, sizeof path, "%s/%s", dir, assemble_surface_names[i]) >= (int)sizeof path)
            return sd_fail(err, SD_EUSAGE, "%s: directory name too long", dir);
        sd_status s = mesh_write(path, ms[i], err);
        if (s)
            return s;
    }
    return SD_OK;
}

/* Relative difference |a - b| / max(1, |b|), recorded in *worst. */
static int differs(double a, double b, double *worst)
{
    double d = fabs(a - b) / fmax(1.0, fabs(b));
    if (!(d <= *worst))
        *worst = isnan(d) ? INFINITY : d;
    return !(d <= 1e-12);
}

static int differs3(const double *a, const double *b, double *worst)
{
    int bad = 0;
    for (int k = 0; k < 3; k++)
        bad |= differs(a[k], b[k], worst);
    return bad;
}

static int differs_vec(vec3 a, vec3 b, double *worst)
{
    double x[3] = {a.x, a.y, a.z}, y[3] = {b.x, b.y, b.z};
    return differs3(x, y, worst);
}

sd_status assemble_verify(const assemble_model *m, const char *model_path, const contact_result *expected,
                          double *deviation, sd_error *err)
{
    model md;
    model_outputs out;
    sd_error e;
    *deviation = 0;
    sd_status s = model_load(model_path, NULL, &md, &e);
    if (s)
        return sd_fail(err, SD_EFAIL, "%s (the model just written does not load back)", e.msg);
    if ((s = model_outputs_new(&md, &out, err))) {
        model_free(&md);
        return s;
    }
    const char *what = NULL;
    double *w = deviation;
    for (int i = 0; i < 3 && !what; i++)
        for (int j = 0; j < 4 && !what; j++)
            if (differs(md.reference_pose.m[i][j], m->reference_pose.m[i][j], w))
                what = "reference_pose";
    if (!what && (differs(md.body.mass, m->body.mass, w) || differs_vec(md.body.inertia, m->body.inertia, w) ||
                  differs_vec(md.body.gravity, m->body.gravity, w)))
        what = "bodies.mc1";
    if (!what && (md.n_lig != m->n_lig || md.n_mus != m->n_mus))
        what = "the number of ligament or muscle strings";
    for (size_t i = 0; i < m->n_lig && !what; i++)
        if (differs3(md.lig[i].prox, m->lig[i].prox, w) || differs3(md.lig[i].dist, m->lig[i].dist, w))
            what = "ligament attachments";
    for (size_t i = 0; i < m->n_mus && !what; i++)
        if (differs3(md.mus[i].prox, m->mus[i].prox, w) || differs3(md.mus[i].dist, m->mus[i].dist, w))
            what = "muscle attachments";
    if (!what) {
        model_state st = {md.reference_pose, vec3_make(0, 0, 0), vec3_make(0, 0, 0)};
        vec3 F, M;
        model_eval(&md, &st, NULL, NULL, &out, &F, &M);
        const contact_result *c = &out.contact;
        if (c->active != expected->active || differs(c->area, expected->area, w) ||
            differs(c->max_pen, expected->max_pen, w) || differs_vec(c->force, expected->force, w) ||
            differs_vec(c->moment, expected->moment, w))
            what = "the contact at the reference pose";
    }
    if (what)
        s = sd_fail(err, SD_EFAIL, "%s: reads back differently from what was assembled: %s (relative difference %.3g)",
                    model_path, what, *deviation);
    model_outputs_free(&out);
    model_free(&md);
    return s;
}

static json_t *matrix_json(xform a)
{
    double v[16];
    xform_to_array(a, v);
    return jsonio_from_matrix4(v);
}

static json_t *vec_json(vec3 a)
{
    double v[3] = {a.x, a.y, a.z};
    return jsonio_from_vector(v, 3);
}

static json_t *body_json(const assemble_model *m, int b)
{
    json_t *o = json_object();
    json_object_set_new(o, "frame", matrix_json(m->frame[b]));
    json_object_set_new(o, "display", json_string(assemble_surface_names[b]));
    if (b == ASM_MC1) {
        json_object_set_new(o, "mass_t", json_real(m->body.mass));
        json_object_set_new(o, "inertia_t_mm2", vec_json(m->body.inertia));
    }
    return o;
}

static json_t *contact_json(const contact_params *p)
{
    static const char *modes[] = {"two-pass", "mc1-master", "tz-master"};
    json_t *o = json_object();
    json_object_set_new(o, "tz_surface", json_string(assemble_surface_names[4]));
    json_object_set_new(o, "mc1_surface", json_string(assemble_surface_names[5]));
    json_object_set_new(o, "law", json_string(p->nonlinear ? "nonlinear" : "linear"));
    json_object_set_new(o, "mode", json_string(modes[p->mode]));
    json_object_set_new(o, "layer_thickness_mm", json_real(p->h));
    json_object_set_new(o, "stiffness_N_mm3", json_real(p->c));
    json_object_set_new(o, "lambda", json_real(p->lambda));
    json_object_set_new(o, "tangent_fraction", json_real(p->tangent_fraction));
    json_object_set_new(o, "damping_N_s_mm3", json_real(p->damping));
    json_object_set_new(o, "friction", json_real(p->mu));
    json_object_set_new(o, "vbar_mm_s", json_real(p->vbar));
    json_object_set_new(o, "search_distance_mm", json_real(p->search_distance));
    json_object_set_new(o, "partial_elements", json_boolean(p->partial_elements));
    json_object_set_new(o, "rim_fade_mm", json_real(p->rim_fade));
    return o;
}

static json_t *ligaments_json(const assemble_model *m)
{
    json_t *o = json_object(), *a = json_array();
    json_object_set_new(o, "stiffness_N_mm2", json_real(m->ligament.stiffness));
    json_object_set_new(o, "mean_csa_mm2", json_real(m->ligament.mean_csa));
    for (size_t i = 0; i < m->n_lig; i++) {
        const ligament_row *L = &m->lig[i];
        json_t *e = json_object();
        json_object_set_new(e, "name", json_string(L->name));
        json_object_set_new(e, "group", json_string(L->group));
        json_object_set_new(e, "strings", json_integer(L->strings));
        json_object_set_new(e, "prox", jsonio_from_vector(L->prox, 3));
        json_object_set_new(e, "dist", jsonio_from_vector(L->dist, 3));
        json_object_set_new(e, "csa_mm2", json_real(L->csa));
        json_array_append_new(a, e);
    }
    json_object_set_new(o, "strings", a);
    return o;
}

static json_t *muscles_json(const assemble_model *m)
{
    const muscle_params *p = &m->muscle;
    json_t *o = json_object(), *a = json_array();
    json_object_set_new(o, "specific_tension_N_mm2", json_real(p->specific_tension));
    json_object_set_new(o, "passive_at_zero_strain", json_real(p->passive_zero));
    json_object_set_new(o, "passive_at_strain_0_3", json_real(p->passive_030));
    json_object_set_new(o, "force_length_centre", json_real(p->fl_centre));
    json_object_set_new(o, "force_length_width", json_real(p->fl_width));
    json_object_set_new(o, "max_strain_rate_1_s", json_real(p->max_strain_rate));
    json_object_set_new(o, "force_velocity", json_boolean(p->force_velocity));
    for (size_t i = 0; i < m->n_mus; i++) {
        const muscle_row *M = &m->mus[i];
        json_t *e = json_object();
        json_object_set_new(e, "name", json_string(M->name));
        json_object_set_new(e, "muscle", json_string(M->muscle));
        json_object_set_new(e, "pair", json_string(M->pair));
        json_object_set_new(e, "prox", jsonio_from_vector(M->prox, 3));
        json_object_set_new(e, "dist", jsonio_from_vector(M->dist, 3));
        json_object_set_new(e, "pcsa_mm2", json_real(M->pcsa));
        json_object_set_new(e, "l0_mm", json_real(M->l0));
        json_object_set_new(e, "ia", json_real(M->ia));
        json_array_append_new(a, e);
    }
    json_object_set_new(o, "strings", a);
    return o;
}

static json_t *integrator_json(const integrator_params *p)
{
    json_t *o = json_object();
    json_object_set_new(o, "rtol", json_real(p->rtol));
    json_object_set_new(o, "atol_mm", json_real(p->atol_length));
    json_object_set_new(o, "atol_rad", json_real(p->atol_angle));
    json_object_set_new(o, "initial_step_s", json_real(p->initial_step));
    json_object_set_new(o, "max_step_s", json_real(p->max_step));
    json_object_set_new(o, "output_step_s", json_real(p->output_step));
    return o;
}

json_t *assemble_model_json(const assemble_model *m, const char *subject)
{
    json_t *o = json_object(), *bodies = json_object();
    json_object_set_new(o, "stage", json_string("saddle-assemble"));
    json_object_set_new(o, "version", json_string(SADDLE_VERSION));
    json_object_set_new(o, "subject", json_string(subject));
    json_object_set_new(o, "units", json_string("mm, N, s, t"));
    for (int b = 0; b < ASM_BONES; b++)
        json_object_set_new(bodies, assemble_bone_names[b], body_json(m, b));
    json_object_set_new(o, "bodies", bodies);
    json_object_set_new(o, "reference_pose", matrix_json(m->reference_pose));
    json_object_set_new(o, "gravity_mm_s2", vec_json(m->body.gravity));
    json_t *contact = contact_json(&m->contact);
    json_object_set_new(contact, "cartilage_thickness_mm", json_real(m->cartilage_thickness));
    json_object_set_new(o, "contact", contact);
    json_object_set_new(o, "ligaments", ligaments_json(m));
    json_object_set_new(o, "muscles", muscles_json(m));
    json_object_set_new(o, "integrator", integrator_json(&m->integrator));
    return o;
}

json_t *assemble_body_json(const assemble_model *m)
{
    json_t *o = json_object();
    json_object_set_new(o, "mc1_density_kg_m3", json_real(m->cylinder[0]));
    json_object_set_new(o, "mc1_cylinder_diameter_mm", json_real(m->cylinder[1]));
    json_object_set_new(o, "mc1_cylinder_height_mm", json_real(m->cylinder[2]));
    json_object_set_new(o, "mass_t", json_real(m->body.mass));
    json_object_set_new(o, "mass_g", json_real(m->body.mass * 1e6));
    json_object_set_new(o, "inertia_t_mm2", vec_json(m->body.inertia));
    json_object_set_new(o, "inertia_kg_mm2", vec_json(vec3_scale(m->body.inertia, 1e3)));
    json_object_set_new(o, "gravity_mm_s2", vec_json(m->body.gravity));
    return o;
}

size_t assemble_attachment_gaps(const assemble_model *m, double limit, double *gap, size_t *which, int *end)
{
    size_t n = 0;
    *gap = 0;
    *which = 0;
    *end = 0;
    for (size_t i = 0; m->snap && i < m->n_lig; i++)
        for (int e = 0; e < 2; e++) {
            double d = e ? m->snap[i].dist_moved : m->snap[i].prox_moved;
            n += d > limit;
            if (d > *gap) {
                *gap = d;
                *which = i;
                *end = e;
            }
        }
    return n;
}

json_t *assemble_snap_json(const assemble_model *m)
{
    if (!m->snap)
        return json_null();
    json_t *a = json_array();
    for (size_t i = 0; i < m->n_lig; i++) {
        const assemble_snap *sn = &m->snap[i];
        json_t *e = json_object();
        json_object_set_new(e, "name", json_string(m->lig[i].name));
        json_object_set_new(e, "prox_bone", json_string(assemble_bone_names[sn->prox_bone]));
        json_object_set_new(e, "prox_from", jsonio_from_vector(sn->prox_from, 3));
        json_object_set_new(e, "prox_to", jsonio_from_vector(sn->prox_to, 3));
        json_object_set_new(e, "prox_moved_mm", json_real(sn->prox_moved));
        json_object_set_new(e, "dist_from", jsonio_from_vector(sn->dist_from, 3));
        json_object_set_new(e, "dist_to", jsonio_from_vector(sn->dist_to, 3));
        json_object_set_new(e, "dist_moved_mm", json_real(sn->dist_moved));
        json_array_append_new(a, e);
    }
    return a;
}

json_t *assemble_tz_shift_json(const assemble_model *m)
{
    json_t *o = json_object();
    json_object_set_new(o, "mode", json_string(m->tz_shift_apex ? "apex" : "given"));
    json_object_set_new(o, "shift_mm", json_real(m->tz_shift));
    json_object_set_new(o, "tz_r_mm", isnan(m->tz_r) ? json_null() : json_real(m->tz_r));
    json_object_set_new(o, "thesis_joint_level_mm", isnan(m->tz_level) ? json_null() : json_real(m->tz_level));
    return o;
}

json_t *assemble_shift_json(const assemble_model *m)
{
    json_t *o = json_object();
    json_object_set_new(o, "mode", json_string(m->mc1_shift_auto ? "auto" : "given"));
    json_object_set_new(o, "shift_mm", json_real(m->mc1_shift));
    json_object_set_new(o, "ligaments_compared", json_integer((json_int_t)m->l0_compared));
    json_object_set_new(o, "l0_rms_vs_thesis_before_mm", isnan(m->l0_rms_before) ? json_null() : json_real(m->l0_rms_before));
    json_object_set_new(o, "l0_rms_vs_thesis_after_mm", isnan(m->l0_rms_after) ? json_null() : json_real(m->l0_rms_after));
    return o;
}
