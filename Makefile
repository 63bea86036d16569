# The paper's experiment (MARLHF, Tables 2–7) as a dependency graph of mpeds verbs.
#
#   make quick      reduced profile: 3,840 episodes per dataset, short training
#   make paper      the full protocol: 38,400 episodes per dataset, so with the same 10
#                   pairs per episode 10× the pairs
#   make quick ENVS=spread          one env only
#   make quick SEEDS="0 1 2"        the trained steps' seeds (default 0 1 2; SEEDS=0 runs
#                                   seed 0 alone, on the single-seed protocol's seeds)
#   make quick JOBS=1               steps one at a time (default 2: side by side; the
#                                   results are the same bytes either way)
#   make paper ENVS=tag MIXES=diversified SEEDS="1 2"
#                                   one part of the grid (a long run split over
#                                   machines or days); the report reads every result
#                                   in results/<profile>, from this run or earlier ones
#   make times PROFILE=quick        wall and CPU time per verb and per env, from the step log
#   make clean-quick / clean-paper  remove a profile's runs and results
#   make active     active query selection against uniform labels on the quick
#                   Diversified data of spread and tag → results/active/active.md
#   make clean-active               remove its runs and results
#   make install [PREFIX=$HOME/.local]  copy the mpeds built here to PREFIX/bin
#
# For each env: the shipped VDN policies (datasets/policies/) → generate the four
# sources → mix Diversified, Mix-Expert, Pure-Expert → label (simulated human, the only
# step that reads true returns) → reward train → score → filter at 1.0/0.8/0.6/0.4 →
# BC → eval → offline VDN fine-tune (learned reward + KL to that BC) → eval →
# results/<profile>/tables.md, cells.csv and plots (`mpeds report`). Steps that are up
# to date are not rerun; every seed is on the command lines below and in each manifest
# and card. Datasets and models go to runs/<profile>/ (not committed), eval results and
# tables to results/<profile>/.
#
# Seeds: the datasets are the benchmark and are built once; every trained step (reward
# model, BC, fine-tune) and its eval runs once per seed k of SEEDS, in
# runs/<profile>/<env>/<mix>/seed-<k>/ and results/<profile>/<env>/<mix>/[<ratio>/]seed-<k>/,
# with each base seed moved by 100·k (k = 0: the seeds of the single-seed protocol).
# Every mpeds step appends its start, end, wall and CPU seconds to runs/<profile>/steps.tsv
# (MPEDS_STEP_LOG), so a run's time is measured even when make resumes it later.

PROFILE ?= quick
ENVS ?= spread reference tag
SEEDS ?= 0 1 2
JOBS ?= 2
MIXES ?= diversified mix-expert pure-expert
RATIOS := 1.0 0.8 0.6 0.4

ifeq ($(PROFILE),paper)
  EPISODES := 38400
  # 40 epochs of 540 updates on the full mix: 100 took 7.4 min for one BC here, which
  # would put the 36 BC runs alone past the 3-hour budget. The budgets that would fit
  # 3 hours (7,560 updates, fine-tunes of 5,000) cost the unfiltered cells 3.5–5
  # points (docs/measurements.md, "The cost of the paper-scale protocol").
  BC_BUDGET := --epochs 40
  BC_NOTE := BC ≤ 40 epochs of 64 episodes
  RM_ARGS :=                    # the default, 256 episodes per update
  RM_NOTE := reward models in batches of 256 episodes
  FT_UPDATES :=                 # the default, 1e4 (the reference code: tag 5e4)
  EVAL_EPISODES := 1000
else
  EPISODES := 3840
  # A budget in updates, so the best 40 % trains as long as the whole mix (by epochs it
  # got 40 % of the updates), in batches of 32 episodes; reward models in batches of 64
  # (on these sets better than 256 or level on every card measured, at a third of the
  # time).
  # Measured to fit `make quick` with 3 seeds in 20 minutes on the 2-core AVX-512 machine
  # (docs/measurements.md, "The cost of `make quick`").
  BC_BUDGET := --update-budget 1200 --batch-episodes 32
  BC_NOTE := BC 1200 updates of 32 episodes
  RM_ARGS := --batch-episodes 64
  RM_NOTE := reward models in batches of 64 episodes
  FT_UPDATES := --updates 2000
  EVAL_EPISODES := 500
