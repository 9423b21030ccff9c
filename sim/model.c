/* The CMC joint model: reading the model and equilibrium files, and the
 * net load on MC1 from every force element (sim/model.h). */
#include "model.h"

#include <libgen.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "contact_io.h"
#include "jsonio.h"
#include "p2p.h"

static sd_status copy_name(char *dst, size_t size, const char *src, const char *what, const char *where,
                           sd_error *err)
{
    if (!src[0] || strlen(src) >= size)
        return sd_fail(err, SD_EDATA, "%s: %s \"%s\": empty or longer than %zu characters", where, what, src,
                       size - 1);
    memcpy(dst, src, strlen(src) + 1);
    return SD_OK;
}

static sd_status read_rigid(const json_t *obj, const char *key, xform *out, const char *where, sd_error *err)
{
    double a[16];
    sd_status s = jsonio_matrix4(obj, key, a, where, err);
    if (s)
        return s;
    *out = xform_from_array(a);
    if (!(xform_rigid_error(*out) <= 1e-6))
        return sd_fail(err, SD_EDATA, "%s: %s is not a rigid transform", where, key);
    return SD_OK;
}

static sd_status read_point(const json_t *obj, const char *key, double p[3], const char *what, const char *where,
                            sd_error *err)
{
    const json_t *a = json_object_get(obj, key);
    if (!json_is_array(a))
        return sd_fail(err, SD_EDATA, "%s: %s: \"%s\" missing or not an array", where, what, key);
    return jsonio_vector(a, p, 3, what, where, err);
}

static sd_status read_positive(const json_t *obj, const char *key, double *out, const char *what,
                               const char *where, sd_error *err)
{
    sd_status s = jsonio_number(obj, key, out, where, err);
    if (s)
        return s;
    if (!(*out > 0 && isfinite(*out)))
        return sd_fail(err, SD_EDATA, "%s: %s: %s must be positive", where, what, key);
    return SD_OK;
}

/* Join the model file's directory and a relative name. */
static sd_status model_path(const char *model_file, const char *name, char *out, size_t size, const char *where,
                            sd_error *err)
{
    char buf[4096];
    if (strlen(model_file) >= sizeof buf)
        return sd_fail(err, SD_EUSAGE, "%s: path too long", model_file);
    strcpy(buf, model_file);
    int n = name[0] == '/' ? snprintf(out, size, "%s", name) : snprintf(out, size, "%s/%s", dirname(buf), name);
    if (n < 0 || (size_t)n >= size)
        return sd_fail(err, SD_EDATA, "%s: surface path too long", where);
    return SD_OK;
}

static sd_status load_body(const json_t *root, model *m, const char *where, sd_error *err)
{
    const json_t *bodies = json_object_get(root, "bodies");
    const json_t *tz = json_object_get(bodies, "tz"), *mc1 = json_object_get(bodies, "mc1");
    if (!json_is_object(tz) || !json_is_object(mc1))
        return sd_fail(err, SD_EDATA, "%s: bodies.tz and bodies.mc1 are required", where);
    double I[3], g[3];
    sd_status s;
    if ((s = read_rigid(tz, "frame", &m->frame_tz, where, err)) ||
        (s = read_rigid(mc1, "frame", &m->frame_mc1, where, err)) ||
        (s = read_positive(mc1, "mass_t", &m->body.mass, "bodies.mc1", where, err)) ||
        (s = read_point(mc1, "inertia_t_mm2", I, "bodies.mc1", where, err)) ||
        (s = read_rigid(root, "reference_pose", &m->reference_pose, where, err)) ||
        (s = read_point(root, "gravity_mm_s2", g, "model", where, err)))
        return s;
    m->body.inertia = vec3_make(I[0], I[1], I[2]);
    m->body.gravity = vec3_make(g[0], g[1], g[2]);
    for (int k = 0; k < 3; k++)
        if (!(I[k] > 0))
            return sd_fail(err, SD_EDATA, "%s: bodies.mc1: inertia_t_mm2 must be positive", where);
    /* A rigid body's principal moments obey the triangle inequality. */
    if (I[0] > I[1] + I[2] || I[1] > I[0] + I[2] || I[2] > I[0] + I[1])
        return sd_fail(err, SD_EDATA, "%s: bodies.mc1: inertia_t_mm2 violates the triangle inequality", where);
    m->start_pose = m->reference_pose;
    return SD_OK;
}

