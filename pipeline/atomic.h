/* Atomic output: write to a temporary name beside the target, then rename,
 * so a failed stage never leaves a half-written file that Make would trust. */
#ifndef SADDLE_ATOMIC_H
#define SADDLE_ATOMIC_H

#include <stdio.h>
#include "error.h"

/* Temporary name for path in the same directory, keeping the file's name
 * (and so its extension, which libnifti and assimp look at) at the end:
 * "dir/name.nii.gz" -> "dir/.tmp-<pid>-name.nii.gz". */
sd_status atomic_tmpname(const char *path, char *buf, size_t size, sd_error *err);

/* Move tmp over path (rename). On failure tmp is removed. */
sd_status atomic_commit(const char *tmp, const char *path, sd_error *err);

/* Remove tmp, ignoring errors; for failure paths. */
void atomic_discard(const char *tmp);

/* A stdio stream on a temporary file; atomic_file_close commits it when
 * ok is nonzero and no write failed, otherwise removes it. */
typedef struct {
    FILE *fp;
    char tmp[4096];
    char path[4096];
} atomic_file;

sd_status atomic_file_open(atomic_file *af, const char *path, const char *mode, sd_error *err);
sd_status atomic_file_close(atomic_file *af, int ok, sd_error *err);

/* Write a whole buffer to path atomically. */
sd_status atomic_write(const char *path, const void *data, size_t size, sd_error *err);

#endif