endif
# Sources: enough expert data for Pure-Expert; a quarter for the others (Diversified).
SOURCE_EPISODES := $(shell echo $$(($(EPISODES) / 4)))

TARGET_DIR := $(or $(CARGO_TARGET_DIR),target)
MPEDS_BIN := $(TARGET_DIR)/release/mpeds
# RUN: a command that runs each step elsewhere and waits, e.g. RUN=tools/ray_run.py sends
# every step to a Ray cluster as a task over a shared filesystem (docs/experiment.md: "The
# experiment on Ray"). Empty: the steps run here.
RUN ?=
MPEDS := $(strip $(RUN) $(MPEDS_BIN))
RUNS := runs/$(PROFILE)
RES := results/$(PROFILE)
POL := datasets/policies
export MPEDS_STEP_LOG := $(abspath $(RUNS))/steps.tsv

# Seed k's value of base seed $(1): $(1) + 100·$(2).
sd = $(shell echo $$(($(1) + 100 * $(2))))

.DELETE_ON_ERROR:
.PHONY: quick paper all report bin install test clean-quick clean-paper active active-report clean-active times

# Build first (a no-op when up to date), so the runs never use a stale binary. The
# build is the test command's (`cargo test --release` builds the same binary): a plain
# `cargo build` resolves the dependencies' features without the dev-dependencies and
# would compile polars a second time.
BUILD := cargo test --release --no-run --quiet
# The steps run $(JOBS) at a time, each step's output printed whole when it ends.
quick:
	$(BUILD)
	@mkdir -p runs/quick
	@$(MAKE) --no-print-directory -j$(JOBS) --output-sync=target PROFILE=quick report
paper:
	$(BUILD)
	@mkdir -p runs/paper
	@$(MAKE) --no-print-directory -j$(JOBS) --output-sync=target PROFILE=paper report

bin:
	$(BUILD)
$(MPEDS_BIN):
	$(BUILD)

# The whole test suite: the Rust tests, then the Python package's, installed into a
# virtual environment of its own ($(VENV)) from the same target directory. Not logged
# as experiment steps: the tests run mpeds hundreds of times.
VENV ?= $(or $(MPEDS_VENV),$(HOME)/.cache/mpeds/venv)
test:
	env -u MPEDS_STEP_LOG cargo test --release
	[ -x $(VENV)/bin/python ] || python3 -m venv $(VENV)
	env -u MPEDS_STEP_LOG $(VENV)/bin/pip install -q "./python[test]"
	env -u MPEDS_STEP_LOG $(VENV)/bin/python -m pytest -q -rs python/tests

# `mpeds` on the PATH without a second build: the binary `bin` makes, copied to
# $(PREFIX)/bin (`cargo install --path .` would build again, polars included, in its own
# target directory and with other features).
PREFIX ?= $(HOME)/.local
install: bin
	install -d $(PREFIX)/bin
	install -m 755 $(MPEDS_BIN) $(PREFIX)/bin/mpeds
	@echo "installed $(PREFIX)/bin/mpeds; add $(PREFIX)/bin to PATH if it is not there"

# ---- per env: sources, mixes, labels, reward models --------------------------------

# unilateral = the expert with agent 0 replaced by rookie1 (reference code: 149|198);
# rookie = rookie2; trivial = the shipped weak checkpoint (the reference code's
# "trivial" is its worst saved checkpoint, worse than random on spread and reference;
# the paper's tables come from that data, while the paper's text describes trivial as
# uniform random actions, which is `--policy random`).
define ENV_RULES
$(RUNS)/$(1)/src/expert/manifest.json: $(POL)/$(1)/expert/card.json | $(MPEDS_BIN)
	$(MPEDS) generate --env $(1) --policy $(POL)/$(1)/expert --epsilon 0.05 --source expert \
	  --episodes $(EPISODES) --seed 11 -o $$(@D) --force