static sd_status load_integrator(const json_t *root, integrator_params *p, const char *where, sd_error *err)
{
    const json_t *o = json_object_get(root, "integrator");
    if (!json_is_object(o))
        return sd_fail(err, SD_EDATA, "%s: \"integrator\" missing", where);
    sd_status s;
    int split = json_object_get(o, "atol_mm") || json_object_get(o, "atol_rad") || !json_object_get(o, "atol");
    if ((s = read_positive(o, "rtol", &p->rtol, "integrator", where, err)) ||
        (split && ((s = read_positive(o, "atol_mm", &p->atol_length, "integrator", where, err)) ||
                   (s = read_positive(o, "atol_rad", &p->atol_angle, "integrator", where, err)))) ||
        (!split && (s = read_positive(o, "atol", &p->atol_length, "integrator", where, err))) ||
        (s = read_positive(o, "initial_step_s", &p->initial_step, "integrator", where, err)) ||
        (s = read_positive(o, "max_step_s", &p->max_step, "integrator", where, err)) ||
        (s = read_positive(o, "output_step_s", &p->output_step, "integrator", where, err)))
        return s;
    if (!split)
        p->atol_angle = p->atol_length;     /* an older file's one tolerance for everything */
    return SD_OK;
}

static sd_status load_contact(const json_t *root, const char *model_file, model *m, sd_error *err)
{
    const char *where = model_file;
    const json_t *o = json_object_get(root, "contact");
    if (!json_is_object(o))
        return sd_fail(err, SD_EDATA, "%s: \"contact\" missing", where);
    contact_params *p = &m->contact;
    const char *law, *mode, *tz_name, *mc1_name;
    sd_status s;
    if ((s = jsonio_string(o, "law", &law, where, err)) || (s = jsonio_string(o, "mode", &mode, where, err)) ||
        (s = jsonio_string(o, "tz_surface", &tz_name, where, err)) ||
        (s = jsonio_string(o, "mc1_surface", &mc1_name, where, err)) ||
        (s = jsonio_number(o, "layer_thickness_mm", &p->h, where, err)) ||
        (s = jsonio_number(o, "stiffness_N_mm3", &p->c, where, err)) ||
        (s = jsonio_number(o, "lambda", &p->lambda, where, err)) ||
        (s = jsonio_number(o, "tangent_fraction", &p->tangent_fraction, where, err)) ||
        (s = jsonio_number(o, "damping_N_s_mm3", &p->damping, where, err)) ||
        (s = jsonio_number(o, "friction", &p->mu, where, err)) ||
        (s = jsonio_number(o, "vbar_mm_s", &p->vbar, where, err)) ||
        (s = jsonio_number(o, "search_distance_mm", &p->search_distance, where, err)))
        return s;
    /* Optional (older files lack it): the partial-element quadrature, off when absent. */
    const json_t *pe = json_object_get(o, "partial_elements");
    if (pe && !json_is_boolean(pe))
        return sd_fail(err, SD_EDATA, "%s: contact.partial_elements must be true or false", where);
    p->partial_elements = json_is_true(pe);
    /* Optional too: the rim fade's width, off when absent. */
    const json_t *rf = json_object_get(o, "rim_fade_mm");
    if (rf && !json_is_number(rf))
        return sd_fail(err, SD_EDATA, "%s: contact.rim_fade_mm must be a number of mm", where);
    p->rim_fade = rf ? json_number_value(rf) : 0;
    /* Optional too: each cartilage layer's thickness; absent, the law's 2h stands for both layers. */
    const json_t *ct = json_object_get(o, "cartilage_thickness_mm");
    if (ct && !(json_is_number(ct) && json_number_value(ct) > 0 && json_number_value(ct) <= 10))
        return sd_fail(err, SD_EDATA, "%s: contact.cartilage_thickness_mm must be a length in (0, 10] mm", where);
    m->cartilage_depth = ct ? 2 * json_number_value(ct) : 2 * p->h;
    if (strcmp(law, "nonlinear") == 0)
        p->nonlinear = 1;
    else if (strcmp(law, "linear") == 0)
        p->nonlinear = 0;
    else
        return sd_fail(err, SD_EDATA, "%s: contact.law \"%s\": expected nonlinear or linear", where, law);
    if (strcmp(mode, "two-pass") == 0)
        p->mode = CONTACT_TWO_PASS;
    else if (strcmp(mode, "mc1-master") == 0)
        p->mode = CONTACT_MC1_MASTER;
    else if (strcmp(mode, "tz-master") == 0)
        p->mode = CONTACT_TZ_MASTER;
    else
        return sd_fail(err, SD_EDATA, "%s: contact.mode \"%s\": expected two-pass, mc1-master or tz-master", where,
                       mode);
    sd_error e;
    if (contact_params_check(p, &e))
        return sd_fail(err, SD_EDATA, "%s: contact: %s", where, e.msg);
    char path[4096];
    if ((s = model_path(model_file, tz_name, path, sizeof path, where, err)) ||
        (s = contact_read_surface(path, &m->tz, err)) ||
        (s = model_path(model_file, mc1_name, path, sizeof path, where, err)) ||
        (s = contact_read_surface(path, &m->mc1, err)))
        return s;
    m->contact_on = 1;
    return SD_OK;
}

