/* saddle-contact: evaluate the cartilage contact (modified PCM, SPEC §6.1)
 * between an MC1 and a TZ surface at one relative pose and print every
 * output as JSON; --repeat N times the evaluation. */
#include <getopt.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "cli.h"
#include "contact.h"
#include "contact_io.h"
#include "jsonio.h"
#include "report.h"
#include "tables.h"

static const char *VERB = "contact";

static void usage(void)
{
    printf("Usage: saddle-contact [options] MC1.ply TZ.ply POSE.json\n"
           "\n"
           "Evaluate the cartilage contact of SPEC §6.1 (thesis §2.3.2, §3.2.2) between the MC1\n"
           "surface (moving body) and the TZ surface (fixed; the ground frame), each given in its\n"
           "own body frame, and print every output as JSON on stdout: active elements, contact\n"
           "area, max and area-weighted mean penetration, force and moment on MC1 (TZ frame and\n"
           "MC1 frame; moment about the MC1 frame origin), centre of pressure (TZ frame),\n"
           "elements on the nonlinear law's tangent, and each pass of two-pass mode.\n"
           "\n"
           "POSE.json: {\"matrix\": [[4 numbers] x 4], the pose of the MC1 surface frame in the TZ\n"
           "surface frame (x_TZ = matrix * x_MC1, mm), optional \"velocity\": [3] of the MC1 origin\n"
           "relative to TZ in the TZ frame (mm/s) and \"angular_velocity\": [3] in the MC1 frame\n"
           "(rad/s)}.\n"
           "\n"
           "Options (defaults in brackets; force-law constants from the constants file):\n"
           "  --constants FILE     constants [$SADDLE_DATA or the source tree's data/constants.json]\n"
           "  --law L              nonlinear (eq. 3.50) or linear (eq. 3.48) [nonlinear]\n"
           "  --mode M             two-pass, mc1-master or tz-master [two-pass]\n"
           "  --friction MU        friction coefficient, 0 = off [constants: 0]\n"
           "  --damping D          damping d, N s/mm^3 [constants: 0.0015]\n"
           "  --search-distance S  longest ray, mm [constants, else 4 h = 4]\n"
           "  --partial-elements on|off\n"
           "                       an element partly in contact integrates its penetration over\n"
           "                       the part in contact (sim/contact.h) [constants: off]\n"
           "  --rim-fade W         weigh elements within W mm of a surface's rim down to 0 at the\n"
           "                       rim (sim/contact.h); 0: off [constants]\n"
           "  --velocity VX,VY,VZ  override the pose file's velocity, mm/s\n"
           "  --angular-velocity WX,WY,WZ\n"
           "                       override the pose file's angular velocity, rad/s\n"
           "  --repeat N           time N evaluations and add \"timing\": median, mean and minimum\n"
           "                       microseconds per evaluation, searching the trees every time\n"
           "                       (\"cold\"), with the coherence cache at this pose (\"warm\"), and\n"
           "                       with the cache along a steady screw motion of --walk steps [0: off]\n"
           "  --walk DEG,MM        steps of that motion: rotation (degrees, about a fixed axis through\n"
           "                       the MC1 origin) and translation (mm) per evaluation, like an\n"
           "                       integrator's successive states [0.002,0.002]\n"
           "  --cache-radius R     radius of the coherence cache, mm [0.05]\n"
           "  --threads N          the cached evaluations on 1 or 2 threads (the passes' elements shared) [1]\n"
           "  --report FILE        JSON side file: inputs, parameters, the result [none]\n"
           "  --help               this text\n"
           "\n"
           "Exit status: 0 success, 2 usage error, 3 invalid input data (a pose that is not rigid,\n"
           "a mesh without faces, a surface over 1 m across), 1 other failure.\n");
}

static double now_us(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec * 1e6 + ts.tv_nsec * 1e-3;
}

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* One step along a steady screw motion, like an integrator's successive
 * states: rotation by walk[0] degrees about a fixed axis through the MC1
 * origin and translation by walk[1] mm along a fixed direction (both drawn
 * once from a seeded xorshift: deterministic). */
static void walk_step(contact_motion *m, const double walk[2], const vec3 *axis, const vec3 *dir)
{
    mat3 R = mat3_mul(mat3_axis_angle(*axis, rad_from_deg(walk[0])), xform_rot(m->pose));
    m->pose = xform_make(mat3_orthonormalize(R), vec3_axpy(walk[1], *dir, xform_trans(m->pose)));
}