$(RUNS)/$(1)/src/unilateral/manifest.json: $(POL)/$(1)/expert/card.json $(POL)/$(1)/rookie1/card.json | $(MPEDS_BIN)
	$(MPEDS) generate --env $(1) --policy $(POL)/$(1)/expert --epsilon 0.05 --deviate 0=$(POL)/$(1)/rookie1 \
	  --episodes $(SOURCE_EPISODES) --seed 12 -o $$(@D) --force
$(RUNS)/$(1)/src/rookie/manifest.json: $(POL)/$(1)/rookie2/card.json | $(MPEDS_BIN)
	$(MPEDS) generate --env $(1) --policy $(POL)/$(1)/rookie2 --epsilon 0.05 --source rookie \
	  --episodes $(SOURCE_EPISODES) --seed 13 -o $$(@D) --force
$(RUNS)/$(1)/src/trivial/manifest.json: $(POL)/$(1)/trivial/card.json | $(MPEDS_BIN)
	$(MPEDS) generate --env $(1) --policy $(POL)/$(1)/trivial --epsilon 0.05 --source trivial \
	  --episodes $(SOURCE_EPISODES) --seed 14 -o $$(@D) --force

$(RUNS)/$(1)/diversified/labelled: $(foreach s,expert unilateral rookie trivial,$(RUNS)/$(1)/src/$(s)/manifest.json)
	$(MPEDS) mix --recipe diversified --total $(EPISODES) --seed 21 -o $$(@D)/data --force \
	  $(foreach s,expert unilateral rookie trivial,$(s)=$(RUNS)/$(1)/src/$(s))
	$(MPEDS) label $$(@D)/data --pairs-per-episode 10 --steepness 5 --normalize zscore --seed 31
	touch $$@
$(RUNS)/$(1)/mix-expert/labelled: $(foreach s,expert trivial,$(RUNS)/$(1)/src/$(s)/manifest.json)
	$(MPEDS) mix --recipe mix-expert --total $(EPISODES) --seed 22 -o $$(@D)/data --force \
	  $(foreach s,expert trivial,$(s)=$(RUNS)/$(1)/src/$(s))
	$(MPEDS) label $$(@D)/data --pairs-per-episode 10 --steepness 5 --normalize zscore --seed 32
	touch $$@
$(RUNS)/$(1)/pure-expert/labelled: $(RUNS)/$(1)/src/expert/manifest.json
	$(MPEDS) mix --recipe pure-expert --total $(EPISODES) --seed 23 -o $$(@D)/data --force \
	  expert=$(RUNS)/$(1)/src/expert
	$(MPEDS) label $$(@D)/data --pairs-per-episode 10 --steepness 5 --normalize zscore --seed 33
	touch $$@
endef

# ---- per env, mix and seed: reward model, score ------------------------------------

# $(1) env, $(2) mix, $(3) seed index k. The scored copy of the data is the seed's own:
# each seed's reward model filters the same episodes differently.
define SEED_RULES
$(RUNS)/$(1)/$(2)/seed-$(3)/rm/card.json: $(RUNS)/$(1)/$(2)/labelled
	$(MPEDS) reward train $(RUNS)/$(1)/$(2)/data -o $$(@D) $(RM_ARGS) --seed $(call sd,41,$(3)) --force
$(RES)/$(1)/$(2)/seed-$(3)/rm.json: $(RUNS)/$(1)/$(2)/seed-$(3)/rm/card.json
	@mkdir -p $$(@D)
	cp $$< $$@
$(RUNS)/$(1)/$(2)/seed-$(3)/scored: $(RUNS)/$(1)/$(2)/seed-$(3)/rm/card.json
	rm -rf $$(@D)/data
	cp -r $(RUNS)/$(1)/$(2)/data $$(@D)/data
	$(MPEDS) score --reward-model $$(@D)/rm $$(@D)/data
	touch $$@
