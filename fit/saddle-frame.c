/* saddle-frame: bone frames on the reference surfaces (SPEC §4): PCA
 * frames of MC1, MC2, MC3 and the paraboloid frame of TZ. */
#include <getopt.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cli.h"
#include "frame.h"
#include "jsonio.h"
#include "report.h"
#include "surf_io.h"

static const char *VERB = "frame";

static void usage(void)
{
    printf("Usage: saddle-frame [options] TZ.ply MC1.ply MC2.ply MC3.ply OUT.json\n"
           "\n"
           "Bone frames on the reference surfaces, in the reference image's mm (SPEC §4):\n"
           "helpers d = unit(c_MC1 - c_TZ), u = unit(c_MC2 - c_MC1), p = unit(d x u) from the\n"
           "surface centroids; MC1, MC2, MC3 by principal components (eq. 3.22-3.26: y = e1,\n"
           "z = e2, x = e3; y away from the carpus, x.x_TZ > 0 for MC1, x.p > 0 for MC2/MC3);\n"
           "TZ by the paraboloid of eq. 3.27-3.32 fitted to its articular vertices V_S (TZ\n"
           "vertices near MC1 whose normal faces MC1, largest connected patch): the frame\n"
           "pose with p_b = p_d = p_e = p_f = 0 and the best fit (NLopt BOBYQA search of the\n"
           "axis, the origin on the stationary point), optionally with quartic terms (--terms);\n"
           "z_P out of the bone, x_P convex (p_a < 0); TZ origin = the centre of the convex\n"
           "circle, y = z_P, x = x_P (flipped with z so that x.p > 0), z = x x y.\n"
           "\n"
           "  --select-distance D   V_S: TZ vertices within D mm of MC1 [2 mm beyond the\n"
           "                        smallest TZ-MC1 distance]\n"
           "  --select-extra E      the 2 mm of the default above [2]\n"
           "  --select-sphere cx,cy,cz,r\n"
           "                        V_S: the TZ vertices inside this sphere instead (mm)\n"
           "  --select-vertices F   V_S: the TZ vertex indices listed in the JSON file F,\n"
           "                        {\"vertices\": [i, ...]}, instead\n"
           "  --terms quartic|quadric\n"
           "                        fit the quadric plus x^4, x^3y, x^2y^2, xy^3, y^4 (so that\n"
           "                        a circular, not parabolic, profile does not bias the\n"
           "                        axis; on the phantom TZ axes within 1.4 deg instead of 3.8,\n"
           "                        best with --window off), or the quadric of eq. 3.27 alone\n"
           "                        [quadric]\n"
           "  --window on|off       fit in the part of V_S symmetric about the vertex [on]\n"
           "  --taper T             window weight ramp inside its edge, mm [2]\n"
           "  --complete mirror|off fit again on V_S completed by the TZ vertices whose mirror\n"
           "                        image along the concave direction lies in V_S and that lie\n"
           "                        near the fitted surface, so that the patch covers both\n"
           "                        rims of the valley alike (best with --terms quartic\n"
           "                        --window off; the convex circle is still fitted to V_S) [off]\n"
           "  --complete-bin B      cell of the mirror test, mm [0.5]\n"
           "  --complete-tol T      distance from the fitted surface, mm [0.5]\n"
           "  --radius circle|paraboloid\n"
           "                        the convex circle: fitted to the convex profile of V_S\n"
           "                        (unbiased for a circular arc), or r = 1/(2|p_a|) of\n"
           "                        eq. 3.32, origin = vertex - r z_P (the thesis) [circle]\n"
           "  --pca surface|vertices\n"
           "                        PCA moments integrated over the surface, or of the\n"
           "                        vertices with weight 1 (eq. 3.22 literally) [surface]\n"
           "  --ambiguity F         relative eigenvalue gap flagged as ambiguous [0.05]\n"
           "  --min-vertices N      fewer articular vertices are flagged [100]\n"
           "  --no-restart-check    skip the rerun of the TZ search from a perturbed start\n"
           "  --patch F.ply         also write the articular patch V_S (an open mesh)\n"
           "  --fitted-patch F.ply  also write the patch the paraboloid was fitted to (V_S, or\n"
           "                        V_S and its completion with --complete mirror)\n"
           "  --report F            JSON side file: parameters and summary\n"
           "  --help                this text\n"
           "\n"
           "OUT.json: per bone origin, axes (rows x, y, z), matrix (4x4 frame -> reference mm,\n"
           "columns x, y, z, origin), euler_deg (R = Rx Ry Rz, for display), det; for TZ also\n"
           "r, the paraboloid, the selection, convergence figures, saddle (and saddle_why),\n"
           "ambiguous (and why) and warnings; for MC1-3 the eigenvalues and ambiguous.\n"
           "Exit: 0 ok, 2 usage, 3 invalid input, 1 other.\n");
}

