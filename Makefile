# ocmpc: every target bootstraps what it needs (.venv with pinned wheels, then colcon build).
SHELL := /bin/bash
.SHELLFLAGS := -eo pipefail -c
PYTHON ?= python3.11
PYTHON_EXE := $(shell scripts/find-python $(PYTHON) 2>/dev/null)
PYVER := $(shell $(PYTHON_EXE) -c 'import sys; print("%d.%d" % sys.version_info[:2])' 2>/dev/null)
# one venv and one colcon tree per Python (3.11: .venv, ros_ws/install; 3.12: .venv-py3.12,
# ros_ws/install-py3.12), so the builds sit side by side
SUFFIX := $(if $(filter 3.11,$(PYVER)),,-py$(PYVER))
VENV := .venv$(SUFFIX)
PY := $(VENV)/bin/python
INSTALL := ros_ws/install$(SUFFIX)
# torch: on Python 3.11 pip takes the CPU build (a wheel on this machine's disk); on other Pythons
# PyPI's build (CUDA-enabled, ~5 GB with its libraries, runs on CPUs too). TORCH_INDEX (e.g.
# https://download.pytorch.org/whl/cpu, where reachable) installs the pinned torch from that
# index first: the CPU build, ~10x smaller.
TORCH_INDEX ?=
TORCH_PIN := $(shell grep -m1 '^torch==' requirements.txt)
SOURCES := $(shell find src -type f \( -name '*.py' -o -name package.xml -o -name setup.cfg \) -not -path '*/__pycache__/*') $(wildcard src/*/models/*)
WS := source $(INSTALL)/setup.bash
export MUJOCO_GL := egl
export PYTHONDONTWRITEBYTECODE := 1

.PHONY: all help bootstrap build lint test test-fast demo soak train-recorded bench bench-report bench-flow bench-recorded bench-arm bench-camera bench-demo bench-cell bench-perception bench-cem bench-ik bench-ray bench-indirect bench-ceiling bench-models train train-paper clean
all: test

help:  ## this list: every target, one line each
	@awk -F':[^#]*## ' '/^[a-z][a-z0-9-]*:[^=]*## /{printf "  %-17s %s\n", $$1, $$2}' $(firstword $(MAKEFILE_LIST))

bootstrap: $(VENV)/.installed  ## the .venv with the pinned wheels
$(VENV)/.installed: requirements.txt constraints.txt
	@test -n "$(PYTHON_EXE)" || { echo "need $(PYTHON) (Python 3.11 or 3.12) on PATH or in pyenv" >&2; exit 1; }
	@test -x $(PY) || $(PYTHON_EXE) -m venv $(VENV)
	$(if $(TORCH_INDEX),$(PY) -m pip install --quiet --disable-pip-version-check "$(TORCH_PIN)" --index-url $(TORCH_INDEX))
	$(PY) -m pip install --quiet --disable-pip-version-check -r requirements.txt -c constraints.txt
	@touch $@

# Interface packages the environment lacks (tf2_msgs from the PyPI wheels; an apt install has it)
# are built from interfaces/ into the same install tree, with the venv as their CMake/ament prefix.
build: $(INSTALL)/.built  ## bootstrap + colcon build of the workspace (every target does it first)
$(INSTALL)/.built: $(VENV)/.installed $(SOURCES) $(wildcard interfaces/*/* interfaces/*/*/*)
	cd ros_ws && extra="$$(../scripts/interfaces-to-build ../$(PY) install$(SUFFIX))" && \
	  if [ -n "$$extra" ]; then prefix="$(abspath $(VENV))"; export PATH="$$prefix/bin:$$PATH" \
	    AMENT_PREFIX_PATH="$$prefix$${AMENT_PREFIX_PATH:+:$$AMENT_PREFIX_PATH}" \
	    CMAKE_PREFIX_PATH="$$prefix$${CMAKE_PREFIX_PATH:+:$$CMAKE_PREFIX_PATH}"; fi && \
	  ../$(VENV)/bin/colcon build --base-paths . $$extra --build-base build$(SUFFIX) \
	    --install-base install$(SUFFIX) --event-handlers console_stderr-
	@touch $@

lint: bootstrap  ## ruff over the repository
	$(VENV)/bin/ruff check .

