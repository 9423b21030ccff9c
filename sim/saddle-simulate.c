/* saddle-simulate: one experiment (SPEC §7.2-7.3) on an assembled model,
 * from its equilibrium pose at rest, integrated by SUNDIALS IDA; the CSV
 * of every output time and a JSON report. */
#include <getopt.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "atomic.h"
#include "cli.h"
#include "experiment.h"
#include "jsonio.h"
#include "model.h"
#include "report.h"
#include "simulate.h"

#ifndef SADDLE_VERSION
#define SADDLE_VERSION "0"
#endif

static const char *VERB = "simulate";

static void usage(void)
{
    printf("Usage: saddle-simulate [options] --equilibrium EQ.json MODEL.json EXPERIMENT.json OUT.csv\n"
           "\n"
           "Simulate one experiment (SPEC §7.3, thesis chapter 4) on the CMC joint model MODEL.json\n"
           "(saddle-assemble): MC1 starts at rest in the equilibrium pose of EQ.json\n"
           "(saddle-equilibrium, which also gives the ligaments' l0 and the muscles' eps0) and moves\n"
           "under the cartilage contact, the ligaments and the muscles, activated as EXPERIMENT.json\n"
           "says. The Newton-Euler equations (eq. 2.25-2.28; position, unit quaternion, velocity,\n"
           "angular velocity) are integrated by SUNDIALS IDA (BDF, the successor of the thesis's\n"
           "DASSL). OUT.csv gets one row per output time: the pose of MC1 in TZ, the Euler angles\n"
           "alpha (adduction +), beta (pronation +), gamma (flexion +) of the rotation since the start\n"
           "(R(0) R(t)^T = Rx(alpha) Ry(beta) Rz(gamma), Table 3.5), velocities and every force\n"
           "element's outputs. A long run shows its progress when stderr is a terminal.\n"
           "\n"
           "Options (defaults in brackets; [model] = MODEL.json's integrator section, which holds\n"
           "SPEC §7.2's values):\n"
           "  --equilibrium FILE   saddle-equilibrium output; without it the run starts from the\n"
           "                       reference pose with l0 = r and eps0 = 0 there (for tests only)\n"
           "  --report FILE        JSON report: complete, final angles and offset, solver counts,\n"
           "                       contact evaluations per second, quaternion norm drift,\n"
           "                       physiological, problems, overrides, parameters [none]\n"
           "  --duration S         simulated time, s [the experiment's duration_s]\n"
           "  --output-step S      output grid, s [model: 0.001]\n"
           "  --rtol R             IDA's relative tolerance [model: 5e-5]\n"
           "  --atol-length A      absolute tolerance of the position (mm) and velocity (mm/s)\n"
           "                       [model: 0.05, the thesis's 5e-5 m]\n"
           "  --atol-angle A       absolute tolerance of the quaternion and angular velocity (rad/s)\n"
           "                       [model: 5e-5]\n"
           "  --atol A             both absolute tolerances A\n"
           "  --initial-step S     first step, s [model: 1e-13]\n"
           "  --max-step S         longest step, s [model: 1e-4]\n"
           "  --max-order K        highest BDF order 1..5 [5]\n"
           "  --jacobian J         analytic: rigid-body terms exact at every Newton iterate, the load's\n"
           "                       derivatives by 12 difference quotients per Jacobian (keeps |q| = 1\n"
           "                       to round-off); dq: IDA's own 13 difference quotients [analytic]\n"
           "  --contact-law L      linear (eq. 3.48) or nonlinear (eq. 3.50) [experiment, else model]\n"
           "  --friction MU        friction coefficient (eq. 2.39) [experiment, else model]\n"
           "  --ligament-scale S   ligament stiffness K times S [experiment, else 1]\n"
           "  --damping D          contact damping d, N s/mm^3 [model]\n"
           "  --partial-elements on|off\n"
           "                       an element partly in contact integrates its penetration over\n"
           "                       the part in contact (sim/contact.h) [model]\n"
           "  --no-contact         switch the contact off (energy checks)\n"
           "  --start-offset RX,RY,RZ,TX,TY,TZ\n"
           "                       perturb the start pose: rotate MC1 about its origin by\n"
           "                       Rx(RX) Ry(RY) Rz(RZ) (degrees, TZ-frame axes), then move it by\n"
           "                       (TX, TY, TZ) mm [0]\n"
           "  --start-velocity VX,VY,VZ,WX,WY,WZ\n"
           "                       start velocity of the MC1 origin (mm/s, TZ frame) and angular\n"
           "                       velocity (rad/s, MC1 frame) [at rest]\n"
           "  --leave-distance MM  MC1 has left the joint when no contact element is active and\n"
           "                       its origin is more than MM from where it started [5]\n"
           "  --collapse-length MM a muscle string whose attachments come closer than MM has\n"
           "                       collapsed (its line of action has no direction there) [0.5]\n"
           "  --keep-going         do not stop at the first physiology problem\n"
           "  --allow-partial      a run that stops early (a physiology problem or an integrator\n"
           "                       failure) exits 0 once its report (--report, required) and\n"
           "                       OUT.partial.csv are written: the report's \"complete\": false\n"
           "                       carries the outcome (for pipelines that tabulate such runs)\n"
           "  --cache-radius R     contact coherence cache radius, mm; 0: none [0.2]\n"
           "  --threads N          1, or 2: the contact's elements on two threads (needs the cache; a\n"
           "                       helper thread spins between evaluations: for one run on an\n"
           "                       idle machine, not for parallel runs) [1]; same results\n"
           "  --exact-output       stop the integrator on every output time rather than take the\n"
           "                       rows from its interpolant between steps (q normalised)\n"
           "  --no-progress        no progress line even on a terminal\n"
           "  --help               this text\n"
           "\n"
           "The experiment's \"overrides\" (contact_law, friction, ligament_stiffness_scale) apply\n"
           "first; the options above override them.\n"
           "\n"
           "Physiology checks at every output time: a non-finite state, penetration beyond the\n"
           "cartilage (max penetration > both layers' thickness: the bones meet) and MC1 leaving\n"
           "the joint (above). A run\n"
           "that fails them stops there (unless --keep-going), keeps what it computed as\n"
           "OUT.partial.csv (never OUT.csv, and a stale OUT.csv is removed), reports the problems\n"
           "with their times (\"physiological\": false) and exits 1. An integrator failure does the\n"
           "same, with the time reached and the state in the message. A complete run removes a\n"
           "stale OUT.partial.csv. The CSV is byte-for-byte the same for the same inputs.\n"
           "\n"
           "Exit status: 0 success, 2 usage error, 3 invalid input data (a model, equilibrium or\n"
           "experiment file that is missing an entry or names an unknown muscle), 1 other failure\n"
           "(integrator failure, a non-physiological run, I/O).\n");
}