static int read_vertex_list(const char *path, uint32_t **out, size_t *n, sd_error *err)
{
    json_t *root;
    sd_status s = jsonio_read(path, &root, err);
    if (s)
        return s;
    json_t *a = json_object_get(root, "vertices");
    if (!json_is_array(a) || json_array_size(a) == 0) {
        json_decref(root);
        return sd_fail(err, SD_EDATA, "%s: expected {\"vertices\": [index, ...]} with at least one index", path);
    }
    size_t k = json_array_size(a);
    uint32_t *v = malloc(k * sizeof *v);
    if (!v) {
        json_decref(root);
        return sd_fail(err, SD_EFAIL, "%s: out of memory", path);
    }
    for (size_t i = 0; i < k; i++) {
        json_t *e = json_array_get(a, i);
        if (!json_is_integer(e) || json_integer_value(e) < 0 || json_integer_value(e) > (json_int_t)UINT32_MAX) {
            free(v);
            json_decref(root);
            return sd_fail(err, SD_EDATA, "%s: vertices[%lu] is not a vertex index", path, (unsigned long)i);
        }
        v[i] = (uint32_t)json_integer_value(e);
    }
    json_decref(root);
    *out = v;
    *n = k;
    return SD_OK;
}

static sd_status write_patch(const char *path, const artic_patch *pt, sd_error *err)
{
    mesh pm = {0};
    sd_status s = mesh_alloc(&pm, pt->n, pt->nf, err);
    if (!s) {
        memcpy(pm.v, pt->p, 3 * pt->n * sizeof *pm.v);
        memcpy(pm.f, pt->f, 3 * pt->nf * sizeof *pm.f);
        s = mesh_write(path, &pm, err);
    }
    mesh_free(&pm);
    return s;
}