# the whole suite, three tests at a time on two cores (graph tests wait on DDS and simulated
# pushes, each in a ROS domain of their own; four at a time ran slower); a module whose tests
# share one graph or Ray instance is an xdist_group: its tests run on one worker. The suite keeps
# more threads busy than there are cores, where OpenMP's idle threads spinning for work (torch's
# default) burn the cores the other tests need (a 2-thread training run: 25-31 CPU-s spinning
# beside two busy loops, 8 CPU-s passive): its threads sleep when idle instead
PYTEST := OMP_WAIT_POLICY=PASSIVE $(PY) -m pytest tests -n 3 --dist loadgroup
# --durations: the slowest tests in every run (CI's log too), where the five minutes go
test: build lint  ## lint + the whole suite, three tests at a time (what CI runs)
	$(WS) && $(PYTEST) --durations=15

# quick feedback on the pure cores: lint + every test that starts no ROS graph, trains no model
# and compiles nothing (markers `graph`, `slow`; tests/conftest.py)
test-fast: build lint  ## lint + the tests that start no graph and train or compile nothing (~30 s)
	$(WS) && $(PYTEST) -q -m "not graph and not slow"

demo: build  ## the simulated cell through the whole graph, one episode (out/demo)
	$(WS) && scripts/ros2run ocmpc_bringup demo --out out/demo

# The shipped models, end to end: collect -> train (IN, w/o IN, the baselines, correction, segmenter)
# -> evaluate -> cards. Its forward models are the small ones (`*_small`, 28,500 transitions);
# `make train-paper` makes the default `forward_in` / `forward_no_in` at the paper's scale.
# ~160 min on the 2-core CPU machine: collection ~1.5 min, the two forward models ~45 min in parallel,
# correction ~11 min, the Imp-Plan and Imp-Inv baselines ~50 min in parallel, the Flow and Flow-GT
# baselines ~50 min in parallel, segmenter ~1 min.
DATA := data/sim_l12
TEST_DATA := data/sim_l12_test
RUN := $(WS) && scripts/ros2run
train: export OCMPC_MAKE_TARGET = train
train: build  ## every shipped model from a fresh collection, with model cards (~3 h)
	$(RUN) ocmpc_sim_bridge collect --out $(DATA) --videos 1000 --steps 30 --objects 1,2 --seed 0
	$(RUN) ocmpc_sim_bridge collect --out $(TEST_DATA) --videos 100 --steps 30 --objects 1,2 --seed 1
	$(RUN) ocmpc_training train_forward --data $(DATA) --out models/forward_in_small --steps 6000 --threads 1 & pid=$$!; \
	$(RUN) ocmpc_training train_forward --data $(DATA) --out models/forward_no_in_small --rounds 0 --steps 6000 --threads 1; \
	wait $$pid
	$(RUN) ocmpc_training train_forward --model flow --data $(DATA) --out models/flow --steps 3000 --threads 1 & pid=$$!; \
	$(RUN) ocmpc_training train_forward --model flow_gt --data $(DATA) --out models/flow_gt --steps 3000 --threads 1; \
	wait $$pid
	$(RUN) ocmpc_evaluation eval_forward --data $(TEST_DATA) --model models/forward_in_small --no-in models/forward_no_in_small \
	  --flow models/flow --flow-gt models/flow_gt --json docs/eval_forward.json --figure docs/eval_forward.png \
	  --card models/forward_in_small.md --card models/forward_no_in_small.md --card models/flow.md --card models/flow_gt.md
	$(RUN) ocmpc_training train_correction --data $(DATA) --out models/correction --steps 3000 --threads 2
	$(RUN) ocmpc_evaluation eval_correction --data $(TEST_DATA) --model models/forward_in_small --correction models/correction \
	  --json docs/correction_ablation.json --card models/correction.md
	$(RUN) ocmpc_training train_forward --model implicit --data $(DATA) --out out/train/imp_plan_joint --steps 2500 --threads 2 & pid=$$!; \
	$(RUN) ocmpc_training train_forward --model implicit_inverse --data $(DATA) --out models/imp_inv --steps 2000 --threads 1; \
	wait $$pid
	$(RUN) ocmpc_training train_forward --model implicit --init out/train/imp_plan_joint --dynamics-only --data $(DATA) \
	  --out models/imp_plan --steps 4000 --batch 256 --threads 2
	$(RUN) ocmpc_sim_bridge make_segmentation_set --out data/segmentation_set --images 30
	$(RUN) ocmpc_training train_segmentation --images data/segmentation_set/images \
	  --masks data/segmentation_set/masks --out models/segmenter

