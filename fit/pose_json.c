#include <math.h>
#include <string.h>

#include "jsonio.h"
#include "pose.h"

static json_t *num(double x) { return isfinite(x) ? json_real(x) : json_null(); }

static json_t *vec(vec3 v)
{
    double a[3] = {v.x, v.y, v.z};
    return jsonio_from_vector(a, 3);
}

static json_t *mat(mat3 m)
{
    json_t *rows = json_array();
    for (int i = 0; i < 3; i++)
        json_array_append_new(rows, jsonio_from_vector(m.m[i], 3));
    return rows;
}

json_t *pose_result_json(const pose_result *r, const pose_params *p)
{
    json_t *o = json_object();
    mat3 R = xform_rot(r->pose);
    vec3 t = xform_trans(r->pose);
    double m16[16];
    xform_to_array(r->pose, m16);
    euler_xyz e = euler_from_mat3(R);
    double eu[3] = {deg_from_rad(e.alpha), deg_from_rad(e.beta), deg_from_rad(e.gamma)};
    json_object_set_new(o, "transform", json_string("detail-image mm -> reference-image mm: x_ref = R x_detail + t"));
    json_object_set_new(o, "R", mat(R));
    json_object_set_new(o, "t", vec(t));
    json_object_set_new(o, "matrix", jsonio_from_matrix4(m16));
    json_object_set_new(o, "euler_deg", jsonio_from_vector(eu, 3));
    json_object_set_new(o, "euler_convention", json_string("R = Rx(alpha) Ry(beta) Rz(gamma), [alpha, beta, gamma]"));
    json_object_set_new(o, "sd_deg", num(r->sd_deg));
    json_object_set_new(o, "sd_mm", num(r->sd_mm));
    json_object_set_new(o, "sem_deg", num(r->sem_deg));
    json_object_set_new(o, "sem_mm", num(r->sem_mm));
    json_object_set_new(o, "sd_centroid_mm", num(r->sd_centroid_mm));
    json_object_set_new(o, "runs", json_integer(r->runs));
    json_object_set_new(o, "seed", json_integer((json_int_t)p->seed));
    json_object_set_new(o, "samples", json_integer(p->samples));
    json_object_set_new(o, "icp_rms_mm", num(r->icp_rms));
    json_object_set_new(o, "overlap", num(r->overlap));
    json_object_set_new(o, "ambiguous", json_boolean(r->ambiguous));
    json_object_set_new(o, "why", r->ambiguous ? json_string(r->why) : json_null());
    json_object_set_new(o, "centroid", vec(r->centroid));
    json_object_set_new(o, "rho_mm", num(r->rho));

    json_t *d = json_object();
    json_object_set_new(d, "detail_vertices", json_integer((json_int_t)r->detail_vertices));
    json_object_set_new(d, "reference_vertices", json_integer((json_int_t)r->reference_vertices));
    json_object_set_new(d, "spacing_mm", num(r->spacing));
    json_object_set_new(d, "side_band_mm", jsonio_from_vector((double[]){r->side_min, r->side_max}, 2));
    json_object_set_new(d, "kernel_mm", num(r->kernel));
    json_object_set_new(d, "detail_points", json_integer((json_int_t)r->detail_points));
    json_object_set_new(d, "reference_points", json_integer((json_int_t)r->reference_points));
    json_object_set_new(d, "index_entries", json_integer((json_int_t)r->index_size));
    json_object_set_new(d, "icp_points", json_integer((json_int_t)r->icp_points));
    json_object_set_new(d, "icp_pairs", json_integer((json_int_t)r->icp_pairs));
    json_object_set_new(d, "icp_distance_mm", num(r->icp_dist));
    json_object_set_new(d, "samples_per_run", num(r->cluster_samples));
    json_object_set_new(d, "cluster_share", num(r->cluster_share));
    json_object_set_new(d, "cluster_ratio", num(r->cluster_ratio));
    json_object_set_new(d, "cluster_rms_deg", num(r->cluster_rms_deg));
    json_object_set_new(d, "cluster_rms_mm", num(r->cluster_rms_mm));
    json_object_set_new(d, "tie_runs", json_integer(r->tie_runs));
    json_object_set_new(d, "tie_angle_deg", num(r->tie_angle_deg));
    json_object_set_new(d, "prior_runs", json_integer(r->prior_runs));
    json_object_set_new(d, "mode_changed_runs", json_integer(r->mode_changed_runs));
    json_object_set_new(d, "information_ratio", num(r->condition));
    json_object_set_new(d, "weak_direction_rotation_share", num(r->weak_rotation_share));
    json_object_set_new(d, "weak_rotation_axis", vec(r->weak_rotation));
    json_object_set_new(o, "diagnostics", d);
    if (p->labels) {
        const label_fit_result *l = &r->label_fit;
        json_t *lf = json_object();
        json_object_set_new(lf, "applied", json_boolean(r->label_refined));
        json_object_set_new(lf, "note", r->label_note[0] ? json_string(r->label_note) : json_null());
        json_object_set_new(lf, "label", json_integer(p->label));
        json_object_set_new(lf, "boundary_voxels", json_integer((json_int_t)l->boundary_voxels));
        json_object_set_new(lf, "used_voxels", json_integer((json_int_t)l->used));
        json_object_set_new(lf, "wrong_side_voxels", json_integer((json_int_t)l->wrong_side));
        json_object_set_new(lf, "outlier_voxels", json_integer((json_int_t)l->outliers));
        json_object_set_new(lf, "tau_mm", num(l->tau_mm));
        json_object_set_new(lf, "cut_mm", num(l->cut_mm));
        json_object_set_new(lf, "moved_deg", num(l->moved_deg));
        json_object_set_new(lf, "moved_mm", num(l->moved_mm));
        json_object_set_new(lf, "steps", json_integer(l->steps));
        json_object_set_new(lf, "converged", json_boolean(l->converged));
        double m16[16];
        xform_to_array(r->icp_pose, m16);
        json_object_set_new(lf, "icp_matrix", jsonio_from_matrix4(m16));
        json_object_set_new(o, "label_refinement", lf);
    }
    if (r->runs > 0 && r->run_angle_deg) {
        json_object_set_new(o, "run_angle_deg", jsonio_from_vector(r->run_angle_deg, (size_t)r->runs));
        json_object_set_new(o, "run_shift_mm", jsonio_from_vector(r->run_shift_mm, (size_t)r->runs));
    }
    return o;
}

