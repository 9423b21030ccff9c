/* saddle-correct: accuracy correction of a bone surface against its label
 * volume (SPEC §3 step 5, thesis eq. 3.11, 3.12, 3.20). */
#include <getopt.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cli.h"
#include "correct.h"
#include "report.h"
#include "surf_io.h"

static const char *VERB = "correct";

static void usage(void)
{
    printf("Usage: saddle-correct --label L [options] LABELS.nii.gz IN.ply OUT.ply\n"
           "\n"
           "Move every vertex of the closed bone surface IN along its normal by the\n"
           "neighbourhood mean of its signed distance to the boundary voxels of label L\n"
           "(SPEC §3 step 5; thesis eq. 3.11, 3.12, 3.20) and write OUT.\n"
           "\n"
           "  --label L            label of the bone in LABELS (required)\n"
           "  --reference faces|centres\n"
           "                       reference point of a boundary voxel: its outer face\n"
           "                       (the segmented boundary) or its centre, as the thesis\n"
           "                       did (shrinks by about half a voxel) [faces]\n"
           "  --sigma S            D-tilde = Gaussian-weighted mean of D-bar (sigma S mm) over\n"
           "                       the vertex and the vertices reachable along edges within\n"
           "                       3 S of it [the largest voxel edge of LABELS: the filter\n"
           "                       averages out the staircase of the coarsest axis]\n"
           "  --rings K            D-tilde = plain mean of D-bar over the vertices within K\n"
           "                       edges instead; --rings 1 is eq. 3.20 (SPEC §3 step 5)\n"
           "  --report F           JSON side file: accuracy before/after (mean |D|, SD,\n"
           "                       signed mean), points, vertices moved\n"
           "  --help               this text\n"
           "\n"
           "Exit: 0 ok, 2 usage, 3 invalid input (e.g. a surface with a hole), 1 other.\n");
}

static json_t *acc_json(const correct_accuracy *a)
{
    json_t *o = json_object();
    json_object_set_new(o, "points", json_integer((json_int_t)a->points));
    json_object_set_new(o, "mean_abs", json_real(a->mean_abs));
    json_object_set_new(o, "sd_abs", json_real(a->sd_abs));
    json_object_set_new(o, "signed_mean", json_real(a->signed_mean));
    json_object_set_new(o, "sd_signed", json_real(a->sd_signed));
    json_object_set_new(o, "max_abs", json_real(a->max_abs));
    return o;
}

