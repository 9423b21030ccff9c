/* saddle-pose: the detail -> reference pose of one bone by pose clustering
 * over congruent point triples, ICP and repeated runs (SPEC §4, thesis
 * eq. 3.40-3.44). Thin front over pose_estimate(). */
#include <getopt.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "cli.h"
#include "jsonio.h"
#include "pose.h"
#include "report.h"
#include "surf_io.h"

static const char *VERB = "pose";

static void usage(void)
{
    printf("Usage: saddle-pose [options] DETAIL.ply REFERENCE.ply OUT.json\n"
           "\n"
           "The rigid pose taking one bone's surface from the detail image onto the same bone's\n"
           "surface in the reference image (x_ref = R x_detail + t, mm), SPEC §4: in each run,\n"
           "pose clustering (Hillenbrand 2008) over pose samples, each the Kabsch motion of a\n"
           "random detail point triple onto an approximately congruent reference triple found\n"
           "in an index of side lengths and corner normals; point-to-plane ICP from the densest\n"
           "clusters, trimmed for the detail image's cut field of view. Over the runs: R = the\n"
           "geodesic L1 median (thesis eq. 3.41), t = the mean (eq. 3.42), per-run SD and the\n"
           "thesis's precision sigma_r, sigma_t (eq. 3.43-3.44, standard errors).\n"
           "\n"
           "Options (defaults in brackets):\n"
           "  --samples N        pose samples per run [100000]\n"
           "  --runs N           runs, each with its own random stream [100]\n"
           "  --seed N           random seed, an integer >= 0 [1]\n"
           "  --prior FILE       JSON with \"R\" (3x3) or \"matrix\" (4x4), e.g. the other bone's\n"
           "                     output: of two poses that fit about as well (a near-symmetric\n"
           "                     bone), take the one nearer this rotation [none]\n"
           "  --start FILE       JSON with \"matrix\" (4x4) or \"R\" and \"t\": no clustering, only\n"
           "                     ICP from this pose (to refine a known pose) [off]\n"
           "  --spacing MM       point spacing of the triples [detail RMS radius / 7]\n"
           "  --sides LO,HI      triangle side band, mm [0.5, 1.2 x detail RMS radius]\n"
           "  --index N          reference triples drawn for the index [1000000]\n"
           "  --icp-distance MM  final ICP pairing distance (trimming) [0.8]\n"
           "  --icp-spacing MM   spacing of the detail points of the final ICP [0.6]\n"
           "  --labels FILE      the detail label volume (NIfTI, in the detail surface's mm):\n"
           "                     refine the pose so that the bone's boundary voxel centres fall\n"
           "                     inside the reference surface and their neighbours outside\n"
           "                     (fit/pose_labels.h; needs --label) [off]\n"
           "  --label N          the bone's label in FILE [none]\n"
           "  --threads N        runs in parallel (the output does not depend on it) [the\n"
           "                     processors online, at most 64]\n"
           "  --report FILE      JSON side file: inputs, parameters, summary, time [none]\n"
           "  --help             this text\n"
           "\n"
           "OUT.json: R, t, matrix (4x4), euler_deg (R = Rx Ry Rz), sd_deg, sd_mm, sem_deg,\n"
           "sem_mm, runs, seed, samples, icp_rms_mm, overlap, ambiguous and why (a warning for\n"
           "too few points, a near-symmetric shape, a poorly constrained motion, runs that\n"
           "disagree or little overlap), diagnostics, label_refinement (with --labels: applied,\n"
           "note, voxels used, on the wrong side and left out as outliers, how far it moved\n"
           "the pose, icp_matrix before it). The same inputs and seed give the same output.\n"
           "Exit: 0 ok, 2 usage, 3 invalid input, 1 other.\n");
}