# The default forward models at the paper's scale (issue 27, docs/interaction.md): 10,000 videos x
# 60 pushes (600,000 transitions, 5.8 GB of lzf shards, ~45 min here), 200 held-out videos, IN and
# w/o IN trained side by side with the same 14,000 steps (~2.4 h here, one thread each; images
# stream from the shards, ~4.3 GB resident each), evaluated beside the small models. Every step
# resumes: rerunning the target keeps complete shards and continues from the checkpoints.
PAPER_DATA := data/sim_paper
PAPER_TEST := data/sim_paper_test
PAPER_TRAIN = $(RUN) ocmpc_training train_forward --data $(PAPER_DATA) --steps 14000 --decay-from 0.6 --threads 1 --resume
train-paper: export OCMPC_MAKE_TARGET = train-paper
train-paper: build  ## the default forward models at the paper's scale (~3 h, resumes)
	$(RUN) ocmpc_sim_bridge collect --out $(PAPER_DATA) --videos 10000 --steps 60 --objects 1,2 --seed 100 --workers 2
	$(RUN) ocmpc_sim_bridge collect --out $(PAPER_TEST) --videos 200 --steps 60 --objects 1,2 --seed 101 --workers 2
	$(PAPER_TRAIN) --out models/forward_in --work out/train/paper_forward_in --rounds 1 & pid=$$!; \
	$(PAPER_TRAIN) --out models/forward_no_in --work out/train/paper_forward_no_in --rounds 0; \
	wait $$pid
	$(RUN) ocmpc_evaluation eval_forward --data $(PAPER_TEST) --model models/forward_in --no-in models/forward_no_in \
	  --also "ocmpc (IN) small=models/forward_in_small" --also "w/o IN small=models/forward_no_in_small" \
	  --json docs/eval_forward_paper.json --figure docs/eval_forward_paper.png --doc docs/eval_forward_paper.md \
	  --card models/forward_in.md --card models/forward_no_in.md

# Learning from recordings (docs/recording.md): random pushes through the graph on the simulated
# arm (Kinect V2 qhd with noise) recorded into shards, the shipped forward model fine-tuned on them,
# both evaluated on held-out recorded videos (~110 min here: recording runs in real time).
REC_TRAIN := data/graph_arm_train
REC_TEST := data/graph_arm_test
# chosen on the recorded folder's own validation videos (19, 39): 1-step RMSE 2.20 px before,
# 1.36 / 1.33 / 1.30 / 1.36 / 1.37 px after 100 ... 500 steps
FINETUNE := --steps 300 --lr 3e-4
train-recorded: export OCMPC_MAKE_TARGET = train-recorded
train-recorded: build  ## record pushes through the graph, fine-tune, evaluate (~2 h)
	$(RUN) ocmpc_bringup record_pushes --out $(REC_TRAIN) --videos 40 --pushes-per-video 10 --seed 100
	$(RUN) ocmpc_bringup record_pushes --out $(REC_TEST) --videos 10 --pushes-per-video 20 --seed 200
	$(RUN) ocmpc_training train_forward --init models/forward_in --data $(REC_TRAIN) \
	  --out models/forward_in_recorded $(FINETUNE) --threads 2
	$(RUN) ocmpc_evaluation eval_forward --data $(REC_TEST) --model models/forward_in --model-label "sim only" \
	  --also "fine-tuned=models/forward_in_recorded" --json docs/eval_forward_recorded.json \
	  --figure docs/eval_forward_recorded.png --doc docs/eval_forward_recorded.md --card models/forward_in_recorded.md
	$(MAKE) bench-recorded

# The closed loop with the fine-tuned weights beside the sim-only ones, same seeds, through the
# Kinect V2 qhd camera with sensor noise (the view the pushes were recorded in): two sections of
# docs/recording.md (~30 min here), then with the arm (~30 min).
QHD = --scenario $(BENCH_SCENARIOS) --method ocmpc --camera kinect2_qhd --noise kinect2 \
  --episodes $(BENCH_EPISODES) --seed $(BENCH_SEED) --no-progress