endef

# ---- per env, mix, seed and ratio: filter, BC, fine-tune, evals --------------------

# The fine-tune learns from the whole mix (the learned reward is its signal; the
# filter acts through the BC reference), as the reference code's offline VDN does.
# $(1) env, $(2) mix, $(3) seed index, $(4) ratio. Each seed evaluates on its own test
# episodes (seed 1000003 + 100·k), so the intervals hold the evaluation's noise too.
define RATIO_RULES
$(RUNS)/$(1)/$(2)/seed-$(3)/$(4)/data/manifest.json: $(RUNS)/$(1)/$(2)/seed-$(3)/scored
	$(MPEDS) filter $(RUNS)/$(1)/$(2)/seed-$(3)/data --ratio $(4) -o $$(@D) --force
$(RUNS)/$(1)/$(2)/seed-$(3)/$(4)/bc/card.json: $(RUNS)/$(1)/$(2)/seed-$(3)/$(4)/data/manifest.json \
  | $$(AFTER_$(1)/$(2)/$(3)/$(4))
	$(MPEDS) bc train $$(<D) -o $$(@D) $(BC_BUDGET) --seed $(call sd,51,$(3)) --force
$(RUNS)/$(1)/$(2)/seed-$(3)/$(4)/vdn/card.json: $(RUNS)/$(1)/$(2)/seed-$(3)/$(4)/bc/card.json $(RUNS)/$(1)/$(2)/seed-$(3)/rm/card.json
	$(MPEDS) vdn finetune $(RUNS)/$(1)/$(2)/data --reward-model $(RUNS)/$(1)/$(2)/seed-$(3)/rm \
	  --reference $(RUNS)/$(1)/$(2)/seed-$(3)/$(4)/bc $(FT_UPDATES) --seed $(call sd,61,$(3)) -o $$(@D) --force
$(RES)/$(1)/$(2)/$(4)/seed-$(3)/bc.json: $(RUNS)/$(1)/$(2)/seed-$(3)/$(4)/bc/card.json
	@mkdir -p $$(@D)
	$(MPEDS) eval --env $(1) --policy $$(<D) --episodes $(EVAL_EPISODES) --seed $(call sd,1000003,$(3)) --json > $$@
$(RES)/$(1)/$(2)/$(4)/seed-$(3)/bc-sample.json: $(RUNS)/$(1)/$(2)/seed-$(3)/$(4)/bc/card.json
	@mkdir -p $$(@D)
	$(MPEDS) eval --env $(1) --policy $$(<D) --sample --episodes $(EVAL_EPISODES) --seed $(call sd,1000003,$(3)) --json > $$@
$(RES)/$(1)/$(2)/$(4)/seed-$(3)/vdn.json: $(RUNS)/$(1)/$(2)/seed-$(3)/$(4)/vdn/card.json
	@mkdir -p $$(@D)
	$(MPEDS) eval --env $(1) --policy $$(<D) --episodes $(EVAL_EPISODES) --seed $(call sd,1000003,$(3)) --json > $$@
endef

# ---- per env: the anchors of the normalised scores (report's aggregate) -------------

# The uniform-random policy and the shipped expert (greedy), on seed 0's test episodes.
define ANCHOR_RULES
$(RES)/$(1)/anchors/random.json: | $(MPEDS_BIN)
	@mkdir -p $$(@D)
	$(MPEDS) eval --env $(1) --policy random --episodes $(EVAL_EPISODES) --json > $$@
$(RES)/$(1)/anchors/expert.json: $(POL)/$(1)/expert/card.json | $(MPEDS_BIN)
	@mkdir -p $$(@D)
	$(MPEDS) eval --env $(1) --policy $(POL)/$(1)/expert --episodes $(EVAL_EPISODES) --json > $$@
endef

