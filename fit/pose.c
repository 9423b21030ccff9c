#include "pose.h"

#include <math.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "pose_cluster.h"
#include "pose_rng.h"
#include "rotation_average.h"
#include "triple_index.h"

/* Warning thresholds (see pose.h). */
#define POSE_MIN_VERTICES 100       /* vertices of either surface */
#define POSE_MIN_POINTS 30          /* subsampled points of either surface */
#define POSE_MIN_CONDITION 2e-3     /* ICP information matrix, smallest / largest eigenvalue */
#define POSE_MAX_SD_DEG 1.0         /* per-run SD */
#define POSE_MAX_SD_MM 0.5
#define POSE_MIN_OVERLAP 0.25
#define POSE_TIE_SHARE 0.5          /* share of runs with a tie */

#define PI 3.14159265358979323846
#define POSE_MAX_THREADS 64

/* Descriptor bins and tolerances (triple_index.h), sides relative to the
 * spacing. */
#ifndef POSE_SIDE_BIN
#define POSE_SIDE_BIN 1.0
#endif
#ifndef POSE_SIDE_TOL
#define POSE_SIDE_TOL 0.6
#endif
#ifndef POSE_NORMAL_BIN
#define POSE_NORMAL_BIN 0.3
#endif
#ifndef POSE_NORMAL_TOL
#define POSE_NORMAL_TOL 0.25
#endif


void pose_defaults(pose_params *p)
{
    memset(p, 0, sizeof *p);
    p->samples = 100000;
    p->runs = 100;
    p->seed = 1;
    p->index_triples = 1000000;
    p->icp_spacing = 0.6;
    p->candidates = 3;
    p->candidate_ratio = 0.5;
    p->tie_ratio = 1.5;
    p->tie_angle_deg = 5.0;
    p->threads = 1;
    icp_defaults(&p->icp);
    label_fit_defaults(&p->label_fit);
    p->label_max_deg = 2.0;
    p->label_max_mm = 0.5;
}

void pose_result_free(pose_result *r)
{
    free(r->run_angle_deg);
    free(r->run_shift_mm);
    r->run_angle_deg = r->run_shift_mm = NULL;
}

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : (x > y);
}