# then the same with the simulated Sawyer pushing (the pushes' source), ARM_EPISODES seeds
QHD_ARM = $(QHD) --robot sawyer --episodes $(ARM_EPISODES)  # the later --episodes counts
# $(call weights_pair,ARGS VARIABLE,RUN NAME,SECTION,TITLE): the benchmark with the sim-only and the
# fine-tuned weights, sections SECTION_sim_only / SECTION_fine_tuned of docs/recording.md
define weights_pair
	$(RUN) ocmpc_evaluation benchmark $($(1)) --json out/bench/$(2)_sim_only.json
	$(RUN) ocmpc_evaluation benchmark $($(1)) --forward-model models/forward_in_recorded \
	  --json out/bench/$(2)_fine_tuned.json
	$(RUN) ocmpc_evaluation results_report --json out/bench/$(2)_sim_only.json --doc docs/recording.md \
	  --section "$(3)_sim_only=$(4), sim-only weights (models/forward_in)"
	$(RUN) ocmpc_evaluation results_report --json out/bench/$(2)_fine_tuned.json --doc docs/recording.md \
	  --section "$(3)_fine_tuned=$(4), fine-tuned weights (models/forward_in_recorded)"
endef
bench-recorded: build  ## the fine-tuned models' benchmark rows (docs/recording.md)
	@mkdir -p out/bench
	$(call weights_pair,QHD,qhd,closed_loop,Closed loop)
	$(call weights_pair,QHD_ARM,qhd_arm,closed_loop_arm,The simulated Sawyer pushing)

# The closed-loop benchmark (docs/results.md): the harder scenarios (three/four objects, around) and
# the interaction probe on them (docs/interaction.md), seven more supplementary runs, then every
# scenario x method, whose run writes docs/results.md and its figures (~50 min here;
# BENCH_EPISODES=10 for a quick look).
BENCH_EPISODES ?= 100
BENCH_SEED ?= 1000
BENCH_SCENARIOS := one_object,two_objects,obstacle
# every method but the Flow baselines, whose CEM plans take ~10 s each on this CPU (bench-flow)
# ocmpc and its w/o-IN ablation with the forward models trained on 21x less data (issue 27)
SMALL_METHODS := ocmpc_small,no_interaction_small
BENCH_METHODS := ocmpc,analytic,analytic_oracle,no_interaction,no_correction,imp_plan,imp_inv,$(SMALL_METHODS)
HARDER_SCENARIOS := three_objects,four_objects,around
# the harder scenarios' run, shared by bench and bench-models (resumable: its episode log)
HARDER_BENCH = $(RUN) ocmpc_evaluation benchmark --scenario $(HARDER_SCENARIOS) \
  --method ocmpc,no_interaction,analytic,$(SMALL_METHODS) --steps 90 --episodes $(BENCH_EPISODES) \
  --seed $(BENCH_SEED) --json out/bench/harder.json --episode-log out/bench/harder.jsonl
BENCH_SUPPLEMENTS := \
  --supplement "Three and four objects, and around a blocker that must stay (the paper's harder subset); 90 pushes=out/bench/harder.json" \
  --supplement "Ablation: the paper's cost on the final predicted state only (ocmpc, --horizon-cost final)=out/bench/final_cost.json" \
  --supplement "The literal protocol: pushes up to 1.5 cm, goals 15 x 1.5 cm away (--push-length 0.015)=out/bench/literal_protocol.json" \
  --supplement "Goal orientations at random (--turn-goals), feature weight lambda = 100 (default)=out/bench/turned_goals.json" \
  --supplement "Goal orientations at random (--turn-goals), feature weight lambda = 0 (--feature-weight 0)=out/bench/turned_goals_lambda0.json" \
  --supplement "The tracker also snapping to segmentation detections (--associate; the main table does not)=out/bench/associate.json" \
  --supplement "Ablation: no wider CEM search when the estimate stalls (ocmpc, --stall-steps 0)=out/bench/stall0_model.json" \
  --supplement "Planning time with both cores to one episode, as the planner node has them (--workers 1 --threads 2)=out/bench/one_worker.json"
