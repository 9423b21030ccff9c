/* saddle-quality: quality report of a surface (SPEC §3 step 9, thesis
 * Tables 3.2 and 3.3). */
#include <getopt.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cli.h"
#include "quality.h"
#include "report.h"
#include "surf_io.h"

static const char *VERB = "quality";

static void usage(void)
{
    printf("Usage: saddle-quality [options] IN.ply\n"
           "\n"
           "Quality measures of a triangle surface (SPEC §3 step 9): vertex and face counts,\n"
           "closed, oriented, manifold, components, genus, triangle area mean/SD (eq. 3.10),\n"
           "edge ratio longest/shortest mean/SD, mean curvature |H| mean/SD (eq. 3.13-3.18;\n"
           "see --curvature), enclosed volume, and with a label volume the accuracy\n"
           "E = mean |D| with SD and signed mean (eq. 3.11-3.12) and the label's voxel\n"
           "volume. The measures are the \"summary\" of the JSON report.\n"
           "\n"
           "  --labels F           label volume for accuracy and voxel volume\n"
           "  --label L            the bone's label in F (required with --labels)\n"
           "  --reference faces|centres\n"
           "                       boundary voxel reference point, as saddle-correct [faces]\n"
           "  --curvature edge|paraboloid|spec\n"
           "                       mean curvature estimator: edge = the polyhedral surface's\n"
           "                       own (dihedral angle x length of its edges over the vertex\n"
           "                       area), mean/SD over the surface (area-weighted);\n"
           "                       paraboloid = eq. 3.13-3.18 with linear terms p_e x + p_f y\n"
           "                       and H of the tilted graph, mean/SD over the vertices;\n"
           "                       spec = SPEC §3 step 9 as written (no linear terms,\n"
           "                       H = p_a + p_c, mean/SD over the vertices) [edge]\n"
           "  --report F           write the JSON report to F (default: standard output)\n"
           "  --help               this text\n"
           "\n"
           "An open or non-manifold mesh is reported (closed false, genus null), not refused.\n"
           "Exit: 0 ok, 2 usage, 3 invalid input, 1 other.\n");
}

int main(int argc, char **argv)
{
    static const struct option opts[] = {{"labels", required_argument, 0, 'L'},
                                         {"label", required_argument, 0, 'l'},
                                         {"reference", required_argument, 0, 'r'},
                                         {"report", required_argument, 0, 'R'},
                                         {"curvature", required_argument, 0, 'c'},
                                         {"help", no_argument, 0, 'h'},
                                         {0, 0, 0, 0}};
    const char *labels_path = NULL, *report_path = NULL;
    long label = -1;
    correct_reference ref = CORRECT_REF_FACES;
    quality_params qp;
    quality_defaults(&qp);
    opterr = 0;
    int c;
    while ((c = getopt_long(argc, argv, "", opts, NULL)) != -1) {
        switch (c) {
        case 'L':
            labels_path = optarg;
            break;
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
        case 'c':
            if (quality_curvature_parse(optarg, &qp.curvature))
                return cli_usage(VERB, "--curvature: expected edge, paraboloid or spec, got \"%s\"", optarg);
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
    if ((labels_path != NULL) != (label > 0))
        return cli_usage(VERB, "--labels and --label go together");
    if (argc - optind != 1)
        return cli_usage(VERB, "expected IN.ply");
    const char *in_path = argv[optind];

    sd_error err;
    sd_error_clear(&err);
    mesh m = {0};
    volume lab = {0};
    double *pts = NULL;
    size_t npts = 0, count = 0;
    quality_report q;
    sd_status s = surf_read_mesh(in_path, &m, &err);
    if (!s && labels_path) {
        s = surf_read_labels(labels_path, (int)label, &lab, &count, &err);
        if (!s)
            s = correct_boundary_points(&lab, (int)label, ref, labels_path, &pts, &npts, &err);
    }
    if (!s && (s = quality_compute(&m, pts, npts, &qp, &q, &err)))
        surf_error_prefix(&err, in_path);
    if (!s) {
        if (labels_path) {
            q.has_voxels = 1;
            q.label_voxels = count;
            q.voxel_volume = (double)count * surf_voxel_volume(&lab);
        }
        json_t *r = report_new(VERB);
        json_object_set_new(report_inputs(r), "mesh", json_string(in_path));
        json_object_set_new(report_parameters(r), "curvature", json_string(quality_curvature_name(qp.curvature)));
        if (labels_path) {
            json_object_set_new(report_inputs(r), "labels", json_string(labels_path));
            json_object_set_new(report_parameters(r), "label", json_integer(label));
            json_object_set_new(report_parameters(r), "reference",
                                json_string(ref == CORRECT_REF_FACES ? "faces" : "centres"));
        }
        json_object_set_new(r, "summary", quality_to_json(&q));
        if (report_path) {
            s = report_write(r, report_path, &err);
        } else {
            char *text = json_dumps(r, JSON_INDENT(2) | JSON_PRESERVE_ORDER | JSON_REAL_PRECISION(17));
            if (!text || fputs(text, stdout) == EOF || fputc('\n', stdout) == EOF || fflush(stdout) != 0)
                s = sd_fail(&err, SD_EFAIL, "cannot write the report to standard output");
            free(text);
        }
        json_decref(r);
    }
    free(pts);
    volume_free(&lab);
    mesh_free(&m);
    return s ? cli_fail(VERB, &err) : 0;
}
