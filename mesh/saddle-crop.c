/* saddle-crop: cut a cartilage surface down to its articular patch (SPEC §3
 * step 8). */
#include <getopt.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cli.h"
#include "crop.h"
#include "jsonio.h"
#include "report.h"
#include "surf_io.h"

static const char *VERB = "crop";

static void usage(void)
{
    printf("Usage: saddle-crop [options] IN.ply OPPOSING.ply OUT.ply\n"
           "\n"
           "Keep the faces of IN whose centroid lies closer than the crop distance to the\n"
           "surface OPPOSING (exact point-to-triangle distance), or inside a box or sphere,\n"
           "then the largest edge-connected patch of them, grown (distance mode) over the\n"
           "rest of the facet that faces the same way; vertices are compacted and the\n"
           "result is an open mesh (SPEC §3 step 8).\n"
           "\n"
           "  --distance D         crop distance, mm [4]\n"
           "  --grow-angle A       then grow the patch over the adjacent faces whose normal\n"
           "                       is within A degrees of its mean normal (the rest of the\n"
           "                       articular facet, up to its rim); 0: SPEC §3 step 8's\n"
           "                       rule alone [50]\n"
           "  --grow-distance G    grow at most G mm along the surface [2 x distance]\n"
           "  --box x0,y0,z0,x1,y1,z1\n"
           "                       keep the faces whose centroid is in this box instead (mm,\n"
           "                       the coordinates of the image the surfaces come from)\n"
           "  --sphere cx,cy,cz,r  keep the faces whose centroid is in this sphere instead\n"
           "  --report F           JSON side file: faces in/selected/kept, components,\n"
           "                       kept area\n"
           "  --help               this text\n"
           "\n"
           "With --box or --sphere, OPPOSING is not used and may be given as '-'.\n"
           "An empty result is an error (exit 3) and writes nothing.\n"
           "Exit: 0 ok, 2 usage, 3 invalid input, 1 other.\n");
}

int main(int argc, char **argv)
{
    static const struct option opts[] = {{"distance", required_argument, 0, 'd'},
                                         {"box", required_argument, 0, 'b'},
                                         {"grow-angle", required_argument, 0, 'g'},
                                         {"grow-distance", required_argument, 0, 'G'},
                                         {"sphere", required_argument, 0, 's'},
                                         {"report", required_argument, 0, 'R'},
                                         {"help", no_argument, 0, 'h'},
                                         {0, 0, 0, 0}};
    crop_params p;
    crop_defaults(&p);
    const char *report_path = NULL;
    int regions = 0;
    opterr = 0;
    int c;
    while ((c = getopt_long(argc, argv, "", opts, NULL)) != -1) {
        switch (c) {
        case 'd':
            if (cli_double(optarg, &p.distance) || !(p.distance > 0))
                return cli_usage(VERB, "--distance: expected a positive number of mm, got \"%s\"", optarg);
            break;
        case 'g':
            if (cli_double(optarg, &p.grow_angle) || !(p.grow_angle >= 0 && p.grow_angle < 180))
                return cli_usage(VERB, "--grow-angle: expected degrees in [0, 180), got \"%s\"", optarg);
            break;
        case 'G':
            if (cli_double(optarg, &p.grow_distance) || !(p.grow_distance >= 0))
                return cli_usage(VERB, "--grow-distance: expected a non-negative number of mm, got \"%s\"", optarg);
            break;
        case 'b':
            if (cli_doubles(optarg, p.box, 6))
                return cli_usage(VERB, "--box: expected x0,y0,z0,x1,y1,z1, got \"%s\"", optarg);
            for (int a = 0; a < 3; a++)
                if (!(p.box[a] < p.box[a + 3]))
                    return cli_usage(VERB, "--box: x0 < x1, y0 < y1, z0 < z1 needed, got \"%s\"", optarg);
            p.mode = CROP_BOX;
            regions++;
            break;
        case 's':
            if (cli_doubles(optarg, p.sphere, 4) || !(p.sphere[3] > 0))
                return cli_usage(VERB, "--sphere: expected cx,cy,cz,r with r > 0, got \"%s\"", optarg);
            p.mode = CROP_SPHERE;
            regions++;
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
    if (regions > 1)
        return cli_usage(VERB, "--box and --sphere exclude each other");
    if (argc - optind != 3)
        return cli_usage(VERB, "expected IN.ply OPPOSING.ply OUT.ply");
    const char *in_path = argv[optind], *opp_path = argv[optind + 1], *out_path = argv[optind + 2];
    if (p.mode == CROP_DISTANCE && strcmp(opp_path, "-") == 0)
        return cli_usage(VERB, "OPPOSING is needed unless --box or --sphere is given");

    sd_error err;
    sd_error_clear(&err);
    mesh in = {0}, opp = {0}, out = {0};
    crop_report rep;
    int use_opp = p.mode == CROP_DISTANCE;
    sd_status s = surf_read_mesh(in_path, &in, &err);
    if (!s && use_opp)
        s = surf_read_mesh(opp_path, &opp, &err);
    if (!s && (s = crop_mesh(&in, use_opp ? &opp : NULL, &p, &out, &rep, &err)))
        surf_error_prefix(&err, in_path);
    if (!s)
        s = mesh_write(out_path, &out, &err);
    if (!s && report_path) {
        json_t *r = report_new(VERB);
        json_object_set_new(report_inputs(r), "mesh", json_string(in_path));
        if (use_opp)
            json_object_set_new(report_inputs(r), "opposing", json_string(opp_path));
        json_t *par = report_parameters(r);
        if (p.mode == CROP_DISTANCE) {
            json_object_set_new(par, "mode", json_string("distance"));
            json_object_set_new(par, "distance", json_real(p.distance));
            json_object_set_new(par, "grow_angle", json_real(p.grow_angle));
            json_object_set_new(par, "grow_distance",
                                json_real(p.grow_distance >= 0 ? p.grow_distance : CROP_GROW_DISTANCE * p.distance));
        } else if (p.mode == CROP_BOX) {
            json_object_set_new(par, "mode", json_string("box"));
            json_object_set_new(par, "box", jsonio_from_vector(p.box, 6));
        } else {
            json_object_set_new(par, "mode", json_string("sphere"));
            json_object_set_new(par, "sphere", jsonio_from_vector(p.sphere, 4));
        }
        json_t *sum = report_summary(r);
        json_object_set_new(sum, "faces_in", json_integer((json_int_t)rep.faces_in));
        json_object_set_new(sum, "faces_selected", json_integer((json_int_t)rep.selected));
        json_object_set_new(sum, "components", json_integer((json_int_t)rep.components));
        json_object_set_new(sum, "faces_dropped", json_integer((json_int_t)rep.dropped_faces));
        if (use_opp) {
            json_object_set_new(sum, "faces_contact", json_integer((json_int_t)rep.contact_faces));
            json_object_set_new(sum, "faces_grown", json_integer((json_int_t)rep.grown_faces));
        }
        json_object_set_new(sum, "faces", json_integer((json_int_t)rep.kept));
        json_object_set_new(sum, "vertices", json_integer((json_int_t)rep.vertices_kept));
        json_object_set_new(sum, "area", json_real(rep.area_kept));
        if (use_opp)
            json_object_set_new(sum, "min_distance", json_real(rep.min_distance));
        s = report_write(r, report_path, &err);
        json_decref(r);
        if (s)
            remove(out_path);
    }
    mesh_free(&in);
    mesh_free(&opp);
    mesh_free(&out);
    return s ? cli_fail(VERB, &err) : 0;
}
