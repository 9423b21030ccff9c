/* saddle-ingest: a subject's label volume -> the cleaned label volume every
 * later stage reads (SPEC §2). Thin front over ingest_run(). */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cli.h"
#include "ingest.h"
#include "jsonio.h"
#include "report.h"
#include "volume.h"

static const char *const verb = "ingest";

static void usage(void)
{
    printf("Usage: saddle-ingest [OPTIONS] IN.nii[.gz] OUT.nii[.gz]\n"
           "\n"
           "Read a subject's label volume (NIfTI-1 or NIfTI-2; geometry from sform, else qform,\n"
           "else the voxel size), relabel the selected bones to TZ=1, MC1=2, MC2=3, MC3=4 (every\n"
           "other label becomes 0), keep the largest 6-connected component of each bone, mirror\n"
           "a left hand (x -> -x in scanner space), pad by one empty voxel and write OUT\n"
           "(NIfTI-1, uint8 labels) atomically.\n"
           "\n"
           "Options (defaults in brackets):\n"
           "  --labels LIST    input label of each bone, e.g. tz=1,mc1=2,mc2=3,mc3=4; bones not\n"
           "                   named keep their label [tz=1,mc1=2,mc2=3,mc3=4]\n"
           "  --bones LIST     bones to keep; each must have voxels [tz,mc1,mc2,mc3]\n"
           "  --side SIDE      right or left; left is mirrored [right]\n"
           "  --subject FILE   subject.json: \"labels\" and \"side\" (the options above win)\n"
           "  --report FILE    JSON side file: parameters and per-bone summary [none]\n"
           "  --help           this text\n"
           "\n"
           "Exit status: 0 success, 2 usage error, 3 invalid input data, 1 other failure.\n");
}

int main(int argc, char **argv)
{
    const char *labels = NULL, *bones = NULL, *side = NULL, *subject = NULL, *report_path = NULL;
    const char *files[2];
    int nfiles = 0;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        const char **opt = NULL;
        if (strcmp(a, "--help") == 0 || strcmp(a, "-h") == 0) {
            usage();
            return 0;
        } else if (strcmp(a, "--labels") == 0) {
            opt = &labels;
        } else if (strcmp(a, "--bones") == 0) {
            opt = &bones;
        } else if (strcmp(a, "--side") == 0) {
            opt = &side;
        } else if (strcmp(a, "--subject") == 0) {
            opt = &subject;
        } else if (strcmp(a, "--report") == 0) {
            opt = &report_path;
        } else if (a[0] == '-' && a[1] != '\0') {
            return cli_usage(verb, "unknown option '%s'", a);
        } else {
            if (nfiles == 2)
                return cli_usage(verb, "too many arguments ('%s')", a);
            files[nfiles++] = a;
            continue;
        }
        if (i + 1 >= argc)
            return cli_usage(verb, "option %s needs a value", a);
        *opt = argv[++i];
    }
    if (nfiles != 2)
        return cli_usage(verb, "expected IN and OUT volume files");
    const char *in_path = files[0], *out_path = files[1];

    sd_error err;
    sd_error_clear(&err);
    ingest_params p;
    ingest_params_default(&p);
    if (subject) {
        json_t *sj;
        if (jsonio_read(subject, &sj, &err) != SD_OK)
            return cli_fail(verb, &err);
        sd_status s = ingest_apply_subject(sj, subject, &p, &err);
        json_decref(sj);
        if (s)
            return cli_fail(verb, &err);
    }
    if ((labels && ingest_parse_labels(labels, &p, &err)) || (bones && ingest_parse_bones(bones, &p, &err)) ||
        (side && ingest_parse_side(side, &p, &err)) || ingest_check_params(&p, &err))
        return cli_usage(verb, "%s", err.msg);

    volume in, out;
    ingest_summary sum;
    if (volume_read(in_path, &in, &err) != SD_OK)
        return cli_fail(verb, &err);
    sd_status s = ingest_run(&in, &p, in_path, &out, &sum, &err);
    volume_free(&in);
    if (s)
        return cli_fail(verb, &err);

    json_t *rep = report_new(verb);
    json_object_set_new(report_inputs(rep), "volume", json_string(in_path));
    if (subject)
        json_object_set_new(report_inputs(rep), "subject", json_string(subject));
    json_t *params = ingest_params_json(&p);
    json_object_update(report_parameters(rep), params);
    json_decref(params);
    json_t *summary = ingest_summary_json(&sum, &p);
    json_object_update(report_summary(rep), summary);
    json_decref(summary);
    json_t *outputs = json_object();
    json_object_set_new(outputs, "volume", json_string(out_path));
    json_object_set_new(rep, "outputs", outputs);

    /* The report first, the volume (the Make target) last; if the volume
     * cannot be written, remove the report so nothing is left behind. */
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
