/* saddle-params: a subject's subject.json -> one options file per stage. */
#include <stdio.h>
#include <string.h>

#include "cli.h"
#include "jsonio.h"
#include "params.h"
#include "report.h"

static const char *verb = "params";

static void usage(void)
{
    printf("Usage: saddle-params [--report F] SUBJECT.json|- OUTDIR\n"
           "\n"
           "Check a subject's subject.json (or '-': no overrides, SPEC's defaults) and write\n"
           "OUTDIR/<stage>.args, the command-line options of each stage, rewriting a file\n"
           "only when its content changes (so Make reruns only the stages whose\n"
           "parameters changed). Keys: labels {tz, mc1, mc2, mc3}, side (right|left),\n"
           "surfaces {reference_box [7], detail_box [3], correction_reference [faces],\n"
           "correction_rings, correction_sigma, crop_grow_angle, crop_grow_distance,\n"
           "reference_laplace [3], detail_laplace [1], laplace_method\n"
           "[explicit], cartilage_thickness [1.2], crop_distance [4], crop_box\n"
           "[x0,y0,z0,x1,y1,z1], crop_sphere [cx,cy,cz,r]}, frames {select_distance,\n"
           "select_sphere [cx,cy,cz,r], terms (quadric|quartic), window (on|off),\n"
           "complete (mirror|off)},\n"
           "pose {samples [100000], runs [100], seed [1]}, model {gravity [constants],\n"
           "tz_attachment_shift [apex]: mm along y_TZ, or \"apex\", mc1_attachment_shift [auto]: mm\n"
           "along y_MC1, or \"auto\" (saddle-assemble --help; 0 and 0: SPEC §6.4's table as printed)}.\n"
           "\n"
           "  --report F   JSON side file: the files and which of them changed\n"
           "  --help       this text\n"
           "\n"
           "Exit: 0 ok, 2 usage, 3 invalid subject.json, 1 other.\n");
}

int main(int argc, char **argv)
{
    const char *report_path = NULL, *args[2];
    int nargs = 0;
    for (int i = 1; i < argc; i++) {
        if (strcmp(argv[i], "--help") == 0 || strcmp(argv[i], "-h") == 0) {
            usage();
            return 0;
        } else if (strcmp(argv[i], "--report") == 0 && i + 1 < argc) {
            report_path = argv[++i];
        } else if (argv[i][0] == '-' && argv[i][1] != '\0') {
            return cli_usage(verb, "unknown or incomplete option '%s'", argv[i]);
        } else if (nargs < 2) {
            args[nargs++] = argv[i];
        } else {
            return cli_usage(verb, "too many arguments");
        }
    }
    if (nargs != 2)
        return cli_usage(verb, "expected SUBJECT.json (or -) and OUTDIR");

    sd_error err;
    json_t *subject = NULL;
    sd_status s = strcmp(args[0], "-") == 0 ? SD_OK : jsonio_read(args[0], &subject, &err);
    params_file files[32];
    size_t n = 0, changed = 0;
    if (!s)
        s = params_build(subject, args[0], files, 32, &n, &err);
    if (!s)
        s = params_write(args[1], files, n, &changed, &err);
    if (!s && report_path) {
        json_t *rep = report_new(verb);
        json_object_set_new(report_inputs(rep), "subject", json_string(args[0]));
        json_t *list = json_object();
        for (size_t i = 0; i < n; i++)
            json_object_set_new(list, files[i].name, json_string(files[i].text));
        json_object_set_new(report_summary(rep), "files", list);
        json_object_set_new(report_summary(rep), "changed", json_integer((json_int_t)changed));
        s = report_write(rep, report_path, &err);
        json_decref(rep);
    }
    json_decref(subject);
    return s ? cli_fail(verb, &err) : 0;
}