int main(int argc, char **argv)
{
    enum { O_DIST = 1, O_EXTRA, O_SPHERE, O_VERTS, O_TERMS, O_WINDOW, O_TAPER, O_COMPLETE, O_CBIN, O_CTOL, O_RADIUS,
           O_PCA, O_AMB, O_MINV, O_NORESTART, O_PATCH, O_FITTED, O_REPORT, O_HELP };
    static const struct option opts[] = {{"select-distance", required_argument, 0, O_DIST},
                                         {"select-extra", required_argument, 0, O_EXTRA},
                                         {"select-sphere", required_argument, 0, O_SPHERE},
                                         {"select-vertices", required_argument, 0, O_VERTS},
                                         {"terms", required_argument, 0, O_TERMS},
                                         {"window", required_argument, 0, O_WINDOW},
                                         {"taper", required_argument, 0, O_TAPER},
                                         {"complete", required_argument, 0, O_COMPLETE},
                                         {"complete-bin", required_argument, 0, O_CBIN},
                                         {"complete-tol", required_argument, 0, O_CTOL},
                                         {"radius", required_argument, 0, O_RADIUS},
                                         {"pca", required_argument, 0, O_PCA},
                                         {"ambiguity", required_argument, 0, O_AMB},
                                         {"min-vertices", required_argument, 0, O_MINV},
                                         {"no-restart-check", no_argument, 0, O_NORESTART},
                                         {"patch", required_argument, 0, O_PATCH},
                                         {"fitted-patch", required_argument, 0, O_FITTED},
                                         {"report", required_argument, 0, O_REPORT},
                                         {"help", no_argument, 0, O_HELP},
                                         {0, 0, 0, 0}};
    frame_params p;
    frame_defaults(&p);
    const char *report_path = NULL, *verts_path = NULL, *patch_path = NULL, *fitted_path = NULL;
    int modes = 0;
    long lv;
    opterr = 0;
    int c;
    while ((c = getopt_long(argc, argv, "", opts, NULL)) != -1) {
        switch (c) {
        case O_DIST:
            if (cli_double(optarg, &p.select.distance) || !(p.select.distance > 0))
                return cli_usage(VERB, "--select-distance: expected a positive number of mm, got \"%s\"", optarg);
            break;
        case O_EXTRA:
            if (cli_double(optarg, &p.select.extra) || !(p.select.extra >= 0))
                return cli_usage(VERB, "--select-extra: expected a number of mm >= 0, got \"%s\"", optarg);
            break;
        case O_SPHERE:
            if (cli_doubles(optarg, p.select.sphere, 4) || !(p.select.sphere[3] > 0))
                return cli_usage(VERB, "--select-sphere: expected cx,cy,cz,r with r > 0, got \"%s\"", optarg);
            p.select.mode = ARTIC_SPHERE;
            modes++;
            break;
        case O_VERTS:
            verts_path = optarg;
            p.select.mode = ARTIC_VERTICES;
            modes++;
            break;
        case O_TERMS:
            if (strcmp(optarg, "quartic") == 0)
                p.parab.quartic = 1;
            else if (strcmp(optarg, "quadric") == 0)
                p.parab.quartic = 0;
            else
                return cli_usage(VERB, "--terms: expected quartic or quadric, got \"%s\"", optarg);
            break;
        case O_WINDOW:
            if (strcmp(optarg, "on") == 0)
                p.parab.window = 1;
            else if (strcmp(optarg, "off") == 0)
                p.parab.window = 0;
            else
                return cli_usage(VERB, "--window: expected on or off, got \"%s\"", optarg);
            break;
        case O_TAPER:
            if (cli_double(optarg, &p.parab.taper) || !(p.parab.taper >= 0))
                return cli_usage(VERB, "--taper: expected a number of mm >= 0, got \"%s\"", optarg);
            break;
        case O_COMPLETE:
            if (strcmp(optarg, "mirror") == 0)
                p.complete = 1;
            else if (strcmp(optarg, "off") == 0)
                p.complete = 0;
            else
                return cli_usage(VERB, "--complete: expected mirror or off, got \"%s\"", optarg);
            break;
        case O_CBIN:
            if (cli_double(optarg, &p.complete_bin) || !(p.complete_bin > 0))
                return cli_usage(VERB, "--complete-bin: expected a positive number of mm, got \"%s\"", optarg);
            break;
        case O_CTOL:
            if (cli_double(optarg, &p.complete_tol) || !(p.complete_tol > 0))
                return cli_usage(VERB, "--complete-tol: expected a positive number of mm, got \"%s\"", optarg);
            break;
        case O_RADIUS:
            if (strcmp(optarg, "paraboloid") == 0)
                p.radius = FRAME_RADIUS_PARABOLOID;
            else if (strcmp(optarg, "circle") == 0)
                p.radius = FRAME_RADIUS_CIRCLE;
            else
                return cli_usage(VERB, "--radius: expected circle or paraboloid, got \"%s\"", optarg);
            break;
        case O_PCA:
            if (strcmp(optarg, "surface") == 0)
                p.pca = PCA_SURFACE;
            else if (strcmp(optarg, "vertices") == 0)
                p.pca = PCA_VERTICES;
            else
                return cli_usage(VERB, "--pca: expected surface or vertices, got \"%s\"", optarg);
            break;
        case O_AMB:
            if (cli_double(optarg, &p.ambiguity) || !(p.ambiguity >= 0 && p.ambiguity < 1))
                return cli_usage(VERB, "--ambiguity: expected a fraction in [0, 1), got \"%s\"", optarg);
            break;
        case O_MINV:
            if (cli_long(optarg, &lv) || lv < 0)
                return cli_usage(VERB, "--min-vertices: expected an integer >= 0, got \"%s\"", optarg);
            p.min_vertices = (size_t)lv;
            break;
        case O_NORESTART:
            p.restart_check = 0;
            break;
        case O_PATCH:
            patch_path = optarg;
            break;
        case O_FITTED:
            fitted_path = optarg;
            break;
        case O_REPORT:
            report_path = optarg;
            break;
        case O_HELP:
            usage();
            return 0;
        default:
            return cli_usage(VERB, "unknown or incomplete option \"%s\"", argv[optind - 1]);
        }
    }
    if (modes > 1)
        return cli_usage(VERB, "--select-sphere and --select-vertices exclude each other");
    if (modes && !isnan(p.select.distance))
        return cli_usage(VERB, "--select-distance applies to the default selection only");
    if (argc - optind != 5)
        return cli_usage(VERB, "expected TZ.ply MC1.ply MC2.ply MC3.ply OUT.json");
    const char *in[4] = {argv[optind], argv[optind + 1], argv[optind + 2], argv[optind + 3]};
    const char *out_path = argv[optind + 4];

    sd_error err;
    sd_error_clear(&err);
    mesh m[4];
    memset(m, 0, sizeof m);
    uint32_t *verts = NULL;
    frame_result res;
    memset(&res, 0, sizeof res);
    sd_status s = SD_OK;
    int have_res = 0;
    if (verts_path) {
        s = read_vertex_list(verts_path, &verts, &p.select.nvertices, &err);
        p.select.vertices = verts;
    }
    for (int b = 0; b < 4 && !s; b++)
        s = surf_read_mesh(in[b], &m[b], &err);
    for (int b = 0; b < 4 && !s; b++)
        s = surf_require_closed(&m[b], in[b], "a bone frame needs the closed bone surface", &err);
    if (!s) {
        s = frame_compute(&m[0], &m[1], &m[2], &m[3], &p, &res, &err);
        if (s && res.failed_bone >= 0)
            surf_error_prefix(&err, in[res.failed_bone]);
        else if (s)
            surf_error_prefix(&err, in[0]);
        have_res = !s;
    }
    if (!s) {
        json_t *doc = json_object();
        json_object_set_new(doc, "stage", json_string("saddle-frame"));
        json_object_set_new(doc, "version", json_string(SADDLE_VERSION));
        json_t *ins = json_object();
        static const char *keys[4] = {"tz", "mc1", "mc2", "mc3"};
        for (int b = 0; b < 4; b++)
            json_object_set_new(ins, keys[b], json_string(in[b]));
        json_object_set_new(doc, "inputs", ins);
        json_t *fr = frame_result_json(&res, &p);
        json_object_update(doc, fr);
        json_decref(fr);
        s = jsonio_write(out_path, doc, &err);
        json_decref(doc);
    }
    if (!s && patch_path && (s = write_patch(patch_path, &res.tz.patch, &err)))
        remove(out_path);
    if (!s && fitted_path && (s = write_patch(fitted_path, p.complete ? &res.tz.completed : &res.tz.patch, &err))) {
        remove(out_path);
        if (patch_path)
            remove(patch_path);
    }
    if (!s && report_path) {
        json_t *r = report_new(VERB);
        static const char *keys[4] = {"tz", "mc1", "mc2", "mc3"};
        for (int b = 0; b < 4; b++)
            json_object_set_new(report_inputs(r), keys[b], json_string(in[b]));
        if (verts_path)
            json_object_set_new(report_inputs(r), "select_vertices", json_string(verts_path));
        json_t *par = report_parameters(r);
        static const char *modes_s[3] = {"distance", "sphere", "vertices"};
        json_object_set_new(par, "select_mode", json_string(modes_s[p.select.mode]));
        if (p.select.mode == ARTIC_DISTANCE) {
            json_object_set_new(par, "select_distance", isnan(p.select.distance) ? json_string("auto") : json_real(p.select.distance));
            json_object_set_new(par, "select_extra", json_real(p.select.extra));
        } else if (p.select.mode == ARTIC_SPHERE) {
            json_object_set_new(par, "select_sphere", jsonio_from_vector(p.select.sphere, 4));
        }
        json_object_set_new(par, "terms", json_string(p.parab.quartic ? "quartic" : "quadric"));
        json_object_set_new(par, "window", json_boolean(p.parab.window));
        json_object_set_new(par, "taper", json_real(p.parab.taper));
        json_object_set_new(par, "complete", json_string(p.complete ? "mirror" : "off"));
        json_object_set_new(par, "complete_bin", json_real(p.complete_bin));
        json_object_set_new(par, "complete_tol", json_real(p.complete_tol));
        json_object_set_new(par, "radius", json_string(p.radius == FRAME_RADIUS_CIRCLE ? "circle" : "paraboloid"));
        json_object_set_new(par, "pca", json_string(p.pca == PCA_VERTICES ? "vertices" : "surface"));
        json_object_set_new(par, "ambiguity", json_real(p.ambiguity));
        json_object_set_new(par, "min_vertices", json_integer((json_int_t)p.min_vertices));
        json_object_set_new(par, "restart_check", json_boolean(p.restart_check));
        json_t *sum = report_summary(r);
        json_object_set_new(sum, "output", json_string(out_path));
        json_object_set_new(sum, "tz_r", json_real(res.tz.r));
        json_object_set_new(sum, "tz_r_paraboloid", json_real(res.tz.r_paraboloid));
        json_object_set_new(sum, "tz_r_circle", isfinite(res.tz.r_circle) ? json_real(res.tz.r_circle) : json_null());
        json_object_set_new(sum, "tz_saddle", json_boolean(res.tz.saddle));
        json_object_set_new(sum, "tz_ambiguous", json_boolean(res.tz.ambiguous));
        json_object_set_new(sum, "tz_warnings", json_integer(res.tz.nwarn));
        json_object_set_new(sum, "tz_selected_vertices", json_integer((json_int_t)res.tz.patch.n));
        json_object_set_new(sum, "tz_patch_area_mm2", json_real(res.tz.patch.area));
        json_object_set_new(sum, "tz_select_distance_mm",
                            isfinite(res.tz.patch.distance_used) ? json_real(res.tz.patch.distance_used) : json_null());
        json_object_set_new(sum, "tz_converged", json_boolean(res.tz.fit.converged));
        json_object_set_new(sum, "tz_fit_rms_mm", json_real(res.tz.fit.rms));
        static const char *mn[3] = {"mc1", "mc2", "mc3"};
        for (int b = 0; b < 3; b++) {
            char key[32];
            snprintf(key, sizeof key, "%s_ambiguous", mn[b]);
            json_object_set_new(sum, key, json_boolean(res.mc[b].ambiguous));
        }
        s = report_write(r, report_path, &err);
        json_decref(r);
        if (s) {
            remove(out_path);
            if (patch_path)
                remove(patch_path);
            if (fitted_path)
                remove(fitted_path);
        }
    }
    if (have_res)
        frame_result_free(&res);
    for (int b = 0; b < 4; b++)
        mesh_free(&m[b]);
    free(verts);
    return s ? cli_fail(VERB, &err) : 0;
}
