# The saddle pipeline as a Make DAG: one rule per stage of the thesis's flow
# chart, files between stages, every subject under $(SUBJECTS)/ in parallel
# under `make -j N`. Run through the root Makefile (`make all`), which builds
# the executables first and passes BIN.
#
#   subjects/<id>/reference.nii.gz, detail.nii.gz   label volumes (SPEC §2)
#        |  saddle-ingest: labels, largest component, mirror left hands, pad
#   out/<id>/volumes/{reference,detail}.nii.gz + .json
#
# Later stages (surfaces, frames, poses, model, equilibrium, experiments) are
# added here as they land.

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
	@echo "saddle: results are in $(OUT)/:"; for d in $(OUT)/*/; do [ -d "$$d" ] && echo "  $$d  (volumes/: cleaned label volumes and their reports)"; done; true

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

results: $(foreach id,$(ids),$(OUT)/$(id)/volumes/reference.json $(OUT)/$(id)/volumes/detail.json)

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

status:
	@for id in $(ids); do \
	  for f in volumes/reference.json volumes/detail.json; do \
	    if [ -f $(OUT)/$$id/$$f ]; then s=done; else s=missing; fi; echo "$$id $$f $$s"; \
	  done; \
	done