FLOW_TITLE := The Flow baselines (make bench-flow), the main table's scenarios and seeds
FLOW_SUPPLEMENT = $(if $(wildcard out/bench/flow.json),--supplement "$(FLOW_TITLE)=out/bench/flow.json")
bench: build  ## the closed-loop benchmark, every method (docs/results.md; ~50 min)
	@mkdir -p out/bench
	$(HARDER_BENCH)
	$(RUN) ocmpc_evaluation interaction_probe --episodes-json out/bench/harder.json --doc docs/interaction.md
	$(RUN) ocmpc_evaluation benchmark --scenario $(BENCH_SCENARIOS) --method ocmpc --horizon-cost final \
	  --episodes $(BENCH_EPISODES) --seed $(BENCH_SEED) --json out/bench/final_cost.json
	$(RUN) ocmpc_evaluation benchmark --scenario one_object,two_objects --method ocmpc,analytic,analytic_oracle \
	  --push-length 0.015 --episodes 20 --seed $(BENCH_SEED) --json out/bench/literal_protocol.json
	$(RUN) ocmpc_evaluation benchmark --scenario one_object,two_objects --method ocmpc --turn-goals \
	  --episodes 20 --seed $(BENCH_SEED) --json out/bench/turned_goals.json
	$(RUN) ocmpc_evaluation benchmark --scenario one_object,two_objects --method ocmpc --turn-goals --feature-weight 0 \
	  --episodes 20 --seed $(BENCH_SEED) --json out/bench/turned_goals_lambda0.json
	$(RUN) ocmpc_evaluation benchmark --scenario two_objects,obstacle --method ocmpc --associate \
	  --episodes 50 --seed $(BENCH_SEED) --json out/bench/associate.json
	$(RUN) ocmpc_evaluation benchmark --scenario $(BENCH_SCENARIOS) --method ocmpc --stall-steps 0 \
	  --episodes $(BENCH_EPISODES) --seed $(BENCH_SEED) --json out/bench/stall0_model.json
	$(RUN) ocmpc_evaluation benchmark --scenario two_objects --method ocmpc --workers 1 --threads 2 \
	  --episodes $(BENCH_EPISODES) --seed $(BENCH_SEED) --json out/bench/one_worker.json
	$(RUN) ocmpc_evaluation benchmark --scenario $(BENCH_SCENARIOS) --method $(BENCH_METHODS) --episodes $(BENCH_EPISODES) --seed $(BENCH_SEED) \
	  --json out/bench/results.json --episode-log out/bench/results.jsonl --figures docs \
	  $(BENCH_SUPPLEMENTS) $(FLOW_SUPPLEMENT)

# docs/results.md again from the runs' JSON files (after editing docs/results_notes.md; no episodes)
bench-report: build  ## docs/results.md again from the runs' JSON (no episodes)
	$(RUN) ocmpc_evaluation results_report --json out/bench/results.json --folder docs \
	  $(BENCH_SUPPLEMENTS) $(FLOW_SUPPLEMENT)

# The benchmark through the Kinect V2 qhd camera with sensor noise (docs/results_camera.md; ~9 min here).
bench-camera: build  ## the benchmark through the Kinect V2 qhd camera with noise (~9 min)
	@mkdir -p out/bench
	$(RUN) ocmpc_evaluation benchmark --scenario $(BENCH_SCENARIOS) --method ocmpc,analytic \
	  --camera kinect2_qhd --noise kinect2 --episodes $(BENCH_EPISODES) --seed $(BENCH_SEED) \
	  --json out/bench/kinect2_qhd_noise.json --no-progress
	$(RUN) ocmpc_evaluation results_report --json out/bench/kinect2_qhd_noise.json --doc docs/results_camera.md \
	  --section "kinect2_qhd_noise=Kinect V2 qhd with sensor noise: ocmpc and analytic, every scenario"

# The demo through the whole graph (5 processes over DDS): seeds 0-3 at qhd + noise, seed 0 at hd, sd
# and 640x480 (the bridge's finger, ~5 min here); then the simulated Sawyer behind push_executor at
# qhd seeds 0-2 and hd seed 11 (~15 min); one line per run into docs/results_camera.md.
bench-demo: build  ## the demo through the graph at several cameras, finger and arm (~20 min)
	$(RUN) ocmpc_evaluation graph_demos --doc docs/results_camera.md
	$(RUN) ocmpc_evaluation graph_demos --robot sawyer --seeds 0,1,2 --sizes kinect2_hd --size-seed 11 \
	  --doc docs/results_camera.md

