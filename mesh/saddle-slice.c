/* saddle-slice: contours of surfaces over an image slice as PNG (SPEC §3
 * step 10, thesis Fig. 3.12). */
#include <getopt.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cli.h"
#include "jsonio.h"
#include "report.h"
#include "slice.h"
#include "surf_io.h"

static const char *VERB = "slice";

static void usage(void)
{
    printf("Usage: saddle-slice --axis i|j|k --index N|--through X,Y,Z|--through-centroid MESH [options]\n"
           "                    IMAGE.nii.gz OUT.png SURFACE.ply[:COLOUR]...\n"
           "\n"
           "Draw the slice index[axis] = N of IMAGE (labels as grey levels, a float volume by\n"
           "its range in the volume) and over it the intersection of each SURFACE with that\n"
           "plane (SPEC §3 step 10, thesis Fig. 3.12), as an RGB PNG. The first in-plane\n"
           "index axis runs left to right, the second bottom to top; pixels are square in mm.\n"
           "\n"
           "  --axis A             i, j or k (plane normal in index space) [k]\n"
           "  --index N            slice index along the axis\n"
           "  --through X,Y,Z      the slice through this point (mm) instead\n"
           "  --through-centroid M the slice through the area-weighted centroid of the\n"
           "                       surface M (e.g. a cartilage patch) instead\n"
           "                       (one of --index, --through, --through-centroid is required)\n"
           "  --scale S            pixels per voxel along the finer in-plane axis [4]\n"
           "  --line-width W       contour width in pixels [max(1.5, scale/2)]\n"
           "  --report F           JSON side file: picture size, segments per surface\n"
           "  --help               this text\n"
           "\n"
           "COLOUR: red, blue, green, yellow, cyan, magenta, orange, white, black or\n"
           "#rrggbb; without one the surfaces get red, blue, green, yellow, ... in turn\n"
           "(thesis: bone red, cartilage blue).\n"
           "Exit: 0 ok, 2 usage, 3 invalid input, 1 other.\n");
}

