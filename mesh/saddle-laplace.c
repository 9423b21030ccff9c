/* saddle-laplace: Laplacian smoothing of a surface (SPEC §3 step 6, thesis
 * eq. 3.21): explicit (the thesis's), Taubin lambda|mu, or implicit with a
 * CHOLMOD sparse Cholesky solve. */
#include <getopt.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cli.h"
#include "laplace.h"
#include "report.h"
#include "surf_io.h"

static const char *VERB = "laplace";

static void usage(void)
{
    printf("Usage: saddle-laplace [options] IN.ply OUT.ply\n"
           "\n"
           "Smooth a triangle mesh with the uniform (umbrella) Laplacian over each vertex's\n"
           "1-ring, v_i <- v_i + lambda * (mean of neighbours - v_i), all vertices at once\n"
           "(SPEC §3 step 6; thesis eq. 3.21 is lambda = 1).\n"
           "\n"
           "  --iterations N       iterations (SPEC: 1 for detail, 3 for reference\n"
           "                       surfaces); a taubin iteration is a lambda and a mu step [1]\n"
           "  --method M           explicit | taubin | implicit [explicit]\n"
           "                       implicit solves (I - lambda L) x' = x, i.e. the SPD system\n"
           "                       (D + lambda (D - A)) x' = D x, by sparse Cholesky (CHOLMOD)\n"
           "  --lambda L           step factor [explicit 1, taubin 0.5, implicit 1]\n"
           "  --mu M               taubin's second factor, negative [-0.53]\n"
           "  --report F           JSON side file: parameters, volume and area before/after,\n"
           "                       mean and max vertex displacement\n"
           "  --help               this text\n"
           "\n"
           "Open meshes are smoothed too (their boundary vertices move as well).\n"
           "Exit: 0 ok, 2 usage, 3 invalid input, 1 other.\n");
}

int main(int argc, char **argv)
{
    static const struct option opts[] = {{"iterations", required_argument, 0, 'n'},
                                         {"method", required_argument, 0, 'm'},
                                         {"lambda", required_argument, 0, 'l'},
                                         {"mu", required_argument, 0, 'u'},
                                         {"report", required_argument, 0, 'R'},
                                         {"help", no_argument, 0, 'h'},
                                         {0, 0, 0, 0}};
    laplace_method method = LAPLACE_EXPLICIT;
    long iterations = 1;
    double lambda = NAN, mu = NAN;
    const char *report_path = NULL;
    opterr = 0;
    int c;
    while ((c = getopt_long(argc, argv, "", opts, NULL)) != -1) {
        switch (c) {
        case 'n':
            if (cli_long(optarg, &iterations) || iterations < 0 || iterations > 100000)
                return cli_usage(VERB, "--iterations: expected an integer 0..100000, got \"%s\"", optarg);
            break;
        case 'm':
            if (laplace_method_parse(optarg, &method))
                return cli_usage(VERB, "--method: expected explicit, taubin or implicit, got \"%s\"", optarg);
            break;
        case 'l':
            if (cli_double(optarg, &lambda))
                return cli_usage(VERB, "--lambda: expected a number, got \"%s\"", optarg);
            break;
        case 'u':
            if (cli_double(optarg, &mu))
                return cli_usage(VERB, "--mu: expected a number, got \"%s\"", optarg);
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
    laplace_params p;
    laplace_defaults(&p, method);
    p.iterations = (int)iterations;
    if (!isnan(lambda))
        p.lambda = lambda;
    if (!isnan(mu))
        p.mu = mu;

    sd_error err;
    sd_error_clear(&err);
    mesh m = {0};
    double *orig = NULL;
    sd_status s = surf_read_mesh(in_path, &m, &err);
    double vol0 = NAN, area0 = NAN, vol1 = NAN, area1 = NAN, dmean = 0, dmax = 0;
    if (!s) {
        surf_volume_area(&m, &vol0, &area0);
        orig = malloc(3 * m.nv * sizeof *orig);
        if (!orig)
            s = sd_fail(&err, SD_EFAIL, "%s: out of memory", in_path);
        else
            memcpy(orig, m.v, 3 * m.nv * sizeof *orig);
    }
    if (!s)
        s = laplace_smooth(&m, NULL, &p, &err);
    if (!s) {
        for (size_t i = 0; i < m.nv; i++) {
            double dx = m.v[3 * i] - orig[3 * i], dy = m.v[3 * i + 1] - orig[3 * i + 1],
                   dz = m.v[3 * i + 2] - orig[3 * i + 2];
            double d = sqrt(dx * dx + dy * dy + dz * dz);
            dmean += d;
            dmax = fmax(dmax, d);
        }
        dmean /= (double)m.nv;
        surf_volume_area(&m, &vol1, &area1);
        s = mesh_write(out_path, &m, &err);
    }
    if (!s && report_path) {
        json_t *r = report_new(VERB);
        json_object_set_new(report_inputs(r), "mesh", json_string(in_path));
        json_t *par = report_parameters(r);
        json_object_set_new(par, "method", json_string(laplace_method_name(p.method)));
        json_object_set_new(par, "iterations", json_integer(p.iterations));
        json_object_set_new(par, "lambda", json_real(p.lambda));
        if (p.method == LAPLACE_TAUBIN)
            json_object_set_new(par, "mu", json_real(p.mu));
        json_t *sum = report_summary(r);
        json_object_set_new(sum, "vertices", json_integer((json_int_t)m.nv));
        json_object_set_new(sum, "faces", json_integer((json_int_t)m.nf));
        json_object_set_new(sum, "volume_before", json_real(vol0));
        json_object_set_new(sum, "volume_after", json_real(vol1));
        json_object_set_new(sum, "area_before", json_real(area0));
        json_object_set_new(sum, "area_after", json_real(area1));
        json_object_set_new(sum, "displacement_mean", json_real(dmean));
        json_object_set_new(sum, "displacement_max", json_real(dmax));
        s = report_write(r, report_path, &err);
        json_decref(r);
        if (s)
            remove(out_path);
    }
    free(orig);
    mesh_free(&m);
    return s ? cli_fail(VERB, &err) : 0;
}
