#include "report.h"

#include <stdio.h>

#include "jsonio.h"

#ifndef SADDLE_VERSION
#define SADDLE_VERSION "0"
#endif

json_t *report_new(const char *verb)
{
    char stage[128];
    snprintf(stage, sizeof stage, "saddle-%s", verb);
    json_t *r = json_object();
    json_object_set_new(r, "stage", json_string(stage));
    json_object_set_new(r, "version", json_string(SADDLE_VERSION));
    json_object_set_new(r, "inputs", json_object());
    json_object_set_new(r, "parameters", json_object());
    json_object_set_new(r, "summary", json_object());
    return r;
}

json_t *report_inputs(json_t *report) { return json_object_get(report, "inputs"); }
json_t *report_parameters(json_t *report) { return json_object_get(report, "parameters"); }
json_t *report_summary(json_t *report) { return json_object_get(report, "summary"); }

sd_status report_write(const json_t *report, const char *path, sd_error *err)
{
    return path ? jsonio_write(path, report, err) : SD_OK;
}
