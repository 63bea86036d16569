# The paper's experiment (MARLHF, Tables 2–7) as a dependency graph of mpeds verbs.
#
#   make quick      reduced profile: 3,840 episodes per dataset, short training
#   make paper      the full protocol: 38,400 episodes per dataset, so with the same 10
#                   pairs per episode 10× the pairs
#   make quick ENVS=spread          one env only
#   make quick ENVS="speaker-listener spread-4"
#                                   the same experiment on envs the paper did not run
#                                   (sources in datasets/policies/<env>; spread-N runs
#                                   spread:N): their tables have no paper column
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
#   make active     which pairs to label: five query strategies and three teachers on
#                   the quick Diversified data of spread, reference and tag, over SEEDS
#                   → results/active/active.md (ACTIVE_* knobs: docs/active.md)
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

# The --env of env directory $(1): a path holds no colon, so spread:N lives in
# spread-N (ENVS=spread-4 runs spread:4, with its sources in datasets/policies/spread-4).
env_arg = $(patsubst spread-%,spread:%,$(1))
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
	$(MPEDS) generate --env $(call env_arg,$(1)) --policy $(POL)/$(1)/expert --epsilon 0.05 --source expert \
	  --episodes $(EPISODES) --seed 11 -o $$(@D) --force
$(RUNS)/$(1)/src/unilateral/manifest.json: $(POL)/$(1)/expert/card.json $(POL)/$(1)/rookie1/card.json | $(MPEDS_BIN)
	$(MPEDS) generate --env $(call env_arg,$(1)) --policy $(POL)/$(1)/expert --epsilon 0.05 --deviate 0=$(POL)/$(1)/rookie1 \
	  --episodes $(SOURCE_EPISODES) --seed 12 -o $$(@D) --force
$(RUNS)/$(1)/src/rookie/manifest.json: $(POL)/$(1)/rookie2/card.json | $(MPEDS_BIN)
	$(MPEDS) generate --env $(call env_arg,$(1)) --policy $(POL)/$(1)/rookie2 --epsilon 0.05 --source rookie \
	  --episodes $(SOURCE_EPISODES) --seed 13 -o $$(@D) --force
$(RUNS)/$(1)/src/trivial/manifest.json: $(POL)/$(1)/trivial/card.json | $(MPEDS_BIN)
	$(MPEDS) generate --env $(call env_arg,$(1)) --policy $(POL)/$(1)/trivial --epsilon 0.05 --source trivial \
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
	$(MPEDS) eval --env $(call env_arg,$(1)) --policy $$(<D) --episodes $(EVAL_EPISODES) --seed $(call sd,1000003,$(3)) --json > $$@
$(RES)/$(1)/$(2)/$(4)/seed-$(3)/bc-sample.json: $(RUNS)/$(1)/$(2)/seed-$(3)/$(4)/bc/card.json
	@mkdir -p $$(@D)
	$(MPEDS) eval --env $(call env_arg,$(1)) --policy $$(<D) --sample --episodes $(EVAL_EPISODES) --seed $(call sd,1000003,$(3)) --json > $$@
$(RES)/$(1)/$(2)/$(4)/seed-$(3)/vdn.json: $(RUNS)/$(1)/$(2)/seed-$(3)/$(4)/vdn/card.json
	@mkdir -p $$(@D)
	$(MPEDS) eval --env $(call env_arg,$(1)) --policy $$(<D) --episodes $(EVAL_EPISODES) --seed $(call sd,1000003,$(3)) --json > $$@
endef

# ---- per env: the anchors of the normalised scores (report's aggregate) -------------

# The uniform-random policy and the shipped expert (greedy), on seed 0's test episodes.
define ANCHOR_RULES
$(RES)/$(1)/anchors/random.json: | $(MPEDS_BIN)
	@mkdir -p $$(@D)
	$(MPEDS) eval --env $(call env_arg,$(1)) --policy random --episodes $(EVAL_EPISODES) --json > $$@
