/* saddle-voxelize: closed meshes (+ optional rigid motions) -> a label
 * volume (SPEC §10). Thin front over voxelize_run(). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cli.h"
#include "jsonio.h"
#include "mesh.h"
#include "report.h"
#include "volume.h"
#include "voxelize.h"

static const char *const verb = "voxelize";

static void usage(void)
{
    printf("Usage: saddle-voxelize [OPTIONS] OUT.nii[.gz] LABEL=MESH[@MOTION.json] ...\n"
           "\n"
           "Turn closed, consistently oriented, manifold triangle meshes (mm; PLY, STL, OBJ or any\n"
           "format assimp reads) into one label volume: every voxel inside MESH gets LABEL\n"
           "(1..65535); where meshes overlap the later one wins (the overlap is reported).\n"
           "MOTION.json {\"matrix\": 4x4 row-major} is a rigid motion (to 1e-6) applied to the\n"
           "mesh first. Output: NIfTI-1, sform = qform = the grid, written atomically.\n"
           "\n"
           "Grid: either --voxel (axis-aligned, voxel centres from the field of view's corner)\n"
           "or --grid. Options (defaults in brackets):\n"
           "  --voxel X,Y,Z        voxel size in mm, e.g. 0.34,0.38,0.34 [required without --grid]\n"
           "  --fov X0,Y0,Z0,X1,Y1,Z1  field of view in mm [bounding box of all moved meshes\n"
           "                       plus --margin on every side]\n"
           "  --margin MM          margin of the default field of view [3]\n"
           "  --grid GRID.json     {\"affine\": 4x4 voxel -> mm, \"dim\": [nx, ny, nz]}, for\n"
           "                       oblique or anisotropic grids; excludes --voxel/--fov/--margin\n"
           "  --supersample N      N^3 samples per voxel, labelled if at least half are inside;\n"
           "                       1 tests the voxel centre (1..%d) [1]\n"
           "  --report FILE        JSON side file: parameters, grid, per label voxel count,\n"
           "                       voxel volume, mesh volume and their relative difference [none]\n"
           "  --help               this text\n"
           "\n"
           "Exit status: 0 success, 2 usage error, 3 invalid input data, 1 other failure.\n",
           VOXELIZE_MAX_SUPERSAMPLE);
}

typedef struct {
    int label;
    const char *mesh_path;
    char *motion_path;      /* NULL or owned */
} spec;

/* "LABEL=MESH[@MOTION.json]"; the motion is split at the last '@' when what
 * follows ends in ".json" */
static int parse_spec(const char *arg, spec *sp, char **own)
{
    const char *eq = strchr(arg, '=');
    if (!eq || eq == arg || eq[1] == '\0')
        return -1;
    char lab[32];
    size_t ll = (size_t)(eq - arg);
    if (ll >= sizeof lab)
        return -1;
    memcpy(lab, arg, ll);
    lab[ll] = '\0';
    long l;
    if (cli_long(lab, &l) || l < 1 || l > 65535)
        return -1;
    sp->label = (int)l;
    char *copy = strdup(eq + 1);
    if (!copy)
        return -1;
    *own = copy;
    sp->mesh_path = copy;
    sp->motion_path = NULL;
    char *at = strrchr(copy, '@');
    if (at && at != copy) {
        size_t n = strlen(at + 1);
        if (n > 5 && strcmp(at + 1 + n - 5, ".json") == 0) {
            *at = '\0';
            sp->motion_path = at + 1;
        }
    }
    return 0;
}

typedef struct {
    spec *specs;
    char **owned;
    int nspec;
    mesh *meshes;
    voxelize_item *items;
    voxelize_stats *stats;
    size_t *counts;
    json_t *report;
    volume out;
} state;

static void cleanup(state *st)
{
    for (int i = 0; i < st->nspec; i++) {
        if (st->meshes)
            mesh_free(&st->meshes[i]);
        free(st->owned[i]);
    }
    free(st->specs);
    free(st->owned);
    free(st->meshes);
    free(st->items);
    free(st->stats);
    free(st->counts);
    if (st->report)
        json_decref(st->report);
    volume_free(&st->out);
}

