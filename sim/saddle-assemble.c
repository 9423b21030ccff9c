/* saddle-assemble: one self-contained model per subject (SPEC §5, thesis
 * §3.5): model.json in the format of model.h plus the surfaces it names,
 * and a report with the contact at the reference pose. */
#include <errno.h>
#include <getopt.h>
#include <libgen.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "assemble.h"
#include "atomic.h"
#include "cli.h"
#include "contact_io.h"
#include "jsonio.h"
#include "report.h"
#include "tables.h"

static const char *VERB = "assemble";

static void usage(void)
{
    printf("Usage: saddle-assemble [options] --frames FRAMES.json --pose-tz TZ.json --pose-mc1 MC1.json\n"
           "         --tz-cartilage TZ.ply --mc1-cartilage MC1.ply --bones DIR OUT/model.json\n"
           "\n"
           "Assemble the CMC joint model of SPEC §5 (thesis §3.5) and write OUT/model.json in the\n"
           "format of sim/model.h, with the surfaces it names beside it (binary PLY, body frames):\n"
           "tz.ply, mc1.ply, mc2.ply, mc3.ply (the reference bones, x_B = F_B^-1 x_ref, for display)\n"
           "and tz-cartilage.ply, mc1-cartilage.ply (the cropped cartilage patches, x_B = F_B^-1 P_B\n"
           "x_detail). The surfaces are written first, model.json last, each atomically; model.json\n"
           "is read back (model_load) and checked before it takes its name.\n"
           "\n"
           "The model: body frames F_B (frame -> reference-image mm) from saddle-frame; reference pose\n"
           "of MC1 in TZ = F_TZ^-1 F_MC1; MC1 a cylinder of the constants' body section (eq. 3.66,\n"
           "corrected: m = rho pi r^2 h, I_yy = m r^2/2 about the long axis y, I_xx = I_zz =\n"
           "m (3 r^2 + h^2)/12; mass in t, inertia in t mm^2); gravity along -y of the TZ frame;\n"
           "the contact, ligament, muscle and integrator constants and the ligament and muscle\n"
           "tables, so the model file is self-contained.\n"
           "\n"
           "Inputs:\n"
           "  --frames FILE        saddle-frame output: TZ, MC1, MC2, MC3 each with \"matrix\"\n"
           "  --pose-tz FILE       saddle-pose output for TZ: \"matrix\", x_ref = M x_detail\n"
           "  --pose-mc1 FILE      the same for MC1\n"
           "  --tz-cartilage FILE  cropped TZ cartilage patch, detail-image mm\n"
           "  --mc1-cartilage FILE cropped MC1 cartilage patch, detail-image mm\n"
           "  --bones DIR          reference bone surfaces DIR/tz.ply, mc1.ply, mc2.ply, mc3.ply\n"
           "Options (defaults in brackets):\n"
           "  --data DIR           ligaments.csv, muscles.csv and constants.json [$SADDLE_DATA or the\n"
           "                       source tree's data/]\n"
           "  --constants FILE     constants instead of DIR/constants.json\n"
           "  --gravity G          gravity, mm/s^2, along -y of the TZ frame [constants: 0]\n"
           "  --cartilage-thickness MM  each cartilage layer, the dilation of the surfaces (the bones\n"
           "                       meet at a penetration of twice it: the simulations' limit) [1.2]\n"
           "  --mc1-attachment-shift MM|auto\n"
           "                       move every distal attachment (ligaments and muscles, MC1 frame)\n"
           "                       by MM along y_MC1, or by the shift that brings the ligament lengths\n"
           "                       at the reference pose nearest the thesis's (Table B.1, literature\n"
           "                       ligament_l0_mm): SPEC §6.4's points are in the thesis's MC1 frame,\n"
           "                       centred on the part of MC1 its image held [0]\n"
           "  --tz-attachment-shift MM|apex\n"
           "                       move every proximal attachment (ligaments and muscles, TZ frame)\n"
           "                       by MM along y_TZ, or by r - 23.32 mm (\"apex\": r of the TZ frame\n"
           "                       minus the thesis's joint level, literature tz_joint_level_mm), so\n"
           "                       that SPEC §6.4's points keep their place relative to the joint\n"
           "                       surface, which lies at y = r; applied before the MC1 shift [0]\n"
           "  --literature FILE    the thesis's ligament lengths and joint level [DIR/literature.json]\n"
           "  --subject ID         subject name in the model [the name of the folder of --frames]\n"
           "  --snap               move each ligament attachment to the nearest point of the reference\n"
           "                       bones (proximal: nearest of TZ, MC2, MC3; distal: MC1) and report\n"
           "                       the distances moved (SPEC §4) [off]\n"
           "  --report FILE        JSON side file: inputs, parameters, mass and inertia, the contact\n"
           "                       at the reference pose, each ligament end's distance from its\n"
           "                       bone (attachment_gaps; snap with --snap), warnings [none]\n"
           "  --help               this text\n"
           "\n"
           "A warning (stderr and the report) is given when the cartilage patches do not overlap at\n"
           "the reference pose or overlap by more than 2h (twice the layer thickness), and when\n"
           "a ligament attachment lies more than 5 mm from its bone (without --snap).\n"
           "Exit status: 0 success, 2 usage error, 3 invalid input data (a frame or pose that is not\n"
           "rigid, a mesh without faces or over 1 m across, a missing entry), 1 other failure.\n");
}

