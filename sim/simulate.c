#include "simulate.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "jsonio.h"

simulate_options simulate_defaults(const model *m, const experiment *e)
{
    simulate_options o;
    memset(&o, 0, sizeof o);
    o.ip = m->integrator;
    o.duration = e ? e->duration : 0;
    o.jacobian = INTEGRATE_JAC_ANALYTIC;
    o.max_order = 5;
    o.leave_distance = 5;
    o.collapse_length = 0.5;
    /* 0.2 mm rather than contact.h's 0.05: at the integrator's 1e-4 s steps
     * a sliding MC1 renews every certificate within a few steps at 0.05
     * (cache hit rate 75-90 %), and a renewal costs ten warm evaluations of
     * its element. With the candidates' distance bounds and 16 per list,
     * 0.2 mm beats 0.1 (opensim-hand flexion 0.80 -> 0.73 s processor time,
     * the phantom's the same within noise; 0.3 is no better on the phantom and
     * makes every renewal search a wider neighbourhood). */
    o.cache_radius = 0.2;
    o.threads = 1;
    o.start.pose = m->start_pose;
    return o;
}

void simulate_apply_overrides(model *m, const experiment_overrides *ov)
{
    if (ov->set_law)
        m->contact.nonlinear = ov->nonlinear;
    if (ov->set_friction)
        m->contact.mu = ov->friction;
    if (ov->set_ligament_scale)
        m->ligament.stiffness *= ov->ligament_scale;
}

experiment_overrides simulate_merge_overrides(const experiment_overrides *a, const experiment_overrides *b)
{
    experiment_overrides r = *a;
    if (b->set_law)
        r.set_law = 1, r.nonlinear = b->nonlinear;
    if (b->set_friction)
        r.set_friction = 1, r.friction = b->friction;
    if (b->set_ligament_scale)
        r.set_ligament_scale = 1, r.ligament_scale = b->ligament_scale;
    return r;
}

json_t *simulate_overrides_json(const experiment_overrides *ov)
{
    json_t *o = json_object();
    if (ov->set_law)
        json_object_set_new(o, "contact_law", json_string(ov->nonlinear ? "nonlinear" : "linear"));
    if (ov->set_ligament_scale)
        json_object_set_new(o, "ligament_stiffness_scale", json_real(ov->ligament_scale));
    if (ov->set_friction)
        json_object_set_new(o, "friction", json_real(ov->friction));
    return o;
}

void simulate_result_free(simulate_result *r)
{
    json_decref(r->problems);
    r->problems = NULL;
}

void simulate_csv_header(FILE *fp, const model *m)
{
    fputs("t_s,x_mm,y_mm,z_mm,qw,qx,qy,qz,adduction_deg,pronation_deg,flexion_deg,"
          "vx_mm_s,vy_mm_s,vz_mm_s,wx_rad_s,wy_rad_s,wz_rad_s,"
          "contact_active,contact_tangent,contact_area_mm2,contact_max_pen_mm,contact_mean_pen_mm,contact_normal_N,"
          "contact_fx_N,contact_fy_N,contact_fz_N,contact_mx_Nmm,contact_my_Nmm,contact_mz_Nmm,"
          "contact_cop_x_mm,contact_cop_y_mm,contact_cop_z_mm",
          fp);
    for (size_t i = 0; i < m->n_lig; i++) {
        const char *n = m->lig[i].name;
        fprintf(fp, ",%s_r_mm,%s_deflection_mm,%s_force_N", n, n, n);
    }
    for (size_t i = 0; i < m->n_mus; i++) {
        const char *n = m->mus[i].name;
        fprintf(fp, ",%s_alpha,%s_r_mm,%s_strain,%s_fl,%s_active_N,%s_passive_N,%s_force_N", n, n, n, n, n, n, n);
    }
    fputs(",net_fx_N,net_fy_N,net_fz_N,net_mx_Nmm,net_my_Nmm,net_mz_Nmm\n", fp);
}

typedef struct {
    const model *m;
    const experiment *e;
    const simulate_options *o;
    contact_cache *cache;
    double *alpha;
    model_outputs out;
    FILE *csv;
    simulate_result *r;
    mat3 R0;
    vec3 p0;
    int seen_penetration, seen_left, seen_collapse;
    vec3 *prev_dist;        /* each muscle string's MC1 point at the previous output row (TZ frame) */
    int have_prev;
} sim_run;

