#include "params.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <string.h>
#include <sys/stat.h>

#include "atomic.h"

/* One subject.json parameter: section.key -> an option of one args file. */
typedef enum { P_INT, P_NUMBER, P_CHOICE, P_NUMBERS, P_NUMBER_OR_CHOICE } param_kind;

typedef struct {
    const char *section, *key;  /* subject.json path; section NULL = top level */
    const char *file;           /* args file */
    const char *option;         /* command-line option */
    param_kind kind;
    const char *deflt;          /* default value as text, NULL = omitted unless given */
    double lo, hi;              /* range for numbers */
    const char *choices;        /* "a|b" for P_CHOICE and P_NUMBER_OR_CHOICE; count for P_NUMBERS ("6") */
} param_def;

/* Defaults are SPEC §3's; the model's attachment shifts default to
 * carrying SPEC §6.4's table to the subject's bones (apex, auto: see
 * saddle-assemble --help; 0 and 0 use it as printed). Bones' labels and
 * the side are handled apart. */
static const param_def defs[] = {
    {"surfaces", "reference_box", "smooth-reference", "--box", P_INT, "7", 1, 39, NULL},
    {"surfaces", "detail_box", "smooth-detail", "--box", P_INT, "3", 1, 39, NULL},
    {"surfaces", "correction_reference", "correct", "--reference", P_CHOICE, "faces", 0, 0, "faces|centres"},
    {"surfaces", "correction_rings", "correct", "--rings", P_INT, NULL, 1, 64, NULL},
    {"surfaces", "correction_sigma", "correct", "--sigma", P_NUMBER, NULL, 0, 100, NULL},
    {"surfaces", "reference_laplace", "laplace-reference", "--iterations", P_INT, "3", 0, 1000, NULL},
    {"surfaces", "detail_laplace", "laplace-detail", "--iterations", P_INT, "1", 0, 1000, NULL},
    {"surfaces", "laplace_method", "laplace-reference", "--method", P_CHOICE, "explicit", 0, 0, "explicit|taubin|implicit"},
    {"surfaces", "laplace_method", "laplace-detail", "--method", P_CHOICE, "explicit", 0, 0, "explicit|taubin|implicit"},
    {"surfaces", "cartilage_thickness", "dilate", "--thickness", P_NUMBER, "1.2", 0, 10, NULL},
    {"surfaces", "cartilage_thickness", "assemble", "--cartilage-thickness", P_NUMBER, "1.2", 0, 10, NULL},
    {"surfaces", "crop_distance", "crop", "--distance", P_NUMBER, "4", 0, 100, NULL},
    {"surfaces", "crop_grow_angle", "crop", "--grow-angle", P_NUMBER, NULL, 0, 90, NULL},
    {"surfaces", "crop_grow_distance", "crop", "--grow-distance", P_NUMBER, NULL, 0, 100, NULL},
    {"surfaces", "crop_box", "crop", "--box", P_NUMBERS, NULL, -1e6, 1e6, "6"},
    {"surfaces", "crop_sphere", "crop", "--sphere", P_NUMBERS, NULL, -1e6, 1e6, "4"},
    {"pose", "samples", "pose", "--samples", P_INT, "100000", 1000, 1e8, NULL},
    {"pose", "runs", "pose", "--runs", P_INT, "100", 1, 100000, NULL},
    {"pose", "seed", "pose", "--seed", P_INT, "1", 0, 4294967295.0, NULL},
    {"frames", "select_distance", "frame", "--select-distance", P_NUMBER, NULL, 0, 100, NULL},
    {"frames", "select_sphere", "frame", "--select-sphere", P_NUMBERS, NULL, -1e6, 1e6, "4"},
    {"frames", "terms", "frame", "--terms", P_CHOICE, NULL, 0, 0, "quadric|quartic"},
    {"frames", "window", "frame", "--window", P_CHOICE, NULL, 0, 0, "on|off"},
    {"frames", "complete", "frame", "--complete", P_CHOICE, NULL, 0, 0, "mirror|off"},
    {"model", "gravity", "assemble", "--gravity", P_NUMBER, NULL, -1e6, 1e6, NULL},
    {"model", "mc1_attachment_shift", "assemble", "--mc1-attachment-shift", P_NUMBER_OR_CHOICE, "auto", -50, 50, "auto"},
    {"model", "tz_attachment_shift", "assemble", "--tz-attachment-shift", P_NUMBER_OR_CHOICE, "apex", -50, 50, "apex"},
};
static const char *const bones[4] = {"tz", "mc1", "mc2", "mc3"};
static const char *const top_keys[] = {"labels", "side", "surfaces", "frames", "pose", "model", "about", NULL};