static sd_status load_ligaments(const json_t *root, model *m, const char *where, sd_error *err)
{
    const json_t *o = json_object_get(root, "ligaments");
    const json_t *a = json_object_get(o, "strings");
    if (!json_is_object(o) || !json_is_array(a) || json_array_size(a) == 0)
        return sd_fail(err, SD_EDATA, "%s: ligaments.strings missing or empty", where);
    sd_status s;
    if ((s = read_positive(o, "stiffness_N_mm2", &m->ligament.stiffness, "ligaments", where, err)) ||
        (s = read_positive(o, "mean_csa_mm2", &m->ligament.mean_csa, "ligaments", where, err)))
        return s;
    m->n_lig = json_array_size(a);
    m->lig = calloc(m->n_lig, sizeof *m->lig);
    m->l0 = calloc(m->n_lig, sizeof *m->l0);
    if (!m->lig || !m->l0)
        return sd_fail(err, SD_EFAIL, "out of memory");
    for (size_t i = 0; i < m->n_lig; i++) {
        const json_t *r = json_array_get(a, i);
        ligament_row *L = &m->lig[i];
        const char *name, *group;
        double strings;
        if ((s = jsonio_string(r, "name", &name, where, err)) ||
            (s = copy_name(L->name, sizeof L->name, name, "ligament string", where, err)) ||
            (s = jsonio_string(r, "group", &group, where, err)) ||
            (s = copy_name(L->group, sizeof L->group, group, "ligament group", where, err)) ||
            (s = read_positive(r, "strings", &strings, name, where, err)) ||
            (s = read_point(r, "prox", L->prox, name, where, err)) ||
            (s = read_point(r, "dist", L->dist, name, where, err)) ||
            (s = read_positive(r, "csa_mm2", &L->csa, name, where, err)))
            return s;
        if (strings != floor(strings) || strings > 8)
            return sd_fail(err, SD_EDATA, "%s: ligament %s: strings must be a small whole number", where, name);
        L->strings = (int)strings;
        /* Without an equilibrium the ligaments are just taut at the reference pose. */
        m->l0[i] = p2p_geometry(L->prox, L->dist, m->reference_pose).r;
    }
    return SD_OK;
}

static sd_status load_muscles(const json_t *root, model *m, const char *where, sd_error *err)
{
    const json_t *o = json_object_get(root, "muscles");
    const json_t *a = json_object_get(o, "strings");
    if (!json_is_object(o) || !json_is_array(a) || json_array_size(a) == 0)
        return sd_fail(err, SD_EDATA, "%s: muscles.strings missing or empty", where);
    muscle_params p = {0};
    const json_t *fv = json_object_get(o, "force_velocity");
    sd_status s;
    if ((s = read_positive(o, "specific_tension_N_mm2", &p.specific_tension, "muscles", where, err)) ||
        (s = read_positive(o, "passive_at_zero_strain", &p.passive_zero, "muscles", where, err)) ||
        (s = read_positive(o, "passive_at_strain_0_3", &p.passive_030, "muscles", where, err)) ||
        (s = jsonio_number(o, "force_length_centre", &p.fl_centre, where, err)) ||
        (s = read_positive(o, "force_length_width", &p.fl_width, "muscles", where, err)) ||
        (s = read_positive(o, "max_strain_rate_1_s", &p.max_strain_rate, "muscles", where, err)))
        return s;
    if (!json_is_boolean(fv))
        return sd_fail(err, SD_EDATA, "%s: muscles.force_velocity must be true or false", where);
    p.force_velocity = json_is_true(fv);
    if (!(p.passive_030 > p.passive_zero))
        return sd_fail(err, SD_EDATA, "%s: muscles: passive_at_strain_0_3 must exceed passive_at_zero_strain", where);
    m->n_mus = json_array_size(a);
    m->mus = calloc(m->n_mus, sizeof *m->mus);
    m->zero_alpha = calloc(m->n_mus, sizeof *m->zero_alpha);
    if (!m->mus || !m->zero_alpha)
        return sd_fail(err, SD_EFAIL, "out of memory");
    for (size_t i = 0; i < m->n_mus; i++) {
        const json_t *r = json_array_get(a, i);
        muscle_row *M = &m->mus[i];
        const char *name, *muscle, *pair;
        if ((s = jsonio_string(r, "name", &name, where, err)) ||
            (s = copy_name(M->name, sizeof M->name, name, "muscle string", where, err)) ||
            (s = jsonio_string(r, "muscle", &muscle, where, err)) ||
            (s = copy_name(M->muscle, sizeof M->muscle, muscle, "muscle", where, err)) ||
            (s = jsonio_string(r, "pair", &pair, where, err)) ||
            (s = read_point(r, "prox", M->prox, name, where, err)) ||
            (s = read_point(r, "dist", M->dist, name, where, err)) ||
            (s = read_positive(r, "pcsa_mm2", &M->pcsa, name, where, err)) ||
            (s = read_positive(r, "l0_mm", &M->l0, name, where, err)) ||
            (s = read_positive(r, "ia", &M->ia, name, where, err)))
            return s;
        if (pair[0] && (s = copy_name(M->pair, sizeof M->pair, pair, "muscle pair", where, err)))
            return s;
        if (!(M->ia < 1))
            return sd_fail(err, SD_EDATA, "%s: muscle %s: architecture index ia must be below 1", where, name);
    }
    sd_error e;
    if ((s = muscle_set_init(&m->muscles, m->mus, m->n_mus, &p, m->reference_pose, &e)))
        return sd_fail(err, s, "%s: %s", where, e.msg);
    return SD_OK;
}