static double median(double *v, size_t n)
{
    if (!n)
        return NAN;
    qsort(v, n, sizeof *v, cmp_double);
    return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

static void add_why(pose_result *r, const char *fmt, ...) SD_PRINTF(2, 3);
static void add_why(pose_result *r, const char *fmt, ...)
{
    char line[400];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(line, sizeof line, fmt, ap);
    va_end(ap);
    size_t len = strlen(r->why);
    if (len)
        snprintf(r->why + len, sizeof r->why - len, "; %s", line);
    else
        snprintf(r->why, sizeof r->why, "%s", line);
    r->ambiguous = 1;
}

static vec3 centroid_of(const mesh *m, double *rho)
{
    double s[3] = {0, 0, 0};
    for (size_t i = 0; i < m->nv; i++)
        for (int a = 0; a < 3; a++)
            s[a] += m->v[3 * i + a];
    vec3 c = vec3_make(s[0] / (double)m->nv, s[1] / (double)m->nv, s[2] / (double)m->nv);
    double r2 = 0;
    for (size_t i = 0; i < m->nv; i++) {
        double dx = m->v[3 * i] - c.x, dy = m->v[3 * i + 1] - c.y, dz = m->v[3 * i + 2] - c.z;
        r2 += dx * dx + dy * dy + dz * dz;
    }
    if (rho)
        *rho = sqrt(r2 / (double)m->nv);
    return c;
}

/* What one run found. */
typedef struct {
    mat3 r;
    vec3 t;
    mat3 r_cluster;         /* the chosen mode, before ICP */
    vec3 c_cluster;
    double share, ratio, dist;
    double samples;
    int tie, by_prior, changed;
    double tie_angle;
} run_out;

typedef struct {
    const pose_params *p;
    tri_set det, ref;
    tri_index ix;
    icp_target target;
    icp_source coarse, fine;
    double *fine_p, *fine_n;
    cluster_params cp;
    vec3 centroid;
} pose_ctx;

static void ctx_free(pose_ctx *c)
{
    tri_set_free(&c->det);
    tri_set_free(&c->ref);
    tri_index_free(&c->ix);
    icp_target_free(&c->target);
    free(c->fine_p);
    free(c->fine_n);
}

/* One run: clustering, ICP from the densest distinct modes, the best fit
 * refined on the fine points. */
static sd_status one_run(const pose_ctx *c, cluster_work *work, int run, run_out *o, sd_error *err)
{
    const pose_params *p = c->p;
    pose_rng rng;
    pose_rng_seed(&rng, p->seed, (uint64_t)run + 1);
    cluster_result cr;
    sd_status st;
    if (p->have_start) {
        /* the given pose as the only mode */
        memset(&cr, 0, sizeof cr);
        cr.nmodes = 1;
        cr.mode[0].r = xform_rot(p->start);
        cr.mode[0].c = xform_point(p->start, c->centroid);
        cr.mode[0].density = 1;
    } else if ((st = pose_cluster_run(&c->det, &c->ref, &c->ix, &c->cp, c->centroid, &rng, work, &cr, err)))
        return st;
    memset(o, 0, sizeof *o);
    o->samples = (double)cr.samples;
    o->share = (double)cr.mode[0].members / (double)(cr.samples ? cr.samples : 1);
    o->ratio = cr.nmodes > 1 ? cr.mode[1].density / cr.mode[0].density : 0.0;

    icp_params coarse = p->icp;
    coarse.tol = 1e-3;
    coarse.max_iterations = 12;
    coarse.exact_finish = 0;
    icp_result best = {0}, second = {0};
    int nbest = -1, nsecond = -1;
    for (int k = 0; k < cr.nmodes && k < p->candidates; k++) {
        if (k > 0 && cr.mode[k].density < p->candidate_ratio * cr.mode[0].density)
            break;
        mat3 r0 = cr.mode[k].r;
        vec3 t0 = vec3_sub(cr.mode[k].c, mat3_apply(r0, c->centroid));
        icp_result ir;
        sd_error e2;
        if (icp_run(&c->target, &c->coarse, &coarse, r0, t0, &ir, &e2))
            continue;           /* a mode that pairs nothing is no candidate */
        if (nbest < 0 || ir.cost < best.cost) {
            /* the old best becomes the runner-up if it is a different pose */
            if (nbest >= 0) {
                second = best;
                nsecond = nbest;
            }
            best = ir;
            nbest = k;
        } else if (nsecond < 0 || ir.cost < second.cost) {
            second = ir;
            nsecond = k;
        }
    }
    if (nbest < 0)
        return sd_fail(err, SD_EDATA, "no cluster of run %d leads to an ICP fit", run);
    if (nsecond >= 0) {
        double ang = rot_angdist(best.r, second.r);
        if (ang * 180.0 / PI >= p->tie_angle_deg && second.cost <= p->tie_ratio * best.cost) {
            o->tie = 1;
            o->tie_angle = ang;
            if (p->have_prior && rot_angdist(second.r, p->prior) < rot_angdist(best.r, p->prior)) {
                icp_result t = best;
                best = second;
                second = t;
                int tk = nbest;
                nbest = nsecond;
                nsecond = tk;
                o->by_prior = 1;
            } else if (p->have_prior)
                o->by_prior = 1;
        }
    }
    o->changed = nbest != 0;
    o->r_cluster = cr.mode[nbest].r;
    o->c_cluster = cr.mode[nbest].c;
    icp_params fine = p->icp;
    fine.start_dist = best.dist;
    icp_result fr;
    st = icp_run(&c->target, &c->fine, &fine, best.r, best.t, &fr, err);
    if (st)
        return st;
    o->r = fr.r;
    o->t = fr.t;
    o->dist = fr.dist;
    return SD_OK;
}

/* Runs first, first + step, ... of n, each with its own random stream, so
 * the result does not depend on the number of threads. A thread stops at
 * its first failing run; the smallest failing run over all threads is the
 * first failing run of all. */
typedef struct {
    const pose_ctx *c;
    run_out *ro;
    int first, step, n;
    int failed;             /* first failing run, or n */
    sd_status st;
    sd_error err;
} run_worker;

static void *run_worker_main(void *arg)
{
    run_worker *w = arg;
    cluster_work work;
    memset(&work, 0, sizeof work);
    w->failed = w->n;
    w->st = SD_OK;
    sd_error_clear(&w->err);
    for (int i = w->first; i < w->n; i += w->step) {
        sd_status st = one_run(w->c, &work, i, &w->ro[i], &w->err);
        if (st) {
            w->st = st;
            w->failed = i;
            break;
        }
    }
    cluster_work_free(&work);
    return NULL;
}

sd_status pose_estimate(mesh *detail, mesh *reference, const pose_params *p, pose_result *r, sd_error *err)
{
    memset(r, 0, sizeof *r);
    r->pose = xform_identity();
    if (p->runs < 1 || p->samples < 1 || p->index_triples < 1)
        return sd_fail(err, SD_EUSAGE, "pose: runs, samples and index triples must be positive");
    if (detail->nv == 0 || reference->nv == 0)
        return sd_fail(err, SD_EDATA, "pose: a surface has no vertices");
    sd_status st;
    if (!detail->vn && (st = mesh_compute_normals(detail, err)))
        return st;
    if (!reference->vn && (st = mesh_compute_normals(reference, err)))
        return st;

    pose_ctx c;
    memset(&c, 0, sizeof c);
    c.p = p;
    c.centroid = centroid_of(detail, &r->rho);
    r->centroid = c.centroid;
    r->detail_vertices = detail->nv;
    r->reference_vertices = reference->nv;
    double rho = r->rho > 0 ? r->rho : 1.0;
    r->spacing = p->spacing > 0 ? p->spacing : fmin(3.0, fmax(0.5, rho / 7.0));
    r->side_min = p->side_min > 0 ? p->side_min : 0.5 * rho;
    r->side_max = p->side_max > 0 ? p->side_max : 1.2 * rho;
    r->kernel = p->kernel > 0 ? p->kernel : r->spacing;
    double ref_rho;
    vec3 ref_c = centroid_of(reference, &ref_rho);
    /* fallback pose: the centroids onto each other */
    r->pose = xform_make(mat3_identity(), vec3_sub(ref_c, c.centroid));
    r->sd_deg = r->sd_mm = r->sem_deg = r->sem_mm = r->sd_centroid_mm = NAN;
    r->icp_rms = r->overlap = r->icp_dist = r->condition = NAN;
    r->cluster_samples = r->cluster_share = r->cluster_ratio = r->tie_angle_deg = NAN;
    r->cluster_rms_deg = r->cluster_rms_mm = NAN;

    if (!(r->side_max > r->side_min))
        return sd_fail(err, SD_EUSAGE, "pose: triangle sides [%g, %g] mm are no band", r->side_min, r->side_max);
    if ((st = tri_set_build(&c.det, detail, r->spacing, r->side_min, r->side_max, err)) ||
        (st = tri_set_build(&c.ref, reference, r->spacing, r->side_min, r->side_max, err))) {
        ctx_free(&c);
        return st;
    }
    r->detail_points = c.det.n;
    r->reference_points = c.ref.n;
    if (detail->nv < POSE_MIN_VERTICES || reference->nv < POSE_MIN_VERTICES) {
        add_why(r, "too few points: %zu detail and %zu reference vertices (need %d each)", detail->nv,
                reference->nv, POSE_MIN_VERTICES);
        ctx_free(&c);
        return SD_OK;
    }
    if (c.det.n < POSE_MIN_POINTS || c.ref.n < POSE_MIN_POINTS) {
        add_why(r, "too few points: %zu detail and %zu reference points at the triple spacing %.2g mm (need %d each)",
                c.det.n, c.ref.n, r->spacing, POSE_MIN_POINTS);
        ctx_free(&c);
        return SD_OK;
    }
    tri_params tp = {.min_height = 0.3,
                     .side_bin = POSE_SIDE_BIN * r->spacing,
                     .normal_bin = POSE_NORMAL_BIN,
                     .side_tol = POSE_SIDE_TOL * r->spacing,
                     .normal_tol = POSE_NORMAL_TOL};
    if ((!p->have_start && (st = tri_index_build(&c.ix, &c.ref, &tp, (size_t)p->index_triples, p->seed, err))) ||
        (st = icp_target_build(&c.target, reference, err)) ||
        (st = tri_subsample(detail, p->icp_spacing, &c.fine_p, &c.fine_n, &c.fine.np, err))) {
        ctx_free(&c);
        return st;
    }
    r->index_size = c.ix.n;
    c.coarse.p = c.det.p;
    c.coarse.n = c.det.nrm;
    c.coarse.np = c.det.n;
    c.fine.p = c.fine_p;
    c.fine.n = c.fine_n;
    r->icp_points = c.fine.np;
    c.cp.samples = (size_t)p->samples;
    c.cp.kernel = r->kernel;
    c.cp.lever = rho;
    c.cp.seeds = 6;
    c.cp.max_candidates = 64;

    int n = p->runs;
    run_out *ro = calloc((size_t)n, sizeof *ro);
    mat3 *rs = malloc((size_t)n * sizeof *rs);
    double *tmp = malloc((size_t)n * sizeof *tmp);
    r->run_angle_deg = calloc((size_t)n, sizeof *r->run_angle_deg);
    r->run_shift_mm = calloc((size_t)n, sizeof *r->run_shift_mm);
    if (!ro || !rs || !tmp || !r->run_angle_deg || !r->run_shift_mm) {
        free(ro);
        free(rs);
        free(tmp);
        pose_result_free(r);
        ctx_free(&c);
        return sd_fail(err, SD_EFAIL, "pose: out of memory");
    }
    int nth = p->threads < 1 ? 1 : (p->threads > n ? n : p->threads);
    if (nth > POSE_MAX_THREADS)
        nth = POSE_MAX_THREADS;
    run_worker wk[POSE_MAX_THREADS];
    pthread_t th[POSE_MAX_THREADS];
    int started[POSE_MAX_THREADS] = {0};
    for (int k = 0; k < nth; k++) {
        wk[k] = (run_worker){.c = &c, .ro = ro, .first = k, .step = nth, .n = n};
        if (k > 0)
            started[k] = pthread_create(&th[k], NULL, run_worker_main, &wk[k]) == 0;
    }
    run_worker_main(&wk[0]);
    for (int k = 1; k < nth; k++) {
        if (started[k])
            pthread_join(th[k], NULL);
        else
            run_worker_main(&wk[k]);    /* no thread: the runs here */
    }
    int bad = -1;
    for (int k = 0; k < nth; k++)
        if (wk[k].st && (bad < 0 || wk[k].failed < wk[bad].failed))
            bad = k;
    if (bad >= 0) {
        st = wk[bad].st;
        free(ro);
        free(rs);
        free(tmp);
        ctx_free(&c);
        if (st == SD_EDATA) {
            /* no congruent triples at all: a shape too small or too plain */
            add_why(r, "too few points or no congruent triples: %s", wk[bad].err.msg);
            return SD_OK;
        }
        *err = wk[bad].err;
        pose_result_free(r);
        return st;
    }
    for (int i = 0; i < n; i++)
        rs[i] = ro[i].r;
    r->runs = n;

    /* eq. 3.41, 3.42 */
    mat3 rbar;
    rotavg_info info;
    if ((st = rotavg_l1_median(rs, NULL, (size_t)n, &rbar, &info, err))) {
        free(ro);
        free(rs);
        free(tmp);
        pose_result_free(r);
        ctx_free(&c);
        return st;
    }
    vec3 tbar = {0, 0, 0};
    for (int i = 0; i < n; i++)
        tbar = vec3_add(tbar, ro[i].t);
    tbar = vec3_scale(tbar, 1.0 / n);
    r->pose = xform_make(rbar, tbar);
    vec3 cbar = vec3_add(mat3_apply(rbar, c.centroid), tbar);
    double sa = 0, st2 = 0, sc = 0;
    for (int i = 0; i < n; i++) {
        double a = rot_angdist(rbar, ro[i].r), d = vec3_dist(tbar, ro[i].t);
        double dc = vec3_dist(cbar, vec3_add(mat3_apply(ro[i].r, c.centroid), ro[i].t));
        r->run_angle_deg[i] = a * 180.0 / PI;
        r->run_shift_mm[i] = d;
        sa += a * a;
        st2 += d * d;
        sc += dc * dc;
    }
    if (n > 1) {
        r->sd_deg = sqrt(sa / (n - 1)) * 180.0 / PI;
        r->sd_mm = sqrt(st2 / (n - 1));
        r->sem_deg = sqrt(sa / ((double)n * (n - 1))) * 180.0 / PI; /* eq. 3.43 */
        r->sem_mm = sqrt(st2 / ((double)n * (n - 1)));              /* eq. 3.44 */
        r->sd_centroid_mm = sqrt(sc / (n - 1));
    } else
        r->sd_deg = r->sd_mm = r->sem_deg = r->sem_mm = r->sd_centroid_mm = 0.0;
    /* the clustering alone (the thesis's estimate, which had no ICP) */
    double ca = 0, cc = 0;
    for (int i = 0; i < n; i++) {
        double a = rot_angdist(rbar, ro[i].r_cluster), d = vec3_dist(cbar, ro[i].c_cluster);
        ca += a * a;
        cc += d * d;
    }
    r->cluster_rms_deg = sqrt(ca / n) * 180.0 / PI;
    r->cluster_rms_mm = sqrt(cc / n);

    /* medians over runs */
    for (int i = 0; i < n; i++)
        tmp[i] = ro[i].samples;
    r->cluster_samples = median(tmp, (size_t)n);
    for (int i = 0; i < n; i++)
        tmp[i] = ro[i].share;
    r->cluster_share = median(tmp, (size_t)n);
    for (int i = 0; i < n; i++)
        tmp[i] = ro[i].ratio;
    r->cluster_ratio = median(tmp, (size_t)n);
    for (int i = 0; i < n; i++)
        tmp[i] = ro[i].dist;
    double dist = median(tmp, (size_t)n);
    int nt = 0;
    for (int i = 0; i < n; i++) {
        r->tie_runs += ro[i].tie;
        r->prior_runs += ro[i].by_prior;
        r->mode_changed_runs += ro[i].changed;
        if (ro[i].tie)
            tmp[nt++] = ro[i].tie_angle * 180.0 / PI;
    }
    r->tie_angle_deg = median(tmp, (size_t)nt);

    /* the detail image's own labels settle what the surfaces' voxel-scale
     * errors leave open (pose_labels.h) */
    r->icp_pose = r->pose;
    if (p->labels) {
        sd_error e4;
        label_fit_result lf;
        if (label_fit_refine(p->labels, p->label, &c.target, r->pose, &p->label_fit, &lf, &e4))
            snprintf(r->label_note, sizeof r->label_note, "not applied: %.400s", e4.msg);
        else if (lf.moved_deg > p->label_max_deg || lf.moved_mm > p->label_max_mm)
            snprintf(r->label_note, sizeof r->label_note,
                     "not applied: it moved the pose by %.2f deg, %.2f mm (limits %g deg, %g mm): the labels and "
                     "the surfaces disagree", lf.moved_deg, lf.moved_mm, p->label_max_deg, p->label_max_mm);
        else {
            r->pose = lf.pose;
            r->label_refined = 1;
            rbar = xform_rot(lf.pose);
            tbar = xform_trans(lf.pose);
        }
        r->label_fit = lf;
        if (!r->label_refined)      /* the labels were given for a reason: say that they went unused */
            add_why(r, "the refinement against the detail labels was %.300s", r->label_note);
    }

    /* the fit at the final pose */
    icp_params ev = p->icp;
    ev.max_iterations = 0;
    ev.start_dist = dist;
    icp_result fin;
    sd_error e3;
    if (!icp_run(&c.target, &c.fine, &ev, rbar, tbar, &fin, &e3)) {
        r->icp_rms = fin.rms;
        r->overlap = fin.overlap;
        r->icp_dist = fin.dist;
        r->icp_pairs = fin.pairs;
        r->condition = fin.eig[5] > 0 ? fin.eig[0] / fin.eig[5] : 0.0;
        vec3 rot = vec3_make(fin.eigvec[0][0], fin.eigvec[1][0], fin.eigvec[2][0]);
        r->weak_rotation_share = vec3_dot(rot, rot);
        r->weak_rotation = vec3_unit(rot);
    } else
        add_why(r, "the final pose pairs too few points (%s)", e3.msg);

    /* warnings */
    if (r->tie_runs > POSE_TIE_SHARE * n && !p->have_prior)
        add_why(r, "a second pose %.1f deg away fits about as well in %.0f%% of the runs (near-symmetric shape%s)",
                r->tie_angle_deg, 100.0 * r->tie_runs / n,
                r->tie_angle_deg > 90 ? "; a --prior rotation can settle a two-fold symmetry" : "");
    (void)info;
    if (r->condition < POSE_MIN_CONDITION)
        add_why(r, "the surface barely constrains one direction of motion (information ratio %.2g, %.0f%% rotation)",
                r->condition, 100.0 * r->weak_rotation_share);
    if (r->sd_deg > POSE_MAX_SD_DEG || r->sd_mm > POSE_MAX_SD_MM)
        add_why(r, "the runs disagree: per-run SD %.2f deg, %.2f mm", r->sd_deg, r->sd_mm);
    if (r->overlap < POSE_MIN_OVERLAP)
        add_why(r, "only %.0f%% of the detail surface overlaps the reference", 100.0 * r->overlap);

    free(ro);
    free(rs);
    free(tmp);
    ctx_free(&c);
    return SD_OK;
}