static params_file *file_for(params_file *files, size_t max, size_t *n, const char *name, sd_error *err)
{
    for (size_t i = 0; i < *n; i++)
        if (strcmp(files[i].name, name) == 0)
            return &files[i];
    if (*n == max) {
        sd_fail(err, SD_EFAIL, "too many parameter files");
        return NULL;
    }
    params_file *f = &files[(*n)++];
    snprintf(f->name, sizeof f->name, "%s", name);
    f->text[0] = '\0';
    return f;
}

static sd_status append(params_file *f, const char *option, const char *value, sd_error *err)
{
    size_t len = strlen(f->text);
    int k = snprintf(f->text + len, sizeof f->text - len, "%s%s %s", len ? " " : "", option, value);
    if (k < 0 || (size_t)k >= sizeof f->text - len)
        return sd_fail(err, SD_EFAIL, "%s: options too long", f->name);
    return SD_OK;
}

static sd_status format_number(const json_t *v, const param_def *d, const char *where, char *buf, size_t size,
                               sd_error *err)
{
    if (!json_is_number(v))
        return sd_fail(err, SD_EDATA, "%s: %s.%s must be a number", where, d->section, d->key);
    double x = json_number_value(v);
    if (!isfinite(x) || x < d->lo || x > d->hi || (d->kind == P_INT && x != floor(x)))
        return sd_fail(err, SD_EDATA, "%s: %s.%s must be %s in [%g, %g]", where, d->section, d->key,
                       d->kind == P_INT ? "an integer" : "a number", d->lo, d->hi);
    snprintf(buf, size, "%.17g", x);
    return SD_OK;
}

static sd_status format_choice(const json_t *v, const param_def *d, const char *where, char *buf, size_t size,
                              sd_error *err)
{
    const char *s = json_string_value(v);
    size_t len = s ? strlen(s) : 0;
    const char *c = d->choices;
    while (s && len && c) {
        if (strncmp(c, s, len) == 0 && (c[len] == '|' || c[len] == '\0')) {
            snprintf(buf, size, "%s", s);
            return SD_OK;
        }
        c = strchr(c, '|');
        c = c ? c + 1 : NULL;
    }
    return sd_fail(err, SD_EDATA, "%s: %s.%s must be one of %s", where, d->section, d->key, d->choices);
}

static sd_status format_value(const json_t *v, const param_def *d, const char *where, char *buf, size_t size,
                              sd_error *err)
{
    switch (d->kind) {
    case P_INT:
    case P_NUMBER:
        return format_number(v, d, where, buf, size, err);
    case P_NUMBER_OR_CHOICE: {
        sd_error e2;
        if ((json_is_number(v) ? format_number(v, d, where, buf, size, &e2) : format_choice(v, d, where, buf, size, &e2)))
            return sd_fail(err, SD_EDATA, "%s: %s.%s must be a number in [%g, %g] or one of %s", where, d->section,
                           d->key, d->lo, d->hi, d->choices);
        return SD_OK;
    }
    case P_CHOICE:
        return format_choice(v, d, where, buf, size, err);
    case P_NUMBERS: {
        size_t want = (size_t)(d->choices[0] - '0');
        if (!json_is_array(v) || json_array_size(v) != want)
            return sd_fail(err, SD_EDATA, "%s: %s.%s must be an array of %zu numbers", where, d->section, d->key, want);
        size_t len = 0;
        buf[0] = '\0';
        for (size_t i = 0; i < want; i++) {
            char one[32];
            sd_status s = format_number(json_array_get(v, i), d, where, one, sizeof one, err);
            if (s)
                return s;
            len += (size_t)snprintf(buf + len, size - len, "%s%s", i ? "," : "", one);
        }
        return SD_OK;
    }
    }
    return sd_fail(err, SD_EFAIL, "bad parameter kind");
}

static int known_key(const char *section, const char *key)
{
    for (size_t i = 0; i < sizeof defs / sizeof defs[0]; i++)
        if (strcmp(defs[i].section, section) == 0 && strcmp(defs[i].key, key) == 0)
            return 1;
    return 0;
}

static sd_status check_keys(const json_t *subject, const char *where, sd_error *err)
{
    const char *key;
    const json_t *val;
    json_object_foreach((json_t *)subject, key, val) {
        int ok = 0;
        for (int i = 0; top_keys[i]; i++)
            ok |= strcmp(key, top_keys[i]) == 0;
        if (!ok)
            return sd_fail(err, SD_EDATA, "%s: unknown key \"%s\" (expected labels, side, surfaces, frames, pose, model)", where, key);
        if (strcmp(key, "labels") != 0 && strcmp(key, "side") != 0 && strcmp(key, "about") != 0) {
            if (!json_is_object(val))
                return sd_fail(err, SD_EDATA, "%s: \"%s\" is not an object", where, key);
            const char *k2;
            const json_t *v2;
            json_object_foreach((json_t *)val, k2, v2) {
                (void)v2;
                if (!known_key(key, k2))
                    return sd_fail(err, SD_EDATA, "%s: unknown key \"%s.%s\"", where, key, k2);
            }
        }
    }
    return SD_OK;
}

