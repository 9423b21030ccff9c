/* saddle-isosurface: smoothed float volume -> closed triangle mesh in mm
 * (SPEC §3 step 3, thesis §3.2.1, eq. 3.19). Thin front over iso_extract(). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "cli.h"
#include "isosurface.h"
#include "mesh.h"
#include "report.h"
#include "volume.h"

static const char *const verb = "isosurface";

static void usage(void)
{
    printf("Usage: saddle-isosurface [OPTIONS] IN.nii[.gz] OUT.ply\n"
           "\n"
           "Marching cubes (Lewiner et al.'s Marching Cubes 33, as scikit-image's 'lewiner') on a\n"
           "float volume (saddle-smooth's output; a label volume is taken by its values) at the\n"
           "level g_t: a closed, consistently oriented 2-manifold triangle mesh with shared\n"
           "vertices, normals pointing out of the bone (toward lower values), vertices mapped\n"
           "through the volume's affine to millimetres. A voxel above the level on the volume\n"
           "border is handled as if the volume were padded by one empty voxel (reported).\n"
           "OUT: .ply (binary, double), .stl or .obj by extension; written atomically.\n"
           "\n"
           "Options (defaults in brackets):\n"
           "  --level G       iso level g_t [0.5]\n"
           "  --report FILE   JSON side file: parameters, counts, area, volume, topology and\n"
           "                  \"seconds\" of the extraction (without file I/O) [none]\n"
           "  --help          this text\n"
           "\n"
           "Exit status: 0 success, 2 usage error, 3 invalid input data (non-finite values, no\n"
           "voxel above the level), 1 other failure.\n");
}

static json_t *long3(const long a[3])
{
    json_t *j = json_array();
    for (int i = 0; i < 3; i++)
        json_array_append_new(j, json_integer((json_int_t)a[i]));
    return j;
}

int main(int argc, char **argv)
{
    const char *report_path = NULL, *files[2];
    int nfiles = 0;
    double level = 0.5;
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
        if (strcmp(a, "--level") && strcmp(a, "--report"))
            return cli_usage(verb, "unknown option '%s'", a);
        if (i + 1 >= argc)
            return cli_usage(verb, "option %s needs a value", a);
        const char *val = argv[++i];
        if (strcmp(a, "--level") == 0) {
            if (cli_double(val, &level))
                return cli_usage(verb, "--level: '%s' is not a finite number", val);
        } else {
            report_path = val;
        }
    }
    if (nfiles != 2)
        return cli_usage(verb, "expected IN volume and OUT mesh files");
    const char *in_path = files[0], *out_path = files[1];

    sd_error err;
    sd_error_clear(&err);
    volume in;
    if (volume_read(in_path, &in, &err) != SD_OK)
        return cli_fail(verb, &err);
    mesh m;
    iso_info info;
    struct timespec t0, t1;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    sd_status s = iso_extract(&in, level, in_path, &m, &info, &err);
    clock_gettime(CLOCK_MONOTONIC, &t1);
    int label_input = in.type == VOLUME_LABEL;
    volume_free(&in);
    if (s)
        return cli_fail(verb, &err);
    double seconds = (double)(t1.tv_sec - t0.tv_sec) + 1e-9 * (double)(t1.tv_nsec - t0.tv_nsec);

    mesh_topology topo;
    s = mesh_topology_check(&m, &topo, &err);
    if (s) {
        mesh_free(&m);
        return cli_fail(verb, &err);
    }
    json_t *rep = report_new(verb);
    json_object_set_new(report_inputs(rep), "volume", json_string(in_path));
    json_object_set_new(report_parameters(rep), "level", json_real(level));
    json_object_set_new(report_parameters(rep), "method", json_string("marching cubes 33 (Lewiner 2003)"));
    json_t *sum = report_summary(rep);
    json_object_set_new(sum, "vertices", json_integer((json_int_t)m.nv));
    json_object_set_new(sum, "faces", json_integer((json_int_t)m.nf));
    json_object_set_new(sum, "area", json_real(topo.area));
    json_object_set_new(sum, "volume", json_real(topo.volume));
    json_object_set_new(sum, "closed", json_boolean(topo.closed));
    json_object_set_new(sum, "oriented", json_boolean(topo.oriented));
    json_object_set_new(sum, "manifold", json_boolean(topo.manifold));
    json_object_set_new(sum, "components", json_integer((json_int_t)topo.components));
    if (topo.closed && topo.manifold)
        json_object_set_new(sum, "genus", json_integer(topo.genus));
    json_object_set_new(sum, "inside_voxels", json_integer((json_int_t)info.inside));
    json_object_set_new(sum, "voxels_at_level", json_integer((json_int_t)info.equal));
    json_object_set_new(sum, "box_lo", long3(info.lo));
    json_object_set_new(sum, "box_hi", long3(info.hi));
    json_object_set_new(sum, "box_cells", json_integer((json_int_t)info.cells));
    json_object_set_new(sum, "active_cells", json_integer((json_int_t)info.active_cells));
    json_object_set_new(sum, "face_tests", json_integer((json_int_t)info.face_tests));
    json_object_set_new(sum, "face_ties", json_integer((json_int_t)info.face_ties));
    json_object_set_new(sum, "interior_tests", json_integer((json_int_t)info.interior_tests));
    json_object_set_new(sum, "interior_vertices", json_integer((json_int_t)info.interior_vertices));
    json_object_set_new(sum, "double_walls_opened", json_integer((json_int_t)info.double_walls));
    json_object_set_new(sum, "padded", json_boolean(info.padded));
    json_object_set_new(sum, "reflected_affine", json_boolean(info.reflected));
    json_object_set_new(sum, "seconds", json_real(seconds));
    json_t *warnings = json_array();
    char msg[256];
    if (info.padded) {
        snprintf(msg, sizeof msg, "voxels above level %g on the volume border; treated as padded by one empty voxel",
                 level);
        json_array_append_new(warnings, json_string(msg));
        fprintf(stderr, "saddle-%s: %s: warning: %s\n", verb, in_path, msg);
    }
    if (label_input) {
        snprintf(msg, sizeof msg, "a label volume: its label values were taken as intensities");
        json_array_append_new(warnings, json_string(msg));
    }
    if (!(topo.closed && topo.oriented && topo.manifold) || info.impossible_cells) {
        /* cannot happen (see isosurface.c); say so loudly rather than hide it */
        snprintf(msg, sizeof msg, "surface not a closed oriented 2-manifold (%zu boundary, %zu non-manifold edges)",
                 topo.boundary_edges, topo.nonmanifold_edges);
        json_array_append_new(warnings, json_string(msg));
        fprintf(stderr, "saddle-%s: %s: warning: %s\n", verb, in_path, msg);
    }
    json_object_set_new(rep, "warnings", warnings);
    json_t *outputs = json_object();
    json_object_set_new(outputs, "mesh", json_string(out_path));
    json_object_set_new(rep, "outputs", outputs);

    s = report_write(rep, report_path, &err);
    json_decref(rep);
    if (s == SD_OK) {
        s = mesh_write(out_path, &m, &err);
        if (s && report_path)
            remove(report_path);
    }
    mesh_free(&m);
    return s ? cli_fail(verb, &err) : 0;
}