# The main ocmpc row with the simulated Sawyer executing every push (IK, joint trajectory, physics)
# beside the floating finger on the same seeds (docs/results_arm.md; ~15 min here).
ARM_EPISODES ?= 30
# The Flow baselines on the main table's seeds: out/bench/flow.json. One CEM plan takes ~10 s on a
# thread of this 2-core CPU, so this is ~1.5 days here; on a GPU machine: make bench-flow
# FLOW_DEVICE=cuda FLOW_WORKERS=8. Every finished episode goes into docs/flow_episodes.jsonl
# (committed): a stopped run resumes where it was, in a later session or on another machine;
# BENCH_EPISODES=20 makes the table of the first 20 seeds of every cell from it. RAY=HEAD:6379
# runs the episodes as Ray tasks on that cluster (RAY=local: a local instance; docs/cluster.md).
FLOW_DEVICE ?= cpu
FLOW_WORKERS ?= 2
bench-flow: build  ## the Flow and Flow-GT baselines' rows (resumable; FLOW_DEVICE=cuda where there is one)
	@mkdir -p out/bench
	$(RUN) ocmpc_evaluation benchmark --scenario $(BENCH_SCENARIOS) --method flow,flow_gt \
	  --episodes $(BENCH_EPISODES) --seed $(BENCH_SEED) --device $(FLOW_DEVICE) --workers $(FLOW_WORKERS) \
	  $(if $(RAY),--ray $(RAY)) --episode-log docs/flow_episodes.jsonl --json out/bench/flow.json
	$(MAKE) bench-report

# Where interaction decides (issue 27; docs/interaction.md): `indirect` (only a model of
# interaction can move the keep-out object B: push A into it) for ocmpc, its w/o-IN ablation and
# the analytic baseline, then what the blocker suffered in `around` and `obstacle` (~35 min here).
INDIRECT_TITLE := indirect: B must move 10-15 cm and the finger may not touch it (keep-out)
MOVED_TITLE := What the blocker suffered: around and obstacle (moved m: mover / blocker)
bench-indirect: build  ## the indirect scenario and what blockers suffer (docs/interaction.md; ~35 min)
	@mkdir -p out/bench
	$(RUN) ocmpc_evaluation benchmark --scenario indirect --method ocmpc,no_interaction,$(SMALL_METHODS),analytic \
	  --episodes $(BENCH_EPISODES) --seed $(BENCH_SEED) --episode-log out/bench/indirect.jsonl \
	  --json out/bench/indirect.json --no-progress
	for doc in docs/interaction.md docs/results.md; do $(RUN) ocmpc_evaluation results_report \
	  --json out/bench/indirect.json --doc $$doc --section "indirect=$(INDIRECT_TITLE)"; done
	$(RUN) ocmpc_evaluation benchmark --scenario around,obstacle --method ocmpc,no_interaction,$(SMALL_METHODS) \
	  --steps 90 --episodes $(BENCH_EPISODES) --seed $(BENCH_SEED) --episode-log out/bench/moved.jsonl \
	  --json out/bench/moved.json --no-progress
	$(RUN) ocmpc_evaluation results_report --json out/bench/moved.json --doc docs/interaction.md \
	  --section "blocker_moved=$(MOVED_TITLE)"

# indirect with the simulator itself as the planner's model (a ceiling for any learned model under
# ocmpc's search; no stall widening), without and with the tool term, then with cut strokes too,
# dev seeds 500-519;
# sections of docs/interaction.md. ~40 min here (both cores).
bench-ceiling: build  ## the simulator as the model: the planner's ceiling (~40 min)
	$(RUN) ocmpc_evaluation sim_model_probe --episodes 20 --seed 500 --samples 200 --horizon 5 \
	  --tool-weight 0 --json out/bench/ceiling_tool0.json --doc docs/interaction.md
	$(RUN) ocmpc_evaluation sim_model_probe --episodes 20 --seed 500 --samples 200 --horizon 5 \
	  --tool-weight 0.3 --json out/bench/ceiling_tool0.3.json --doc docs/interaction.md
	$(RUN) ocmpc_evaluation sim_model_probe --episodes 20 --seed 500 --samples 200 --horizon 5 \
	  --tool-weight 0.3 --cut --json out/bench/ceiling_tool0.3_cut.json --doc docs/interaction.md

