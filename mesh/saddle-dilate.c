/* saddle-dilate: bone surface -> cartilage surface by an offset along the
 * vertex normals and Laplacian smoothing (SPEC §3 step 7). */
#include <getopt.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cli.h"
#include "dilate.h"
#include "report.h"
#include "surf_io.h"

static const char *VERB = "dilate";

static void usage(void)
{
    printf("Usage: saddle-dilate [options] IN.ply OUT.ply\n"
           "\n"
           "Offset every vertex along its vertex normal (eq. 3.4), v_i <- v_i + t n_i, then\n"
           "smooth with explicit Laplacian iterations (eq. 3.21) (SPEC §3 step 7).\n"
           "\n"
           "  --thickness T        cartilage thickness t, mm (negative erodes) [1.2]\n"
           "  --smooth-iterations N\n"
           "                       Laplacian iterations after the offset [1]\n"
           "  --report F           JSON side file: parameters, vertices moved, volume and\n"
           "                       area before/after\n"
           "  --help               this text\n"
           "\n"
           "Exit: 0 ok, 2 usage, 3 invalid input, 1 other.\n");
}

int main(int argc, char **argv)
{
    static const struct option opts[] = {{"thickness", required_argument, 0, 't'},
                                         {"smooth-iterations", required_argument, 0, 'n'},
                                         {"report", required_argument, 0, 'R'},
                                         {"help", no_argument, 0, 'h'},
                                         {0, 0, 0, 0}};
    dilate_params p;
    dilate_defaults(&p);
    const char *report_path = NULL;
    long n;
    opterr = 0;
    int c;
    while ((c = getopt_long(argc, argv, "", opts, NULL)) != -1) {
        switch (c) {
        case 't':
            if (cli_double(optarg, &p.thickness) || fabs(p.thickness) > 1000)
                return cli_usage(VERB, "--thickness: expected a number of mm, got \"%s\"", optarg);
            break;
        case 'n':
            if (cli_long(optarg, &n) || n < 0 || n > 100000)
                return cli_usage(VERB, "--smooth-iterations: expected an integer 0..100000, got \"%s\"", optarg);
            p.smooth_iterations = (int)n;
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
    if (argc - optind != 2)
        return cli_usage(VERB, "expected IN.ply OUT.ply");
    const char *in_path = argv[optind], *out_path = argv[optind + 1];

    sd_error err;
    sd_error_clear(&err);
    mesh m = {0};
    dilate_report rep;
    sd_status s = surf_read_mesh(in_path, &m, &err);
    if (!s)
        s = dilate_mesh(&m, &p, &rep, &err);
    if (!s)
        s = mesh_write(out_path, &m, &err);
    if (!s && report_path) {
        json_t *r = report_new(VERB);
        json_object_set_new(report_inputs(r), "mesh", json_string(in_path));
        json_object_set_new(report_parameters(r), "thickness", json_real(p.thickness));
        json_object_set_new(report_parameters(r), "smooth_iterations", json_integer(p.smooth_iterations));
        json_t *sum = report_summary(r);
        json_object_set_new(sum, "vertices", json_integer((json_int_t)m.nv));
        json_object_set_new(sum, "faces", json_integer((json_int_t)m.nf));
        json_object_set_new(sum, "vertices_moved", json_integer((json_int_t)rep.moved));
        json_object_set_new(sum, "vertices_without_normal", json_integer((json_int_t)rep.unmoved));
        json_object_set_new(sum, "volume_before", json_real(rep.volume_before));
        json_object_set_new(sum, "volume_after", json_real(rep.volume_after));
        json_object_set_new(sum, "area_before", json_real(rep.area_before));
        json_object_set_new(sum, "area_after", json_real(rep.area_after));
        s = report_write(r, report_path, &err);
        json_decref(r);
        if (s)
            remove(out_path);
    }
    mesh_free(&m);
    return s ? cli_fail(VERB, &err) : 0;
}
