/* Per-stage parameter files from a subject's subject.json (SPEC §8): each
 * stage's options go to out/<id>/params/<stage>.args, rewritten only when
 * their content changes, so Make reruns exactly the stages whose parameters
 * changed. subject.json keys are checked: a misspelt key is an error. */
#ifndef SADDLE_PARAMS_H
#define SADDLE_PARAMS_H

#include <stddef.h>
#include <jansson.h>
#include "error.h"

typedef struct {
    char name[48];      /* args file name without ".args", e.g. "smooth-reference" */
    char text[1024];    /* the options, one line */
} params_file;

/* Build every stage's options from subject (NULL or an empty object: the
 * defaults). where names the file for messages. files has room for max. */
sd_status params_build(const json_t *subject, const char *where, params_file *files, size_t max, size_t *n,
                       sd_error *err);

/* Write dir/<name>.args for each file whose content differs from what is
 * there (atomic); *changed counts the files written. */
sd_status params_write(const char *dir, const params_file *files, size_t n, size_t *changed, sd_error *err);

#endif