/* OUT.csv -> OUT.partial.csv (or OUT.partial for another extension). */
static void partial_name(const char *out, char *buf, size_t size)
{
    size_t n = strlen(out);
    if (n > 4 && strcmp(out + n - 4, ".csv") == 0)
        snprintf(buf, size, "%.*s.partial.csv", (int)(n - 4), out);
    else
        snprintf(buf, size, "%s.partial", out);
}

static json_t *parameters_json(const model *m, const simulate_options *o, const double offset[6])
{
    json_t *p = json_object();
    json_object_set_new(p, "duration_s", json_real(o->duration));
    json_object_set_new(p, "output_step_s", json_real(o->ip.output_step));
    json_object_set_new(p, "rtol", json_real(o->ip.rtol));
    json_object_set_new(p, "atol_mm", json_real(o->ip.atol_length));
    json_object_set_new(p, "atol_rad", json_real(o->ip.atol_angle));
    json_object_set_new(p, "initial_step_s", json_real(o->ip.initial_step));
    json_object_set_new(p, "max_step_s", json_real(o->ip.max_step));
    json_object_set_new(p, "max_order", json_integer(o->max_order));
    json_object_set_new(p, "jacobian", json_string(o->jacobian == INTEGRATE_JAC_ANALYTIC ? "analytic" : "dq"));
    json_object_set_new(p, "contact", json_boolean(m->contact_on));
    json_object_set_new(p, "contact_law", json_string(m->contact.nonlinear ? "nonlinear" : "linear"));
    json_object_set_new(p, "friction", json_real(m->contact.mu));
    json_object_set_new(p, "damping_N_s_mm3", json_real(m->contact.damping));
    json_object_set_new(p, "partial_elements", json_boolean(m->contact.partial_elements));
    json_object_set_new(p, "ligament_stiffness_N_mm2", json_real(m->ligament.stiffness));
    json_object_set_new(p, "gravity_mm_s2", jsonio_from_vector((const double[3]){m->body.gravity.x,
                                                                                 m->body.gravity.y,
                                                                                 m->body.gravity.z}, 3));
    json_object_set_new(p, "leave_distance_mm", json_real(o->leave_distance));
    json_object_set_new(p, "collapse_length_mm", json_real(o->collapse_length));
    json_object_set_new(p, "keep_going", json_boolean(o->keep_going));
    json_object_set_new(p, "cache_radius_mm", json_real(o->cache_radius));
    json_object_set_new(p, "threads", json_integer(o->threads));
    json_object_set_new(p, "exact_output", json_boolean(o->exact_output));
    json_object_set_new(p, "start_offset", jsonio_from_vector(offset, 6));
    json_object_set_new(p, "start_velocity", jsonio_from_vector((const double[6]){o->start.v.x, o->start.v.y,
                                                                                  o->start.v.z, o->start.w.x,
                                                                                  o->start.w.y, o->start.w.z}, 6));
    double a[16];
    xform_to_array(o->start.pose, a);
    json_object_set_new(p, "start_pose", jsonio_from_matrix4(a));
    return p;
}

