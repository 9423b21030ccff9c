/* saddle-summary: a subject's reports -> summary.json; summaries -> summary.csv. */
#include <stdio.h>
#include <string.h>

#include "cli.h"
#include "jsonio.h"
#include "summary.h"

static const char *verb = "summary";

static void usage(void)
{
    printf("Usage: saddle-summary --subject ID DIR OUT.json\n"
           "       saddle-summary --table OUT.csv SUMMARY.json...\n"
           "\n"
           "The first form gathers the stage reports under DIR (out/<id>) into one JSON:\n"
           "subject, surfaces (quality of each surface), frames, poses, equilibrium,\n"
           "experiments, rom, stage_wall_s (null where a stage has not run). The second\n"
           "writes one CSV row per subject: RoM, equilibrium offset, pose SD per bone,\n"
           "surface accuracy, total wall time.\n"
           "\n"
           "  --help   this text\n"
           "Exit: 0 ok, 2 usage, 3 invalid report, 1 other.\n");
}

int main(int argc, char **argv)
{
    sd_error err;
    if (argc >= 2 && (strcmp(argv[1], "--help") == 0 || strcmp(argv[1], "-h") == 0)) {
        usage();
        return 0;
    }
    if (argc == 5 && strcmp(argv[1], "--subject") == 0) {
        json_t *sum;
        sd_status s = summary_gather(argv[2], argv[3], &sum, &err);
        if (!s) {
            s = jsonio_write(argv[4], sum, &err);
            json_decref(sum);
        }
        return s ? cli_fail(verb, &err) : 0;
    }
    if (argc >= 3 && strcmp(argv[1], "--table") == 0) {
        size_t n = (size_t)argc - 3;
        json_t *sums[1024] = {NULL};
        if (n > 1024)
            return cli_usage(verb, "at most 1024 summaries");
        sd_status s = SD_OK;
        size_t got = 0;
        while (got < n && !(s = jsonio_read(argv[3 + got], &sums[got], &err)))
            got++;
        if (!s)
            s = summary_table_write(argv[2], sums, n, &err);
        for (size_t i = 0; i < got; i++)
            json_decref(sums[i]);
        return s ? cli_fail(verb, &err) : 0;
    }
    return cli_usage(verb, "expected --subject ID DIR OUT.json or --table OUT.csv SUMMARY.json...");
}
