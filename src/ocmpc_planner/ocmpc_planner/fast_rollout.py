"""The CEM's inner loop, fast: S push sequences rolled out through the forward model's dynamics
and scored against the goal, in one call that can be compiled.

The same function as `ForwardModel.predict` followed by the MPC's goal cost (equal within float
rounding, tested), computed from the Interaction Network's weights rearranged once per model:
- a Linear after a Linear with no ReLU between is one Linear (the action embedding's output into
  the robot edge, the robot edge's output into the node init, the edge's output into the node
  update);
- the object edge's first layer is split per object, W [h_i, h_j, (b_j - b_i)/s] + c = P_i + Q_j,
  so only relu(P_i + Q_j) is computed per pair, and its second (linear) layer is applied after
  the sum over j: FLOPs grow linearly in the number of objects N, not as N^2;
- pushes are projected from the table (metres) to pixels by the table plane's homography, in torch.
The profile that motivated it: the IN was 75-85 % of a plan (issue 15).

`compile=True` runs it through `torch.compile` with dynamic batch sizes (the CEM uses 200 or 400
samples, the loop baseline 1); where the compiler cannot run (no C++ toolchain, unsupported
backend) it falls back to eager with one warning. With a `background_compile.BackgroundCompile`
gate it runs eager until the compile on that thread is ready, so a planner serves at once.
"""

from __future__ import annotations

import logging

import torch
from torch import nn
from torch.nn import functional as F

from ocmpc_models.interaction_network import InteractionNetwork

from .background_compile import BackgroundCompile, discard_broken_kernels
from .table_plane import table_to_pixels

_log = logging.getLogger(__name__)


def _linears(seq: nn.Sequential, what: str) -> tuple[nn.Linear, nn.Linear]:
    """The two Linears of an `mlp([a, hidden, b])` (Linear, ReLU, Linear)."""
    if len(seq) != 3 or not isinstance(seq[0], nn.Linear) or not isinstance(seq[2], nn.Linear):
        raise ValueError(f"{what}: expected Linear-ReLU-Linear, got {seq}")
    return seq[0], seq[2]