/* Every string name unique, across ligaments and muscles (the CSV's
 * column names are built from them). */
static sd_status check_names(const model *m, const char *where, sd_error *err)
{
    size_t n = m->n_lig + m->n_mus;
    for (size_t i = 0; i < n; i++)
        for (size_t j = i + 1; j < n; j++) {
            const char *a = i < m->n_lig ? m->lig[i].name : m->mus[i - m->n_lig].name;
            const char *b = j < m->n_lig ? m->lig[j].name : m->mus[j - m->n_lig].name;
            if (strcmp(a, b) == 0)
                return sd_fail(err, SD_EDATA, "%s: string name %s used twice", where, a);
        }
    return SD_OK;
}

sd_status model_load(const char *model_path_, const char *equilibrium_path, model *m, sd_error *err)
{
    memset(m, 0, sizeof *m);
    json_t *root = NULL;
    sd_status s = jsonio_read(model_path_, &root, err);
    if (s)
        return s;
    const char *subject = "";
    if (json_is_string(json_object_get(root, "subject")))
        subject = json_string_value(json_object_get(root, "subject"));
    snprintf(m->subject, sizeof m->subject, "%s", subject);
    if ((s = load_body(root, m, model_path_, err)) || (s = load_integrator(root, &m->integrator, model_path_, err)) ||
        (s = load_contact(root, model_path_, m, err)) || (s = load_ligaments(root, m, model_path_, err)) ||
        (s = load_muscles(root, m, model_path_, err)) || (s = check_names(m, model_path_, err))) {
        json_decref(root);
        model_free(m);
        return s;
    }
    json_decref(root);
    if (equilibrium_path) {
        json_t *eq = NULL;
        if ((s = jsonio_read(equilibrium_path, &eq, err)) ||
            (s = model_apply_equilibrium(m, eq, equilibrium_path, err))) {
            json_decref(eq);
            model_free(m);
            return s;
        }
        json_decref(eq);
    }
    return SD_OK;
}

void model_free(model *m)
{
    contact_surface_free(m->tz);
    contact_surface_free(m->mc1);
    free(m->lig);
    free(m->l0);
    muscle_set_free(&m->muscles);
    free(m->mus);
    free(m->zero_alpha);
    memset(m, 0, sizeof *m);
}

/* The entry of array `a` (objects with "name") named `name`, or NULL. */
static const json_t *find_named(const json_t *a, const char *name)
{
    size_t i;
    const json_t *r;
    json_array_foreach(a, i, r)
    {
        const json_t *n = json_object_get(r, "name");
        if (json_is_string(n) && strcmp(json_string_value(n), name) == 0)
            return r;
    }
    return NULL;
}