# The main table's and the harder scenarios with the paper-scale forward models beside the small
# ones (issue 27), as sections of docs/results.md (kept when make bench rewrites it); resumable
# (episode logs). ~70 min here.
MODEL_METHODS := ocmpc,no_interaction,$(SMALL_METHODS),analytic
bench-models: build  ## the paper-scale models beside the small ones (~70 min, resumable)
	@mkdir -p out/bench
	$(HARDER_BENCH) --no-progress
	$(RUN) ocmpc_evaluation results_report --json out/bench/harder.json --doc docs/results.md \
	  --section "models_harder=Three and four objects, around: the paper-scale models beside the small ones (90 pushes)"
	$(RUN) ocmpc_evaluation benchmark --scenario $(BENCH_SCENARIOS) --method $(MODEL_METHODS) \
	  --episodes $(BENCH_EPISODES) --seed $(BENCH_SEED) --json out/bench/models_main.json \
	  --episode-log out/bench/models_main.jsonl --no-progress
	$(RUN) ocmpc_evaluation results_report --json out/bench/models_main.json --doc docs/results.md \
	  --section "models_main=The main table's scenarios: the paper-scale models beside the small ones (60 pushes)"

bench-arm: build  ## the main row with the simulated Sawyer executing every push
	@mkdir -p out/bench
	$(RUN) ocmpc_evaluation benchmark --scenario $(BENCH_SCENARIOS) --method ocmpc --robot finger \
	  --episodes $(ARM_EPISODES) --seed $(BENCH_SEED) --json out/bench/arm_finger.json --no-progress
	$(RUN) ocmpc_evaluation benchmark --scenario $(BENCH_SCENARIOS) --method ocmpc --robot sawyer \
	  --episodes $(ARM_EPISODES) --seed $(BENCH_SEED) --json out/bench/arm_sawyer.json --no-progress
	$(RUN) ocmpc_evaluation results_report --json out/bench/arm_finger.json --doc docs/results_arm.md \
	  --section "finger=The floating finger (the main table's executor), same seeds"
	$(RUN) ocmpc_evaluation results_report --json out/bench/arm_sawyer.json --doc docs/results_arm.md \
	  --section "sawyer=The simulated Sawyer executing every push"

bench-cell: build  ## rendering and physics speed of the simulated cell (docs/speed.md)
	$(WS) && scripts/ros2run ocmpc_evaluation bench_cell --doc docs/speed.md

bench-perception: build  ## segmentation and tracking speed (docs/speed.md)
	$(WS) && scripts/ros2run ocmpc_evaluation bench_perception --doc docs/speed.md

bench-ik: build  ## inverse kinematics speed (docs/speed.md)
	$(WS) && scripts/ros2run ocmpc_evaluation bench_ik --doc docs/speed.md

bench-cem: build  ## planning speed: eager and compiled CEM (docs/speed.md)
	$(WS) && scripts/ros2run ocmpc_evaluation bench_cem --doc docs/speed.md

# the simulated cell left alone (docs/soak.md): episodes and recording with the arm, a fault every
# 2 min, respawned nodes; SOAK_MINUTES=120 for hours. Report: out/soak/soak.json, soak.png
SOAK_MINUTES ?= 5
soak: build  ## the cell left alone with faults, SOAK_MINUTES (default 5) minutes (docs/soak.md)
	$(WS) && scripts/ros2run ocmpc_evaluation soak --minutes $(SOAK_MINUTES) --out out/soak

# benchmark episodes as Ray tasks against local worker processes (docs/cluster.md; RAY=HOST:PORT
# measures a running cluster instead of a new local instance)
bench-ray: build  ## benchmark episodes as Ray tasks (docs/cluster.md)
	$(WS) && scripts/ros2run ocmpc_evaluation bench_ray $(if $(RAY),--address $(RAY)) --doc docs/cluster.md

clean:  ## remove build trees and out/
	rm -rf ros_ws/build ros_ws/install ros_ws/build-py* ros_ws/install-py* ros_ws/log out