static double now(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

int main(int argc, char **argv)
{
    static const struct option opts[] = {{"samples", required_argument, 0, 'n'},
                                         {"runs", required_argument, 0, 'r'},
                                         {"seed", required_argument, 0, 's'},
                                         {"prior", required_argument, 0, 'p'},
                                         {"start", required_argument, 0, 'S'},
                                         {"spacing", required_argument, 0, 'g'},
                                         {"sides", required_argument, 0, 'b'},
                                         {"index", required_argument, 0, 'i'},
                                         {"icp-distance", required_argument, 0, 'd'},
                                         {"icp-spacing", required_argument, 0, 'c'},
                                         {"threads", required_argument, 0, 'T'},
                                         {"labels", required_argument, 0, 'L'},
                                         {"label", required_argument, 0, 'l'},
                                         {"report", required_argument, 0, 'R'},
                                         {"help", no_argument, 0, 'h'},
                                         {0, 0, 0, 0}};
    pose_params p;
    pose_defaults(&p);
    long online = sysconf(_SC_NPROCESSORS_ONLN);  /* the runs are independent: use the machine */
    p.threads = online < 1 ? 1 : online > 64 ? 64 : (int)online;
    const char *report_path = NULL, *prior_path = NULL, *start_path = NULL, *labels_path = NULL;
    long label = -1;
    long v;
    double x, band[2];
    opterr = 0;
    int c;
    while ((c = getopt_long(argc, argv, "", opts, NULL)) != -1) {
        switch (c) {
        case 'n':
            if (cli_long(optarg, &v) || v < 1 || v > 100000000)
                return cli_usage(VERB, "--samples: expected an integer 1..1e8, got \"%s\"", optarg);
            p.samples = v;
            break;
        case 'r':
            if (cli_long(optarg, &v) || v < 1 || v > 100000)
                return cli_usage(VERB, "--runs: expected an integer 1..100000, got \"%s\"", optarg);
            p.runs = (int)v;
            break;
        case 's':
            if (cli_long(optarg, &v) || v < 0)
                return cli_usage(VERB, "--seed: expected an integer >= 0, got \"%s\"", optarg);
            p.seed = (uint64_t)v;
            break;
        case 'p':
            prior_path = optarg;
            break;
        case 'S':
            start_path = optarg;
            break;
        case 'g':
            if (cli_double(optarg, &x) || !(x > 0) || x > 100)
                return cli_usage(VERB, "--spacing: expected a length in (0, 100] mm, got \"%s\"", optarg);
            p.spacing = x;
            break;
        case 'b':
            if (cli_doubles(optarg, band, 2) || !(band[0] > 0) || !(band[1] > band[0]))
                return cli_usage(VERB, "--sides: expected LO,HI with 0 < LO < HI, got \"%s\"", optarg);
            p.side_min = band[0];
            p.side_max = band[1];
            break;
        case 'i':
            if (cli_long(optarg, &v) || v < 1 || v > 100000000)
                return cli_usage(VERB, "--index: expected an integer 1..1e8, got \"%s\"", optarg);
            p.index_triples = v;
            break;
        case 'd':
            if (cli_double(optarg, &x) || !(x > 0) || x > 100)
                return cli_usage(VERB, "--icp-distance: expected a length in (0, 100] mm, got \"%s\"", optarg);
            p.icp.min_dist = x;
            if (p.icp.start_dist < 2 * x)
                p.icp.start_dist = 2 * x;
            break;
        case 'c':
            if (cli_double(optarg, &x) || !(x > 0) || x > 100)
                return cli_usage(VERB, "--icp-spacing: expected a length in (0, 100] mm, got \"%s\"", optarg);
            p.icp_spacing = x;
            break;
        case 'T':
            if (cli_long(optarg, &v) || v < 1 || v > 64)
                return cli_usage(VERB, "--threads: expected an integer 1..64, got \"%s\"", optarg);
            p.threads = (int)v;
            break;
        case 'R':
            report_path = optarg;
            break;
        case 'h':
            usage();
            return 0;
        case 'L':
            labels_path = optarg;
            break;
        case 'l':
            if (cli_long(optarg, &v) || v < 1 || v > 65535)
                return cli_usage(VERB, "--label: expected an integer 1..65535, got \"%s\"", optarg);
            label = v;
            break;
        default:
            return cli_usage(VERB, "unknown or incomplete option \"%s\"", argv[optind - 1]);
        }
    }
    if (argc - optind != 3)
        return cli_usage(VERB, "expected DETAIL.ply REFERENCE.ply OUT.json");
    if (!labels_path != (label < 0))
        return cli_usage(VERB, "--labels and --label go together");
    const char *det_path = argv[optind], *ref_path = argv[optind + 1], *out_path = argv[optind + 2];

    sd_error err;
    sd_error_clear(&err);
    mesh det = {0}, ref = {0};
    volume labels = {0};
    pose_result res;
    memset(&res, 0, sizeof res);
    double t0 = now();
    sd_status s = SD_OK;
    if (prior_path) {
        s = pose_prior_read(prior_path, &p.prior, &err);
        p.have_prior = !s;
    }
    if (!s && start_path) {
        s = pose_start_read(start_path, &p.start, &err);
        p.have_start = !s;
    }
    if (!s && labels_path) {
        s = volume_read(labels_path, &labels, &err);
        if (!s && labels.type != VOLUME_LABEL)
            s = sd_fail(&err, SD_EDATA, "%s: not a label volume (float data)", labels_path);
        if (!s) {
            size_t n = 0, count = volume_count(&labels);
            const uint16_t *d = labels.data;
            for (size_t q = 0; q < count; q++)
                n += d[q] == label;
            if (!n)
                s = sd_fail(&err, SD_EDATA, "%s: no voxel has label %ld", labels_path, label);
        }
        if (!s) {
            p.labels = &labels;
            p.label = (int)label;
        }
    }
    if (!s)
        s = surf_read_mesh(det_path, &det, &err);
    if (!s)
        s = surf_read_mesh(ref_path, &ref, &err);
    if (!s) {
        s = pose_estimate(&det, &ref, &p, &res, &err);
        if (s)
            surf_error_prefix(&err, det_path);  /* "<detail>: pose: ..." */
    }
    double seconds = now() - t0;
    json_t *out = NULL;
    if (!s) {
        out = pose_result_json(&res, &p);
        json_object_set_new(out, "detail", json_string(det_path));
        json_object_set_new(out, "reference", json_string(ref_path));
        if (prior_path)
            json_object_set_new(out, "prior", json_string(prior_path));
        if (start_path)
            json_object_set_new(out, "start", json_string(start_path));
        if (labels_path)
            json_object_set_new(out, "labels", json_string(labels_path));
        s = jsonio_write(out_path, out, &err);
    }
    if (!s && report_path) {
        json_t *r = report_new(VERB);
        json_t *in = report_inputs(r);
        json_object_set_new(in, "detail", json_string(det_path));
        json_object_set_new(in, "reference", json_string(ref_path));
        if (prior_path)
            json_object_set_new(in, "prior", json_string(prior_path));
        if (labels_path)
            json_object_set_new(in, "labels", json_string(labels_path));
        json_t *par = report_parameters(r);
        json_object_set_new(par, "samples", json_integer(p.samples));
        json_object_set_new(par, "runs", json_integer(p.runs));
        json_object_set_new(par, "seed", json_integer((json_int_t)p.seed));
        json_object_set_new(par, "spacing_mm", json_real(res.spacing));
        json_object_set_new(par, "side_band_mm", jsonio_from_vector((double[]){res.side_min, res.side_max}, 2));
        json_object_set_new(par, "kernel_mm", json_real(res.kernel));
        json_object_set_new(par, "index_triples", json_integer(p.index_triples));
        json_object_set_new(par, "icp_distance_mm", json_real(p.icp.min_dist));
        json_object_set_new(par, "icp_spacing_mm", json_real(p.icp_spacing));
        json_object_set_new(par, "threads", json_integer(p.threads));
        if (labels_path)
            json_object_set_new(par, "label", json_integer(label));
        json_t *sum = report_summary(r);
        const char *keys[] = {"sd_deg", "sd_mm", "sem_deg", "sem_mm", "icp_rms_mm", "overlap", "ambiguous", "why"};
        for (size_t k = 0; k < sizeof keys / sizeof *keys; k++)
            json_object_set(sum, keys[k], json_object_get(out, keys[k]));
        json_object_set(sum, "euler_deg", json_object_get(out, "euler_deg"));
        json_object_set(sum, "t", json_object_get(out, "t"));
        if (labels_path)
            json_object_set(sum, "label_refinement", json_object_get(out, "label_refinement"));
        json_object_set_new(sum, "seconds", json_real(seconds));
        s = report_write(r, report_path, &err);
        json_decref(r);
        if (s)
            remove(out_path);
    }
    json_decref(out);
    pose_result_free(&res);
    mesh_free(&det);
    mesh_free(&ref);
    volume_free(&labels);
    return s ? cli_fail(VERB, &err) : 0;
}