sd_status model_apply_equilibrium(model *m, const json_t *eq, const char *where, sd_error *err)
{
    const json_t *lig = json_object_get(eq, "ligaments"), *mus = json_object_get(eq, "muscles");
    if (!json_is_array(lig) || !json_is_array(mus))
        return sd_fail(err, SD_EDATA, "%s: \"ligaments\" and \"muscles\" arrays are required", where);
    if (json_array_size(lig) != m->n_lig || json_array_size(mus) != m->n_mus)
        return sd_fail(err, SD_EDATA, "%s: %zu ligament and %zu muscle strings, the model has %zu and %zu", where,
                       json_array_size(lig), json_array_size(mus), m->n_lig, m->n_mus);
    xform pose;
    sd_status s = read_rigid(eq, "pose", &pose, where, err);
    if (s)
        return s;
    double *l0 = malloc((m->n_lig + 1) * sizeof *l0), *eps0 = malloc((m->n_mus + 1) * sizeof *eps0);
    if (!l0 || !eps0) {
        free(l0);
        free(eps0);
        return sd_fail(err, SD_EFAIL, "out of memory");
    }
    for (size_t i = 0; i < m->n_lig && !s; i++) {
        const json_t *r = find_named(lig, m->lig[i].name);
        if (!r)
            s = sd_fail(err, SD_EDATA, "%s: ligament string %s missing", where, m->lig[i].name);
        else if (!(s = jsonio_number(r, "l0_mm", &l0[i], where, err)) && !(l0[i] > 0 && isfinite(l0[i])))
            s = sd_fail(err, SD_EDATA, "%s: ligament string %s: l0_mm must be positive", where, m->lig[i].name);
    }
    for (size_t i = 0; i < m->n_mus && !s; i++) {
        const json_t *r = find_named(mus, m->mus[i].name);
        if (!r)
            s = sd_fail(err, SD_EDATA, "%s: muscle string %s missing", where, m->mus[i].name);
        else if (!(s = jsonio_number(r, "eps0", &eps0[i], where, err)) && !(fabs(eps0[i]) < 1))
            s = sd_fail(err, SD_EDATA, "%s: muscle string %s: eps0 must be a strain in (-1, 1)", where,
                        m->mus[i].name);
    }
    if (!s) {
        memcpy(m->l0, l0, m->n_lig * sizeof *l0);
        memcpy(m->muscles.eps0, eps0, m->n_mus * sizeof *eps0);
        m->start_pose = pose;
        m->has_equilibrium = 1;
    }
    free(l0);
    free(eps0);
    return s;
}

sd_status model_outputs_new(const model *m, model_outputs *out, sd_error *err)
{
    memset(out, 0, sizeof *out);
    out->lig = calloc(m->n_lig + 1, sizeof *out->lig);
    out->mus = calloc(m->n_mus + 1, sizeof *out->mus);
    if (!out->lig || !out->mus) {
        model_outputs_free(out);
        return sd_fail(err, SD_EFAIL, "out of memory for the outputs");
    }
    return SD_OK;
}

void model_outputs_free(model_outputs *out)
{
    free(out->lig);
    free(out->mus);
    memset(out, 0, sizeof *out);
}

sd_status model_set_activation(const model *m, const char *muscle, double level, double *alpha, sd_error *err)
{
    if (muscle_set_activation(&m->muscles, muscle, level, alpha) == 0)
        return sd_fail(err, SD_EDATA, "the model has no muscle %s", muscle);
    return SD_OK;
}

void model_eval(const model *m, const model_state *s, const double *alpha, contact_cache *cache,
                model_outputs *out, vec3 *force, vec3 *moment)
{
    contact_result c;
    memset(&c, 0, sizeof c);
    if (m->contact_on) {
        contact_motion cm = {s->pose, s->v, s->w};
        contact_eval(m->mc1, m->tz, &m->contact, &cm, cache, &c, NULL);
    }
    vec3 Fl, Ml, Fm, Mm;    /* TZ frame; moments about the MC1 origin */
    ligament_eval(&m->ligament, m->lig, m->n_lig, m->l0, s->pose, out ? out->lig : NULL, &Fl, &Ml);
    muscle_set_eval(&m->muscles, s->pose, s->v, s->w, alpha ? alpha : m->zero_alpha, out ? out->mus : NULL, &Fm,
                    &Mm);
    /* Eq. 2.40-2.43: the sums; gravity acts at the MC1 origin (its centre of mass). */
    vec3 F = vec3_add(vec3_add(c.force, Fl), vec3_axpy(m->body.mass, m->body.gravity, Fm));
    mat3 Rt = mat3_transpose(xform_rot(s->pose));
    vec3 M = vec3_add(c.moment_mc1, mat3_apply(Rt, vec3_add(Ml, Mm)));
    if (out) {
        out->contact = c;
        out->force = F;
        out->moment = M;
    }
    *force = F;
    *moment = M;
}