static int run(int argc, char **argv, state *st)
{
    const char *voxel_s = NULL, *fov_s = NULL, *margin_s = NULL, *grid_s = NULL, *super_s = NULL,
               *report_path = NULL, *out_path = NULL;
    st->specs = calloc((size_t)argc, sizeof *st->specs);
    st->owned = calloc((size_t)argc, sizeof *st->owned);
    if (!st->specs || !st->owned) {
        fprintf(stderr, "saddle-%s: out of memory\n", verb);
        return 1;
    }
    spec *specs = st->specs;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        const char **opt = NULL;
        if (strcmp(a, "--help") == 0 || strcmp(a, "-h") == 0) {
            usage();
            return 0;
        } else if (strcmp(a, "--voxel") == 0) {
            opt = &voxel_s;
        } else if (strcmp(a, "--fov") == 0) {
            opt = &fov_s;
        } else if (strcmp(a, "--margin") == 0) {
            opt = &margin_s;
        } else if (strcmp(a, "--grid") == 0) {
            opt = &grid_s;
        } else if (strcmp(a, "--supersample") == 0) {
            opt = &super_s;
        } else if (strcmp(a, "--report") == 0) {
            opt = &report_path;
        } else if (a[0] == '-' && a[1] != '\0') {
            return cli_usage(verb, "unknown option '%s'", a);
        } else if (!out_path) {
            out_path = a;
            continue;
        } else {
            if (parse_spec(a, &specs[st->nspec], &st->owned[st->nspec]) != 0)
                return cli_usage(verb, "'%s' is not LABEL=MESH[@MOTION.json] with LABEL in 1..65535", a);
            st->nspec++;
            continue;
        }
        if (i + 1 >= argc)
            return cli_usage(verb, "option %s needs a value", a);
        *opt = argv[++i];
    }
    int nspec = st->nspec;
    if (!out_path || nspec == 0)
        return cli_usage(verb, "expected OUT.nii[.gz] and at least one LABEL=MESH");
    double vox[3] = {0, 0, 0}, fov[6] = {0}, margin = 3.0;
    long super = 1;
    if (grid_s && (voxel_s || fov_s || margin_s))
        return cli_usage(verb, "--grid excludes --voxel, --fov and --margin");
    if (!grid_s && !voxel_s)
        return cli_usage(verb, "give --voxel X,Y,Z or --grid GRID.json");
    if (voxel_s && (cli_doubles(voxel_s, vox, 3) || !(vox[0] > 0 && vox[1] > 0 && vox[2] > 0)))
        return cli_usage(verb, "--voxel needs three positive numbers X,Y,Z");
    if (fov_s && (cli_doubles(fov_s, fov, 6) || !(fov[3] > fov[0] && fov[4] > fov[1] && fov[5] > fov[2])))
        return cli_usage(verb, "--fov needs X0,Y0,Z0,X1,Y1,Z1 with X1 > X0, Y1 > Y0, Z1 > Z0");
    if (margin_s && (cli_double(margin_s, &margin) || margin < 0))
        return cli_usage(verb, "--margin needs a number >= 0");
    if (super_s && (cli_long(super_s, &super) || super < 1 || super > VOXELIZE_MAX_SUPERSAMPLE))
        return cli_usage(verb, "--supersample needs an integer 1..%d", VOXELIZE_MAX_SUPERSAMPLE);

    sd_error err;
    sd_error_clear(&err);
    st->meshes = calloc((size_t)nspec, sizeof *st->meshes);
    st->items = calloc((size_t)nspec, sizeof *st->items);
    st->stats = calloc((size_t)nspec, sizeof *st->stats);
    st->counts = calloc(65536, sizeof *st->counts);
    if (!st->meshes || !st->items || !st->stats || !st->counts) {
        fprintf(stderr, "saddle-%s: out of memory\n", verb);
        return 1;
    }
    mesh *meshes = st->meshes;
    voxelize_item *items = st->items;
    voxelize_stats *stats = st->stats;
    for (int i = 0; i < nspec; i++) {
        if (mesh_read(specs[i].mesh_path, &meshes[i], &err) != SD_OK)
            return cli_fail(verb, &err);
        items[i].mesh = &meshes[i];
        items[i].name = specs[i].mesh_path;
        items[i].label = specs[i].label;
        if (specs[i].motion_path) {
            if (voxelize_read_motion(specs[i].motion_path, items[i].motion, &err) != SD_OK)
                return cli_fail(verb, &err);
            items[i].has_motion = 1;
        }
        if (voxelize_check_mesh(&meshes[i], specs[i].mesh_path, NULL, &err) != SD_OK)
            return cli_fail(verb, &err);
    }

    size_t dim[3];
    double affine[16];
    if (grid_s) {
        json_t *g;
        if (jsonio_read(grid_s, &g, &err) != SD_OK)
            return cli_fail(verb, &err);
        sd_status s = voxelize_grid_from_json(g, grid_s, dim, affine, &err);
        json_decref(g);
        if (s)
            return cli_fail(verb, &err);
    } else {
        double lo[3], hi[3];
        if (fov_s) {
            memcpy(lo, fov, sizeof lo);
            memcpy(hi, fov + 3, sizeof hi);
        } else {
            voxelize_bounds(items, (size_t)nspec, lo, hi);
            for (int a = 0; a < 3; a++) {
                lo[a] -= margin;
                hi[a] += margin;
            }
            memcpy(fov, lo, sizeof lo);
            memcpy(fov + 3, hi, sizeof hi);
        }
        if (voxelize_grid_box(lo, hi, vox, dim, affine, &err) != SD_OK)
            return err.code == SD_EUSAGE ? cli_usage(verb, "%s", err.msg) : cli_fail(verb, &err);
    }

    if (volume_create(&st->out, dim, VOLUME_LABEL, affine, &err) != SD_OK)
        return cli_fail(verb, &err);
    size_t overlap = 0;
    if (voxelize_run(items, (size_t)nspec, (int)super, &st->out, stats, &overlap, &err) != SD_OK)
        return cli_fail(verb, &err);

    /* report */
    double voxvol = fabs(affine[0] * (affine[5] * affine[10] - affine[6] * affine[9]) -
                         affine[1] * (affine[4] * affine[10] - affine[6] * affine[8]) +
                         affine[2] * (affine[4] * affine[9] - affine[5] * affine[8]));
    size_t *counts = st->counts;
    volume_label_counts(&st->out, counts, 65535);
    json_t *rep = st->report = report_new(verb);
    json_t *inputs = report_inputs(rep);
    json_t *in_meshes = json_array();
    for (int i = 0; i < nspec; i++) {
        json_t *o = json_object();
        json_object_set_new(o, "label", json_integer(specs[i].label));
        json_object_set_new(o, "mesh", json_string(specs[i].mesh_path));
        json_object_set_new(o, "motion", specs[i].motion_path ? json_string(specs[i].motion_path) : json_null());
        if (items[i].has_motion)
            json_object_set_new(o, "matrix", jsonio_from_matrix4(items[i].motion));
        json_array_append_new(in_meshes, o);
    }
    json_object_set_new(inputs, "meshes", in_meshes);
    if (grid_s)
        json_object_set_new(inputs, "grid", json_string(grid_s));
    json_t *par = report_parameters(rep);
    if (!grid_s) {
        json_object_set_new(par, "voxel_mm", jsonio_from_vector(vox, 3));
        json_object_set_new(par, "fov_mm", jsonio_from_vector(fov, 6));
        json_object_set_new(par, "fov_default", json_boolean(!fov_s));
        json_object_set_new(par, "margin_mm", json_real(margin));
    }
    json_object_set_new(par, "supersample", json_integer(super));
    json_object_set_new(par, "inside_rule", json_string(super == 1 ? "voxel centre inside"
                                                                    : "at least half of N^3 samples inside"));
    json_t *sum = report_summary(rep);
    double dimd[3] = {(double)dim[0], (double)dim[1], (double)dim[2]};
    json_t *grid = json_object();
    json_object_set_new(grid, "dim", jsonio_from_vector(dimd, 3));
    json_object_set_new(grid, "affine", jsonio_from_matrix4(affine));
    json_object_set_new(grid, "voxel_size_mm", jsonio_from_vector(st->out.voxel, 3));
    json_object_set_new(grid, "voxel_volume_mm3", json_real(voxvol));
    json_object_set_new(sum, "grid", grid);
    json_t *labels = json_array();
    for (int i = 0; i < nspec; i++) {
        int seen = 0;
        for (int k = 0; k < i; k++)
            seen |= specs[k].label == specs[i].label;
        if (seen)
            continue;
        double mv = 0.0, area = 0.0;
        size_t inside = 0, over = 0;
        json_t *files = json_array();
        for (int k = i; k < nspec; k++)
            if (specs[k].label == specs[i].label) {
                mv += fabs(stats[k].mesh_volume);
                area += stats[k].mesh_area;
                inside += stats[k].inside;
                over += stats[k].overwritten;
                json_array_append_new(files, json_string(specs[k].mesh_path));
            }
        size_t c = counts[specs[i].label];
        json_t *o = json_object();
        json_object_set_new(o, "label", json_integer(specs[i].label));
        json_object_set_new(o, "meshes", files);
        json_object_set_new(o, "voxels", json_integer((json_int_t)c));
        json_object_set_new(o, "voxel_volume_mm3", json_real((double)c * voxvol));
        json_object_set_new(o, "mesh_volume_mm3", json_real(mv));
        json_object_set_new(o, "mesh_area_mm2", json_real(area));
        json_object_set_new(o, "relative_difference", json_real(mv > 0 ? ((double)c * voxvol - mv) / mv : 0.0));
        json_object_set_new(o, "voxels_inside_mesh", json_integer((json_int_t)inside));
        json_object_set_new(o, "voxels_taken_from_earlier_labels", json_integer((json_int_t)over));
        json_array_append_new(labels, o);
    }
    json_object_set_new(sum, "labels", labels);
    json_object_set_new(sum, "overlap_voxels", json_integer((json_int_t)overlap));
    json_t *outputs = json_object();
    json_object_set_new(outputs, "volume", json_string(out_path));
    json_object_set_new(rep, "outputs", outputs);

    /* the report first, the volume (the Make target) last */
    sd_status s = report_write(rep, report_path, &err);
    if (s == SD_OK) {
        s = volume_write(out_path, &st->out, &err);
        if (s && report_path)
            remove(report_path);
    }
    return s ? cli_fail(verb, &err) : 0;
}

int main(int argc, char **argv)
{
    state st;
    memset(&st, 0, sizeof st);
    int rc = run(argc, argv, &st);
    cleanup(&st);
    return rc;
}