static int wrench(double t, const rigid_state *s, vec3 *F, vec3 *M, void *user)
{
    sim_run *run = user;
    model_state ms = {rigid_state_pose(s), s->v, s->w};
    experiment_alpha(run->e, run->m->mus, run->m->n_mus, t, run->alpha);
    model_eval(run->m, &ms, run->alpha, run->cache, NULL, F, M);
    if (run->m->contact_on)
        run->r->contact_evals++;
    return 0;
}

static void put(FILE *fp, double x)
{
    fprintf(fp, ",%.9g", x);
}

static void put3(FILE *fp, vec3 v)
{
    put(fp, v.x), put(fp, v.y), put(fp, v.z);
}

static int finite_state(const rigid_state *s)
{
    const double v[13] = {s->p.x, s->p.y, s->p.z, s->q.w, s->q.x, s->q.y, s->q.z,
                          s->v.x, s->v.y, s->v.z, s->w.x, s->w.y, s->w.z};
    for (int i = 0; i < 13; i++)
        if (!isfinite(v[i]))
            return 0;
    return 1;
}

static void problem_text(sim_run *run, double t, const char *what)
{
    char buf[256];
    snprintf(buf, sizeof buf, "t = %.3f s: %s", t, what);
    json_array_append_new(run->r->problems, json_string(buf));
    run->r->physiological = 0;
}

static void problem(sim_run *run, const char *fmt, double t, double a, double b)
{
    char what[200];
    snprintf(what, sizeof what, fmt, a, b);
    problem_text(run, t, what);
}

static int output(long k, double t, const rigid_state *s, void *user)
{
    (void)k;
    sim_run *run = user;
    const model *m = run->m;
    FILE *fp = run->csv;
    if (!finite_state(s)) {
        problem(run, "the state is not finite", t, 0, 0);
        return 1;
    }
    model_state ms = {rigid_state_pose(s), s->v, s->w};
    experiment_alpha(run->e, m->mus, m->n_mus, t, run->alpha);
    vec3 F, M;
    model_eval(m, &ms, run->alpha, run->cache, &run->out, &F, &M);
    if (m->contact_on)
        run->r->contact_evals++;
    quat q = quat_normalize(s->q);
    mat3 R = xform_rot(ms.pose);
    /* Table 3.5's angles: eq. 3.37 on R_rel^T = R(0) R(t)^T (simulate.h says why) */
    euler_xyz e = euler_from_mat3(mat3_mul(run->R0, mat3_transpose(R)));
    const contact_result *c = &run->out.contact;

    fprintf(fp, "%.9g", t);
    put3(fp, s->p);
    put(fp, q.w), put(fp, q.x), put(fp, q.y), put(fp, q.z);
    put(fp, deg_from_rad(e.alpha)), put(fp, deg_from_rad(e.beta)), put(fp, deg_from_rad(e.gamma));
    put3(fp, s->v);
    put3(fp, s->w);
    fprintf(fp, ",%zu,%zu", c->active, c->tangent);
    put(fp, c->area), put(fp, c->max_pen), put(fp, c->mean_pen), put(fp, c->normal_force);
    put3(fp, c->force);
    put3(fp, c->moment);
    put3(fp, c->cop);
    for (size_t i = 0; i < m->n_lig; i++) {
        const ligament_out *l = &run->out.lig[i];
        put(fp, l->r), put(fp, l->deflection), put(fp, l->force);
    }
    for (size_t i = 0; i < m->n_mus; i++) {
        const muscle_out *u = &run->out.mus[i];
        put(fp, run->alpha[i]), put(fp, u->r), put(fp, u->strain), put(fp, u->fl);
        put(fp, u->active), put(fp, u->passive), put(fp, u->force);
    }
    put3(fp, F);
    put3(fp, M);
    fputc('\n', fp);

    simulate_result *r = run->r;
    r->final = e;
    r->final_position = s->p;
    r->final_offset = vec3_dist(s->p, run->p0);
    if (c->max_pen > r->max_penetration)
        r->max_penetration = c->max_pen;
    double wn = vec3_norm(s->w), vn = vec3_norm(s->v);
    if (wn > r->peak_w)
        r->peak_w = wn, r->peak_w_t = t;
    if (vn > r->peak_v)
        r->peak_v = vn, r->peak_v_t = t;
    int stop = 0;
    /* beyond both layers the bones meet (penetration beyond 2h alone is the law's tangent line) */
    if (m->contact_on && c->max_pen > m->cartilage_depth && !run->seen_penetration) {
        problem(run, "penetration %.3g mm beyond the cartilage (both layers: %.3g mm)", t, c->max_pen,
                m->cartilage_depth);
        run->seen_penetration = stop = 1;
    }
    if (m->contact_on && c->active == 0 && r->final_offset > run->o->leave_distance && !run->seen_left) {
        problem(run, "MC1 left the joint: no contact, its origin %.3g mm from the start (limit %.3g mm)", t,
                r->final_offset, run->o->leave_distance);
        run->seen_left = stop = 1;
    }
    /* a muscle's closest approach to its proximal point since the previous row, along the chord
     * of its MC1 point's path (at 100 rad/s it moves a millimetre between rows and could pass the
     * point unseen; the chord is within 0.03 mm of the arc there) */
    size_t shortest = 0;
    double closest = INFINITY;
    for (size_t i = 0; i < m->n_mus; i++) {
        const muscle_row *u = &m->mus[i];
        vec3 x = xform_point(ms.pose, vec3_make(u->dist[0], u->dist[1], u->dist[2]));
        vec3 p = vec3_make(u->prox[0], u->prox[1], u->prox[2]);
        double d = run->have_prev ? vec3_segment_dist(p, run->prev_dist[i], x) : vec3_dist(p, x);
        run->prev_dist[i] = x;
        if (d < closest)
            closest = d, shortest = i;
    }
    run->have_prev = 1;
    if (closest < run->o->collapse_length && !run->seen_collapse) {
        char what[200];
        snprintf(what, sizeof what,
                 "muscle %s collapsed: its MC1 point came within %.3f mm of its proximal point (limit %.3g mm)",
                 m->mus[shortest].name, closest, run->o->collapse_length);
        problem_text(run, t, what);
        run->seen_collapse = stop = 1;
    }
    return ferror(fp) ? 1 : stop && !run->o->keep_going;
}

