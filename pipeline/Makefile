# The saddle pipeline as a Make DAG: one rule per stage of the thesis's flow
# chart, files between stages, every subject under $(SUBJECTS)/ in parallel
# under `make -j N`. Run through the root Makefile (`make all`), which builds
# the executables first and passes BIN.
#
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
#
# Later stages (frames, poses, model, equilibrium, experiments) are added here
# as they land.

BIN ?= build/bin
SUBJECTS ?= subjects
OUT ?= out
RUN ?=
SHARED ?= ../shared

.DELETE_ON_ERROR:
.SUFFIXES:
.SECONDARY:

ids := $(patsubst $(SUBJECTS)/%/reference.nii.gz,%,$(wildcard $(SUBJECTS)/*/reference.nii.gz))

.PHONY: all samples results status

# With no subject yet, make the sample subject first, then re-read the tree.
all: samples
	@$(MAKE) --no-print-directory -f pipeline/Makefile results

# The sample subjects: the phantom of SPEC §10 and, where ../shared has the
# real bone meshes, the same bones voxelised as a reference and a detail scan.
samples:
	@if [ -z "$$(ls $(SUBJECTS)/*/reference.nii.gz 2>/dev/null)" ]; then \
	  echo "saddle: no subjects in $(SUBJECTS)/; generating the sample subjects"; \
	  mkdir -p $(SUBJECTS) && $(RUN) $(BIN)/saddle-phantom --seed 1 $(SUBJECTS)/phantom && \
	  if [ -d $(SHARED)/data/opensim-hand ]; then \
	    $(RUN) scripts/real-subject $(BIN) $(SHARED)/data/opensim-hand $(SUBJECTS)/opensim-hand; \
	  fi; \
	fi

# Surface parameters (SPEC §3); per-subject overrides come with the parameter files of issue 7.
reference_box = 7
detail_box = 3
reference_laplace = 3
detail_laplace = 1
cartilage_thickness = 1.2
crop_distance = 4

label_tz = 1
label_mc1 = 2
label_mc2 = 3
label_mc3 = 4
reference_bones = tz mc1 mc2 mc3
detail_bones = tz mc1
opposing_tz = mc1
opposing_mc1 = tz

subject_results = $(OUT)/$(1)/volumes/reference.json $(OUT)/$(1)/volumes/detail.json \
  $(foreach b,$(reference_bones),$(OUT)/$(1)/surfaces/reference/$(b).quality.json) \
  $(foreach b,$(detail_bones),$(OUT)/$(1)/surfaces/detail/$(b).quality.json \
                              $(OUT)/$(1)/surfaces/detail/$(b)-cartilage.quality.json)

results: $(foreach id,$(ids),$(call subject_results,$(id)))
	@echo "saddle: results are in $(OUT)/<id>/ for $(words $(ids)) subject(s): $(ids)"
	@echo "  volumes/   cleaned label volumes and their reports"
	@echo "  surfaces/  bone surfaces (PLY) of both images, cartilage patches, quality reports"

# Run one stage with its log in out/<id>/logs/<name>.log; on failure the log is shown.
# $(call stage,NAME,COMMAND)
define stage
	@mkdir -p $(@D) $(OUT)/$*/logs
	@echo "saddle: $* $(1)"
	@$(RUN) $(2) > $(OUT)/$*/logs/$(1).log 2>&1 || { cat $(OUT)/$*/logs/$(1).log >&2; exit 1; }
endef

# Subject options (labels, side) come from subject.json when there is one.
subject_json = $(wildcard $(SUBJECTS)/$*/subject.json)
subject_opt = $(if $(subject_json),--subject $(subject_json))

# Ingest (SPEC §2): the reference image has all four bones, the detail image TZ and MC1.
$(OUT)/%/volumes/reference.nii.gz $(OUT)/%/volumes/reference.json: $(SUBJECTS)/%/reference.nii.gz $(BIN)/saddle-ingest
	@mkdir -p $(@D)
	$(RUN) $(BIN)/saddle-ingest --bones tz,mc1,mc2,mc3 $(subject_opt) --report $(OUT)/$*/volumes/reference.json $< $(OUT)/$*/volumes/reference.nii.gz

$(OUT)/%/volumes/detail.nii.gz $(OUT)/%/volumes/detail.json: $(SUBJECTS)/%/detail.nii.gz $(BIN)/saddle-ingest
	@mkdir -p $(@D)
	$(RUN) $(BIN)/saddle-ingest --bones tz,mc1 $(subject_opt) --report $(OUT)/$*/volumes/detail.json $< $(OUT)/$*/volumes/detail.nii.gz

# Bone surface of one image: $(call bone_surface,IMAGE,BONE)
define bone_surface
$(OUT)/%/surfaces/$(1)/$(2)-smooth.nii.gz: $(OUT)/%/volumes/$(1).nii.gz $(BIN)/saddle-smooth
	$$(call stage,$(1)-$(2)-smooth,$(BIN)/saddle-smooth --label $(label_$(2)) --box $($(1)_box) --report $$(@:.nii.gz=.json) $$< $$@)

$(OUT)/%/surfaces/$(1)/$(2)-raw.ply: $(OUT)/%/surfaces/$(1)/$(2)-smooth.nii.gz $(BIN)/saddle-isosurface
	$$(call stage,$(1)-$(2)-isosurface,$(BIN)/saddle-isosurface --level 0.5 --report $$(@:.ply=.json) $$< $$@)

$(OUT)/%/surfaces/$(1)/$(2)-corrected.ply: $(OUT)/%/surfaces/$(1)/$(2)-raw.ply $(OUT)/%/volumes/$(1).nii.gz $(BIN)/saddle-correct
	$$(call stage,$(1)-$(2)-correct,$(BIN)/saddle-correct --label $(label_$(2)) --report $$(@:.ply=.json) $(OUT)/$$*/volumes/$(1).nii.gz $$< $$@)

$(OUT)/%/surfaces/$(1)/$(2).ply: $(OUT)/%/surfaces/$(1)/$(2)-corrected.ply $(BIN)/saddle-laplace
	$$(call stage,$(1)-$(2)-laplace,$(BIN)/saddle-laplace --iterations $($(1)_laplace) --report $$(@:.ply=.laplace.json) $$< $$@)

$(OUT)/%/surfaces/$(1)/$(2).quality.json: $(OUT)/%/surfaces/$(1)/$(2).ply $(OUT)/%/volumes/$(1).nii.gz $(BIN)/saddle-quality
	$$(call stage,$(1)-$(2)-quality,$(BIN)/saddle-quality --labels $(OUT)/$$*/volumes/$(1).nii.gz --label $(label_$(2)) --report $$@ $$<)
endef
$(foreach b,$(reference_bones),$(eval $(call bone_surface,reference,$(b))))
$(foreach b,$(detail_bones),$(eval $(call bone_surface,detail,$(b))))

# Cartilage of a detail bone (SPEC §3 steps 7-8): $(call cartilage,BONE)
define cartilage
$(OUT)/%/surfaces/detail/$(1)-cartilage-full.ply: $(OUT)/%/surfaces/detail/$(1).ply $(BIN)/saddle-dilate
	$$(call stage,detail-$(1)-dilate,$(BIN)/saddle-dilate --thickness $(cartilage_thickness) --smooth-iterations 1 --report $$(@:.ply=.json) $$< $$@)

$(OUT)/%/surfaces/detail/$(1)-cartilage.ply: $(OUT)/%/surfaces/detail/$(1)-cartilage-full.ply $(OUT)/%/surfaces/detail/$(opposing_$(1)).ply $(BIN)/saddle-crop
	$$(call stage,detail-$(1)-crop,$(BIN)/saddle-crop --distance $(crop_distance) --report $$(@:.ply=.crop.json) $$< $(OUT)/$$*/surfaces/detail/$(opposing_$(1)).ply $$@)

$(OUT)/%/surfaces/detail/$(1)-cartilage.quality.json: $(OUT)/%/surfaces/detail/$(1)-cartilage.ply $(BIN)/saddle-quality
	$$(call stage,detail-$(1)-cartilage-quality,$(BIN)/saddle-quality --report $$@ $$<)
endef
$(foreach b,$(detail_bones),$(eval $(call cartilage,$(b))))

status:
	@for id in $(ids); do \
	  for f in volumes/reference.json volumes/detail.json; do \
	    if [ -f $(OUT)/$$id/$$f ]; then s=done; else s=missing; fi; echo "$$id $$f $$s"; \
	  done; \
	done