int main(int argc, char **argv)
{
    static const struct option opts[] = {{"label", required_argument, 0, 'l'},
                                         {"reference", required_argument, 0, 'r'},
                                         {"rings", required_argument, 0, 'k'},
                                         {"sigma", required_argument, 0, 'd'},
                                         {"report", required_argument, 0, 'R'},
                                         {"help", no_argument, 0, 'h'},
                                         {0, 0, 0, 0}};
    long label = -1;
    correct_reference ref = CORRECT_REF_FACES;
    const char *report_path = NULL;
    long rings = -1;            /* -1: not given */
    double sigma = -1;          /* -1: not given (default: largest voxel edge) */
    opterr = 0;
    int c;
    while ((c = getopt_long(argc, argv, "", opts, NULL)) != -1) {
        switch (c) {
        case 'l':
            if (cli_long(optarg, &label) || label < 1 || label > 65535)
                return cli_usage(VERB, "--label: expected an integer 1..65535, got \"%s\"", optarg);
            break;
        case 'r':
            if (strcmp(optarg, "faces") == 0)
                ref = CORRECT_REF_FACES;
            else if (strcmp(optarg, "centres") == 0 || strcmp(optarg, "centers") == 0)
                ref = CORRECT_REF_CENTRES;
            else
                return cli_usage(VERB, "--reference: expected faces or centres, got \"%s\"", optarg);
            break;
        case 'k':
            if (cli_long(optarg, &rings) || rings < 1 || rings > 64)
                return cli_usage(VERB, "--rings: expected an integer 1..64, got \"%s\"", optarg);
            break;
        case 'd':
            if (cli_double(optarg, &sigma) || !(sigma > 0))
                return cli_usage(VERB, "--sigma: expected a positive number of mm, got \"%s\"", optarg);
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
    if (label < 0)
        return cli_usage(VERB, "--label is required");
    if (rings > 0 && sigma > 0)
        return cli_usage(VERB, "--rings and --sigma exclude each other");
    if (argc - optind != 3)
        return cli_usage(VERB, "expected LABELS.nii.gz IN.ply OUT.ply");
    const char *lab_path = argv[optind], *in_path = argv[optind + 1], *out_path = argv[optind + 2];

    sd_error err;
    sd_error_clear(&err);
    volume lab = {0};
    mesh m = {0};
    double *pts = NULL;
    size_t npts = 0;
    correct_report rep;
    correct_params cp = {0};
    sd_status s = surf_read_labels(lab_path, (int)label, &lab, NULL, &err);
    if (!s)
        s = surf_read_mesh(in_path, &m, &err);
    if (!s)
        s = surf_require_closed(&m, in_path, "the correction needs the closed surface of the bone", &err);
    if (!s)
        s = correct_boundary_points(&lab, (int)label, ref, lab_path, &pts, &npts, &err);
    if (!s) {
        correct_defaults(&cp, &lab);
        if (rings > 0)
            cp.rings = (int)rings;
        else if (sigma > 0)
            cp.sigma = sigma;
    }
    if (!s && (s = correct_mesh(&m, pts, npts, &cp, &rep, &err)))
        surf_error_prefix(&err, in_path);
    if (!s)
        s = mesh_write(out_path, &m, &err);
    if (!s && report_path) {
        json_t *r = report_new(VERB);
        json_object_set_new(report_inputs(r), "labels", json_string(lab_path));
        json_object_set_new(report_inputs(r), "mesh", json_string(in_path));
        json_object_set_new(report_parameters(r), "label", json_integer(label));
        json_object_set_new(report_parameters(r), "reference",
                            json_string(ref == CORRECT_REF_FACES ? "faces" : "centres"));
        json_object_set_new(report_parameters(r), "neighbourhood",
                            json_string(cp.rings == CORRECT_RINGS_AUTO ? "gaussian" : "rings"));
        if (cp.rings == CORRECT_RINGS_AUTO) {
            json_object_set_new(report_parameters(r), "sigma", json_real(cp.sigma));
            json_object_set_new(report_parameters(r), "radius", json_real(CORRECT_TRUNCATE * cp.sigma));
        } else
            json_object_set_new(report_parameters(r), "rings", json_integer(cp.rings));
        json_t *sum = report_summary(r);
        json_object_set_new(sum, "vertices", json_integer((json_int_t)m.nv));
        json_object_set_new(sum, "faces", json_integer((json_int_t)m.nf));
        json_object_set_new(sum, "boundary_points", json_integer((json_int_t)npts));
        json_object_set_new(sum, "before", acc_json(&rep.before));
        json_object_set_new(sum, "after", acc_json(&rep.after));
        json_object_set_new(sum, "vertices_with_points", json_integer((json_int_t)rep.vertices_with_points));
        json_object_set_new(sum, "vertices_moved", json_integer((json_int_t)rep.vertices_moved));
        json_object_set_new(sum, "shift_mean", json_real(rep.shift_mean));
        json_object_set_new(sum, "shift_max", json_real(rep.shift_max));
        json_object_set_new(sum, "neighbours_mean", json_real(rep.neighbours_mean));
        s = report_write(r, report_path, &err);
        json_decref(r);
        if (s)
            remove(out_path);
    }
    free(pts);
    mesh_free(&m);
    volume_free(&lab);
    return s ? cli_fail(VERB, &err) : 0;
}
