# The saddle pipeline as a Make DAG: one rule per stage of the thesis's flow
# chart, files between stages, every subject under $(SUBJECTS)/ in parallel
# under `make -j N`. Run through the root Makefile (`make all`), which builds
# the executables first and passes BIN.
#
#   subjects/<id>/subject.json (optional)
#        |  saddle-params: one options file per stage, rewritten only when it changes
#   out/<id>/params/<stage>.args
#   subjects/<id>/reference.nii.gz, detail.nii.gz   label volumes (SPEC §2)
#        |  saddle-ingest: labels, largest component, mirror left hands, pad
#   out/<id>/volumes/{reference,detail}.nii.gz + .json
#        |  per bone (SPEC §3, thesis §3.2.1):
#        |  saddle-smooth      box filter, n = 7 (reference) / 3 (detail)   eq. 3.6-3.8
#        |  saddle-isosurface  marching cubes at 0.5                        eq. 3.19
#        |  saddle-correct     accuracy correction                          eq. 3.11, 3.12, 3.20
#        |  saddle-laplace     Laplacian smoothing, 3 (reference) / 1 (detail) iterations  eq. 3.21
#        |  saddle-quality     quality report                               eq. 3.9-3.18
#   out/<id>/surfaces/{reference,detail}/<bone>.ply + <bone>.quality.json
#        |  detail TZ and MC1 only:
#        |  saddle-dilate      cartilage, t = 1.2 mm, 1 Laplacian iteration
#        |  saddle-crop        faces within 4 mm of the opposing bone, largest patch
#   out/<id>/surfaces/detail/<bone>-cartilage.ply + <bone>-cartilage.quality.json
#        |  saddle-frame: PCA frames (MC1-3), paraboloid frame (TZ)   eq. 3.22-3.32
#   out/<id>/frames.json
#        |  saddle-pose: detail -> reference pose of MC1, then TZ      eq. 3.40-3.44
#        |    (ICP, then refined against the detail image's labels)
#   out/<id>/poses/{mc1,tz}.json
#
#        |  saddle-assemble: bodies, inertia, surfaces in body frames  SPEC §5, eq. 3.66
#   out/<id>/model/model.json
#        |  saddle-equilibrium: bounded least squares, eps0, l0, pose  eq. 3.70-3.77
#   out/<id>/equilibrium.json
#        |  saddle-simulate, per data/experiments/<name>.json: IDA     eq. 2.25-2.28
#   out/<id>/experiments/<name>.csv + .json
#        |  saddle-compare: parametric studies against flexion         eq. 4.2-4.3
#        |  saddle-tabulate, plot-experiments                          Tables 4.1-4.5, Fig. 4.1-4.7
#   out/<id>/tables/, out/<id>/plots/, out/<id>/summary.json, out/summary.csv
#
# Every stage runs as $(RUN) <stage> ..., so RUN='srun -n1 --exclusive' hands
# each one to Slurm; its output goes to out/<id>/logs/<stage>.log.

BIN ?= build/bin
SUBJECTS ?= subjects
OUT ?= out
RUN ?=
SHARED ?= ../shared

.DELETE_ON_ERROR:
.SUFFIXES:
.SECONDEXPANSION:

ids := $(patsubst $(SUBJECTS)/%/reference.nii.gz,%,$(wildcard $(SUBJECTS)/*/reference.nii.gz))

label_tz = 1
label_mc1 = 2
label_mc2 = 3
label_mc3 = 4
reference_bones = tz mc1 mc2 mc3
detail_bones = tz mc1
opposing_tz = mc1
opposing_mc1 = tz
# The literature tables and constants every model embeds (SPEC §6.4).
model_data = data/constants.json data/ligaments.csv data/muscles.csv
# The experiments of SPEC §7.3 and, for each parametric study, the run it varies.
experiments := $(sort $(patsubst data/experiments/%.json,%,$(wildcard data/experiments/*.json)))
studies := $(sort $(patsubst data/experiments/%.json,%,$(shell grep -l '"compare_with"' data/experiments/*.json)))
$(foreach s,$(studies),$(eval compare_with_$(s) := $(shell sed -n 's/.*"compare_with": *"\([^"]*\)".*/\1/p' data/experiments/$(s).json)))

subject_results = $(OUT)/$(1)/volumes/reference.json $(OUT)/$(1)/volumes/detail.json \
  $(foreach b,$(reference_bones),$(OUT)/$(1)/surfaces/reference/$(b).quality.json) \
  $(foreach b,$(detail_bones),$(OUT)/$(1)/surfaces/detail/$(b).quality.json \
                              $(OUT)/$(1)/surfaces/detail/$(b)-cartilage.quality.json) \
  $(OUT)/$(1)/surfaces/detail/slice.png $(OUT)/$(1)/frames.json \
  $(OUT)/$(1)/poses/mc1.json $(OUT)/$(1)/poses/tz.json $(OUT)/$(1)/model/model.json \
  $(OUT)/$(1)/equilibrium.json $(OUT)/$(1)/tables/results.json $(OUT)/$(1)/plots/index.json

.PHONY: all samples results status

# With no subject yet, make the sample subjects first, then re-read the tree.
all: samples
	@if $(MAKE) -q --no-print-directory -f pipeline/Makefile $(result_files) >/dev/null 2>&1; then \
	  echo "saddle: every stage is up to date: nothing to run"; fi
	@$(MAKE) --no-print-directory -f pipeline/Makefile results

# (The results are named here, not only through summary.json's second
# expansion, so that Make never treats a missing one as an intermediate.)
result_files = $(foreach id,$(ids),$(call subject_results,$(id))) $(OUT)/summary.csv
results: $(result_files)
	@echo "saddle: results are in $(OUT)/<id>/ for $(words $(ids)) subject(s): $(ids)"
	@echo "  volumes/   cleaned label volumes and their reports"
	@echo "  surfaces/  bone surfaces (PLY) of both images, cartilage patches, quality reports, slice.png"
	@echo "  frames.json, poses/  bone frames; detail -> reference poses of MC1 and TZ"
	@echo "  model/, equilibrium.json  the joint model; its static equilibrium"
	@echo "  experiments/  one simulation per data/experiments file (CSV + report; .partial.csv: stopped early)"
	@echo "  tables/, plots/  thesis Tables 4.1-4.5, RoM, appendix C (CSV, Markdown); Fig. 4.1-4.7, C.1-C.5 (PNG)"
	@echo "  logs/      what each stage printed and how long it took"
	@echo "  summary.json; over subjects: $(OUT)/summary.csv"

# Every file a subject's stages make, named so that none is an intermediate
# file to Make: one that is deleted is made again, and so is everything after
# it. (A bare .SECONDARY would make every target intermediate, and a missing
# one would be skipped while what follows it is newer than its inputs; GNU Make
# 4.3 has no .NOTINTERMEDIATE.) `make -f pipeline/Makefile stage-files` makes
# them all, which is what `results` does.
subject_files = $(call subject_results,$(1)) $(OUT)/$(1)/summary.json \
  $(OUT)/$(1)/volumes/reference.nii.gz $(OUT)/$(1)/volumes/detail.nii.gz \
  $(foreach b,$(reference_bones),$(foreach s,-smooth.nii.gz -raw.ply -corrected.ply .ply,$(OUT)/$(1)/surfaces/reference/$(b)$(s))) \
  $(foreach b,$(detail_bones),$(foreach s,-smooth.nii.gz -raw.ply -corrected.ply .ply -cartilage-full.ply -cartilage.ply,$(OUT)/$(1)/surfaces/detail/$(b)$(s))) \
  $(foreach e,$(experiments),$(OUT)/$(1)/experiments/$(e).json) \
  $(foreach s,$(studies),$(OUT)/$(1)/experiments/$(s).compare.json)
.PHONY: stage-files
stage-files: $(foreach id,$(ids),$(call subject_files,$(id)))

# Summaries (SPEC §8): per subject, and one table over subjects.
$(OUT)/%/summary.json: $$(call subject_results,$$*) $(BIN)/saddle-summary
	$(call stage,summary,$(BIN)/saddle-summary --subject $* $(OUT)/$* $@)

$(OUT)/summary.csv: $(foreach id,$(ids),$(OUT)/$(id)/summary.json) $(BIN)/saddle-summary
	@$(BIN)/saddle-summary --table $@ $(filter %.json,$^)

# The sample subjects: the phantom of SPEC §10 and, where ../shared has the
# real bone meshes, the same bones voxelised as a reference and a detail scan.
samples:
	@if [ -z "$$(ls $(SUBJECTS)/*/reference.nii.gz 2>/dev/null)" ]; then \
	  echo "saddle: no subjects in $(SUBJECTS)/; generating the sample subjects"; \
	  mkdir -p $(SUBJECTS) && $(RUN) $(BIN)/saddle-phantom --seed 1 $(SUBJECTS)/phantom && \
	  cp data/subjects/phantom.json $(SUBJECTS)/phantom/subject.json && \
	  if [ -d $(SHARED)/data/opensim-hand ]; then \
	    $(RUN) scripts/real-subject $(BIN) $(SHARED)/data/opensim-hand $(SUBJECTS)/opensim-hand && \
	    cp data/subjects/opensim-hand.json $(SUBJECTS)/opensim-hand/subject.json; \
	  fi; \
	fi

# Run one stage with its log in out/<id>/logs/<name>.log; on failure the log
# is shown and <name>.failed marks it for `make status`.
# $(call stage,NAME,COMMAND)   (COMMAND must not contain a comma: use $(comma))
comma := ,
define stage
	@mkdir -p $(@D) $(OUT)/$*/logs
	@echo "saddle: $* $(1)"
	@rm -f $(OUT)/$*/logs/$(1).failed
	@t0=$$(date +%s.%N); $(RUN) $(2) > $(OUT)/$*/logs/$(1).log 2>&1 || { touch $(OUT)/$*/logs/$(1).failed; cat $(OUT)/$*/logs/$(1).log >&2; exit 1; }; \
	 echo "$$t0 $$(date +%s.%N)" > $(OUT)/$*/logs/$(1).time
endef

# The options of stage NAME for this subject, read when the recipe runs.
args = $$(cat $(OUT)/$*/params/$(1).args)

# Parameters (SPEC §8): when this Makefile is read, saddle-params brings each
# subject's out/<id>/params/<stage>.args up to date from its subject.json,
# rewriting only the files whose content changed, so a stage reruns only when
# its own options change (and `make -q` / `make status` see exactly that).
# A subject whose subject.json is invalid has its .args files set aside (in
# params/.kept, mtimes kept, back when it is fixed); its stages then fail
# with saddle-params' message while `make -k` goes on with the others.
params_files = ingest smooth-reference smooth-detail correct laplace-reference laplace-detail dilate crop frame pose assemble
subject_json = $(or $(wildcard $(SUBJECTS)/$(1)/subject.json),-)
$(foreach id,$(ids),$(shell p=$(OUT)/$(id)/params; mkdir -p $$p/.kept $(OUT)/$(id)/logs && \
  { mv $$p/.kept/*.args $$p/ 2>/dev/null; \
    $(BIN)/saddle-params $(call subject_json,$(id)) $$p > $(OUT)/$(id)/logs/params.log 2>&1 || \
    mv $$p/*.args $$p/.kept/ 2>/dev/null; }))
$(foreach p,$(params_files),$(OUT)/%/params/$(p).args):
	@cat $(OUT)/$*/logs/params.log >&2; exit 1

# Ingest (SPEC §2): the reference image has all four bones, the detail image TZ and MC1.
$(OUT)/%/volumes/reference.nii.gz $(OUT)/%/volumes/reference.json: $(SUBJECTS)/%/reference.nii.gz $(OUT)/%/params/ingest.args $(BIN)/saddle-ingest
	$(call stage,reference-ingest,$(BIN)/saddle-ingest --bones tz$(comma)mc1$(comma)mc2$(comma)mc3 $(call args,ingest) --report $(OUT)/$*/volumes/reference.json $< $(OUT)/$*/volumes/reference.nii.gz)

$(OUT)/%/volumes/detail.nii.gz $(OUT)/%/volumes/detail.json: $(SUBJECTS)/%/detail.nii.gz $(OUT)/%/params/ingest.args $(BIN)/saddle-ingest
	$(call stage,detail-ingest,$(BIN)/saddle-ingest --bones tz$(comma)mc1 $(call args,ingest) --report $(OUT)/$*/volumes/detail.json $< $(OUT)/$*/volumes/detail.nii.gz)

# Bone surface of one image (SPEC §3 steps 1-6, 9): $(call bone_surface,IMAGE,BONE)
define bone_surface
$(OUT)/%/surfaces/$(1)/$(2)-smooth.nii.gz: $(OUT)/%/volumes/$(1).nii.gz $(OUT)/%/params/smooth-$(1).args $(BIN)/saddle-smooth
	$$(call stage,$(1)-$(2)-smooth,$(BIN)/saddle-smooth --label $(label_$(2)) $$(call args,smooth-$(1)) --report $$(@:.nii.gz=.json) $$< $$@)

$(OUT)/%/surfaces/$(1)/$(2)-raw.ply: $(OUT)/%/surfaces/$(1)/$(2)-smooth.nii.gz $(BIN)/saddle-isosurface
	$$(call stage,$(1)-$(2)-isosurface,$(BIN)/saddle-isosurface --level 0.5 --report $$(@:.ply=.json) $$< $$@)

$(OUT)/%/surfaces/$(1)/$(2)-corrected.ply: $(OUT)/%/surfaces/$(1)/$(2)-raw.ply $(OUT)/%/volumes/$(1).nii.gz $(OUT)/%/params/correct.args $(BIN)/saddle-correct
	$$(call stage,$(1)-$(2)-correct,$(BIN)/saddle-correct --label $(label_$(2)) $$(call args,correct) --report $$(@:.ply=.json) $(OUT)/$$*/volumes/$(1).nii.gz $$< $$@)

$(OUT)/%/surfaces/$(1)/$(2).ply: $(OUT)/%/surfaces/$(1)/$(2)-corrected.ply $(OUT)/%/params/laplace-$(1).args $(BIN)/saddle-laplace
	$$(call stage,$(1)-$(2)-laplace,$(BIN)/saddle-laplace $$(call args,laplace-$(1)) --report $$(@:.ply=.laplace.json) $$< $$@)

$(OUT)/%/surfaces/$(1)/$(2).quality.json: $(OUT)/%/surfaces/$(1)/$(2).ply $(OUT)/%/volumes/$(1).nii.gz $(BIN)/saddle-quality
	$$(call stage,$(1)-$(2)-quality,$(BIN)/saddle-quality --labels $(OUT)/$$*/volumes/$(1).nii.gz --label $(label_$(2)) --report $$@ $$<)
endef
$(foreach b,$(reference_bones),$(eval $(call bone_surface,reference,$(b))))
$(foreach b,$(detail_bones),$(eval $(call bone_surface,detail,$(b))))

# Cartilage of a detail bone (SPEC §3 steps 7-8): $(call cartilage,BONE)
define cartilage
$(OUT)/%/surfaces/detail/$(1)-cartilage-full.ply: $(OUT)/%/surfaces/detail/$(1).ply $(OUT)/%/params/dilate.args $(BIN)/saddle-dilate
	$$(call stage,detail-$(1)-dilate,$(BIN)/saddle-dilate $$(call args,dilate) --smooth-iterations 1 --report $$(@:.ply=.json) $$< $$@)

$(OUT)/%/surfaces/detail/$(1)-cartilage.ply: $(OUT)/%/surfaces/detail/$(1)-cartilage-full.ply $(OUT)/%/surfaces/detail/$(opposing_$(1)).ply $(OUT)/%/params/crop.args $(BIN)/saddle-crop
	$$(call stage,detail-$(1)-crop,$(BIN)/saddle-crop $$(call args,crop) --report $$(@:.ply=.crop.json) $$< $(OUT)/$$*/surfaces/detail/$(opposing_$(1)).ply $$@)

$(OUT)/%/surfaces/detail/$(1)-cartilage.quality.json: $(OUT)/%/surfaces/detail/$(1)-cartilage.ply $(BIN)/saddle-quality
	$$(call stage,detail-$(1)-cartilage-quality,$(BIN)/saddle-quality --report $$@ $$<)
endef
$(foreach b,$(detail_bones),$(eval $(call cartilage,$(b))))

# A slice of the detail image through the TZ cartilage with the bone (red) and
# cartilage (blue) contours, for checking the dilation (thesis Fig. 3.12).
detail_surfaces = $(foreach b,$(detail_bones),$(OUT)/%/surfaces/detail/$(b).ply) $(foreach b,$(detail_bones),$(OUT)/%/surfaces/detail/$(b)-cartilage.ply)
$(OUT)/%/surfaces/detail/slice.png: $(OUT)/%/volumes/detail.nii.gz $(detail_surfaces) $(BIN)/saddle-slice
	$(call stage,detail-slice,$(BIN)/saddle-slice --axis i --through-centroid $(OUT)/$*/surfaces/detail/tz-cartilage.ply --report $(OUT)/$*/surfaces/detail/slice.json $< $@ \
	  $(foreach b,$(detail_bones),$(OUT)/$*/surfaces/detail/$(b).ply:red $(OUT)/$*/surfaces/detail/$(b)-cartilage.ply:blue))

# Bone frames (SPEC §4) on the reference surfaces: PCA frames of MC1-MC3, the
# paraboloid frame of TZ on its articular patch.
$(OUT)/%/frames.json: $(foreach b,$(reference_bones),$(OUT)/%/surfaces/reference/$(b).ply) $(OUT)/%/params/frame.args $(BIN)/saddle-frame
	$(call stage,frame,$(BIN)/saddle-frame $(call args,frame) --patch $(OUT)/$*/surfaces/reference/tz-articular.ply --report $(OUT)/$*/frames.report.json $(foreach b,$(reference_bones),$(OUT)/$*/surfaces/reference/$(b).ply) $@)

# Pose estimation, detail -> reference, on the bone surfaces (SPEC §4), refined
# against the detail image's labels (fit/pose_labels.h). TZ takes MC1's pose
# as a prior, which settles the near-symmetric TZ. The reference surface is the
# accuracy-corrected one, before the Laplacian smoothing: that smoothing is for
# the meshes' quality and shrinks the surface a little (mean -0.025 mm on the
# phantom MC1), which the poses need not inherit (real MC1 0.075 -> 0.046 deg,
# TZ 0.200 -> 0.133 deg, started from the truth).
$(OUT)/%/poses/mc1.json: $(OUT)/%/surfaces/detail/mc1.ply $(OUT)/%/surfaces/reference/mc1-corrected.ply $(OUT)/%/volumes/detail.nii.gz $(OUT)/%/params/pose.args $(BIN)/saddle-pose
	$(call stage,pose-mc1,$(BIN)/saddle-pose $(call args,pose) --labels $(OUT)/$*/volumes/detail.nii.gz --label $(label_mc1) --report $(OUT)/$*/poses/mc1.report.json $(OUT)/$*/surfaces/detail/mc1.ply $(OUT)/$*/surfaces/reference/mc1-corrected.ply $@)

$(OUT)/%/poses/tz.json: $(OUT)/%/surfaces/detail/tz.ply $(OUT)/%/surfaces/reference/tz-corrected.ply $(OUT)/%/volumes/detail.nii.gz $(OUT)/%/poses/mc1.json $(OUT)/%/params/pose.args $(BIN)/saddle-pose
	$(call stage,pose-tz,$(BIN)/saddle-pose $(call args,pose) --prior $(OUT)/$*/poses/mc1.json --labels $(OUT)/$*/volumes/detail.nii.gz --label $(label_tz) --report $(OUT)/$*/poses/tz.report.json $(OUT)/$*/surfaces/detail/tz.ply $(OUT)/$*/surfaces/reference/tz-corrected.ply $@)

# Model assembly (SPEC §5): bodies, frames, inertia, the cartilage patches mapped
# by their poses into the reference image and expressed in the TZ and MC1
# frames, force elements with their parameters, the reference pose.
$(OUT)/%/model/model.json: $(OUT)/%/frames.json $(OUT)/%/poses/tz.json $(OUT)/%/poses/mc1.json \
  $(OUT)/%/surfaces/detail/tz-cartilage.ply $(OUT)/%/surfaces/detail/mc1-cartilage.ply \
  $(foreach b,$(reference_bones),$(OUT)/%/surfaces/reference/$(b).ply) $(model_data) $(OUT)/%/params/assemble.args $(BIN)/saddle-assemble
	$(call stage,assemble,$(BIN)/saddle-assemble $(call args,assemble) --subject $* --frames $(OUT)/$*/frames.json --pose-tz $(OUT)/$*/poses/tz.json --pose-mc1 $(OUT)/$*/poses/mc1.json --tz-cartilage $(OUT)/$*/surfaces/detail/tz-cartilage.ply --mc1-cartilage $(OUT)/$*/surfaces/detail/mc1-cartilage.ply --bones $(OUT)/$*/surfaces/reference --report $(OUT)/$*/model/report.json $@)

# Static equilibrium (SPEC §7.1, eq. 3.70-3.77): contact at the reference pose,
# bounded least squares for the 20 strings' forces, eps0 and l0, then the pose
# where the net load on MC1 vanishes. Every simulation starts there.
$(OUT)/%/equilibrium.json: $(OUT)/%/model/model.json $(BIN)/saddle-equilibrium
	$(call stage,equilibrium,$(BIN)/saddle-equilibrium --report $(OUT)/$*/equilibrium.report.json $< $@)

# Experiments (SPEC §7.2-7.3, thesis chapter 4): one simulation per file in
# data/experiments/, from the equilibrium pose, with SUNDIALS IDA. The report
# <name>.json is the target (written last); the CSV is <name>.csv, or
# <name>.partial.csv for a run that stopped early (a motion that is not
# physiological, an integrator failure): such a run is the subject's recorded
# outcome ("complete": false in its report, marked in every table), not a
# failure of the pipeline.
define experiment
$(OUT)/%/experiments/$(1).json: $(OUT)/%/model/model.json $(OUT)/%/equilibrium.json data/experiments/$(1).json $(BIN)/saddle-simulate
	$$(call stage,simulate-$(1),$(BIN)/saddle-simulate --allow-partial --equilibrium $(OUT)/$$*/equilibrium.json --report $$@ $(OUT)/$$*/model/model.json data/experiments/$(1).json $(OUT)/$$*/experiments/$(1).csv)
endef
$(foreach e,$(experiments),$(eval $(call experiment,$(e))))

# The CSV a run left: $(call run_csv,NAME), read when the recipe runs.
run_csv = $$(ls $(OUT)/$*/experiments/$(1).csv $(OUT)/$*/experiments/$(1).partial.csv 2>/dev/null | head -1)

# Parametric studies (thesis §4.1, eq. 4.2-4.3): each against the run it varies.
define study
$(OUT)/%/experiments/$(1).compare.json: $(OUT)/%/experiments/$(1).json $(OUT)/%/experiments/$(2).json $(BIN)/saddle-compare
	$$(call stage,compare-$(1),$(BIN)/saddle-compare --common-span $$(call run_csv,$(2)) $$(call run_csv,$(1)) $$@)
endef
$(foreach s,$(studies),$(eval $(call study,$(s),$(compare_with_$(s)))))

# Tables (thesis Tables 4.1-4.5, RoM, appendix C) and plots (Fig. 4.1-4.7, C.1-C.5).
experiment_reports = $(foreach e,$(experiments),$(OUT)/%/experiments/$(e).json)
$(OUT)/%/tables/results.json: $(experiment_reports) $(foreach s,$(studies),$(OUT)/%/experiments/$(s).compare.json) \
  $(foreach e,$(experiments),data/experiments/$(e).json) data/literature.json $(BIN)/saddle-tabulate
	$(call stage,tabulate,$(BIN)/saddle-tabulate --allow-incomplete --subject $* --literature data/literature.json $(OUT)/$*/tables $(filter-out $(BIN)/% data/literature.json,$^) $(call run_csv,flexion) $(call run_csv,circumduction))

$(OUT)/%/plots/index.json: $(experiment_reports) scripts/plot-experiments
	$(call stage,plot,scripts/plot-experiments --subject $* $(OUT)/$*/plots $(foreach e,$(experiments),$(call run_csv,$(e))))

# Per subject, each result: done (up to date), stale (exists, out of date),
# missing; and the stages whose last run failed.
status:
	@for id in $(ids); do \
	  for f in $(call subject_results,$$id); do \
	    if [ ! -f $$f ]; then s=missing; \
	    elif $(MAKE) -q --no-print-directory -f pipeline/Makefile $$f >/dev/null 2>&1; then s=done; \
	    else s=stale; fi; \
	    echo "$$id $${f#$(OUT)/$$id/} $$s"; \
	  done; \
	  for l in $(OUT)/$$id/logs/*.failed; do [ -f "$$l" ] && echo "$$id $$(basename $$l .failed) failed (see $${l%.failed}.log)"; done; \
	done; true
