#include "ingest.h"

#include <errno.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "jsonio.h"

static const char *const bone_names[INGEST_BONES] = {"tz", "mc1", "mc2", "mc3"};

const char *ingest_bone_name(int bone)
{
    return bone >= 0 && bone < INGEST_BONES ? bone_names[bone] : "?";
}

int ingest_bone_index(const char *name)
{
    for (int b = 0; b < INGEST_BONES; b++)
        if (strcmp(name, bone_names[b]) == 0)
            return b;
    return -1;
}

static int bone_index_n(const char *name, size_t len)
{
    for (int b = 0; b < INGEST_BONES; b++)
        if (strlen(bone_names[b]) == len && strncmp(name, bone_names[b], len) == 0)
            return b;
    return -1;
}

void ingest_params_default(ingest_params *p)
{
    for (int b = 0; b < INGEST_BONES; b++) {
        p->labels[b] = INGEST_OUTPUT_LABEL(b);
        p->selected[b] = 1;
    }
    p->mirror = 0;
    p->pad = 1;
}

sd_status ingest_parse_labels(const char *s, ingest_params *p, sd_error *err)
{
    int labels[INGEST_BONES], seen[INGEST_BONES] = {0};
    memcpy(labels, p->labels, sizeof labels);
    const char *q = s;
    if (*q == '\0')
        return sd_fail(err, SD_EUSAGE, "--labels: empty list");
    for (;;) {
        const char *eq = strchr(q, '=');
        const char *comma = strchr(q, ',');
        if (!eq || (comma && comma < eq))
            return sd_fail(err, SD_EUSAGE, "--labels: expected bone=label in '%s'", s);
        int b = bone_index_n(q, (size_t)(eq - q));
        if (b < 0)
            return sd_fail(err, SD_EUSAGE, "--labels: unknown bone '%.*s' (expected tz, mc1, mc2, mc3)",
                           (int)(eq - q), q);
        if (seen[b])
            return sd_fail(err, SD_EUSAGE, "--labels: bone %s given twice", bone_names[b]);
        seen[b] = 1;
        char *end;
        errno = 0;
        long v = strtol(eq + 1, &end, 10);
        if (end == eq + 1 || (*end != ',' && *end != '\0') || errno == ERANGE || v < 1 || v > 65535)
            return sd_fail(err, SD_EUSAGE, "--labels: label of %s must be an integer in 1..65535", bone_names[b]);
        labels[b] = (int)v;
        if (*end == '\0')
            break;
        q = end + 1;
    }
    memcpy(p->labels, labels, sizeof labels);
    return SD_OK;
}

sd_status ingest_parse_bones(const char *s, ingest_params *p, sd_error *err)
{
    int sel[INGEST_BONES] = {0};
    const char *q = s;
    for (;;) {
        const char *comma = strchr(q, ',');
        size_t len = comma ? (size_t)(comma - q) : strlen(q);
        int b = bone_index_n(q, len);
        if (b < 0)
            return sd_fail(err, SD_EUSAGE, "--bones: unknown bone '%.*s' (expected tz, mc1, mc2, mc3)", (int)len, q);
        if (sel[b])
            return sd_fail(err, SD_EUSAGE, "--bones: bone %s given twice", bone_names[b]);
        sel[b] = 1;
        if (!comma)
            break;
        q = comma + 1;
    }
    memcpy(p->selected, sel, sizeof sel);
    return SD_OK;
}

sd_status ingest_parse_side(const char *s, ingest_params *p, sd_error *err)
{
    if (strcmp(s, "right") == 0)
        p->mirror = 0;
    else if (strcmp(s, "left") == 0)
        p->mirror = 1;
    else
        return sd_fail(err, SD_EUSAGE, "--side: expected right or left, not '%s'", s);
    return SD_OK;
}

sd_status ingest_apply_subject(const json_t *subject, const char *where, ingest_params *p, sd_error *err)
{
    const json_t *labels = json_object_get(subject, "labels");
    if (labels) {
        if (!json_is_object(labels))
            return sd_fail(err, SD_EDATA, "%s: \"labels\" is not an object", where);
        const char *key;
        const json_t *val;
        json_object_foreach((json_t *)labels, key, val) {
            int b = ingest_bone_index(key);
            if (b < 0)
                return sd_fail(err, SD_EDATA, "%s: labels: unknown bone \"%s\" (expected tz, mc1, mc2, mc3)", where,
                               key);
            if (!json_is_integer(val) || json_integer_value(val) < 1 || json_integer_value(val) > 65535)
                return sd_fail(err, SD_EDATA, "%s: labels.%s must be an integer in 1..65535", where, key);
            p->labels[b] = (int)json_integer_value(val);
        }
    }
    const json_t *side = json_object_get(subject, "side");
    if (side) {
        const char *sv = json_string_value(side);
        if (sv && strcmp(sv, "right") == 0)
            p->mirror = 0;
        else if (sv && strcmp(sv, "left") == 0)
            p->mirror = 1;
        else
            return sd_fail(err, SD_EDATA, "%s: \"side\" must be \"right\" or \"left\"", where);
    }
    return SD_OK;
}