static vec3 random_unit(unsigned long long *state)
{
    double u[3];
    for (int i = 0; i < 3; i++) {
        *state ^= *state << 13;
        *state ^= *state >> 7;
        *state ^= *state << 17;
        u[i] = (double)(*state >> 11) / 9007199254740992.0 * 2 - 1;
    }
    return vec3_unit(vec3_make(u[0], u[1], u[2] + 1e-9));
}

static json_t *time_series(double *t, long n)
{
    double sum = 0;
    for (long i = 0; i < n; i++)
        sum += t[i];
    qsort(t, (size_t)n, sizeof *t, cmp_double);
    json_t *o = json_object();
    json_object_set_new(o, "median_us", json_real(t[n / 2]));
    json_object_set_new(o, "mean_us", json_real(sum / (double)n));
    json_object_set_new(o, "min_us", json_real(t[0]));
    json_object_set_new(o, "evaluations_per_s", json_real(1e6 / t[n / 2]));
    return o;
}

static sd_status timing(const contact_surface *mc1, const contact_surface *tz, const contact_params *p,
                        const contact_motion *mo, long n, const double walk[2], double radius, int threads,
                        json_t *out, sd_error *err)
{
    double *t = malloc((size_t)n * sizeof *t);
    contact_cache *cache = NULL;
    sd_status s = t ? contact_cache_new(mc1, tz, radius, &cache, err)
                    : sd_fail(err, SD_EFAIL, "out of memory for --repeat %ld", n);
    if (!s && (s = contact_cache_set_threads(cache, threads, err)))
        contact_cache_free(cache);
    if (s) {
        free(t);
        return s;
    }
    contact_result r;
    json_t *tm = json_object();
    json_object_set_new(tm, "repeat", json_integer(n));
    for (long i = 0; i < n; i++) {
        double t0 = now_us();
        contact_eval(mc1, tz, p, mo, NULL, &r, NULL);
        t[i] = now_us() - t0;
    }
    json_object_set_new(tm, "cold", time_series(t, n));
    contact_eval(mc1, tz, p, mo, cache, &r, NULL);     /* fills the cache */
    for (long i = 0; i < n; i++) {
        double t0 = now_us();
        contact_eval(mc1, tz, p, mo, cache, &r, NULL);
        t[i] = now_us() - t0;
    }
    json_object_set_new(tm, "warm", time_series(t, n));
    contact_motion m = *mo;
    unsigned long long state = 88172645463325252ULL;
    vec3 axis = random_unit(&state), dir = random_unit(&state);
    size_t w0, c0, w1, c1;
    contact_cache_stats(cache, &w0, &c0);
    for (long i = 0; i < n; i++) {
        walk_step(&m, walk, &axis, &dir);
        double t0 = now_us();
        contact_eval(mc1, tz, p, &m, cache, &r, NULL);
        t[i] = now_us() - t0;
    }
    contact_cache_stats(cache, &w1, &c1);
    json_t *wk = time_series(t, n);
    json_object_set_new(wk, "step_deg", json_real(walk[0]));
    json_object_set_new(wk, "step_mm", json_real(walk[1]));
    json_object_set_new(wk, "cached_fraction", json_real(w1 - w0 + c1 - c0 ? (double)(w1 - w0) / (double)(w1 - w0 + c1 - c0) : 0));
    json_object_set_new(tm, "walk", wk);
    json_object_set_new(tm, "cache_radius_mm", json_real(radius));
    json_object_set_new(tm, "threads", json_integer(threads));
    json_object_set_new(out, "timing", tm);
    contact_cache_free(cache);
    free(t);
    return SD_OK;
}

