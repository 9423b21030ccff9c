/* The per-subject summary (out/<id>/summary.json) and the table over
 * subjects (out/summary.csv) of SPEC §8: gathered from the stage reports. */
#ifndef SADDLE_SUMMARY_H
#define SADDLE_SUMMARY_H

#include <stddef.h>
#include <jansson.h>
#include "error.h"

/* Gather subject dir's reports into a new summary object. Reports a stage
 * has not written yet are null; a report that exists but does not parse is
 * an error (SD_EDATA). */
sd_status summary_gather(const char *subject, const char *dir, json_t **out, sd_error *err);

/* One CSV row per summary (header first) to path, atomically. */
sd_status summary_table_write(const char *path, json_t *const *summaries, size_t n, sd_error *err);

#endif