sd_status ingest_check_params(const ingest_params *p, sd_error *err)
{
    int any = 0;
    for (int b = 0; b < INGEST_BONES; b++) {
        if (!p->selected[b])
            continue;
        any = 1;
        if (p->labels[b] < 1 || p->labels[b] > 65535)
            return sd_fail(err, SD_EUSAGE, "label of %s must be in 1..65535", bone_names[b]);
        for (int c = 0; c < b; c++)
            if (p->selected[c] && p->labels[c] == p->labels[b])
                return sd_fail(err, SD_EUSAGE, "bones %s and %s have the same label %d", bone_names[c],
                               bone_names[b], p->labels[b]);
    }
    if (!any)
        return sd_fail(err, SD_EUSAGE, "no bone selected");
    return SD_OK;
}

/* Input label of voxel i; a float volume must hold integral labels. */
static sd_status remap(const volume *in, const ingest_params *p, const char *name, volume *work, size_t *ignored,
                       sd_error *err)
{
    /* lookup: input label -> output label, for the selected bones */
    uint16_t *lut = calloc(65536, sizeof *lut);
    if (!lut)
        return sd_fail(err, SD_EFAIL, "%s: out of memory", name);
    for (int b = 0; b < INGEST_BONES; b++)
        if (p->selected[b])
            lut[p->labels[b]] = (uint16_t)INGEST_OUTPUT_LABEL(b);
    size_t n = volume_count(in), ign = 0;
    uint16_t *o = work->data;
    if (in->type == VOLUME_LABEL) {
        const uint16_t *d = in->data;
        for (size_t i = 0; i < n; i++) {
            o[i] = lut[d[i]];
            ign += d[i] != 0 && o[i] == 0;
        }
    } else {
        const float *d = in->data;
        for (size_t i = 0; i < n; i++) {
            float x = d[i];
            if (!(x >= 0.0f && x <= 65535.0f && x == floorf(x))) {
                size_t ii = i % in->dim[0], jj = (i / in->dim[0]) % in->dim[1], kk = i / (in->dim[0] * in->dim[1]);
                free(lut);
                return sd_fail(err, SD_EDATA, "%s: not a label volume: value %g at voxel (%zu, %zu, %zu)", name,
                               (double)x, ii, jj, kk);
            }
            uint16_t l = (uint16_t)x;
            o[i] = lut[l];
            ign += l != 0 && o[i] == 0;
        }
    }
    free(lut);
    *ignored = ign;
    return SD_OK;
}

static double det3(const double a[16])
{
    return a[0] * (a[5] * a[10] - a[6] * a[9]) - a[1] * (a[4] * a[10] - a[6] * a[8]) +
           a[2] * (a[4] * a[9] - a[5] * a[8]);
}

static void bone_stats(const volume *v, ingest_summary *sum, const ingest_params *p)
{
    double vv = fabs(det3(v->affine));
    for (int b = 0; b < INGEST_BONES; b++) {
        ingest_bone_summary *bs = &sum->bone[b];
        bs->voxels = 0;
        for (int a = 0; a < 3; a++) {
            bs->bbox_min[a] = INFINITY;
            bs->bbox_max[a] = -INFINITY;
        }
    }
    const uint16_t *d = v->data;
    for (size_t k = 0; k < v->dim[2]; k++)
        for (size_t j = 0; j < v->dim[1]; j++)
            for (size_t i = 0; i < v->dim[0]; i++) {
                uint16_t l = d[volume_index(v, i, j, k)];
                if (l == 0 || l > INGEST_BONES)
                    continue;
                ingest_bone_summary *bs = &sum->bone[l - 1];
                double x[3];
                volume_to_mm(v, (double)i, (double)j, (double)k, x);
                bs->voxels++;
                for (int a = 0; a < 3; a++) {
                    if (x[a] < bs->bbox_min[a])
                        bs->bbox_min[a] = x[a];
                    if (x[a] > bs->bbox_max[a])
                        bs->bbox_max[a] = x[a];
                }
            }
    for (int b = 0; b < INGEST_BONES; b++) {
        ingest_bone_summary *bs = &sum->bone[b];
        bs->volume_mm3 = (double)bs->voxels * vv;
        if (!p->selected[b] || bs->voxels == 0)
            for (int a = 0; a < 3; a++)
                bs->bbox_min[a] = bs->bbox_max[a] = 0.0;
    }
}

