#include "atomic.h"

#include <errno.h>
#include <stdio.h>
#include <string.h>
#include <unistd.h>

sd_status atomic_tmpname(const char *path, char *buf, size_t size, sd_error *err)
{
    const char *slash = strrchr(path, '/');
    int dirlen = slash ? (int)(slash - path + 1) : 0;
    const char *base = slash ? slash + 1 : path;
    if (*base == '\0')
        return sd_fail(err, SD_EUSAGE, "%s: not a file name", path);
    int n = snprintf(buf, size, "%.*s.tmp-%ld-%s", dirlen, path, (long)getpid(), base);
    if (n < 0 || (size_t)n >= size)
        return sd_fail(err, SD_EUSAGE, "%s: path too long", path);
    return SD_OK;
}

sd_status atomic_commit(const char *tmp, const char *path, sd_error *err)
{
    if (rename(tmp, path) != 0) {
        int e = errno;
        remove(tmp);
        return sd_fail(err, SD_EFAIL, "%s: cannot rename from %s: %s", path, tmp, strerror(e));
    }
    return SD_OK;
}

void atomic_discard(const char *tmp)
{
    if (tmp && *tmp)
        remove(tmp);
}

sd_status atomic_file_open(atomic_file *af, const char *path, const char *mode, sd_error *err)
{
    af->fp = NULL;
    if (strlen(path) >= sizeof af->path)
        return sd_fail(err, SD_EUSAGE, "%s: path too long", path);
    strcpy(af->path, path);
    sd_status s = atomic_tmpname(path, af->tmp, sizeof af->tmp, err);
    if (s)
        return s;
    af->fp = fopen(af->tmp, mode);
    if (!af->fp)
        return sd_fail(err, SD_EFAIL, "%s: cannot create: %s", path, strerror(errno));
    return SD_OK;
}

sd_status atomic_file_close(atomic_file *af, int ok, sd_error *err)
{
    if (!af->fp)
        return ok ? sd_fail(err, SD_EFAIL, "%s: not open", af->path) : SD_OK;
    int bad = ferror(af->fp);
    if (fclose(af->fp) != 0)
        bad = 1;
    af->fp = NULL;
    if (!ok || bad) {
        remove(af->tmp);
        return ok ? sd_fail(err, SD_EFAIL, "%s: write failed", af->path) : SD_OK;
    }
    return atomic_commit(af->tmp, af->path, err);
}

sd_status atomic_write(const char *path, const void *data, size_t size, sd_error *err)
{
    atomic_file af;
    sd_status s = atomic_file_open(&af, path, "wb", err);
    if (s)
        return s;
    int ok = fwrite(data, 1, size, af.fp) == size;
    return atomic_file_close(&af, ok, err);
}