static double clock_s(clockid_t id)
{
    struct timespec ts;
    clock_gettime(id, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

sd_status simulate_run(const model *m, const experiment *e, const simulate_options *o, FILE *csv,
                       simulate_result *r, sd_error *err)
{
    memset(r, 0, sizeof *r);
    r->problems = json_array();
    r->physiological = 1;
    sd_status s = experiment_check_muscles(e, m->mus, m->n_mus, e->name, err);
    if (s)
        return s;
    if (!(o->duration > 0) || !isfinite(o->duration) || !(o->leave_distance > 0) || !(o->cache_radius >= 0) ||
        !(o->collapse_length >= 0 && isfinite(o->collapse_length)))
        return sd_fail(err, SD_EUSAGE, "simulation: need a positive duration and leave distance");
    sim_run run = {.m = m, .e = e, .o = o, .csv = csv, .r = r};
    run.alpha = calloc(m->n_mus + 1, sizeof *run.alpha);
    run.prev_dist = calloc(m->n_mus + 1, sizeof *run.prev_dist);
    if (!run.alpha || !run.prev_dist) {
        free(run.alpha);
        free(run.prev_dist);
        return sd_fail(err, SD_EFAIL, "out of memory");
    }
    if ((s = model_outputs_new(m, &run.out, err)) ||
        (m->contact_on && o->cache_radius > 0 &&
         ((s = contact_cache_new(m->mc1, m->tz, o->cache_radius, &run.cache, err)) ||
          (s = contact_cache_set_threads(run.cache, o->threads, err))))) {
        contact_cache_free(run.cache);
        free(run.alpha);
        free(run.prev_dist);
        model_outputs_free(&run.out);
        return s;
    }
    run.R0 = xform_rot(o->start.pose);
    run.p0 = xform_trans(o->start.pose);

    rigid_body b = {m->body.mass, m->body.inertia};
    rigid_state s0 = {run.p0, quat_from_mat3(run.R0), o->start.v, o->start.w};
    integrate_options io = integrate_defaults();
    io.rtol = o->ip.rtol;
    io.atol_length = o->ip.atol_length;
    io.atol_angle = o->ip.atol_angle;
    io.initial_step = o->ip.initial_step;
    io.max_step = o->ip.max_step;
    io.output_step = o->ip.output_step;
    io.t0 = 0;
    io.t_end = o->duration;
    io.max_order = o->max_order;
    io.jacobian = o->jacobian;
    io.progress = o->progress;
    io.exact_output = o->exact_output;

    simulate_csv_header(csv, m);
    double w0 = clock_s(CLOCK_MONOTONIC), c0 = clock_s(CLOCK_PROCESS_CPUTIME_ID);
    s = integrate_rigid_body(&b, &s0, &io, wrench, output, &run, &r->st, err);
    r->wall_s = clock_s(CLOCK_MONOTONIC) - w0;
    r->cpu_s = clock_s(CLOCK_PROCESS_CPUTIME_ID) - c0;
    r->sim_s = r->st.t_reached;
    r->max_norm_drift = r->st.max_norm_error;
    r->complete = !s && !r->st.stopped && r->st.t_reached >= o->duration;
    if (s == SD_EFAIL)
        snprintf(r->failure, sizeof r->failure, "%s", err->msg);
    if (!s && ferror(csv))
        s = sd_fail(err, SD_EFAIL, "cannot write the CSV rows");
    if (run.cache)
        contact_cache_stats(run.cache, &r->cache_warm, &r->cache_cold);
    contact_cache_free(run.cache);
    model_outputs_free(&run.out);
    free(run.alpha);
    free(run.prev_dist);
    return s;
}

json_t *simulate_report(const experiment *e, const simulate_result *r)
{
    json_t *o = json_object();
    json_object_set_new(o, "stage", json_string("saddle-simulate"));
    json_object_set_new(o, "experiment", json_string(e->name));
    json_object_set_new(o, "complete", json_boolean(r->complete));
    json_object_set_new(o, "sim_s", json_real(r->sim_s));
    json_object_set_new(o, "wall_s", json_real(r->wall_s));
    json_t *f = json_object();
    json_object_set_new(f, "flexion", json_real(deg_from_rad(r->final.gamma)));
    json_object_set_new(f, "adduction", json_real(deg_from_rad(r->final.alpha)));
    json_object_set_new(f, "pronation", json_real(deg_from_rad(r->final.beta)));
    json_object_set_new(o, "final_deg", f);
    double p[3] = {r->final_position.x, r->final_position.y, r->final_position.z};
    json_object_set_new(o, "final_position_mm", jsonio_from_vector(p, 3));
    json_object_set_new(o, "final_offset_mm", json_real(r->final_offset));
    json_object_set_new(o, "steps", json_integer(r->st.steps));
    json_object_set_new(o, "residual_evals", json_integer(r->st.residual_evals));
    json_object_set_new(o, "jacobian_evals", json_integer(r->st.jacobian_evals));
    json_object_set_new(o, "contact_evals", json_integer(r->contact_evals));
    json_object_set_new(o, "contact_evals_per_s", json_real(r->wall_s > 0 ? (double)r->contact_evals / r->wall_s : 0));
    json_object_set_new(o, "quaternion_norm_drift", json_real(r->max_norm_drift));
    json_t *pk = json_object();
    json_object_set_new(pk, "angular_speed_rad_s", json_real(r->peak_w));
    json_object_set_new(pk, "angular_speed_at_s", json_real(r->peak_w_t));
    json_object_set_new(pk, "speed_mm_s", json_real(r->peak_v));
    json_object_set_new(pk, "speed_at_s", json_real(r->peak_v_t));
    json_object_set_new(o, "peaks", pk);
    json_object_set_new(o, "physiological", json_boolean(r->physiological));
    json_object_set_new(o, "problems", json_deep_copy(r->problems));
    json_t *x = json_object();
    json_object_set_new(x, "cpu_s", json_real(r->cpu_s));
    json_object_set_new(x, "wrench_evals", json_integer(r->st.wrench_evals));
    json_object_set_new(x, "linear_setups", json_integer(r->st.linear_setups));
    json_object_set_new(x, "error_test_fails", json_integer(r->st.error_test_fails));
    json_object_set_new(x, "nonlinear_iters", json_integer(r->st.nonlinear_iters));
    json_object_set_new(x, "nonlinear_fails", json_integer(r->st.nonlinear_fails));
    json_object_set_new(x, "output_rows", json_integer(r->st.outputs));
    json_object_set_new(x, "max_penetration_mm", json_real(r->max_penetration));
    json_object_set_new(x, "cache_warm_elements", json_integer((json_int_t)r->cache_warm));
    json_object_set_new(x, "cache_cold_elements", json_integer((json_int_t)r->cache_cold));
    double looked_up = (double)r->cache_warm + (double)r->cache_cold;
    json_object_set_new(x, "cache_hit_rate", json_real(looked_up > 0 ? (double)r->cache_warm / looked_up : 0));
    json_object_set_new(o, "solver", x);
    if (r->failure[0])
        json_object_set_new(o, "failure", json_string(r->failure));
    return o;
}