/* An attachment shift's argument: the word (*is_word = 1, *mm = 0) or a
 * length within 50 mm; nonzero if it is neither. */
static int shift_arg(const char *arg, const char *word, double *mm, int *is_word)
{
    *is_word = strcmp(arg, word) == 0;
    *mm = 0;
    return !*is_word && (cli_double(arg, mm) || !(fabs(*mm) <= 50));
}

/* The folder name holding path ("out/ph/frames.json" -> "ph"). */
static void folder_name(const char *path, char *out, size_t size)
{
    char buf[4096];
    snprintf(buf, sizeof buf, "%s", path);
    char *d = dirname(buf);
    char buf2[4096];
    snprintf(buf2, sizeof buf2, "%s", d);
    snprintf(out, size, "%s", basename(buf2));
}

static sd_status ensure_dir(const char *dir, sd_error *err)
{
    struct stat st;
    if (stat(dir, &st) == 0)
        return S_ISDIR(st.st_mode) ? SD_OK : sd_fail(err, SD_EFAIL, "%s: not a directory", dir);
    if (mkdir(dir, 0777) != 0 && errno != EEXIST)
        return sd_fail(err, SD_EFAIL, "%s: cannot create the directory: %s", dir, strerror(errno));
    return SD_OK;
}

static json_t *report_of(const assemble_inputs *in, const assemble_model *m, const assemble_options *opt,
                         const char *subject, const char *out_path, const contact_result *r,
                         const contact_result pass[2], json_t *warnings)
{
    json_t *rep = report_new(VERB);
    json_t *ri = report_inputs(rep), *rp = report_parameters(rep), *rs = report_summary(rep);
    json_object_set_new(ri, "frames", json_string(in->frames));
    json_object_set_new(ri, "pose_tz", json_string(in->pose[ASM_TZ]));
    json_object_set_new(ri, "pose_mc1", json_string(in->pose[ASM_MC1]));
    json_object_set_new(ri, "tz_cartilage", json_string(in->cartilage[ASM_TZ]));
    json_object_set_new(ri, "mc1_cartilage", json_string(in->cartilage[ASM_MC1]));
    for (int b = 0; b < ASM_BONES; b++) {
        char key[32];
        snprintf(key, sizeof key, "%s_bone", assemble_bone_names[b]);
        json_object_set_new(ri, key, json_string(in->bone[b]));
    }
    json_object_set_new(ri, "constants", json_string(in->constants));
    json_object_set_new(ri, "ligaments", json_string(in->ligaments));
    json_object_set_new(ri, "muscles", json_string(in->muscles));
    json_object_set_new(ri, "literature", json_string(in->literature));
    json_object_set_new(rp, "subject", json_string(subject));
    json_object_set_new(rp, "gravity_mm_s2", json_real(-m->body.gravity.y));
    json_object_set_new(rp, "snap", json_boolean(opt->snap));
    if (opt->mc1_shift_auto)
        json_object_set_new(rp, "mc1_attachment_shift", json_string("auto"));
    else
        json_object_set_new(rp, "mc1_attachment_shift", json_real(opt->mc1_shift));
    if (opt->tz_shift_apex)
        json_object_set_new(rp, "tz_attachment_shift", json_string("apex"));
    else
        json_object_set_new(rp, "tz_attachment_shift", json_real(opt->tz_shift));
    json_t *cp = contact_params_json(&m->contact);
    json_object_set_new(rp, "contact", cp);
    json_object_set_new(rs, "model", json_string(out_path));
    json_object_set_new(rs, "mc1_body", assemble_body_json(m));
    double a[16];
    xform_to_array(m->reference_pose, a);
    json_t *ref = json_object();
    json_object_set_new(ref, "matrix", jsonio_from_matrix4(a));
    euler_xyz e = euler_from_mat3(xform_rot(m->reference_pose));
    double deg[3] = {deg_from_rad(e.alpha), deg_from_rad(e.beta), deg_from_rad(e.gamma)};
    json_object_set_new(ref, "euler_deg", jsonio_from_vector(deg, 3));
    json_object_set_new(ref, "euler_convention", json_string("R = Rx(alpha) Ry(beta) Rz(gamma), degrees"));
    json_object_set_new(rs, "reference_pose", ref);
    json_t *faces = json_object();
    for (int b = 0; b < ASM_BONES; b++)
        json_object_set_new(faces, assemble_bone_names[b], json_integer((json_int_t)m->bone[b].nf));
    json_object_set_new(faces, "tz_cartilage", json_integer((json_int_t)m->cartilage[ASM_TZ].nf));
    json_object_set_new(faces, "mc1_cartilage", json_integer((json_int_t)m->cartilage[ASM_MC1].nf));
    json_object_set_new(rs, "faces", faces);
    json_t *rc = contact_result_json(r);
    json_t *passes = json_object();
    if (m->contact.mode != CONTACT_TZ_MASTER)
        json_object_set_new(passes, "mc1_master", contact_result_json(&pass[0]));
    if (m->contact.mode != CONTACT_MC1_MASTER)
        json_object_set_new(passes, "tz_master", contact_result_json(&pass[1]));
    json_object_set_new(rc, "passes", passes);
    json_object_set_new(rs, "reference_contact", rc);
    json_object_set_new(rs, "ligaments", json_integer((json_int_t)m->n_lig));
    json_object_set_new(rs, "muscles", json_integer((json_int_t)m->n_mus));
    json_object_set_new(rs, "tz_attachment_shift", assemble_tz_shift_json(m));
    json_object_set_new(rs, "mc1_attachment_shift", assemble_shift_json(m));
    /* where the ligaments' ends are against the bones; with --snap, where they went */
    json_object_set_new(rs, m->snapped ? "snap" : "attachment_gaps", assemble_snap_json(m));
    json_object_set(rep, "warnings", warnings);
    return rep;
}

