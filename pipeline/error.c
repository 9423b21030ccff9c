#include "error.h"

#include <stdarg.h>
#include <stdio.h>

sd_status sd_fail(sd_error *err, sd_status code, const char *fmt, ...)
{
    if (err) {
        va_list ap;
        va_start(ap, fmt);
        vsnprintf(err->msg, sizeof err->msg, fmt, ap);
        va_end(ap);
        err->code = code;
    }
    return code;
}

void sd_error_clear(sd_error *err)
{
    if (err) {
        err->code = SD_OK;
        err->msg[0] = '\0';
    }
}