static sd_status ingest_options(const json_t *subject, const char *where, params_file *f, sd_error *err)
{
    int labels[4] = {1, 2, 3, 4};
    const json_t *lab = json_object_get(subject, "labels");
    if (lab) {
        if (!json_is_object(lab))
            return sd_fail(err, SD_EDATA, "%s: \"labels\" is not an object", where);
        const char *key;
        const json_t *val;
        json_object_foreach((json_t *)lab, key, val) {
            int b = -1;
            for (int i = 0; i < 4; i++)
                if (strcmp(key, bones[i]) == 0)
                    b = i;
            if (b < 0)
                return sd_fail(err, SD_EDATA, "%s: labels: unknown bone \"%s\" (expected tz, mc1, mc2, mc3)", where, key);
            if (!json_is_integer(val) || json_integer_value(val) < 1 || json_integer_value(val) > 65535)
                return sd_fail(err, SD_EDATA, "%s: labels.%s must be an integer in 1..65535", where, key);
            labels[b] = (int)json_integer_value(val);
        }
    }
    const char *side = "right";
    const json_t *sv = json_object_get(subject, "side");
    if (sv) {
        side = json_string_value(sv);
        if (!side || (strcmp(side, "right") != 0 && strcmp(side, "left") != 0))
            return sd_fail(err, SD_EDATA, "%s: \"side\" must be \"right\" or \"left\"", where);
    }
    char buf[128];
    snprintf(buf, sizeof buf, "tz=%d,mc1=%d,mc2=%d,mc3=%d", labels[0], labels[1], labels[2], labels[3]);
    sd_status s = append(f, "--labels", buf, err);
    return s ? s : append(f, "--side", side, err);
}

sd_status params_build(const json_t *subject, const char *where, params_file *files, size_t max, size_t *n,
                       sd_error *err)
{
    json_t *empty = NULL;
    if (!subject)
        subject = empty = json_object();
    *n = 0;
    sd_status s = check_keys(subject, where, err);
    params_file *f = s ? NULL : file_for(files, max, n, "ingest", err);
    if (!s && !f)
        s = SD_EFAIL;
    if (!s)
        s = ingest_options(subject, where, f, err);
    /* crop: a box or sphere replaces the distance rule */
    const json_t *surf = json_object_get(subject, "surfaces");
    int crop_region = surf && (json_object_get(surf, "crop_box") || json_object_get(surf, "crop_sphere"));
    if (!s && surf && json_object_get(surf, "crop_box") && json_object_get(surf, "crop_sphere"))
        s = sd_fail(err, SD_EDATA, "%s: give surfaces.crop_box or surfaces.crop_sphere, not both", where);
    for (size_t i = 0; !s && i < sizeof defs / sizeof defs[0]; i++) {
        const param_def *d = &defs[i];
        const json_t *sec = json_object_get(subject, d->section);
        const json_t *v = sec ? json_object_get(sec, d->key) : NULL;
        if (crop_region && strcmp(d->key, "crop_distance") == 0 && !v)
            continue;
        if (!(f = file_for(files, max, n, d->file, err))) {
            s = SD_EFAIL;
            break;
        }
        char buf[256];
        if (v)
            s = format_value(v, d, where, buf, sizeof buf, err);
        else if (d->deflt)
            snprintf(buf, sizeof buf, "%s", d->deflt);
        else
            continue;
        if (!s)
            s = append(f, d->option, buf, err);
    }
    json_decref(empty);
    return s;
}

static int same_content(const char *path, const char *text)
{
    FILE *fp = fopen(path, "rb");
    if (!fp)
        return 0;
    char buf[2048];
    size_t len = fread(buf, 1, sizeof buf, fp);
    fclose(fp);
    size_t want = strlen(text);
    return len == want + 1 && memcmp(buf, text, want) == 0 && buf[want] == '\n';
}

sd_status params_write(const char *dir, const params_file *files, size_t n, size_t *changed, sd_error *err)
{
    *changed = 0;
    if (mkdir(dir, 0777) != 0 && errno != EEXIST)
        return sd_fail(err, SD_EFAIL, "%s: cannot create: %s", dir, strerror(errno));
    for (size_t i = 0; i < n; i++) {
        char path[4096], line[1100];
        snprintf(path, sizeof path, "%s/%s.args", dir, files[i].name);
        if (same_content(path, files[i].text))
            continue;
        int len = snprintf(line, sizeof line, "%s\n", files[i].text);
        sd_status s = atomic_write(path, line, (size_t)len, err);
        if (s)
            return s;
        (*changed)++;
    }
    return SD_OK;
}
