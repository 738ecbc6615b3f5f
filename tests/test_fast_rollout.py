"""The planner's fast rollout (issue 15): the same function as the forward model it was folded
from, eager and compiled, and the same plans as the reference path."""

import logging

import numpy as np
import pytest
import torch

from ocmpc_models.forward_model import ForwardModel, ForwardModelConfig, ObjectStates
from ocmpc_models.interaction_network import InteractionNetwork
from ocmpc_planner import fast_rollout
from ocmpc_planner.fast_rollout import CompiledOrEager, FoldedDynamics, RolloutCost
from ocmpc_planner.mpc import MPCConfig, ObjectCentricMPC
from ocmpc_planner.table_plane import TablePlane

# one worker runs these: each compile after the first finds the kernels in inductor's on-disk cache
# (CI starts with none: three compiling side by side took 253 CPU-s, one after another 124)
pytestmark = pytest.mark.xdist_group("inductor_cache")
# Stated tolerance: float32 rounding of the rearranged sums, on coordinates of up to 128 px
LOCATION_TOL_PX, FEATURE_TOL, COST_REL_TOL = 1e-4, 1e-5, 1e-5


def _scenes(n: int, batch: int = 64, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    b = torch.rand(batch, n, 2, generator=g) * 128
    f = torch.randn(batch, n, 32, generator=g)
    mask = torch.rand(batch, n, generator=g) > 0.25
    b = torch.where(mask[..., None], b, torch.zeros_like(b))
    return b, f * mask[..., None], mask, torch.rand(batch, 2, 2, generator=g) * 128


@pytest.mark.parametrize("rounds", [0, 1, 2])
@pytest.mark.parametrize("n", [1, 2, 4])
def test_folded_dynamics_is_the_interaction_network(rounds, n):
    torch.manual_seed(rounds)
    net = InteractionNetwork(32, rounds=rounds).eval()
    with torch.no_grad():  # trained-like weights: larger than init, so rounding would show
        for p in net.parameters():
            p.mul_(1.5)
        b, f, mask, action = _scenes(n)
        b_ref, f_ref = net(b, f, mask, action)
        b_fast, f_fast = FoldedDynamics(net)(b, f, mask.float(), action)
    assert (b_fast - b_ref).abs().max() < LOCATION_TOL_PX
    assert (f_fast - f_ref).abs().max() < FEATURE_TOL * max(1.0, f_ref.abs().max().item())
    assert torch.equal(b_fast[~mask], b[~mask]), "absent objects must stay put"


def _reference_cost(model, state, goal, pushes_px, lam, horizon_cost):
    states = model.predict(state.expand(len(pushes_px)), pushes_px)
    if horizon_cost == "final":
        states = states[-1:]
    return sum(((s.b - goal.b) ** 2).sum((1, 2)) + lam * ((s.f - goal.f) ** 2).sum((1, 2))
               for s in states)


@pytest.mark.parametrize("horizon_cost", ["all_steps", "final"])
def test_rollout_cost_equals_the_forward_models_rollout(cell, horizon_cost):
    model = ForwardModel.load("models/forward_in").eval()
    plane = TablePlane(cell.camera)
    g = torch.Generator().manual_seed(1)
    state = ObjectStates(torch.rand(1, 3, 2, generator=g) * 128,
                         torch.randn(1, 3, 32, generator=g), torch.ones(1, 3, dtype=torch.bool))
    goal = ObjectStates(torch.rand(1, 3, 2, generator=g) * 128,
                        torch.randn(1, 3, 32, generator=g), state.mask)
    env = cell.config.envelope
    pushes_m = torch.stack([torch.rand(150, 5, 2, 2, generator=g)[..., 0] * (env.x_max - env.x_min)
                            + env.x_min,
                            torch.rand(150, 5, 2, 2, generator=g)[..., 1] * (env.y_max - env.y_min)
                            + env.y_min], -1)
    rollout = RolloutCost(model.dynamics, plane.homography(), 100.0, horizon_cost)
    # the homography is the camera's projection on the table plane
    px_cam = cell.camera.project(np.column_stack([pushes_m.reshape(-1, 2).numpy(),
                                                  np.zeros(pushes_m[..., 0].numel())]))
    px = rollout.to_pixels(pushes_m)
    assert np.abs(px.reshape(-1, 2).numpy() - px_cam).max() < 1e-3
    with torch.no_grad():
        fast = rollout(pushes_m, state.b, state.f, state.mask.float(), goal.b, goal.f)
        ref = _reference_cost(model, state, goal, px, 100.0, horizon_cost)
    assert ((fast - ref).abs() / ref.abs()).max() < COST_REL_TOL


@pytest.mark.slow
def test_compiled_rollout_matches_eager_for_each_model_and_batch_size():
    """One process, two models: each compiled rollout uses its own weights (not the first one's
    baked in), and a new batch size neither breaks it nor compiles again. SEVERAL_OBJECTS objects
    and the shipped model's shapes: the graph `warm_up` compiles for several objects, so the
    tests after this one find it in inductor's cache."""
    from torch._dynamo.utils import counters

    costs = {}
    for seed in (0, 1):
        torch.manual_seed(seed)
        model = ForwardModel(ForwardModelConfig()).eval()
        rollout = RolloutCost(model.dynamics, torch.eye(3), 100.0)
        compiled = CompiledOrEager(rollout, compile=True)
        for samples in (200, 37, 2):  # 2: the fewest rows a plan rolls out (`rolled_out`)
            g = torch.Generator().manual_seed(samples)
            n = fast_rollout.SEVERAL_OBJECTS
            args = (torch.rand(samples, 5, 2, 2, generator=g) * 128,
                    torch.rand(1, n, 2, generator=g) * 128, torch.randn(1, n, 32, generator=g),
                    torch.ones(1, n), torch.rand(1, n, 2, generator=g) * 128,
                    torch.randn(1, n, 32, generator=g))
            with torch.no_grad():
                got, want = compiled(*args), rollout(*args)
            assert ((got - want).abs() / want.abs()).max() < COST_REL_TOL, (seed, samples)
            costs[seed, samples] = want
            if samples == 200:
                graphs = counters["stats"]["unique_graphs"]
        assert counters["stats"]["unique_graphs"] == graphs, "a batch size compiled a new graph"
        assert compiled.is_compiled, "torch.compile fell back to eager on this machine"
    assert not torch.allclose(costs[0, 200], costs[1, 200])


def test_a_compiler_failure_falls_back_to_eager_with_one_warning(monkeypatch, caplog):
    def broken_compile(fn, **kwargs):
        def run(*args):
            raise RuntimeError("no C++ compiler found")
        return run

    monkeypatch.setattr(fast_rollout.torch, "compile", broken_compile)
    wrapped = CompiledOrEager(lambda x: 2 * x, compile=True)
    with caplog.at_level(logging.WARNING):
        assert wrapped(torch.ones(1)).item() == 2.0 and wrapped(torch.ones(1)).item() == 2.0
    assert not wrapped.is_compiled
    assert sum("no C++ compiler found" in r.getMessage() for r in caplog.records) == 1


def test_compiled_code_that_disagrees_with_eager_is_dropped_with_one_warning(monkeypatch,
                                                                             caplog):
    """Compiled code is checked against eager at each graph's first call (a compile cache read
    under another instruction set gave NaN costs): wrong code is dropped, eager answers."""
    def wrong_compile(fn, **kwargs):
        return lambda x: fn(x) + 1

    monkeypatch.setattr(fast_rollout.torch, "compile", wrong_compile)
    wrapped = CompiledOrEager(lambda x: 2 * x, compile=True)
    with caplog.at_level(logging.WARNING):
        assert wrapped(torch.ones(3)).tolist() == [2.0] * 3
        assert wrapped(torch.ones(3)).tolist() == [2.0] * 3 and wrapped.last_path == "eager"
    assert not wrapped.is_compiled
    assert sum("disagrees with eager" in r.getMessage() for r in caplog.records) == 1

    monkeypatch.setattr(fast_rollout.torch, "compile", lambda fn, **kwargs: fn)  # right code
    checked = CompiledOrEager(lambda x: 2 * x, compile=True)
    assert checked(torch.ones(3)).tolist() == [2.0] * 3 and checked.last_path == "compiled"


def test_fast_and_eager_paths_plan_the_same_pushes_and_encode_once_per_observation(cell):
    model = ForwardModel.load("models/forward_in")
    states = cell.reset(seed=2, n_objects=2)
    goal = cell.poses()
    goal[:, 0] += 0.08
    goal_px = cell.camera.project(np.column_stack([goal[:, :2], [o.height for o in cell.objects]]))
    rgb, centres = cell.render().rgb, np.array([s.pixel for s in states])
    plans = {}
    for rollout in ("fast", "eager"):
        mpc = ObjectCentricMPC(model, cell.camera, cell.config.envelope, None,
                               MPCConfig(rollout=rollout), seed=3)
        mpc.start(rgb, centres, cell.goal_image(goal), goal_px)
        encodes = []
        encode = mpc.model.encode
        mpc.model.encode = lambda *a: encodes.append(1) or encode(*a)
        try:
            plans[rollout] = [mpc.plan(), mpc.plan()]  # the same observation twice
            mpc.set_observation(rgb, centres + 0.5)  # a new estimate
            plans[rollout].append(mpc.plan())
        finally:
            del mpc.model.encode
        assert len(encodes) == 2, "the state is encoded once per observation"
    for (push_f, pred_f, rec_f), (push_e, pred_e, rec_e) in zip(plans["fast"], plans["eager"]):
        assert np.abs(push_f - push_e).max() < 1e-6  # metres
        assert np.abs(pred_f - pred_e).max() < LOCATION_TOL_PX
        assert abs(rec_f.cost - rec_e.cost) <= COST_REL_TOL * abs(rec_e.cost)


def test_rows_to_roll_out_are_the_unblocked_ones_and_never_fewer_than_two():
    from ocmpc_planner.table_plane import rolled_out

    def rows(blocked: list[bool]) -> list[int]:
        return rolled_out(torch.tensor(blocked)).tolist()

    assert rows([False, True, False, True]) == [0, 2]
    assert rows([True, True, False, True]) == [0, 2]  # padded with a blocked one
    assert rows([True, True, True]) == [0, 1]
    assert rows([False, False]) == [0, 1]
    assert rows([True]) == [0] and rows([False]) == [0]


@pytest.mark.parametrize("rollout", ["fast", "eager"])
def test_sequences_starting_on_an_object_cost_inf_and_are_not_rolled_out(cell, rollout):
    """The executor cannot lower the finger onto an object: such sequences do nothing, so they
    score inf without a rollout; every other one scores what rolling out the whole batch gives."""
    from ocmpc_core.image_tensor import rgb_to_tensor
    from ocmpc_planner.table_plane import occupancy, starts_on_objects

    model = ForwardModel.load("models/forward_in")
    rgb, centres, goal_rgb, goal_px = _scene_and_goal(cell, seed=6)
    mpc = ObjectCentricMPC(model, cell.camera, cell.config.envelope, None,
                           MPCConfig(rollout=rollout), seed=1)
    mpc.start(rgb, centres, goal_rgb, goal_px)
    batches = []
    # what scores a batch: (pushes, state...) on the fast path, (state, pushes) on the other
    owner, name, at = ((mpc.fast_cost, "eager", 0) if rollout == "fast"
                       else (mpc.model, "predict", 1))
    score = getattr(owner, name)
    setattr(owner, name, lambda *a: batches.append(len(a[at])) or score(*a))
    record = mpc.plan()[2]
    state = mpc.model.encode(rgb_to_tensor(rgb), torch.from_numpy(centres).float()[None],
                             torch.ones(1, len(centres), dtype=torch.bool))
    occupied = occupancy(rgb, mpc.config.segmentation, mpc.config.finger_clearance_px)
    mask = state.mask.float()
    assert len(batches) == len(record.history)
    for it, batch in zip(record.history, batches):
        pushes = torch.from_numpy(it["samples"]).float()
        blocked = starts_on_objects(occupied, mpc.pushes_to_pixels(pushes))
        assert 0 < blocked.sum() < len(blocked), "the test needs blocked and free samples"
        assert batch == max(2, int((~blocked).sum()))
        costs = torch.from_numpy(it["costs"]).float()
        assert torch.isinf(costs[blocked]).all()
        with torch.no_grad():
            whole = mpc.fast(pushes, state.b, state.f, mask, mpc.goal.b, mpc.goal.f)
        free = ~blocked
        assert ((costs[free] - whole[free]).abs() / whole[free]).max() < COST_REL_TOL


def test_the_compile_covers_one_object_only_where_a_goal_can_have_one():
    """A config that names object 1 (a keep-out object, a goal object) cannot plan a one-object
    goal (`start` refuses it), so its one-object graphs are not compiled (half the compile)."""
    from ocmpc_planner.mpc import objects_of

    several = fast_rollout.SEVERAL_OBJECTS
    assert objects_of(MPCConfig()) == (1, several)
    assert objects_of(MPCConfig(keep_out=(0,), goal_objects=(0,))) == (1, several)
    assert objects_of(MPCConfig(keep_out=(1,), goal_objects=(1,))) == (several,)
    assert objects_of(MPCConfig(goal_objects=(0, 2))) == (several,)


@pytest.mark.slow
@pytest.mark.parametrize("roles", [{}, {"keep_out": (1,), "goal_objects": (1,)}],
                         ids=["all_goals", "keep_out_and_a_tool"])
def test_compiling_before_serving_leaves_nothing_to_compile_in_the_first_plans(cell, roles):
    """The planner node compiles at start (compile_rollout); its first plan, and the first wider
    search, must not wait for the compiler (each new graph there is seconds on this CPU), with
    two objects or four — also with a keep-out object and a tool, whose plans pass the rollout
    more arguments (another graph)."""
    from torch._dynamo.utils import counters

    from ocmpc_planner.mpc import compile_rollout

    model = ForwardModel.load("models/forward_in")
    config = MPCConfig(compile=True, feature_weight=37.0, stall_steps=1, **roles)
    assert "compiled in" in compile_rollout(model, config)
    graphs = counters["stats"]["unique_graphs"]
    for n_objects in (2, 4):  # every count above one: one graph
        states = cell.reset(seed=4, n_objects=n_objects)
        goal = cell.poses()
        goal[:, 1] += 0.05
        goal_px = cell.camera.project(np.column_stack([goal[:, :2],
                                                       [o.height for o in cell.objects]]))
        mpc = ObjectCentricMPC(model, cell.camera, cell.config.envelope, None, config, seed=0)
        mpc.start(cell.render().rgb, np.array([s.pixel for s in states]), cell.goal_image(goal),
                  goal_px)
        for _ in range(3):  # the same observation: the second and third plans stall and widen
            mpc.plan()
        assert mpc.widened
        assert counters["stats"]["unique_graphs"] == graphs, \
            f"a plan with {n_objects} objects compiled a new graph"


def _scene_and_goal(cell, seed: int):
    states = cell.reset(seed=seed, n_objects=2)
    goal = cell.poses()
    goal[:, 0] -= 0.06
    goal_px = cell.camera.project(np.column_stack([goal[:, :2], [o.height for o in cell.objects]]))
    return cell.render().rgb, np.array([s.pixel for s in states]), cell.goal_image(goal), goal_px


@pytest.mark.slow
def test_a_background_compile_takes_over_when_ready_with_the_same_pushes(cell):
    """The planner node serves at once: plans run eager while the compiler works on its thread,
    compiled once it is done, and the pushes are those of an MPC that never compiles."""
    from ocmpc_planner.background_compile import BackgroundCompile
    from ocmpc_planner.mpc import searches_of

    model = ForwardModel.load("models/forward_in")
    config = MPCConfig(compile=True)
    release = __import__("threading").Event()

    def warm() -> bool:  # holds the compile back until the test has planned eager
        release.wait(60)
        return fast_rollout.warm_up(model.dynamics, model.config.feature_dim, searches_of(config),
                                    config.horizon_cost)

    gate = BackgroundCompile(warm)
    rgb, centres, goal_rgb, goal_px = _scene_and_goal(cell, seed=5)
    served = ObjectCentricMPC(model, cell.camera, cell.config.envelope, None, config, seed=1,
                              compile_gate=gate)
    plain = ObjectCentricMPC(model, cell.camera, cell.config.envelope, None,
                             MPCConfig(compile=False), seed=1)
    for mpc in (served, plain):
        mpc.start(rgb, centres, goal_rgb, goal_px)
    paths = []
    for k in range(4):
        if k == 2:  # the compile finishes between the second and third plan
            release.set()
            assert gate.wait(600) and gate.compiled, gate.describe()
        estimate = centres + 0.5 * k
        pushes = []
        for mpc in (served, plain):
            mpc.set_observation(rgb, estimate)
            pushes.append(mpc.plan()[0])
        paths.append(served.rollout_path)
        assert np.abs(pushes[0] - pushes[1]).max() < 1e-6, (k, paths)
    assert paths == ["eager", "eager", "compiled", "compiled"]
    assert plain.rollout_path == "eager"
    assert "compiled in the background" in gate.describe()


@pytest.mark.parametrize("outcome", ["raises", "unavailable"])
def test_a_failed_background_compile_leaves_eager_with_one_warning(outcome, caplog):
    from ocmpc_planner.background_compile import BackgroundCompile

    def warm() -> bool:
        if outcome == "raises":
            raise RuntimeError("no C++ compiler found")
        return False

    with caplog.at_level(logging.WARNING):
        gate = BackgroundCompile(warm)
        assert gate.wait(10)
    wrapped = CompiledOrEager(lambda x: 2 * x, compile=True, gate=gate)
    assert wrapped(torch.ones(1)).item() == 2.0 and wrapped.last_path == "eager"
    assert not gate.use_compiled and "planning stays eager" in gate.describe()
    warnings = [r for r in caplog.records if "no C++ compiler found" in r.getMessage()]
    assert len(warnings) == (1 if outcome == "raises" else 0)


@pytest.mark.slow
def test_compiling_in_a_process_that_has_rendered_does_not_crash():
    """CUDA builds of torch bring triton, whose LLVM crashed a process where Mesa's EGL had
    loaded its own (issue 24: a segfault at the first torch.compile after a render). In a fresh
    process: render a frame, compile, render again."""
    import subprocess
    import sys

    code = (
        "import numpy as np, torch\n"
        "from ocmpc_sim_bridge.push_cell import PushCell\n"
        "cell = PushCell(); cell.reset(seed=0, n_objects=1); first = cell.render().rgb\n"
        "f = torch.compile(lambda x: (2 * x).sin().sum(), dynamic=True)\n"
        "assert abs(f(torch.ones(3)).item() - 3 * np.sin(2.0)) < 1e-5\n"
        "assert np.array_equal(cell.render().rgb, first) and first.std() > 0\n"
        "print('ok')\n"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300)
    assert run.returncode == 0 and run.stdout.strip().endswith("ok"), run.stderr[-2000:]


@pytest.mark.parametrize("n", [1, 4])
def test_the_planners_encoder_gives_the_trained_encoders_features(n):
    """for_planning folds the BatchNorms into the convolutions (channels-last) and convolves a few
    crops without oneDNN (n=1: 2 crops) but not many (n=4: 8): features equal to 1e-5 either way,
    oneDNN switched back on after; the trained model keeps its BatchNorms and its training mode."""
    model = ForwardModel.load("models/forward_in").train()
    planning = model.for_planning()
    g = torch.Generator().manual_seed(n)
    images, b = torch.rand(2, 3, 128, 128, generator=g), torch.rand(2, n, 2, generator=g) * 100
    mask = torch.ones(2, n, dtype=torch.bool)
    with torch.no_grad(), torch.profiler.profile() as prof:
        got = planning.encode(images, b + 14, mask).f
    with torch.no_grad():
        want = model.eval().encode(images, b + 14, mask).f
    torch.testing.assert_close(got, want, rtol=0, atol=1e-5)
    kernels = {e.key for e in prof.key_averages()}
    assert ("aten::mkldnn_convolution" in kernels) == (n == 4), kernels
    assert torch.backends.mkldnn.enabled
    torch.backends.mkldnn.enabled = False  # a user's own choice: kept, whatever the batch
    try:
        with torch.no_grad():
            planning.encode(images, b + 14, mask)
        assert not torch.backends.mkldnn.enabled
    finally:
        torch.backends.mkldnn.enabled = True
    assert not any(isinstance(m, torch.nn.BatchNorm2d) for m in planning.encoder.modules())
    assert any(isinstance(m, torch.nn.BatchNorm2d) for m in model.encoder.modules())


@pytest.mark.slow
def test_a_process_stopped_while_compiling_exits_with_its_own_code(tmp_path):
    """Finalizing the interpreter under a running compile aborted the planner (SIGABRT) when a
    graph stopped it in its first minute; `exit_now_if_compiling` ends it with its code."""
    import os
    import subprocess
    import sys
    import time
    from pathlib import Path

    code = (
        "import sys, time\n"
        "from ocmpc_planner.background_compile import exit_now_if_compiling\n"
        "from ocmpc_models.forward_model import ForwardModel\n"
        "from ocmpc_planner.mpc import MPCConfig, compile_in_background\n"
        "model = ForwardModel.load('models/forward_in')\n"
        "from ocmpc_planner import background_compile\n"
        "gate = compile_in_background(model, MPCConfig(compile=True))\n"
        "end = time.monotonic() + 30\n"
        "while not background_compile._children and time.monotonic() < end:\n"
        "    time.sleep(0.05)\n"
        "print([p.pid for p in background_compile._children], flush=True)\n"
        "time.sleep(1)\n"
        "assert not gate.ready.is_set(), 'the compile finished: nothing tested'\n"
        "sys.exit(exit_now_if_compiling(3))\n"
    )
    env = dict(os.environ, TORCHINDUCTOR_CACHE_DIR=str(tmp_path))  # cold: still compiling
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, env=env)
    assert run.returncode == 3, run.stderr[-2000:]
    # its compile child (inductor's cache filled in a process of its own) went with it
    children = [int(p) for p in run.stdout.strip().strip("[]").split(",") if p.strip()]
    assert len(children) == 1, run.stdout
    time.sleep(0.5)  # SIGKILL delivered; the orphan is reaped by init
    assert not Path(f"/proc/{children[0]}").exists() or \
        "zombie" in Path(f"/proc/{children[0]}/status").read_text().lower(), children


def test_kernels_left_broken_by_a_killed_compile_are_removed_so_they_compile_again(tmp_path):
    """A compile killed while linking leaves an empty .so; inductor then fails to load it in every
    later process (measured: the planner stayed eager, "file too short"), so warm_up removes
    such files first; a kernel still being written (recent) and whole kernels are kept."""
    import os
    import time

    from ocmpc_planner.background_compile import discard_broken_kernels

    old = time.time() - 600
    broken, partial, whole, young = (tmp_path / d / "k.main.so" for d in "abcd")
    for path, data, mtime in ((broken, b"", old), (partial, b"\x7fE", old),
                              (whole, b"\x7fELF" + bytes(60), old), (young, b"", None)):
        path.parent.mkdir()
        path.write_bytes(data)
        if mtime is not None:
            os.utime(path, (mtime, mtime))
    assert sorted(discard_broken_kernels(root=tmp_path)) == sorted([broken, partial])
    assert whole.exists() and young.exists() and not broken.exists()
    # the cache it scans by default is inductor's own
    from pathlib import Path

    from torch._inductor.runtime.cache_dir_utils import cache_dir

    from ocmpc_planner.background_compile import inductor_cache_dir

    assert inductor_cache_dir() == Path(cache_dir())