int main(int argc, char **argv)
{
    enum { O_EQ = 256, O_REPORT, O_DURATION, O_OUTSTEP, O_RTOL, O_ATOL, O_ATOL_LEN, O_ATOL_ANG, O_H0, O_HMAX,
           O_ORDER, O_JAC, O_LAW, O_MU, O_LIG, O_DAMP, O_PARTIAL_EL, O_NOCONTACT, O_OFFSET, O_VEL, O_LEAVE, O_COLLAPSE, O_KEEP,
           O_PARTIAL, O_CACHE, O_THREADS, O_EXACT, O_NOPROG, O_HELP };
    static const struct option opts[] = {{"equilibrium", required_argument, 0, O_EQ},
                                         {"report", required_argument, 0, O_REPORT},
                                         {"duration", required_argument, 0, O_DURATION},
                                         {"output-step", required_argument, 0, O_OUTSTEP},
                                         {"rtol", required_argument, 0, O_RTOL},
                                         {"atol", required_argument, 0, O_ATOL},
                                         {"atol-length", required_argument, 0, O_ATOL_LEN},
                                         {"atol-angle", required_argument, 0, O_ATOL_ANG},
                                         {"initial-step", required_argument, 0, O_H0},
                                         {"max-step", required_argument, 0, O_HMAX},
                                         {"max-order", required_argument, 0, O_ORDER},
                                         {"jacobian", required_argument, 0, O_JAC},
                                         {"contact-law", required_argument, 0, O_LAW},
                                         {"friction", required_argument, 0, O_MU},
                                         {"ligament-scale", required_argument, 0, O_LIG},
                                         {"damping", required_argument, 0, O_DAMP},
                                         {"partial-elements", required_argument, 0, O_PARTIAL_EL},
                                         {"no-contact", no_argument, 0, O_NOCONTACT},
                                         {"start-offset", required_argument, 0, O_OFFSET},
                                         {"start-velocity", required_argument, 0, O_VEL},
                                         {"leave-distance", required_argument, 0, O_LEAVE},
                                         {"collapse-length", required_argument, 0, O_COLLAPSE},
                                         {"keep-going", no_argument, 0, O_KEEP},
                                         {"allow-partial", no_argument, 0, O_PARTIAL},
                                         {"cache-radius", required_argument, 0, O_CACHE},
                                         {"threads", required_argument, 0, O_THREADS},
                                         {"exact-output", no_argument, 0, O_EXACT},
                                         {"no-progress", no_argument, 0, O_NOPROG},
                                         {"help", no_argument, 0, O_HELP},
                                         {0, 0, 0, 0}};
    const char *eq_path = NULL, *report_path = NULL;
    double duration = 0, outstep = 0, rtol = 0, atol = 0, atol_len = 0, atol_ang = 0, h0 = 0, hmax = 0;
    double damping = -1, leave = 5, radius = 0.2, collapse = 0.5;
    double offset[6] = {0, 0, 0, 0, 0, 0}, vel[6] = {0, 0, 0, 0, 0, 0};
    long order = 5, threads = 1;
    int jac = INTEGRATE_JAC_ANALYTIC, partial_el = -1, no_contact = 0, exact = 0, keep_going = 0, progress = 1;
    int allow_partial = 0;
    experiment_overrides cli_ov;
    memset(&cli_ov, 0, sizeof cli_ov);
    opterr = 0;
    int c;
    while ((c = getopt_long(argc, argv, "", opts, NULL)) != -1) {
        double *target = NULL;
        const char *what = NULL;
        switch (c) {
        case O_EQ:
            eq_path = optarg;
            break;
        case O_REPORT:
            report_path = optarg;
            break;
        case O_DURATION: target = &duration, what = "--duration: expected a positive number of s"; break;
        case O_OUTSTEP: target = &outstep, what = "--output-step: expected a positive number of s"; break;
        case O_RTOL: target = &rtol, what = "--rtol: expected a positive number"; break;
        case O_ATOL: target = &atol, what = "--atol: expected a positive number"; break;
        case O_ATOL_LEN: target = &atol_len, what = "--atol-length: expected a positive number of mm"; break;
        case O_ATOL_ANG: target = &atol_ang, what = "--atol-angle: expected a positive number of rad"; break;
        case O_H0: target = &h0, what = "--initial-step: expected a positive number of s"; break;
        case O_HMAX: target = &hmax, what = "--max-step: expected a positive number of s"; break;
        case O_LEAVE: target = &leave, what = "--leave-distance: expected a positive number of mm"; break;
        case O_COLLAPSE:
            if (cli_double(optarg, &collapse) || !(collapse >= 0))
                return cli_usage(VERB, "--collapse-length: expected a number of mm >= 0, got \"%s\"", optarg);
            break;
        case O_ORDER:
            if (cli_long(optarg, &order) || order < 1 || order > 5)
                return cli_usage(VERB, "--max-order: expected 1..5, got \"%s\"", optarg);
            break;
        case O_JAC:
            if (!strcmp(optarg, "analytic"))
                jac = INTEGRATE_JAC_ANALYTIC;
            else if (!strcmp(optarg, "dq"))
                jac = INTEGRATE_JAC_DQ;
            else
                return cli_usage(VERB, "--jacobian: expected analytic or dq, got \"%s\"", optarg);
            break;
        case O_LAW:
            if (strcmp(optarg, "linear") && strcmp(optarg, "nonlinear"))
                return cli_usage(VERB, "--contact-law: expected linear or nonlinear, got \"%s\"", optarg);
            cli_ov.set_law = 1;
            cli_ov.nonlinear = !strcmp(optarg, "nonlinear");
            break;
        case O_MU:
            if (cli_double(optarg, &cli_ov.friction) || cli_ov.friction < 0)
                return cli_usage(VERB, "--friction: expected a number >= 0, got \"%s\"", optarg);
            cli_ov.set_friction = 1;
            break;
        case O_LIG:
            if (cli_double(optarg, &cli_ov.ligament_scale) || !(cli_ov.ligament_scale > 0))
                return cli_usage(VERB, "--ligament-scale: expected a positive number, got \"%s\"", optarg);
            cli_ov.set_ligament_scale = 1;
            break;
        case O_DAMP:
            if (cli_double(optarg, &damping) || damping < 0)
                return cli_usage(VERB, "--damping: expected a number >= 0, got \"%s\"", optarg);
            break;
        case O_PARTIAL_EL:
            if (strcmp(optarg, "on") && strcmp(optarg, "off"))
                return cli_usage(VERB, "--partial-elements: expected on or off, got \"%s\"", optarg);
            partial_el = !strcmp(optarg, "on");
            break;
        case O_NOCONTACT:
            no_contact = 1;
            break;
        case O_OFFSET:
            if (cli_doubles(optarg, offset, 6))
                return cli_usage(VERB, "--start-offset: expected RX,RY,RZ,TX,TY,TZ, got \"%s\"", optarg);
            break;
        case O_VEL:
            if (cli_doubles(optarg, vel, 6))
                return cli_usage(VERB, "--start-velocity: expected VX,VY,VZ,WX,WY,WZ, got \"%s\"", optarg);
            break;
        case O_KEEP:
            keep_going = 1;
            break;
        case O_PARTIAL:
            allow_partial = 1;
            break;
        case O_CACHE:
            if (cli_double(optarg, &radius) || radius < 0)
                return cli_usage(VERB, "--cache-radius: expected a number of mm >= 0, got \"%s\"", optarg);
            break;
        case O_THREADS:
            if (cli_long(optarg, &threads) || threads < 1 || threads > 2)
                return cli_usage(VERB, "--threads: expected 1 or 2, got \"%s\"", optarg);
            break;
        case O_EXACT:
            exact = 1;
            break;
        case O_NOPROG:
            progress = 0;
            break;
        case O_HELP:
            usage();
            return 0;
        default:
            return cli_usage(VERB, "unknown or incomplete option \"%s\"", argv[optind - 1]);
        }
        if (target && (cli_double(optarg, target) || !(*target > 0)))
            return cli_usage(VERB, "%s, got \"%s\"", what, optarg);
    }
    if (argc - optind != 3)
        return cli_usage(VERB, "expected MODEL.json EXPERIMENT.json OUT.csv");
    if (allow_partial && !report_path)
        return cli_usage(VERB, "--allow-partial needs --report (the report records the outcome)");
    const char *model_path = argv[optind], *exp_path = argv[optind + 1], *out_path = argv[optind + 2];

    sd_error err;
    sd_error_clear(&err);
    model m;
    experiment e;
    memset(&e, 0, sizeof e);
    sd_status s = model_load(model_path, eq_path, &m, &err);
    if (s)
        return cli_fail(VERB, &err);
    if ((s = experiment_load(exp_path, &e, &err)) ||
        (s = experiment_check_muscles(&e, m.mus, m.n_mus, exp_path, &err))) {
        model_free(&m);
        experiment_free(&e);
        return cli_fail(VERB, &err);
    }
    experiment_overrides ov = simulate_merge_overrides(&e.overrides, &cli_ov);
    simulate_apply_overrides(&m, &ov);
    if (damping >= 0)
        m.contact.damping = damping;
    if (partial_el >= 0)
        m.contact.partial_elements = partial_el;
    if (no_contact)
        m.contact_on = 0;

    simulate_options o = simulate_defaults(&m, &e);
    if (duration > 0) o.duration = duration;
    if (outstep > 0) o.ip.output_step = outstep;
    if (rtol > 0) o.ip.rtol = rtol;
    if (atol > 0) o.ip.atol_length = o.ip.atol_angle = atol;
    if (atol_len > 0) o.ip.atol_length = atol_len;
    if (atol_ang > 0) o.ip.atol_angle = atol_ang;
    if (h0 > 0) o.ip.initial_step = h0;
    if (hmax > 0) o.ip.max_step = hmax;
    o.max_order = (int)order;
    o.jacobian = (integrate_jacobian)jac;
    o.leave_distance = leave;
    o.collapse_length = collapse;
    o.keep_going = keep_going;
    o.cache_radius = radius;
    o.threads = (int)threads;
    o.exact_output = exact;
    euler_xyz rot = {rad_from_deg(offset[0]), rad_from_deg(offset[1]), rad_from_deg(offset[2])};
    o.start.pose = xform_make(mat3_mul(euler_to_mat3(rot), xform_rot(m.start_pose)),
                              vec3_add(xform_trans(m.start_pose), vec3_make(offset[3], offset[4], offset[5])));
    o.start.v = vec3_make(vel[0], vel[1], vel[2]);
    o.start.w = vec3_make(vel[3], vel[4], vel[5]);
    char label[256];
    snprintf(label, sizeof label, "saddle-%s: %s", VERB, e.name);
    o.progress = progress ? label : NULL;

    char partial[4096];
    partial_name(out_path, partial, sizeof partial);
    atomic_file af;
    simulate_result r;
    memset(&r, 0, sizeof r);
    if ((s = atomic_file_open(&af, out_path, "w", &err))) {
        model_free(&m);
        experiment_free(&e);
        return cli_fail(VERB, &err);
    }
    s = simulate_run(&m, &e, &o, af.fp, &r, &err);
    int ok = !s && r.complete && r.physiological;
    sd_error cerr;
    sd_error_clear(&cerr);
    if (ok) {
        if (atomic_file_close(&af, 1, &cerr))
            ok = 0, s = cerr.code, err = cerr;
        else
            remove(partial);
    } else if (s == SD_OK || s == SD_EFAIL) {
        /* Keep what was computed, under a name that says it is partial. */
        int wr = fclose(af.fp);
        af.fp = NULL;
        if (wr || atomic_commit(af.tmp, partial, &cerr))
            fprintf(stderr, "saddle-%s: %s: cannot keep the partial results\n", VERB, partial);
        remove(out_path);
    } else {
        atomic_file_close(&af, 0, &cerr);
    }
    int reported = 0;
    if (r.problems && (s == SD_OK || s == SD_EFAIL)) {
        size_t i;
        json_t *p;
        json_array_foreach(r.problems, i, p)
            fprintf(stderr, "saddle-%s: %s: %s\n", VERB, exp_path, json_string_value(p));
        if (report_path) {
            json_t *rep = simulate_report(&e, &r);
            json_object_set_new(rep, "version", json_string(SADDLE_VERSION));
            json_t *in = json_object();
            json_object_set_new(in, "model", json_string(model_path));
            json_object_set_new(in, "equilibrium", eq_path ? json_string(eq_path) : json_null());
            json_object_set_new(in, "experiment", json_string(exp_path));
            json_object_set_new(in, "csv", json_string(ok ? out_path : partial));
            json_object_set_new(rep, "inputs", in);
            json_object_set_new(rep, "overrides", simulate_overrides_json(&ov));
            json_object_set_new(rep, "parameters", parameters_json(&m, &o, offset));
            if (report_write(rep, report_path, &cerr)) {
                fprintf(stderr, "saddle-%s: %s\n", VERB, cerr.msg);
                if (!s)
                    s = SD_EFAIL, ok = 0;
            } else
                reported = 1;
            json_decref(rep);
        }
    }
    int rc = 0;
    if (s)
        rc = cli_fail(VERB, &err);
    else if (!ok) {
        fprintf(stderr, "saddle-%s: %s: %s; partial results in %s\n", VERB, exp_path,
                r.physiological ? "the run did not complete" : "the motion is not physiological", partial);
        rc = 1;
    }
    /* The stop is the run's recorded outcome, not a failure of the stage. */
    if (rc == 1 && allow_partial && reported && !r.complete) {
        fprintf(stderr, "saddle-%s: %s: recorded as incomplete (\"complete\": false in %s)\n", VERB, exp_path,
                report_path);
        rc = 0;
    }
    simulate_result_free(&r);
    model_free(&m);
    experiment_free(&e);
    return rc;
}