sd_status ingest_run(const volume *in, const ingest_params *p, const char *name, volume *out, ingest_summary *sum,
                     sd_error *err)
{
    memset(out, 0, sizeof *out);
    memset(sum, 0, sizeof *sum);
    sd_status s = ingest_check_params(p, err);
    if (s)
        return s;
    volume work;
    s = volume_create(&work, in->dim, VOLUME_LABEL, in->affine, err);
    if (s)
        return s;
    s = remap(in, p, name, &work, &sum->ignored_voxels, err);
    if (s) {
        volume_free(&work);
        return s;
    }
    size_t counts[INGEST_BONES + 1];
    volume_label_counts(&work, counts, INGEST_BONES);
    for (int b = 0; b < INGEST_BONES; b++) {
        if (!p->selected[b])
            continue;
        if (counts[INGEST_OUTPUT_LABEL(b)] == 0) {
            volume_free(&work);
            return sd_fail(err, SD_EDATA, "%s: bone %s (label %d) has no voxels", name, bone_names[b], p->labels[b]);
        }
        s = volume_keep_largest(&work, INGEST_OUTPUT_LABEL(b), &sum->bone[b].lcc, err);
        if (s) {
            volume_free(&work);
            return s;
        }
    }
    if (p->mirror) {
        s = volume_mirror(&work, err);
        if (s) {
            volume_free(&work);
            return s;
        }
    }
    s = volume_pad(&work, p->pad, out, err);
    volume_free(&work);
    if (s)
        return s;
    memcpy(sum->dim_in, in->dim, sizeof sum->dim_in);
    memcpy(sum->dim_out, out->dim, sizeof sum->dim_out);
    memcpy(sum->voxel, out->voxel, sizeof sum->voxel);
    memcpy(sum->affine_in, in->affine, sizeof sum->affine_in);
    memcpy(sum->affine_out, out->affine, sizeof sum->affine_out);
    sum->mirrored = p->mirror;
    bone_stats(out, sum, p);
    return SD_OK;
}

static json_t *size3(const size_t d[3])
{
    json_t *a = json_array();
    for (int i = 0; i < 3; i++)
        json_array_append_new(a, json_integer((json_int_t)d[i]));
    return a;
}

json_t *ingest_params_json(const ingest_params *p)
{
    json_t *o = json_object();
    json_t *labels = json_object(), *bones = json_array();
    for (int b = 0; b < INGEST_BONES; b++) {
        json_object_set_new(labels, bone_names[b], json_integer(p->labels[b]));
        if (p->selected[b])
            json_array_append_new(bones, json_string(bone_names[b]));
    }
    json_t *out_labels = json_object();
    for (int b = 0; b < INGEST_BONES; b++)
        json_object_set_new(out_labels, bone_names[b], json_integer(INGEST_OUTPUT_LABEL(b)));
    json_object_set_new(o, "labels", labels);
    json_object_set_new(o, "bones", bones);
    json_object_set_new(o, "side", json_string(p->mirror ? "left" : "right"));
    json_object_set_new(o, "pad", json_integer((json_int_t)p->pad));
    json_object_set_new(o, "connectivity", json_integer(6));
    json_object_set_new(o, "output_labels", out_labels);
    return o;
}

json_t *ingest_summary_json(const ingest_summary *s, const ingest_params *p)
{
    json_t *o = json_object();
    json_object_set_new(o, "dims_in", size3(s->dim_in));
    json_object_set_new(o, "dims", size3(s->dim_out));
    json_object_set_new(o, "voxel_size_mm", jsonio_from_vector(s->voxel, 3));
    json_object_set_new(o, "voxel_volume_mm3", json_real(fabs(det3(s->affine_out))));
    json_object_set_new(o, "mirrored", json_boolean(s->mirrored));
    /* output mm -> scanner mm of the input (x -> -x for a left hand): how a
     * later stage undoes the mirror */
    double m[16] = {s->mirrored ? -1.0 : 1.0, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
    json_object_set_new(o, "mirror_mm", jsonio_from_matrix4(m));
    json_object_set_new(o, "affine_in", jsonio_from_matrix4(s->affine_in));
    json_object_set_new(o, "affine", jsonio_from_matrix4(s->affine_out));
    json_object_set_new(o, "ignored_voxels", json_integer((json_int_t)s->ignored_voxels));
    json_t *bones = json_object();
    for (int b = 0; b < INGEST_BONES; b++) {
        if (!p->selected[b])
            continue;
        const ingest_bone_summary *bs = &s->bone[b];
        json_t *j = json_object();
        json_object_set_new(j, "input_label", json_integer(p->labels[b]));
        json_object_set_new(j, "label", json_integer(INGEST_OUTPUT_LABEL(b)));
        json_object_set_new(j, "voxels", json_integer((json_int_t)bs->voxels));
        json_object_set_new(j, "volume_mm3", json_real(bs->volume_mm3));
        json_object_set_new(j, "components", json_integer((json_int_t)bs->lcc.components));
        json_object_set_new(j, "dropped_components", json_integer((json_int_t)bs->lcc.dropped_components));
        json_object_set_new(j, "dropped_voxels", json_integer((json_int_t)bs->lcc.dropped_voxels));
        json_t *bb = json_object();
        json_object_set_new(bb, "min", jsonio_from_vector(bs->bbox_min, 3));
        json_object_set_new(bb, "max", jsonio_from_vector(bs->bbox_max, 3));
        json_object_set_new(j, "bbox_mm", bb);
        json_object_set_new(bones, bone_names[b], j);
    }
    json_object_set_new(o, "bones", bones);
    return o;
}
