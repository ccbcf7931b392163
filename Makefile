# make demo  -- set up, then register a real pair (the shared 3DMatch redkitchen pair when ../shared
#              is there, else a simulated pair made by `mvdesc synth`) with the bundled checkpoint
# make test  -- set up, then run the test suite (what CI runs)
VENV       ?= .venv
BIN        := $(VENV)/bin
SHARED     ?= ../shared
# empty: the package's bundled default checkpoint; e.g. CHECKPOINT=../shared/weights/mvdesc-3dmatch
CHECKPOINT ?=
PUBLISHED  ?= $(SHARED)/weights/mvdesc-3dmatch
PAIR       := $(SHARED)/data/3dmatch/fragments/7-scenes-redkitchen
OUT        ?= out
CKPT_ARG   := $(if $(CHECKPOINT),--checkpoint $(CHECKPOINT),)
# the simulated demo pair: a held-out seed (the bundled checkpoint was trained on seeds 1 and 20, validated on 31)
DEMO_SEED  ?= 9001
DEMO_SCENE := $(OUT)/demo-synth/synth-s$(DEMO_SEED)-0000

.PHONY: setup test test-slow demo demo-published bench bench-redkitchen serve clean

setup: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml scripts/setup.sh
	bash scripts/setup.sh
	touch $@

test: setup
	$(BIN)/python -m pytest -q

test-slow: setup
	$(BIN)/python -m pytest -q --runslow

demo: setup
	mkdir -p $(OUT)
ifneq ($(wildcard $(PAIR)/cloud_bin_0.ply),)
	# the 3DMatch keypoint files list a few points twice; mvdesc refuses repeated indices, so each is kept once
	awk '!seen[$$0]++' $(PAIR)/cloud_bin_1.keypoints.txt > $(OUT)/cloud_bin_1.keypoints.txt
	awk '!seen[$$0]++' $(PAIR)/cloud_bin_0.keypoints.txt > $(OUT)/cloud_bin_0.keypoints.txt
	$(BIN)/mvdesc register $(PAIR)/cloud_bin_1.ply $(PAIR)/cloud_bin_0.ply \
	  --source-keypoints $(OUT)/cloud_bin_1.keypoints.txt --target-keypoints $(OUT)/cloud_bin_0.keypoints.txt \
	  $(CKPT_ARG) --seed 0 --json $(OUT)/redkitchen_1_to_0.json
	$(BIN)/python -m benchmarks.tools.compare_transform $(OUT)/redkitchen_1_to_0.json $(PAIR)/gt.log 0 1
else
	@echo "$(PAIR) not found: making a simulated pair instead (mvdesc synth, seed $(DEMO_SEED))"
	$(BIN)/mvdesc synth $(OUT)/demo-synth --scenes 1 --fragments-per-scene 2 --seed $(DEMO_SEED)
	$(BIN)/mvdesc register $(DEMO_SCENE)/cloud_bin_1.ply $(DEMO_SCENE)/cloud_bin_0.ply --num-keypoints 1000 \
	  $(CKPT_ARG) --seed 0 --json $(OUT)/synth_1_to_0.json
	$(BIN)/python -m benchmarks.tools.compare_transform $(OUT)/synth_1_to_0.json $(DEMO_SCENE)/gt.log 0 1
endif

# the same pair with the published weights (needs ../shared)
demo-published:
	$(MAKE) demo CHECKPOINT=$(PUBLISHED)

BENCH_CKPT = $(or $(CHECKPOINT),$(PUBLISHED))
bench: setup
	$(BIN)/python -m benchmarks.redkitchen_pair --checkpoint $(BENCH_CKPT) --shared $(SHARED)
	$(BIN)/python -m benchmarks.speed --checkpoint $(BENCH_CKPT) --shared $(SHARED)
	$(BIN)/python -m benchmarks.soft_backward --checkpoint $(BENCH_CKPT) --shared $(SHARED)
	$(BIN)/python -m benchmarks.load_test --checkpoint $(BENCH_CKPT) --shared $(SHARED)

# The Kitchen benchmark: fuse redkitchen fragments 0-18 from the raw frames (the benchmark's recipe),
# 5000 keypoints each, 3DMatch + 3DLoMatch, plain + rotated, published weights / FPFH / LMVCNN rule,
# sample-size curve. Resumable (fused fragments and descriptors are kept in $(OUT)/redkitchen).
# Smaller: make bench-redkitchen BENCH_ARGS="--keypoints 1000 --methods mvdesc,fpfh --fragments 0-5 --variants plain"
BENCH_ARGS ?=
bench-redkitchen: setup
	$(BIN)/python -m benchmarks.redkitchen_benchmark --shared $(SHARED) --checkpoint $(BENCH_CKPT) \
	  --out $(OUT)/redkitchen $(BENCH_ARGS)

serve: setup
	$(BIN)/mvdesc serve $(CKPT_ARG)

clean:
	rm -rf $(VENV) $(OUT) .pytest_cache
