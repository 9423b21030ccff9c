/* The JSON side file of every stage (SPEC §8, `--report FILE`):
 * {"stage", "version", "inputs", "parameters", "summary", ...}. */
#ifndef SADDLE_REPORT_H
#define SADDLE_REPORT_H

#include <jansson.h>
#include "error.h"

/* A new report for saddle-<verb> with empty "inputs", "parameters" and
 * "summary" objects. */
json_t *report_new(const char *verb);

json_t *report_inputs(json_t *report);
json_t *report_parameters(json_t *report);
json_t *report_summary(json_t *report);

/* Write the report if path is not NULL (atomic). */
sd_status report_write(const json_t *report, const char *path, sd_error *err);

#endif