int main(int argc, char **argv)
{
    static const struct option opts[] = {{"axis", required_argument, 0, 'a'},
                                         {"index", required_argument, 0, 'i'},
                                         {"through", required_argument, 0, 't'},
                                         {"through-centroid", required_argument, 0, 'T'},
                                         {"scale", required_argument, 0, 's'},
                                         {"line-width", required_argument, 0, 'w'},
                                         {"report", required_argument, 0, 'R'},
                                         {"help", no_argument, 0, 'h'},
                                         {0, 0, 0, 0}};
    static const char *cycle[] = {"red", "blue", "green", "yellow", "cyan", "magenta", "orange", "white"};
    slice_params p = {.axis = 2, .index = -1, .scale = 4, .line_width = 0};
    const char *report_path = NULL, *centroid_path = NULL;
    int have_index = 0;
    double through[3];
    opterr = 0;
    int c;
    while ((c = getopt_long(argc, argv, "", opts, NULL)) != -1) {
        switch (c) {
        case 'a':
            if (strlen(optarg) != 1 || !strchr("ijk", optarg[0]))
                return cli_usage(VERB, "--axis: expected i, j or k, got \"%s\"", optarg);
            p.axis = optarg[0] - 'i';
            break;
        case 'i':
            if (cli_long(optarg, &p.index) || p.index < 0)
                return cli_usage(VERB, "--index: expected a non-negative integer, got \"%s\"", optarg);
            have_index++;
            break;
        case 't':
            if (cli_doubles(optarg, through, 3))
                return cli_usage(VERB, "--through: expected X,Y,Z in mm, got \"%s\"", optarg);
            have_index++;
            break;
        case 'T':
            centroid_path = optarg;
            have_index++;
            break;
        case 's':
            if (cli_double(optarg, &p.scale) || !(p.scale > 0) || p.scale > 64)
                return cli_usage(VERB, "--scale: expected a number in (0, 64], got \"%s\"", optarg);
            break;
        case 'w':
            if (cli_double(optarg, &p.line_width) || !(p.line_width > 0) || p.line_width > 100)
                return cli_usage(VERB, "--line-width: expected a number in (0, 100], got \"%s\"", optarg);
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
    if (have_index != 1)
        return cli_usage(VERB, "exactly one of --index, --through, --through-centroid is required");
    int by_point = p.index < 0;
    if (argc - optind < 2)
        return cli_usage(VERB, "expected IMAGE.nii.gz OUT.png SURFACE.ply[:COLOUR]...");
    const char *img_path = argv[optind], *out_path = argv[optind + 1];
    size_t ns = (size_t)(argc - optind - 2);
    char **paths = calloc(ns ? ns : 1, sizeof *paths);
    slice_surface *surf = calloc(ns ? ns : 1, sizeof *surf);
    mesh *meshes = calloc(ns ? ns : 1, sizeof *meshes);
    if (!paths || !surf || !meshes) {
        fprintf(stderr, "saddle-slice: out of memory\n");
        return 1;
    }
    int rc = 0;
    for (size_t k = 0; k < ns && !rc; k++) {
        const char *arg = argv[optind + 2 + (int)k];
        paths[k] = strdup(arg);
        if (!paths[k]) {
            fprintf(stderr, "saddle-slice: out of memory\n");
            return 1;
        }
        slice_parse_colour(cycle[k % (sizeof cycle / sizeof cycle[0])], surf[k].rgb);
        char *colon = strrchr(paths[k], ':');
        if (colon) {
            unsigned char rgb[3];
            if (slice_parse_colour(colon + 1, rgb) == 0) {
                *colon = '\0';
                memcpy(surf[k].rgb, rgb, 3);
            } else if (!strchr(colon + 1, '/') && !strchr(colon + 1, '.')) {
                rc = cli_usage(VERB, "%s: unknown colour \"%s\"", arg, colon + 1);
            }
        }
    }

    sd_error err;
    sd_error_clear(&err);
    volume img = {0};
    unsigned char *rgb = NULL;
    slice_report rep;
    sd_status s = rc ? SD_EUSAGE : volume_read(img_path, &img, &err);
    if (!s && centroid_path) {
        mesh cm = {0};
        s = surf_read_mesh(centroid_path, &cm, &err);
        if (!s && (s = slice_surface_centroid(&cm, through, &err)))
            surf_error_prefix(&err, centroid_path);
        mesh_free(&cm);
    }
    if (!s && by_point && (s = slice_index_through(&img, p.axis, through, &p.index, &err)))
        surf_error_prefix(&err, img_path);
    for (size_t k = 0; k < ns && !s; k++) {
        s = surf_read_mesh(paths[k], &meshes[k], &err);
        surf[k].m = &meshes[k];
    }
    if (!s && (s = slice_render(&img, &p, surf, ns, &rgb, &rep, &err)))
        surf_error_prefix(&err, img_path);
    if (!s)
        s = slice_write_png(out_path, rgb, rep.width, rep.height, &err);
    if (!s && report_path) {
        json_t *r = report_new(VERB);
        json_object_set_new(report_inputs(r), "image", json_string(img_path));
        json_t *arr = json_array();
        for (size_t k = 0; k < ns; k++)
            json_array_append_new(arr, json_string(paths[k]));
        json_object_set_new(report_inputs(r), "surfaces", arr);
        json_object_set_new(report_parameters(r), "axis", json_sprintf("%c", "ijk"[p.axis]));
        json_object_set_new(report_parameters(r), "index", json_integer(p.index));
        if (by_point)
            json_object_set_new(report_parameters(r), "through", jsonio_from_vector(through, 3));
        if (centroid_path)
            json_object_set_new(report_inputs(r), "through_centroid", json_string(centroid_path));
        json_object_set_new(report_parameters(r), "scale", json_real(p.scale));
        json_t *sum = report_summary(r);
        json_object_set_new(sum, "width", json_integer((json_int_t)rep.width));
        json_object_set_new(sum, "height", json_integer((json_int_t)rep.height));
        json_t *segs = json_array();
        for (size_t k = 0; k < ns; k++)
            json_array_append_new(segs, json_integer(k < 16 ? (json_int_t)rep.segments[k] : -1));
        json_object_set_new(sum, "segments", segs);
        s = report_write(r, report_path, &err);
        json_decref(r);
        if (s)
            remove(out_path);
    }
    free(rgb);
    for (size_t k = 0; k < ns; k++) {
        mesh_free(&meshes[k]);
        free(paths[k]);
    }
    free(meshes);
    free(surf);
    free(paths);
    volume_free(&img);
    if (rc)
        return rc;
    return s ? cli_fail(VERB, &err) : 0;
}