int main(int argc, char **argv)
{
    static const struct option opts[] = {{"constants", required_argument, 0, 'C'},
                                         {"law", required_argument, 0, 'l'},
                                         {"mode", required_argument, 0, 'm'},
                                         {"friction", required_argument, 0, 'f'},
                                         {"damping", required_argument, 0, 'd'},
                                         {"search-distance", required_argument, 0, 's'},
                                         {"partial-elements", required_argument, 0, 'p'},
                                         {"rim-fade", required_argument, 0, 'F'},
                                         {"velocity", required_argument, 0, 'v'},
                                         {"angular-velocity", required_argument, 0, 'w'},
                                         {"repeat", required_argument, 0, 'n'},
                                         {"walk", required_argument, 0, 'k'},
                                         {"cache-radius", required_argument, 0, 'r'},
                                         {"threads", required_argument, 0, 'T'},
                                         {"report", required_argument, 0, 'R'},
                                         {"help", no_argument, 0, 'h'},
                                         {0, 0, 0, 0}};
    const char *constants_path = NULL, *report_path = NULL;
    int law = -1, mode = -1, partial = -1, have_v = 0, have_w = 0;
    double mu = -1, damping = -1, search = -1, fade = -1, vel[3], ang[3];
    long repeat = 0, threads = 1;
    double walk[2] = {0.002, 0.002}, radius = 0.05;
    opterr = 0;
    int c;
    while ((c = getopt_long(argc, argv, "", opts, NULL)) != -1) {
        switch (c) {
        case 'C':
            constants_path = optarg;
            break;
        case 'l':
            if (strcmp(optarg, "linear") && strcmp(optarg, "nonlinear"))
                return cli_usage(VERB, "--law: expected linear or nonlinear, got \"%s\"", optarg);
            law = strcmp(optarg, "nonlinear") == 0;
            break;
        case 'm':
            if (!strcmp(optarg, "two-pass"))
                mode = CONTACT_TWO_PASS;
            else if (!strcmp(optarg, "mc1-master"))
                mode = CONTACT_MC1_MASTER;
            else if (!strcmp(optarg, "tz-master"))
                mode = CONTACT_TZ_MASTER;
            else
                return cli_usage(VERB, "--mode: expected two-pass, mc1-master or tz-master, got \"%s\"", optarg);
            break;
        case 'f':
            if (cli_double(optarg, &mu) || mu < 0)
                return cli_usage(VERB, "--friction: expected a number >= 0, got \"%s\"", optarg);
            break;
        case 'd':
            if (cli_double(optarg, &damping) || damping < 0)
                return cli_usage(VERB, "--damping: expected a number >= 0, got \"%s\"", optarg);
            break;
        case 's':
            if (cli_double(optarg, &search) || !(search > 0))
                return cli_usage(VERB, "--search-distance: expected a positive number of mm, got \"%s\"", optarg);
            break;
        case 'p':
            if (strcmp(optarg, "on") && strcmp(optarg, "off"))
                return cli_usage(VERB, "--partial-elements: expected on or off, got \"%s\"", optarg);
            partial = !strcmp(optarg, "on");
            break;
        case 'F':
            if (cli_double(optarg, &fade) || !(fade >= 0))
                return cli_usage(VERB, "--rim-fade: expected a number of mm >= 0, got \"%s\"", optarg);
            break;
        case 'v':
            if (cli_doubles(optarg, vel, 3))
                return cli_usage(VERB, "--velocity: expected VX,VY,VZ, got \"%s\"", optarg);
            have_v = 1;
            break;
        case 'w':
            if (cli_doubles(optarg, ang, 3))
                return cli_usage(VERB, "--angular-velocity: expected WX,WY,WZ, got \"%s\"", optarg);
            have_w = 1;
            break;
        case 'n':
            if (cli_long(optarg, &repeat) || repeat < 0 || repeat > 100000000)
                return cli_usage(VERB, "--repeat: expected an integer 0..100000000, got \"%s\"", optarg);
            break;
        case 'k':
            if (cli_doubles(optarg, walk, 2) || walk[0] < 0 || walk[1] < 0)
                return cli_usage(VERB, "--walk: expected DEG,MM >= 0, got \"%s\"", optarg);
            break;
        case 'r':
            if (cli_double(optarg, &radius) || !(radius > 0))
                return cli_usage(VERB, "--cache-radius: expected a positive number of mm, got \"%s\"", optarg);
            break;
        case 'T':
            if (cli_long(optarg, &threads) || threads < 1 || threads > 2)
                return cli_usage(VERB, "--threads: expected 1 or 2, got \"%s\"", optarg);
            break;
        case 'R':
            report_path = optarg;
            break;
        case 'h':
            usage();
            return 0;
        default:
            return cli_usage(VERB, "unknown or incomplete option \"%s\"", argv[optind - 1]);
        }
    }
    if (argc - optind != 3)
        return cli_usage(VERB, "expected MC1.ply TZ.ply POSE.json");
    const char *mc1_path = argv[optind], *tz_path = argv[optind + 1], *pose_path = argv[optind + 2];

    char cpath[4096];
    if (!constants_path) {
        snprintf(cpath, sizeof cpath, "%s/constants.json", tables_data_dir());
        constants_path = cpath;
    }
    sd_error err;
    sd_error_clear(&err);
    json_t *constants = NULL;
    contact_params p;
    contact_motion mo;
    contact_surface *mc1 = NULL, *tz = NULL;
    sd_status s = constants_read(constants_path, &constants, &err);
    if (!s)
        s = contact_params_load(constants, constants_path, &p, &err);
    double pe = 0;                      /* optional in the constants: the partial-element quadrature */
    if (!s && json_object_get(json_object_get(constants, "contact"), "partial_elements") &&
        !(s = constants_value(constants, "contact", "partial_elements", "1", &pe, constants_path, &err)) && pe != 0 &&
        pe != 1)
        s = sd_fail(&err, SD_EDATA, "%s: contact: partial_elements must be 0 or 1", constants_path);
    p.partial_elements = pe == 1;
    if (!s) {
        if (partial >= 0)
            p.partial_elements = partial;
        if (law >= 0)
            p.nonlinear = law;
        if (mode >= 0)
            p.mode = (contact_mode)mode;
        if (mu >= 0)
            p.mu = mu;
        if (damping >= 0)
            p.damping = damping;
        if (search > 0)
            p.search_distance = search;
        if (fade >= 0)
            p.rim_fade = fade;
        s = contact_read_motion(pose_path, &mo, &err);
    }
    if (!s) {
        if (have_v)
            mo.v = vec3_make(vel[0], vel[1], vel[2]);
        if (have_w)
            mo.w = vec3_make(ang[0], ang[1], ang[2]);
        s = contact_read_surface(mc1_path, &mc1, &err);
    }
    if (!s)
        s = contact_read_surface(tz_path, &tz, &err);
    json_t *out = NULL;
    if (!s) {
        contact_result r, pass[2];
        contact_eval(mc1, tz, &p, &mo, NULL, &r, pass);
        out = contact_result_json(&r);
        json_t *passes = json_object();
        if (p.mode != CONTACT_TZ_MASTER)
            json_object_set_new(passes, "mc1_master", contact_result_json(&pass[0]));
        if (p.mode != CONTACT_MC1_MASTER)
            json_object_set_new(passes, "tz_master", contact_result_json(&pass[1]));
        json_object_set_new(out, "passes", passes);
        json_object_set_new(out, "mc1_faces", json_integer((json_int_t)contact_surface_faces(mc1)));
        json_object_set_new(out, "tz_faces", json_integer((json_int_t)contact_surface_faces(tz)));
        if (repeat > 0)
            s = timing(mc1, tz, &p, &mo, repeat, walk, radius, (int)threads, out, &err);
    }
    if (!s) {
        char *text = json_dumps(out, JSON_INDENT(2) | JSON_PRESERVE_ORDER | JSON_REAL_PRECISION(17));
        if (!text || fputs(text, stdout) == EOF || fputc('\n', stdout) == EOF)
            s = sd_fail(&err, SD_EFAIL, "cannot write the result to stdout");
        free(text);
    }
    if (!s && report_path) {
        json_t *rep = report_new(VERB);
        json_object_set_new(report_inputs(rep), "mc1", json_string(mc1_path));
        json_object_set_new(report_inputs(rep), "tz", json_string(tz_path));
        json_object_set_new(report_inputs(rep), "pose", json_string(pose_path));
        json_object_set_new(report_inputs(rep), "constants", json_string(constants_path));
        json_t *pj = contact_params_json(&p);
        json_object_update(report_parameters(rep), pj);
        json_decref(pj);
        json_object_update(report_summary(rep), out);
        s = report_write(rep, report_path, &err);
        json_decref(rep);
    }
    json_decref(out);
    json_decref(constants);
    contact_surface_free(mc1);
    contact_surface_free(tz);
    return s ? cli_fail(VERB, &err) : 0;
}
