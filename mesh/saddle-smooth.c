/* saddle-smooth: label volume -> smoothed float volume of (label == L)
 * (SPEC §3 steps 1-2, thesis eq. 3.6-3.8). Thin front over smooth_label(). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "cli.h"
#include "report.h"
#include "smooth.h"
#include "volume.h"

static const char *const verb = "smooth";

static void usage(void)
{
    printf("Usage: saddle-smooth --label L [--box N | --gaussian SIGMA] [OPTIONS] IN.nii[.gz] OUT.nii[.gz]\n"
           "\n"
           "Voxel smoothing (thesis eq. 3.6-3.8): the binary volume (label == L) filtered in voxel\n"
           "index space, zero outside the volume, written as a float32 NIfTI volume on the grid of\n"
           "IN. Box filter of n x n x n voxels (the kernel sums to 1; cost per voxel independent\n"
           "of n), or a Gaussian of SIGMA voxels normalised to sum 1. If the label touches the\n"
           "volume border, the output is padded by one empty voxel (SPEC §2; mm positions are\n"
           "kept) and the report says so. Written atomically.\n"
           "\n"
           "Options (defaults in brackets):\n"
           "  --label L          the label to smooth (required)\n"
           "  --box N            box filter size, odd, 1 to %d [7; the thesis: 7 reference, 3 detail]\n"
           "  --gaussian SIGMA   Gaussian filter instead, sigma in voxels [off]\n"
           "  --truncate T       Gaussian kernel radius in sigmas, as scipy [4]\n"
           "  --report FILE      JSON side file: parameters, summary, \"seconds\" (wall) and\n"
           "                     \"cpu_seconds\" of the filter [none]\n"
           "  --help             this text\n"
           "\n"
           "Exit status: 0 success, 2 usage error, 3 invalid input data (e.g. no voxels with the\n"
           "label), 1 other failure.\n",
           SMOOTH_BOX_MAX);
}

static json_t *size3(const size_t a[3])
{
    json_t *j = json_array();
    for (int i = 0; i < 3; i++)
        json_array_append_new(j, json_integer((json_int_t)a[i]));
    return j;
}

int main(int argc, char **argv)
{
    const char *report_path = NULL, *files[2];
    int nfiles = 0, have_label = 0, have_box = 0, have_gauss = 0;
    long label = 0;
    smooth_params p;
    smooth_params_default(&p);
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        if (strcmp(a, "--help") == 0 || strcmp(a, "-h") == 0) {
            usage();
            return 0;
        }
        if (a[0] != '-' || a[1] == '\0') {
            if (nfiles == 2)
                return cli_usage(verb, "too many arguments ('%s')", a);
            files[nfiles++] = a;
            continue;
        }
        if (strcmp(a, "--label") && strcmp(a, "--box") && strcmp(a, "--gaussian") && strcmp(a, "--truncate") &&
            strcmp(a, "--report"))
            return cli_usage(verb, "unknown option '%s'", a);
        if (i + 1 >= argc)
            return cli_usage(verb, "option %s needs a value", a);
        const char *val = argv[++i];
        if (strcmp(a, "--label") == 0) {
            if (cli_long(val, &label) || label < 0 || label > 65535)
                return cli_usage(verb, "--label: '%s' is not a label (0 to 65535)", val);
            have_label = 1;
        } else if (strcmp(a, "--box") == 0) {
            long n;
            if (cli_long(val, &n) || n < 1 || n > SMOOTH_BOX_MAX || n % 2 == 0)
                return cli_usage(verb, "--box: '%s' is not an odd size from 1 to %d", val, SMOOTH_BOX_MAX);
            p.kind = SMOOTH_BOX;
            p.box = (int)n;
            have_box = 1;
        } else if (strcmp(a, "--gaussian") == 0) {
            if (cli_double(val, &p.sigma) || !(p.sigma > 0))
                return cli_usage(verb, "--gaussian: '%s' is not a positive sigma", val);
            p.kind = SMOOTH_GAUSSIAN;
            have_gauss = 1;
        } else if (strcmp(a, "--truncate") == 0) {
            if (cli_double(val, &p.truncate) || !(p.truncate > 0))
                return cli_usage(verb, "--truncate: '%s' is not a positive number", val);
        } else {
            report_path = val;
        }
    }
    if (nfiles != 2)
        return cli_usage(verb, "expected IN and OUT volume files");
    if (!have_label)
        return cli_usage(verb, "--label is required");
    if (have_box && have_gauss)
        return cli_usage(verb, "--box and --gaussian exclude each other");
    const char *in_path = files[0], *out_path = files[1];

    sd_error err;
    sd_error_clear(&err);
    volume in, out;
    if (volume_read(in_path, &in, &err) != SD_OK)
        return cli_fail(verb, &err);
    smooth_info info;
    /* wall time, and the process's CPU time (the filter is single-threaded):
     * the latter does not count time taken by other processes on the cores */
    struct timespec t0, t1, c0, c1;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &c0);
    sd_status s = smooth_label(&in, (int)label, &p, in_path, &out, &info, &err);
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &c1);
    clock_gettime(CLOCK_MONOTONIC, &t1);
    volume_free(&in);
    if (s)
        return cli_fail(verb, &err);
    double seconds = (double)(t1.tv_sec - t0.tv_sec) + 1e-9 * (double)(t1.tv_nsec - t0.tv_nsec);
    double cpu_seconds = (double)(c1.tv_sec - c0.tv_sec) + 1e-9 * (double)(c1.tv_nsec - c0.tv_nsec);

    json_t *rep = report_new(verb);
    json_object_set_new(report_inputs(rep), "volume", json_string(in_path));
    json_t *par = report_parameters(rep);
    json_object_set_new(par, "label", json_integer(label));
    if (p.kind == SMOOTH_BOX) {
        json_object_set_new(par, "filter", json_string("box"));
        json_object_set_new(par, "box", json_integer(p.box));
    } else {
        json_object_set_new(par, "filter", json_string("gaussian"));
        json_object_set_new(par, "sigma", json_real(p.sigma));
        json_object_set_new(par, "truncate", json_real(p.truncate));
    }
    json_t *sum = report_summary(rep);
    json_object_set_new(sum, "voxels", json_integer((json_int_t)info.voxels));
    json_object_set_new(sum, "label_box_lo", size3(info.label_lo));
    json_object_set_new(sum, "label_box_hi", size3(info.label_hi));
    json_object_set_new(sum, "region_lo", size3(info.lo));
    json_object_set_new(sum, "region_hi", size3(info.hi));
    json_object_set_new(sum, "radius", json_integer(info.radius));
    json_object_set_new(sum, "dim", size3(out.dim));
    json_object_set_new(sum, "padded", json_boolean(info.padded));
    json_object_set_new(sum, "seconds", json_real(seconds));
    json_object_set_new(sum, "cpu_seconds", json_real(cpu_seconds));
    json_t *warnings = json_array();
    if (info.padded) {
        char msg[256];
        snprintf(msg, sizeof msg, "label %ld touches the volume border; output padded by one empty voxel", label);
        json_array_append_new(warnings, json_string(msg));
        fprintf(stderr, "saddle-%s: %s: warning: %s\n", verb, in_path, msg);
    }
    json_object_set_new(rep, "warnings", warnings);
    json_t *outputs = json_object();
    json_object_set_new(outputs, "volume", json_string(out_path));
    json_object_set_new(rep, "outputs", outputs);

    /* the report first, the volume (the Make target) last */
    s = report_write(rep, report_path, &err);
    json_decref(rep);
    if (s == SD_OK) {
        s = volume_write(out_path, &out, &err);
        if (s && report_path)
            remove(report_path);
    }
    volume_free(&out);
    return s ? cli_fail(verb, &err) : 0;
}