def _narrow_mm(x: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
    """`x @ w` for a handful of input features (2-4: pixel coordinates) as a sum of broadcast
    products, which the compiler fuses into the neighbouring elementwise kernel instead of
    running a memory-bound GEMM."""
    out = x[..., 0:1] * w[0]
    for k in range(1, w.shape[0]):
        out = out + x[..., k : k + 1] * w[k]
    return out


class FoldedDynamics(nn.Module):
    """`InteractionNetwork.forward` with the algebra rearranged (module docstring); weights are
    copied, so later training of the source network does not reach it (fold again)."""

    def __init__(self, net: InteractionNetwork) -> None:
        super().__init__()
        with torch.no_grad():
            self._fold(net)

    def _fold(self, net: InteractionNetwork) -> None:
        s, half = float(net.scale), float(net.half)
        self.scale, self.rounds = s, net.rounds
        ae1, ae2 = _linears(net.action_embedding, "action_embedding")
        re1, re2 = _linears(net.robot_edge, "robot_edge")
        ni1, ni2 = _linears(net.node_init, "node_init")
        o1, o2 = _linears(net.output, "output")
        hid, D = re2.out_features, re1.in_features - ae2.out_features - 4
        A = ae2.out_features
        W = re1.weight
        w_f, w_emb = W[:, :D], W[:, D : D + A]
        w_rs, w_re = W[:, D + A : D + A + 2], W[:, D + A + 2 :]
        # per sample: x = [start, end] px -> the action embedding's hidden pre-activation (the
        # embedding's input is linear in x) and the robot edge's start/end part
        g = ae1.weight
        g_start = g[:, 0:2] / half - g[:, 4:6] / s
        g_end = g[:, 2:4] / half + g[:, 4:6] / s
        self.register_buffer("x_to_action", torch.cat([g_start, g_end], 1).T.contiguous())
        self.register_buffer("action_bias", ae1.bias - g[:, 0:2].sum(1) - g[:, 2:4].sum(1))
        self.register_buffer("x_to_robot", (torch.cat([w_rs, w_re], 1) / s).T.contiguous())
        self.register_buffer("action_to_robot", (w_emb @ ae2.weight).T.contiguous())
        self.register_buffer("robot_bias", re1.bias + w_emb @ ae2.bias)
        # per object: f -> [robot edge part, node init part]; b -> robot edge part
        w_nf, w_nr = ni1.weight[:, :D], ni1.weight[:, D:]
        self.register_buffer("f_to_hidden", torch.cat([w_f, w_nf], 0).T.contiguous())
        self.register_buffer("b_to_robot", (-(w_rs + w_re) / s).T.contiguous())
        self.register_buffer("robot_to_node", (w_nr @ re2.weight).T.contiguous())
        self.register_buffer("node_bias", ni1.bias + w_nr @ re2.bias)
        self.hidden = hid
        # h = node_init's output is only ever used through Linears (the edges' P and Q, the
        # update's h part, the output's first layer), so those are composed with it; the output's
        # first layer is composed with the last update's second layer the same way
        eye = torch.eye(hid, dtype=W.dtype)
        self.register_buffer("node_to_out", (o1.weight @ ni2.weight).T.contiguous())
        self.register_buffer("node_out_bias", o1.weight @ ni2.bias + o1.bias)
        self.edges = nn.ModuleList()
        for k, (edge, update) in enumerate(zip(net.object_edge, net.node_update)):
            e1, e2 = _linears(edge, f"object_edge[{k}]")
            u1, u2 = _linears(update, f"node_update[{k}]")
            last = k == net.rounds - 1
            w_i, w_j = e1.weight[:, :hid], e1.weight[:, hid : 2 * hid]
            w_b = e1.weight[:, 2 * hid :]
            w_uh, w_um = u1.weight[:, :hid], u1.weight[:, hid:]
            # the source (node_init's hidden in round 0, h after) -> [P, Q, update's h part, the
            # output's first layer (last round) or h itself (to carry to the next round)]
            rows = torch.cat([w_i, w_j, w_uh, o1.weight if last else eye], 0)
            bias = torch.cat([e1.bias, torch.zeros_like(e1.bias), u1.bias,
                              o1.bias if last else torch.zeros_like(e1.bias)])
            if k == 0:
                rows, bias = rows @ ni2.weight, rows @ ni2.bias + bias
            r = nn.Module()
            r.register_buffer("source_to_pqu", rows.T.contiguous())
            r.register_buffer("pqu_bias", bias)
            r.register_buffer("b_to_q", (w_b / s).T.contiguous())
            r.register_buffer("sum_to_update", (w_um @ e2.weight).T.contiguous())
            r.register_buffer("count_to_update", w_um @ e2.bias)
            # after the update's ReLU: its second layer, composed with the output's first if last
            lin2 = (o1.weight @ u2.weight, o1.weight @ u2.bias) if last else (u2.weight, u2.bias)
            r.register_buffer("update_to_next", lin2[0].T.contiguous())
            r.register_buffer("update_bias", lin2[1])
            self.edges.append(r)
        self.out2 = nn.Linear(hid, o2.out_features)
        self.out2.load_state_dict(o2.state_dict())

    def forward(
        self, b: torch.Tensor, f: torch.Tensor, m: torch.Tensor, action: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """b (B, N, 2) px, f (B, N, D), m (B, N) float mask, action (B, 2, 2) px -> (b', f')."""
        N, hid = b.shape[1], self.hidden
        x = action.reshape(-1, 4)
        a = F.relu(_narrow_mm(x, self.x_to_action) + self.action_bias)
        per_sample = a @ self.action_to_robot + _narrow_mm(x, self.x_to_robot) + self.robot_bias
        fh = f @ self.f_to_hidden
        r = F.relu(per_sample[:, None] + fh[..., :hid] + _narrow_mm(b, self.b_to_robot))
        x = F.relu(fh[..., hid:] + r @ self.robot_to_node + self.node_bias)
        if N == 1 or not self.edges:  # no messages: node_init -> output
            pre_out = x @ self.node_to_out + self.node_out_bias
        else:
            others = 1 - torch.eye(N, dtype=m.dtype, device=m.device)
            pair = m[:, :, None] * m[:, None, :] * others
            count = pair.sum(2, keepdim=True)
            for r_ in self.edges:
                pqu = x @ r_.source_to_pqu + r_.pqu_bias
                bq = _narrow_mm(b, r_.b_to_q)
                p = pqu[..., :hid] - bq
                q = pqu[..., hid : 2 * hid] + bq
                e = (F.relu(p[:, :, None] + q[:, None, :]) * pair[..., None]).sum(2)
                u = pqu[..., 2 * hid : 3 * hid] + e @ r_.sum_to_update + count * r_.count_to_update
                # the next round's h, or after the last round the output's first pre-activation
                x = pqu[..., 3 * hid :] + F.relu(u) @ r_.update_to_next + r_.update_bias
            pre_out = x
        out = self.out2(F.relu(pre_out)) * m[..., None]
        return b + self.scale * out[..., :2], f + out[..., 2:]


class RolloutCost(nn.Module):
    """(S, H, 2, 2) pushes in metres -> (S,) goal cost of their rollout from one state: the
    paper's cost sum_i |b_i - g_i|^2 + lambda |f_i - g_i^f|^2, on the last state (`final`) or
    summed over the horizon (`all_steps`)."""

    def __init__(
        self,
        net: InteractionNetwork,
        homography_t: torch.Tensor,
        feature_weight: float,
        horizon_cost: str = "all_steps",
        trace_centres: bool = False,
    ) -> None:
        """`trace_centres`: also return the predicted centres before each push (S, H, N, 2),
        for constraints on where pushes go (keep-out objects)."""
        super().__init__()
        if horizon_cost not in ("final", "all_steps"):
            raise ValueError(f"horizon_cost must be 'final' or 'all_steps', got {horizon_cost!r}")
        self.trace_centres = trace_centres
        self.dynamics = FoldedDynamics(net)
        self.register_buffer("homography_t", homography_t.float())
        # a tensor, not a float: the compiler would bake a float in and recompile for each lambda
        self.register_buffer("lam", torch.tensor(float(feature_weight)))
        self.all_steps = horizon_cost == "all_steps"

    def to_pixels(self, pushes_m: torch.Tensor) -> torch.Tensor:
        """(..., 2) table points in metres -> pixels through the plane's homography."""
        return table_to_pixels(pushes_m, self.homography_t)

    def forward(
        self,
        pushes_m: torch.Tensor,
        b: torch.Tensor,
        f: torch.Tensor,
        m: torch.Tensor,
        goal_b: torch.Tensor,
        goal_f: torch.Tensor,
        goal_weight: torch.Tensor | None = None,
        tool_weight: torch.Tensor | None = None,
        radius: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """b, f, m: the current state (1, N, ...) ; goal_b, goal_f (1, N, ...); goal_weight
        (1, N): how much each object's goal counts (None: all 1; 0: a tool object);
        tool_weight, radius (1, N): the weight of each tool's `behind_cost` and every object's
        extent (px), with goal_weight."""
        S, H = pushes_m.shape[0], pushes_m.shape[1]
        px = self.to_pixels(pushes_m)
        b, f, m = b.expand(S, -1, -1), f.expand(S, -1, -1), m.expand(S, -1)
        cost = torch.zeros(S, dtype=b.dtype, device=b.device)
        trace = []
        for t in range(H):
            if self.trace_centres:
                trace.append(b)
            b, f = self.dynamics(b, f, m, px[:, t])
            if (self.all_steps or t == H - 1) and goal_weight is None:
                cost = cost + ((b - goal_b) ** 2).sum((1, 2))
                cost = cost + self.lam * ((f - goal_f) ** 2).sum((1, 2))
            elif self.all_steps or t == H - 1:
                per_object = ((b - goal_b) ** 2).sum(2) + self.lam * ((f - goal_f) ** 2).sum(2)
                cost = cost + (goal_weight * per_object).sum(1)
                if tool_weight is not None:
                    cost = cost + behind_cost(b, goal_b, goal_weight, tool_weight, radius)
        if self.trace_centres:
            return cost, torch.stack(trace, 1)
        return cost


def behind_cost(b: torch.Tensor, goal_b: torch.Tensor, goal_weight: torch.Tensor,
                tool_weight: torch.Tensor, radius: torch.Tensor) -> torch.Tensor:
    """(S,) how far the tools are from pushing the goal objects: for each goal object g and tool
    t, the squared distance (px^2) of t to the pose from which it would push g straight to g's
    goal (touching g on its far side from the goal), weighted goal_weight[g] * tool_weight[t].

    Where only a tool can move a goal object (`indirect`: the finger may not touch it), the goal
    cost stays flat until a sampled sequence is predicted to shove it; this term is not flat
    before that (the simulator as the model: docs/interaction.md). b, goal_b (S or 1, N, 2);
    the weights and radius (1, N)."""
    to_goal = goal_b - b
    u = to_goal / torch.linalg.norm(to_goal, dim=2, keepdim=True).clamp(min=1e-6)
    reach = (radius[:, :, None] + radius[:, None, :])[..., None]  # (1, G, T, 1)
    pose = b[:, :, None] - reach * u[:, :, None]  # (S, G, T, 2): where t pushes g from
    gap = ((b[:, None] - pose) ** 2).sum(3)  # (S, G, T)
    return (goal_weight[:, :, None] * tool_weight[:, None, :] * gap).sum((1, 2))


def inductor_options(fn) -> dict:
    """The compiler's options for `fn`: on the CPU, inductor's wrapper (the code that calls the
    ~35 kernels of a rollout) in C++ rather than Python, 7-10 % off a two-object rollout here at
    no cost in compile time (docs/speed.md). One owner: `warm_up`'s compile and the planner's
    must match, or the planner's first compiled call would compile again."""
    tensors = [*fn.buffers(), *fn.parameters()] if isinstance(fn, nn.Module) else []
    return {"cpp_wrapper": True} if tensors and tensors[0].device.type == "cpu" else {}


class CompiledOrEager:
    """`fn` through `torch.compile(dynamic=True)` when asked and possible, else `fn` itself; a
    compiler failure, or compiled code whose first output for a graph differs from `fn`'s, is
    logged once and the eager function is used from then on (the same results, slower). With a
    `gate` (BackgroundCompile), the compiled function is called only once the gate's compile has
    succeeded, so no call waits for the compiler.
    `last_path` says which one ran the last call: "compiled" or "eager"."""

    def __init__(self, fn, compile: bool, gate: BackgroundCompile | None = None) -> None:
        self.eager, self.compiled, self.gate = fn, None, gate
        self.last_path = "eager"
        self._checked: set[tuple] = set()  # the graphs whose first call matched eager
        self._wanted = compile
        if compile and gate is None:
            self._wrap()
        # with a gate, torch.compile is called once the gate's compile succeeded: importing the
        # compiler stack alone takes seconds, which the first (eager) plan must not wait for

    def _wrap(self) -> None:
        self._wanted = False
        try:
            self.compiled = torch.compile(self.eager, dynamic=True,
                                          options=inductor_options(self.eager))
        except Exception as exc:  # noqa: BLE001 - any compiler trouble means: run eager
            _log.warning("torch.compile unavailable (%s); planning runs eager", exc)

    @property
    def is_compiled(self) -> bool:
        return self.compiled is not None or (self._wanted and self.gate is not None)

    def __call__(self, *args):
        if self._wanted and self.gate is not None and self.gate.use_compiled:
            self._wrap()
        if self.compiled is not None and (self.gate is None or self.gate.use_compiled):
            try:
                out = self.compiled(*args)
            except Exception as exc:  # noqa: BLE001
                _log.warning(
                    "torch.compile failed (%s: %s); planning runs eager", type(exc).__name__, exc
                )
                self.compiled = None
            else:
                if self._agrees_with_eager(args, out):
                    self.last_path = "compiled"
                    return out
        self.last_path = "eager"
        return self.eager(*args)

    def _agrees_with_eager(self, args: tuple, out) -> bool:
        """At the first call of each graph (inputs of a new 0/1-size pattern, what the compiler
        specialises on), the compiled output is compared with the eager one; if they differ the
        compiled code is dropped with one warning. Seen: a compile cache filled under AVX-512 and
        read with `ATEN_CPU_CAPABILITY=avx2` gave NaN costs (docs/platforms.md)."""
        key = tuple(tuple(n == 1 for n in a.shape) if isinstance(a, torch.Tensor) else None
                    for a in args)
        if key in self._checked:
            return True
        want = self.eager(*args)
        got, want = (out, want) if isinstance(out, tuple) else ((out,), (want,))
        if all(torch.allclose(g, w, rtol=1e-4, atol=1e-4, equal_nan=True)
               for g, w in zip(got, want)):
            self._checked.add(key)
            return True
        error = max(float((g - w).abs().max()) for g, w in zip(got, want))
        _log.warning(
            "the compiled rollout disagrees with eager (largest difference %.3g): its compiled "
            "code is not this function's, e.g. a compile cache (TORCHINDUCTOR_CACHE_DIR, else "
            "/tmp/torchinductor_$USER) filled on another CPU or instruction set; planning runs "
            "eager (remove that cache to compile afresh)", error)
        self.compiled = None
        return False


# The object count a graph for several objects is compiled with: it serves every count from 2 up.
# Not 2: the compiler gives input sizes of equal value one symbol, so the object count shared the
# centres' coordinate size (2, which the code fixes) and the graph was for two objects alone; the
# first plan with three or more compiled again, seconds in the middle of an episode.
SEVERAL_OBJECTS = 3


def warm_up(
    net: InteractionNetwork,
    feature_dim: int,
    searches: list[tuple[int, int]],
    horizon_cost: str = "all_steps",
    objects: tuple[int, ...] = (1, SEVERAL_OBJECTS),
    device: torch.device | str = "cpu",
    trace_centres: bool = False,
    goal_terms: int = 0,
) -> bool:
    """Compile the rollout ahead of the first plan for each (samples, horizon) of `searches` and
    each object count of `objects` (one object and several are two code paths; a graph compiled
    with SEVERAL_OBJECTS serves any number above one), so no plan waits for the compiler. The
    compiled code is reused by every later `CompiledOrEager(RolloutCost(...))` in this process.
    `goal_terms`: how many of RolloutCost's optional goal arguments the plans pass (0; 1:
    goal_weight; 3: and the tool term's), each a graph of its own. Returns whether it compiled
    (False: planning will run eager)."""
    if goal_terms not in (0, 1, 3):
        raise ValueError(f"goal_terms must be 0, 1 or 3, got {goal_terms}")
    discard_broken_kernels()  # what an earlier process killed mid-compile left behind
    rollout = RolloutCost(net, torch.eye(3), 1.0, horizon_cost, trace_centres).to(device)
    compiled = CompiledOrEager(rollout, compile=True)
    with torch.no_grad():
        for n in objects:
            for samples, horizon in searches:
                # distinct tensors, none a view (aliasing and views are guarded on)
                b, goal_b = (torch.rand(1, n, 2, device=device) * 100 for _ in range(2))
                f, goal_f = (torch.randn(1, n, feature_dim, device=device) for _ in range(2))
                extra = (torch.ones(1, n, device=device), torch.zeros(1, n, device=device),
                         torch.full((1, n), 5.0, device=device))[:goal_terms]
                compiled(torch.rand(samples, horizon, 2, 2, device=device), b, f,
                         torch.ones(1, n, device=device), goal_b, goal_f, *extra)
    return compiled.is_compiled
