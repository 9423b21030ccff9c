#include "contact_io.h"

#include <math.h>
#include <stdlib.h>

#include "jsonio.h"
#include "mesh.h"

sd_status contact_read_surface(const char *path, contact_surface **out, sd_error *err)
{
    mesh m = {0};
    *out = NULL;
    sd_status s = mesh_read(path, &m, err);
    if (!s)
        s = mesh_validate(&m, path, err);
    if (!s && m.nf == 0)
        s = sd_fail(err, SD_EDATA, "%s: the mesh has no faces", path);
    if (!s) {
        double lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY}, ext = 0;
        for (size_t i = 0; i < m.nv; i++)
            for (int k = 0; k < 3; k++) {
                double x = m.v[3 * i + k];
                lo[k] = x < lo[k] ? x : lo[k];
                hi[k] = x > hi[k] ? x : hi[k];
            }
        for (int k = 0; k < 3; k++)
            ext = hi[k] - lo[k] > ext ? hi[k] - lo[k] : ext;
        if (ext > CONTACT_MAX_EXTENT_MM)
            s = sd_fail(err, SD_EDATA,
                        "%s: bounding box %.6g mm across, over 1 m: coordinates are not in millimetres", path, ext);
    }
    if (!s)
        s = contact_surface_new(&m, path, out, err);
    mesh_free(&m);
    return s;
}

static sd_status opt_vec3(const json_t *root, const char *key, vec3 *v, const char *where, sd_error *err)
{
    const json_t *a = json_object_get(root, key);
    *v = vec3_make(0, 0, 0);
    if (!a)
        return SD_OK;
    double x[3];
    sd_status s = jsonio_vector(a, x, 3, key, where, err);
    if (!s)
        *v = vec3_make(x[0], x[1], x[2]);
    return s;
}

sd_status contact_motion_from_json(const json_t *root, const char *where, contact_motion *m, sd_error *err)
{
    double a[16];
    sd_status s = jsonio_matrix4(root, "matrix", a, where, err);
    if (s)
        return s;
    for (int i = 0; i < 16; i++)
        if (!isfinite(a[i]))
            return sd_fail(err, SD_EDATA, "%s: matrix has a non-finite entry", where);
    m->pose = xform_from_array(a);
    double e = xform_rigid_error(m->pose);
    if (!(e <= 1e-6))
        return sd_fail(err, SD_EDATA, "%s: matrix is not a rigid motion (deviation %.3g from a rotation with "
                       "last row 0 0 0 1)", where, e);
    vec3 t = xform_trans(m->pose);
    if (vec3_norm(t) > CONTACT_MAX_EXTENT_MM)
        return sd_fail(err, SD_EDATA, "%s: translation %.6g mm, over 1 m: not in millimetres", where, vec3_norm(t));
    if ((s = opt_vec3(root, "velocity", &m->v, where, err)) || (s = opt_vec3(root, "angular_velocity", &m->w, where, err)))
        return s;
    return SD_OK;
}

sd_status contact_read_motion(const char *path, contact_motion *m, sd_error *err)
{
    json_t *root;
    sd_status s = jsonio_read(path, &root, err);
    if (s)
        return s;
    s = contact_motion_from_json(root, path, m, err);
    json_decref(root);
    return s;
}

static json_t *vec_json(vec3 v)
{
    double a[3] = {v.x, v.y, v.z};
    return jsonio_from_vector(a, 3);
}

json_t *contact_result_json(const contact_result *r)
{
    json_t *o = json_object();
    json_object_set_new(o, "active_elements", json_integer((json_int_t)r->active));
    json_object_set_new(o, "tangent_continued_elements", json_integer((json_int_t)r->tangent));
    json_object_set_new(o, "contact_area_mm2", json_real(r->area));
    json_object_set_new(o, "max_penetration_mm", json_real(r->max_pen));
    json_object_set_new(o, "mean_penetration_mm", json_real(r->mean_pen));
    json_object_set_new(o, "normal_force_N", json_real(r->normal_force));
    json_object_set_new(o, "force_N", vec_json(r->force));
    json_object_set_new(o, "moment_Nmm", vec_json(r->moment));
    json_object_set_new(o, "force_mc1_frame_N", vec_json(r->force_mc1));
    json_object_set_new(o, "moment_mc1_frame_Nmm", vec_json(r->moment_mc1));
    json_object_set_new(o, "centre_of_pressure_mm", vec_json(r->cop));
    json_object_set_new(o, "force_magnitude_N", json_real(vec3_norm(r->force)));
    return o;
}

json_t *contact_params_json(const contact_params *p)
{
    static const char *modes[] = {"two-pass", "mc1-master", "tz-master"};
    json_t *o = json_object();
    json_object_set_new(o, "law", json_string(p->nonlinear ? "nonlinear" : "linear"));
    json_object_set_new(o, "mode", json_string(modes[p->mode]));
    json_object_set_new(o, "layer_thickness_mm", json_real(p->h));
    json_object_set_new(o, "layer_stiffness_N_per_mm3", json_real(p->c));
    json_object_set_new(o, "contact_point_lambda", json_real(p->lambda));
    json_object_set_new(o, "tangent_continuation", json_real(p->tangent_fraction));
    json_object_set_new(o, "damping_Ns_per_mm3", json_real(p->damping));
    json_object_set_new(o, "friction_coefficient", json_real(p->mu));
    json_object_set_new(o, "friction_regularisation_velocity_mm_per_s", json_real(p->vbar));
    json_object_set_new(o, "search_distance_mm", json_real(p->search_distance));
    json_object_set_new(o, "partial_elements", json_boolean(p->partial_elements));
    json_object_set_new(o, "rim_fade_mm", json_real(p->rim_fade));
    return o;
}