$(RES)/$(1)/anchors/expert.json: $(POL)/$(1)/expert/card.json | $(MPEDS_BIN)
	@mkdir -p $$(@D)
	$(MPEDS) eval --env $(call env_arg,$(1)) --policy $(POL)/$(1)/expert --episodes $(EVAL_EPISODES) --json > $$@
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
	  e = "-"; for (i = 1; i <= nw; i++) { if (w[i] == "--env") { e = w[i + 1]; sub(":", "-", e); break } \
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

# ---- make active: which pairs to label, over seeds and teachers --------------------
#
# On copies of the quick Diversified data of each env (runs/quick/<env>/diversified/data,
# built by the rules above if needed), per teacher and seed k of SEEDS: a first round of
# $(firstword $(ACTIVE_BUDGETS)) uniform labels (shared by every strategy of that teacher
# and seed), then rounds of query → `label --queries --append` → `reward train
# --ensemble $(ACTIVE_ENSEMBLE)` up to each budget of ACTIVE_BUDGETS, each round's pairs
# chosen with the previous round's ensemble by the strategy. Every round's model scores
# its data → precision.json (`inspect --precision 0.6`: the one step that reads true
# returns, for the report only) → filter 0.6 → BC (the quick budget) → eval. Seed k's
# reward models share seed 41 + 100·k, so all its rounds hold out the same episodes;
# BC and eval take make quick's seeds. Teachers: exact, mistake-<share> (`label
# --mistake`), equal-<margin> (`label --equal-margin`). Every step is a file target:
# a killed run continues where it stopped. Steps log to $(ACTIVE_RUNS)/steps.tsv (`make times
# RUNS=runs/active`). Choices and cost: docs/active.md.
ACTIVE_ENVS ?= spread reference tag
ACTIVE_BUDGETS ?= 500 1000 2000 4000 8000
ACTIVE_TEACHERS ?= exact mistake-0.1 equal-0.25
# The strategies each teacher runs (uniform is the baseline every teacher needs).
ACTIVE_STRATEGIES_exact ?= uniform disagreement entropy cut info-gain
ACTIVE_STRATEGIES_OTHERS ?= uniform cut info-gain
ACTIVE_ENSEMBLE ?= 5
ACTIVE_RATIO := 0.6
ACTIVE_RUNS ?= runs/active
ACTIVE_OUT ?= results/active
active_strategies = $(or $(ACTIVE_STRATEGIES_$(1)),$(ACTIVE_STRATEGIES_OTHERS))
ACTIVE_FIRST := $(firstword $(ACTIVE_BUDGETS))
ACTIVE_LATER := $(wordlist 2,$(words $(ACTIVE_BUDGETS)),$(ACTIVE_BUDGETS))
# PREV_<b>: the budget before b (its round's parent).
$(foreach p,$(join $(ACTIVE_LATER),$(addprefix :,$(wordlist 1,$(words $(ACTIVE_LATER)),$(ACTIVE_BUDGETS)))),\
  $(eval PREV_$(word 1,$(subst :, ,$(p))) := $(word 2,$(subst :, ,$(p)))))
# Seeds of round b of seed k: the query's candidate pool, the simulated labels.
qseed = $(shell echo $$((71 + 100 * $(2) + 1000 * $(1))))
lseed = $(shell echo $$((81 + 100 * $(2) + 1000 * $(1))))
teacher_flags = $(if $(filter mistake-%,$(1)),--mistake $(patsubst mistake-%,%,$(1)),$(if \
  $(filter equal-%,$(1)),--equal-margin $(patsubst equal-%,%,$(1))))
LABEL_ARGS := --steepness 5 --normalize zscore

active:
	$(BUILD)
	@mkdir -p $(ACTIVE_RUNS)
	@$(MAKE) --no-print-directory -j$(JOBS) --output-sync=target PROFILE=quick \
	  MPEDS_STEP_LOG=$(abspath $(ACTIVE_RUNS))/steps.tsv active-report

# The run directory of strategy $(3)'s round at budget $(4), env $(1), teacher $(2),
# seed $(5) (the first round is uniform's).
active_dir = $(ACTIVE_RUNS)/$(1)/$(2)/$(if $(filter $(ACTIVE_FIRST),$(4)),uniform,$(3))/$(4)/seed-$(5)

# One round's model and what follows it: $(1) env, $(2) the round's run directory,
# $(3) its results directory, $(4) seed k.
define ACTIVE_MODEL_RULES
$(2)/rm/card.json: $(2)/labelled
	$(MPEDS) reward train $(2)/data -o $$(@D) --ensemble $(ACTIVE_ENSEMBLE) $(RM_ARGS) --seed $(call sd,41,$(4)) --force
$(2)/scored: $(2)/rm/card.json
	$(MPEDS) score --reward-model $(2)/rm $(2)/data
	touch $$@
$(2)/$(ACTIVE_RATIO)/data/manifest.json: $(2)/scored
	$(MPEDS) filter $(2)/data --ratio $(ACTIVE_RATIO) -o $$(@D) --force
$(2)/$(ACTIVE_RATIO)/bc/card.json: $(2)/$(ACTIVE_RATIO)/data/manifest.json
	$(MPEDS) bc train $$(<D) -o $$(@D) $(BC_BUDGET) --seed $(call sd,51,$(4)) --force
$(3)/rm.json: $(2)/rm/card.json
	@mkdir -p $$(@D)
	cp $$< $$@
$(3)/precision.json: $(2)/scored
	@mkdir -p $$(@D)
	$(MPEDS) inspect $(2)/data --precision $(ACTIVE_RATIO) --json > $$@
$(3)/bc.json: $(2)/$(ACTIVE_RATIO)/bc/card.json
	@mkdir -p $$(@D)
	$(MPEDS) eval --env $(call env_arg,$(1)) --policy $$(<D) --episodes $(EVAL_EPISODES) --seed $(call sd,1000003,$(4)) --json > $$@
endef

# The first round of env $(1), teacher $(2), seed $(3): a copy of the quick data whose
# simulated labels are replaced by uniform ones from this teacher.
define ACTIVE_FIRST_RULES
$(call active_dir,$(1),$(2),uniform,$(ACTIVE_FIRST),$(3))/labelled: $(RUNS)/$(1)/diversified/labelled
	rm -rf $$(@D)/data
	@mkdir -p $$(@D)
	cp -r $(RUNS)/$(1)/diversified/data $$(@D)/data
	$(MPEDS) query $$(@D)/data --strategy uniform --n $(ACTIVE_FIRST) --include-labelled \
	  --seed $(call qseed,$(ACTIVE_FIRST),$(3)) -o $$(@D)/queries.parquet --force
	$(MPEDS) label $$(@D)/data --queries $$(@D)/queries.parquet $(LABEL_ARGS) $(call teacher_flags,$(2)) \
	  --seed $(call lseed,$(ACTIVE_FIRST),$(3)) --force
	touch $$@
$(eval $(call ACTIVE_MODEL_RULES,$(1),$(call active_dir,$(1),$(2),uniform,$(ACTIVE_FIRST),$(3)),$(ACTIVE_OUT)/$(1)/$(2)/uniform/$(ACTIVE_FIRST)/seed-$(3),$(3)))
endef

# The first round's results under another strategy $(4) (env $(1), teacher $(2), seed $(3)).
define ACTIVE_SHARED_RULES
$(ACTIVE_OUT)/$(1)/$(2)/$(4)/$(ACTIVE_FIRST)/seed-$(3)/%.json: $(ACTIVE_OUT)/$(1)/$(2)/uniform/$(ACTIVE_FIRST)/seed-$(3)/%.json
	@mkdir -p $$(@D)
	cp $$< $$@
endef

# Round $(4) of strategy $(3), env $(1), teacher $(2), seed $(5): the previous round's
# data (scored by its model) plus budget − previous new pairs, chosen with that model.
define ACTIVE_ROUND_RULES
$(ACTIVE_RUNS)/$(1)/$(2)/$(3)/$(4)/seed-$(5)/labelled: $(call active_dir,$(1),$(2),$(3),$(PREV_$(4)),$(5))/scored
	rm -rf $$(@D)/data
	@mkdir -p $$(@D)
	cp -r $(call active_dir,$(1),$(2),$(3),$(PREV_$(4)),$(5))/data $$(@D)/data
	$(MPEDS) query $$(@D)/data --reward-model $(call active_dir,$(1),$(2),$(3),$(PREV_$(4)),$(5))/rm \
	  --strategy $(3) --ratio $(ACTIVE_RATIO) --n $(shell echo $$(($(4) - $(PREV_$(4))))) \
	  --seed $(call qseed,$(4),$(5)) -o $$(@D)/queries.parquet --force
	$(MPEDS) label $$(@D)/data --queries $$(@D)/queries.parquet $(LABEL_ARGS) $(call teacher_flags,$(2)) \
	  --seed $(call lseed,$(4),$(5)) --append
	touch $$@
$(eval $(call ACTIVE_MODEL_RULES,$(1),$(ACTIVE_RUNS)/$(1)/$(2)/$(3)/$(4)/seed-$(5),$(ACTIVE_OUT)/$(1)/$(2)/$(3)/$(4)/seed-$(5),$(5)))
endef

# The anchors of the normalised BC return: make quick's commands, here.
define ACTIVE_ANCHOR_RULES
$(ACTIVE_OUT)/$(1)/anchors/random.json: | $(MPEDS_BIN)
	@mkdir -p $$(@D)
	$(MPEDS) eval --env $(call env_arg,$(1)) --policy random --episodes $(EVAL_EPISODES) --json > $$@
$(ACTIVE_OUT)/$(1)/anchors/expert.json: $(POL)/$(1)/expert/card.json | $(MPEDS_BIN)
	@mkdir -p $$(@D)
	$(MPEDS) eval --env $(call env_arg,$(1)) --policy $(POL)/$(1)/expert --episodes $(EVAL_EPISODES) --json > $$@
endef

ACTIVE_GRID := $(foreach e,$(ACTIVE_ENVS),$(foreach t,$(ACTIVE_TEACHERS),$(foreach k,$(SEEDS),$(e)/$(t)/$(k))))
$(foreach g,$(ACTIVE_GRID),$(eval $(call ACTIVE_FIRST_RULES,$(word 1,$(subst /, ,$(g))),$(word 2,$(subst /, ,$(g))),$(word 3,$(subst /, ,$(g))))))
$(foreach g,$(ACTIVE_GRID),$(foreach s,$(filter-out uniform,$(call active_strategies,$(word 2,$(subst /, ,$(g))))),\
  $(eval $(call ACTIVE_SHARED_RULES,$(word 1,$(subst /, ,$(g))),$(word 2,$(subst /, ,$(g))),$(word 3,$(subst /, ,$(g))),$(s)))))
$(foreach g,$(ACTIVE_GRID),$(foreach s,$(call active_strategies,$(word 2,$(subst /, ,$(g)))),$(foreach b,$(ACTIVE_LATER),\
  $(eval $(call ACTIVE_ROUND_RULES,$(word 1,$(subst /, ,$(g))),$(word 2,$(subst /, ,$(g))),$(s),$(b),$(word 3,$(subst /, ,$(g))))))))
$(foreach e,$(ACTIVE_ENVS),$(eval $(call ACTIVE_ANCHOR_RULES,$(e))))

# Seed by seed, so that an interrupted run has whole seeds of results.
ACTIVE_RESULTS := $(foreach k,$(SEEDS),$(foreach e,$(ACTIVE_ENVS),$(foreach t,$(ACTIVE_TEACHERS),\
  $(foreach s,$(call active_strategies,$(t)),$(foreach b,$(ACTIVE_BUDGETS),\
  $(foreach f,precision rm bc,$(ACTIVE_OUT)/$(e)/$(t)/$(s)/$(b)/seed-$(k)/$(f).json))))))
ACTIVE_ANCHORS := $(foreach e,$(ACTIVE_ENVS),$(ACTIVE_OUT)/$(e)/anchors/random.json $(ACTIVE_OUT)/$(e)/anchors/expert.json)

active-report: $(ACTIVE_RESULTS) $(ACTIVE_ANCHORS)
	$(MPEDS) report --active $(ACTIVE_OUT) --note "Quick-scale Diversified data ($(EPISODES) episodes per env), simulated labels at steepness 5, seeds $(SEEDS); reward models: ensembles of $(ACTIVE_ENSEMBLE) ($(RM_NOTE)); $(BC_NOTE) on the best 60 %; eval $(EVAL_EPISODES) episodes."
	@echo "see $(ACTIVE_OUT)/active.md"

clean-active:
	rm -rf $(ACTIVE_RUNS) $(ACTIVE_OUT)