int main(int argc, char **argv)
{
    enum { O_FRAMES = 1, O_POSE_TZ, O_POSE_MC1, O_TZ_CART, O_MC1_CART, O_BONES, O_DATA, O_CONSTANTS, O_GRAVITY, O_THICKNESS,
           O_SHIFT, O_TZ_SHIFT, O_LITERATURE, O_SUBJECT, O_SNAP, O_REPORT, O_HELP };
    static const struct option opts[] = {{"frames", required_argument, 0, O_FRAMES},
                                         {"pose-tz", required_argument, 0, O_POSE_TZ},
                                         {"pose-mc1", required_argument, 0, O_POSE_MC1},
                                         {"tz-cartilage", required_argument, 0, O_TZ_CART},
                                         {"mc1-cartilage", required_argument, 0, O_MC1_CART},
                                         {"bones", required_argument, 0, O_BONES},
                                         {"data", required_argument, 0, O_DATA},
                                         {"constants", required_argument, 0, O_CONSTANTS},
                                         {"gravity", required_argument, 0, O_GRAVITY},
                                         {"mc1-attachment-shift", required_argument, 0, O_SHIFT},
                                         {"tz-attachment-shift", required_argument, 0, O_TZ_SHIFT},
                                         {"literature", required_argument, 0, O_LITERATURE},
                                         {"cartilage-thickness", required_argument, 0, O_THICKNESS},
                                         {"subject", required_argument, 0, O_SUBJECT},
                                         {"snap", no_argument, 0, O_SNAP},
                                         {"report", required_argument, 0, O_REPORT},
                                         {"help", no_argument, 0, O_HELP},
                                         {0, 0, 0, 0}};
    assemble_inputs in;
    memset(&in, 0, sizeof in);
    assemble_options opt = {NAN, 0, 1.2, 0, 0, 0, 0};
    const char *bones_dir = NULL, *data_dir = NULL, *subject = NULL, *report_path = NULL, *literature = NULL;
    opterr = 0;
    int c;
    while ((c = getopt_long(argc, argv, "", opts, NULL)) != -1) {
        switch (c) {
        case O_FRAMES:
            in.frames = optarg;
            break;
        case O_POSE_TZ:
            in.pose[ASM_TZ] = optarg;
            break;
        case O_POSE_MC1:
            in.pose[ASM_MC1] = optarg;
            break;
        case O_TZ_CART:
            in.cartilage[ASM_TZ] = optarg;
            break;
        case O_MC1_CART:
            in.cartilage[ASM_MC1] = optarg;
            break;
        case O_BONES:
            bones_dir = optarg;
            break;
        case O_DATA:
            data_dir = optarg;
            break;
        case O_CONSTANTS:
            in.constants = optarg;
            break;
        case O_THICKNESS:
            if (cli_double(optarg, &opt.cartilage_thickness) || !(opt.cartilage_thickness > 0) ||
                opt.cartilage_thickness > 10)
                return cli_usage(VERB, "--cartilage-thickness: expected a length in (0, 10] mm, got \"%s\"", optarg);
            break;
        case O_GRAVITY:
            if (cli_double(optarg, &opt.gravity))
                return cli_usage(VERB, "--gravity: expected a number of mm/s^2, got \"%s\"", optarg);
            break;
        case O_SUBJECT:
            if (!optarg[0] || strlen(optarg) >= 64)
                return cli_usage(VERB, "--subject: expected a name of 1 to 63 characters, got \"%s\"", optarg);
            subject = optarg;
            break;
        case O_SNAP:
            opt.snap = 1;
            break;
        case O_SHIFT:
            if (shift_arg(optarg, "auto", &opt.mc1_shift, &opt.mc1_shift_auto))
                return cli_usage(VERB, "--mc1-attachment-shift: expected auto or a length in [-50, 50] mm, got \"%s\"",
                                 optarg);
            break;
        case O_TZ_SHIFT:
            if (shift_arg(optarg, "apex", &opt.tz_shift, &opt.tz_shift_apex))
                return cli_usage(VERB, "--tz-attachment-shift: expected apex or a length in [-50, 50] mm, got \"%s\"",
                                 optarg);
            break;
        case O_LITERATURE:
            literature = optarg;
            break;
        case O_REPORT:
            report_path = optarg;
            break;
        case O_HELP:
            usage();
            return 0;
        default:
            return cli_usage(VERB, "unknown or incomplete option \"%s\"", argv[optind - 1]);
        }
    }
    static const char *required[6] = {"--frames", "--pose-tz", "--pose-mc1", "--tz-cartilage", "--mc1-cartilage",
                                      "--bones"};
    const char *given[6] = {in.frames, in.pose[ASM_TZ], in.pose[ASM_MC1], in.cartilage[ASM_TZ],
                            in.cartilage[ASM_MC1], bones_dir};
    for (int i = 0; i < 6; i++)
        if (!given[i])
            return cli_usage(VERB, "%s is required", required[i]);
    if (argc - optind != 1)
        return cli_usage(VERB, "expected one output, OUT/model.json");
    const char *out_path = argv[optind];

    char bone_paths[ASM_BONES][4096], cpath[4096], lpath[4096], mpath[4096], litpath[4096], name[64], out_dir[4096];
    for (int b = 0; b < ASM_BONES; b++) {
        snprintf(bone_paths[b], sizeof bone_paths[b], "%s/%s.ply", bones_dir, assemble_bone_names[b]);
        in.bone[b] = bone_paths[b];
    }
    if (!data_dir)
        data_dir = tables_data_dir();
    snprintf(cpath, sizeof cpath, "%s/constants.json", data_dir);
    snprintf(lpath, sizeof lpath, "%s/ligaments.csv", data_dir);
    snprintf(mpath, sizeof mpath, "%s/muscles.csv", data_dir);
    snprintf(litpath, sizeof litpath, "%s/literature.json", data_dir);
    in.literature = literature ? literature : litpath;
    if (!in.constants)
        in.constants = cpath;
    in.ligaments = lpath;
    in.muscles = mpath;
    if (!subject) {
        folder_name(in.frames, name, sizeof name);
        subject = name;
    }
    char out_buf[4096];
    snprintf(out_buf, sizeof out_buf, "%s", out_path);
    snprintf(out_dir, sizeof out_dir, "%s", dirname(out_buf));

    sd_error err;
    sd_error_clear(&err);
    assemble_model m;
    contact_result r, pass[2];
    json_t *warnings = json_array(), *doc = NULL;
    sd_status s = assemble_build(&in, &opt, &m, &err);
    int built = !s;
    if (!s)
        s = assemble_reference_contact(&m, &r, pass, &err);
    if (!s) {
        char w[512];
        if (r.active == 0)
            snprintf(w, sizeof w, "the cartilage patches do not overlap at the reference pose (no active element): "
                     "check the frames and poses");
        else if (r.max_pen > 2 * m.contact.h)
            snprintf(w, sizeof w, "penetration %.3g mm at the reference pose, beyond the cartilage (2h = %.3g mm)",
                     r.max_pen, 2 * m.contact.h);
        else
            w[0] = 0;
        if (w[0]) {
            fprintf(stderr, "saddle-%s: %s: warning: %s\n", VERB, out_path, w);
            json_array_append_new(warnings, json_string(w));
        }
        size_t gi;
        int ge;
        double gap;
        size_t n = assemble_attachment_gaps(&m, ASM_ATTACHMENT_GAP_WARN, &gap, &gi, &ge);
        if (!m.snapped && n > 0) {
            static const char *const bone[ASM_BONES] = {"TZ", "MC1", "MC2", "MC3"};
            int carried = m.tz_shift_apex && m.mc1_shift_auto;
            snprintf(w, sizeof w,
                     "%zu ligament attachments lie more than %g mm from their bones (worst: %s %s, %.1f mm from %s): "
                     "the attachment table is in the thesis's frames and does not fit these bones%s; %s--snap "
                     "moves the points onto the bones, or give attachments for this subject",
                     n, ASM_ATTACHMENT_GAP_WARN, m.lig[gi].name, ge ? "distal" : "proximal", gap,
                     bone[ge ? ASM_MC1 : m.snap[gi].prox_bone], carried ? " even carried to this joint" : "",
                     carried ? "" : "--tz-attachment-shift apex and --mc1-attachment-shift auto carry it to this joint, ");
            fprintf(stderr, "saddle-%s: %s: warning: %s\n", VERB, out_path, w);
            json_array_append_new(warnings, json_string(w));
        }
        /* Surfaces first; an older model.json goes now, so no model names half-new surfaces. */
        if (remove(out_path) != 0 && errno != ENOENT)
            s = sd_fail(&err, SD_EFAIL, "%s: cannot remove the old model: %s", out_path, strerror(errno));
    }
    if (!s)
        s = ensure_dir(out_dir, &err);
    if (!s)
        s = assemble_write_surfaces(&m, out_dir, &err);
    /* model.json under a temporary name beside the surfaces, read back by
     * model_load (the reader of every later stage), then renamed. */
    char tmp[4096];
    int have_tmp = 0;
    double deviation = 0;
    if (!s && !(s = atomic_tmpname(out_path, tmp, sizeof tmp, &err))) {
        doc = assemble_model_json(&m, subject);
        have_tmp = !(s = jsonio_write(tmp, doc, &err));
    }
    if (!s)
        s = assemble_verify(&m, tmp, &r, &deviation, &err);
    if (!s && report_path) {
        json_t *rep = report_of(&in, &m, &opt, subject, out_path, &r, pass, warnings);
        json_t *rt = json_object();
        json_object_set_new(rt, "loaded", json_true());
        json_object_set_new(rt, "max_relative_difference", json_real(deviation));
        json_object_set_new(report_summary(rep), "round_trip", rt);
        s = report_write(rep, report_path, &err);
        json_decref(rep);
    }
    if (!s)
        s = atomic_commit(tmp, out_path, &err);
    else if (have_tmp)
        atomic_discard(tmp);
    if (!s)
        printf("%s: MC1 %.4g g, inertia %.4g %.4g %.4g kg mm^2; reference contact: %zu elements, %.4g mm^2, "
               "max penetration %.4g mm, force %.4g N\n",
               out_path, m.body.mass * 1e6, m.body.inertia.x * 1e3, m.body.inertia.y * 1e3, m.body.inertia.z * 1e3,
               r.active, r.area, r.max_pen, vec3_norm(r.force));
    json_decref(doc);
    json_decref(warnings);
    if (built)
        assemble_free(&m);
    return s ? cli_fail(VERB, &err) : 0;
}