sd_status pose_prior_read(const char *path, mat3 *r, sd_error *err)
{
    json_t *root;
    sd_status st = jsonio_read(path, &root, err);
    if (st)
        return st;
    json_t *R = json_object_get(root, "R");
    if (R) {
        if (!json_is_array(R) || json_array_size(R) != 3) {
            json_decref(root);
            return sd_fail(err, SD_EDATA, "%s: \"R\" is not 3 rows", path);
        }
        for (int i = 0; i < 3 && !st; i++)
            st = jsonio_vector(json_array_get(R, (size_t)i), r->m[i], 3, "R row", path, err);
    } else {
        double m[16];
        st = jsonio_matrix4(root, "matrix", m, path, err);
        if (!st)
            *r = xform_rot(xform_from_array(m));
    }
    json_decref(root);
    if (!st && mat3_rotation_error(*r) > 1e-6)
        st = sd_fail(err, SD_EDATA, "%s: the prior is not a rotation (error %.2g)", path, mat3_rotation_error(*r));
    return st;
}

sd_status pose_start_read(const char *path, xform *x, sd_error *err)
{
    json_t *root;
    sd_status st = jsonio_read(path, &root, err);
    if (st)
        return st;
    double m[16];
    if (json_object_get(root, "matrix"))
        st = jsonio_matrix4(root, "matrix", m, path, err);
    else {
        json_t *R = json_object_get(root, "R");
        double t[3];
        if (!json_is_array(R) || json_array_size(R) != 3)
            st = sd_fail(err, SD_EDATA, "%s: no \"matrix\" and no 3-row \"R\"", path);
        for (int i = 0; i < 3 && !st; i++)
            st = jsonio_vector(json_array_get(R, (size_t)i), m + 4 * i, 3, "R row", path, err);
        if (!st)
            st = jsonio_vector(json_object_get(root, "t"), t, 3, "t", path, err);
        if (!st) {
            for (int i = 0; i < 3; i++)
                m[4 * i + 3] = t[i];
            m[12] = m[13] = m[14] = 0;
            m[15] = 1;
        }
    }
    json_decref(root);
    if (st)
        return st;
    *x = xform_from_array(m);
    if (xform_rigid_error(*x) > 1e-6)
        return sd_fail(err, SD_EDATA, "%s: the start pose is not rigid (error %.2g)", path, xform_rigid_error(*x));
    return SD_OK;
}