# tag-paper runs against the paper's learned prey, which mpeds cannot ship: say so
# plainly before any step starts (docs/environments.md: "tag-paper: tag against the paper's prey").
PREY_DIR := $(or $(MPEDS_PREY),datasets/external/tag-paper-prey)
ifneq ($(filter tag-paper,$(ENVS)),)
  ifeq ($(wildcard $(PREY_DIR)/model.safetensors),)
    $(error ENVS has tag-paper, but the paper's prey is not imported ($(PREY_DIR) is empty): download https://github.com/NataliaZhang/Jax-MARLHF/raw/main/model/tag/fixed_good_agent.msgpack and run `mpeds prey import fixed_good_agent.msgpack`)
  endif
  export MPEDS_PREY := $(abspath $(PREY_DIR))
endif

$(foreach e,$(ENVS),$(eval $(call ENV_RULES,$(e))))
$(foreach e,$(ENVS),$(eval $(call ANCHOR_RULES,$(e))))
$(foreach e,$(ENVS),$(foreach m,$(MIXES),$(foreach k,$(SEEDS),$(eval $(call SEED_RULES,$(e),$(m),$(k))))))
# Each pipeline's BC waits (order-only) for the results of the pipeline two places
# before it in the grid. Left alone, make -j trains every BC before it evaluates or
# fine-tunes any, so an interrupted run leaves nothing in results/; this way results/
# fills pipeline by pipeline while two steps still run side by side. Order only: no
# step's inputs or outputs change.
PIPELINES := $(foreach e,$(ENVS),$(foreach m,$(MIXES),$(foreach k,$(SEEDS),$(foreach r,$(RATIOS),$(e)/$(m)/$(k)/$(r)))))
pipeline_results = $(foreach a,bc bc-sample vdn,$(RES)/$(word 1,$(1))/$(word 2,$(1))/$(word 4,$(1))/seed-$(word 3,$(1))/$(a).json)
$(foreach p,$(join $(PIPELINES),$(addprefix @,$(wordlist 1,$(words $(PIPELINES)),- - $(PIPELINES)))),\
  $(eval AFTER_$(firstword $(subst @, ,$(p))) := $(if $(filter -,$(lastword $(subst @, ,$(p)))),,\
    $(call pipeline_results,$(subst /, ,$(lastword $(subst @, ,$(p))))))))
$(foreach e,$(ENVS),$(foreach m,$(MIXES),$(foreach k,$(SEEDS),$(foreach r,$(RATIOS),\
  $(eval $(call RATIO_RULES,$(e),$(m),$(k),$(r)))))))

EVALS := $(foreach e,$(ENVS),$(RES)/$(e)/anchors/random.json $(RES)/$(e)/anchors/expert.json \
  $(foreach m,$(MIXES),$(foreach k,$(SEEDS),$(RES)/$(e)/$(m)/seed-$(k)/rm.json $(foreach r,$(RATIOS),\
  $(foreach a,bc bc-sample vdn,$(RES)/$(e)/$(m)/$(r)/seed-$(k)/$(a).json)))))

all: $(EVALS)

report: $(EVALS)
	$(MPEDS) report $(RES) --note "Profile \`$(PROFILE)\`: $(EPISODES) episodes per dataset, 10 pairs per episode, steepness 5, $(RM_NOTE), $(BC_NOTE), fine-tune $(or $(subst --updates ,,$(FT_UPDATES)),10000) updates, eval $(EVAL_EPISODES) episodes, seeds $(SEEDS)."
	@echo "see $(RES)/tables.md"

# Summed wall and CPU seconds per verb, then per env (the word after --env, or the
# env directory of the first runs/<profile>/<env>/ path), of runs/<profile>/steps.tsv.
times:
	@test -f $(RUNS)/steps.tsv || { echo "no $(RUNS)/steps.tsv yet (run make $(PROFILE))"; exit 1; }
	@awk -F'\t' '{ nw = split($$6, w, " "); v = w[2]; if (v == "reward" || v == "bc" || v == "vdn") v = v " " w[3]; \
	  n[v]++; wall[v] += $$3; cpu[v] += $$4; W += $$3; C += $$4; \
	  e = "-"; for (i = 1; i <= nw; i++) { if (w[i] == "--env") { e = w[i + 1]; break } \
	    if (w[i] ~ /^runs\//) { split(w[i], p, "/"); e = p[3]; break } } \
	  en[e]++; ewall[e] += $$3; ecpu[e] += $$4; \
	  if (first == "" || $$1 < first) first = $$1; if ($$2 > last) last = $$2 } \
	  END { for (v in n) printf "%9.1f s wall %9.1f s cpu %5d steps  %s\n", wall[v], cpu[v], n[v], v | "sort -rn"; \
	  close("sort -rn"); printf "%9.1f s wall %9.1f s cpu %5d steps  all (first start to last end: %.1f s)\n", W, C, NR, last - first; \
	  print "by env:"; for (e in en) printf "%9.1f s wall %9.1f s cpu %5d steps  %s\n", ewall[e], ecpu[e], en[e], e | "sort -rn"; \
	  close("sort -rn") }' $(RUNS)/steps.tsv

clean-quick:
	rm -rf runs/quick results/quick
clean-paper:
	rm -rf runs/paper results/paper

# ---- make active: which pairs to label (uniform vs ensemble disagreement) -----------
#
# On a copy of the quick Diversified data of each env (runs/quick/<env>/diversified/data,
# built by the rules above), rounds of query → label (simulated: `label --queries
# --append`) → `reward train --ensemble 5`, until 500, 1000, 2000, 4000, 8000 pairs are
# labelled. The first round (500 pairs) is uniform and shared by both strategies; each
# later round asks as many new pairs as are labelled already, chosen by the previous
# round's ensemble (disagreement) or uniformly. Every round's model then scores its
# data → filter 0.6 → BC → eval. The reward models share seed 41, so every round of an
# env holds out the same episodes: their Spearman is measured on one episode set.
ACTIVE_ENVS ?= spread tag
ACTIVE_STRATEGIES := uniform disagreement
ACTIVE_ENSEMBLE := 5
ACTIVE_BC_EPOCHS := 20
ACTIVE_EVAL_EPISODES := 500
AR := runs/active
ARES := results/active
# The budgets and, for each later one, the budget before it (its round's parent).
ACTIVE_LATER := 1000 2000 4000 8000
PREV_1000 := 500
PREV_2000 := 1000
PREV_4000 := 2000
PREV_8000 := 4000
# Seeds per round: the query's candidate pool and the simulated labels.
QSEED_500 := 71
QSEED_1000 := 72
QSEED_2000 := 73
QSEED_4000 := 74
QSEED_8000 := 75
LSEED_500 := 81
LSEED_1000 := 82
LSEED_2000 := 83
LSEED_4000 := 84
LSEED_8000 := 85

active:
	$(BUILD)
	@$(MAKE) --no-print-directory PROFILE=quick active-report

# The directory of strategy $(2)'s round at budget $(3) in env $(1) (round one is shared).
active_dir = $(if $(filter 500,$(3)),$(AR)/$(1)/uniform/500,$(AR)/$(1)/$(2)/$(3))

# One round's model and what follows it: $(1) env, $(2) the round's directory,
# $(3) its results directory.
define ACTIVE_MODEL_RULES
$(2)/rm/card.json: $(2)/labelled
	$(MPEDS) reward train $(2)/data -o $$(@D) --ensemble $(ACTIVE_ENSEMBLE) --seed 41 --force
$(2)/scored: $(2)/rm/card.json
	$(MPEDS) score --reward-model $(2)/rm $(2)/data
	touch $$@
$(2)/0.6/data/manifest.json: $(2)/scored
	$(MPEDS) filter $(2)/data --ratio 0.6 -o $$(@D) --force
$(2)/0.6/bc/card.json: $(2)/0.6/data/manifest.json
	$(MPEDS) bc train $$(<D) -o $$(@D) --epochs $(ACTIVE_BC_EPOCHS) --seed 51 --force
$(3)/rm.json: $(2)/rm/card.json
	@mkdir -p $$(@D)
	cp $$< $$@
$(3)/bc.json: $(2)/0.6/bc/card.json
	@mkdir -p $$(@D)
	$(MPEDS) eval --env $(1) --policy $$(<D) --episodes $(ACTIVE_EVAL_EPISODES) --json > $$@
endef

# Round one: a copy of the quick data whose 38,400 simulated labels are replaced by 500
# uniform ones.
define ACTIVE_FIRST_RULES
$(AR)/$(1)/uniform/500/labelled: $(RUNS)/$(1)/diversified/labelled
	rm -rf $$(@D)/data
	@mkdir -p $$(@D)
	cp -r $(RUNS)/$(1)/diversified/data $$(@D)/data
	$(MPEDS) query $$(@D)/data --strategy uniform --n 500 --include-labelled \
	  --seed $(QSEED_500) -o $$(@D)/queries.parquet --force
	$(MPEDS) label $$(@D)/data --queries $$(@D)/queries.parquet --steepness 5 --normalize zscore \
	  --seed $(LSEED_500) --force
	touch $$@
$(eval $(call ACTIVE_MODEL_RULES,$(1),$(AR)/$(1)/uniform/500,$(ARES)/$(1)/uniform/500))
$(ARES)/$(1)/disagreement/500/%.json: $(ARES)/$(1)/uniform/500/%.json
	@mkdir -p $$(@D)
	cp $$< $$@
endef

# A later round $(3) of strategy $(2) in env $(1): the previous round's data (scored by
# its model), plus as many new pairs as it had, chosen with that model.
define ACTIVE_ROUND_RULES
$(AR)/$(1)/$(2)/$(3)/labelled: $(call active_dir,$(1),$(2),$(PREV_$(3)))/scored
	rm -rf $$(@D)/data
	@mkdir -p $$(@D)
	cp -r $(call active_dir,$(1),$(2),$(PREV_$(3)))/data $$(@D)/data
	$(MPEDS) query $$(@D)/data --reward-model $(call active_dir,$(1),$(2),$(PREV_$(3)))/rm --strategy $(2) \
	  --n $(PREV_$(3)) --seed $(QSEED_$(3)) -o $$(@D)/queries.parquet --force
	$(MPEDS) label $$(@D)/data --queries $$(@D)/queries.parquet --steepness 5 --normalize zscore \
	  --seed $(LSEED_$(3)) --append
	touch $$@
$(eval $(call ACTIVE_MODEL_RULES,$(1),$(AR)/$(1)/$(2)/$(3),$(ARES)/$(1)/$(2)/$(3)))
endef

$(foreach e,$(ACTIVE_ENVS),$(eval $(call ACTIVE_FIRST_RULES,$(e))))
$(foreach e,$(ACTIVE_ENVS),$(foreach s,$(ACTIVE_STRATEGIES),$(foreach b,$(ACTIVE_LATER),\
  $(eval $(call ACTIVE_ROUND_RULES,$(e),$(s),$(b))))))

ACTIVE_RESULTS := $(foreach e,$(ACTIVE_ENVS),$(foreach s,$(ACTIVE_STRATEGIES),\
  $(foreach b,500 $(ACTIVE_LATER),$(ARES)/$(e)/$(s)/$(b)/rm.json $(ARES)/$(e)/$(s)/$(b)/bc.json)))

active-report: $(ACTIVE_RESULTS)
	$(MPEDS) report --active $(ARES) --note "Quick-scale Diversified data ($(EPISODES) episodes per env), simulated labels at steepness 5, reward models: ensembles of $(ACTIVE_ENSEMBLE) (seed 41), BC ≤ $(ACTIVE_BC_EPOCHS) epochs on the best 60 %, eval $(ACTIVE_EVAL_EPISODES) episodes."
	@echo "see $(ARES)/active.md"

clean-active:
	rm -rf runs/active results/active
