"""The forward model: crops, unroll shapes and batching, interaction structure, files, baselines,
training.
"""

import pytest
import torch

from ocmpc_core.machine_info import cpu_name
from ocmpc_models.analytic_model import AnalyticModel
from ocmpc_models.crop_encoder import crop_at
from ocmpc_models.forward_model import ForwardModel, ForwardModelConfig, ObjectStates
from ocmpc_models.weights_file import WeightsError

TINY = ForwardModelConfig(
    image_size=64,
    crop_size=16,
    encoder_width=4,
    feature_dim=8,
    hidden=32,
    action_dim=8,
    decoder_size=32,
    decoder_patch=8,
    decoder_width=8,
)


def _scene(B=3, N=2, D=8, seed=0):
    g = torch.Generator().manual_seed(seed)
    return ObjectStates(
        torch.rand(B, N, 2, generator=g) * 40 + 12,
        torch.randn(B, N, D, generator=g),
        torch.ones(B, N, dtype=torch.bool),
    )


def test_crop_is_centred_on_fractional_locations():
    img = torch.zeros(1, 1, 20, 20)
    img[0, 0, 7, 11] = 1.0  # v = 7, u = 11
    crop = crop_at(img, torch.tensor([[[11.0, 7.0], [10.5, 7.0]]]), 5)
    assert crop.shape == (1, 2, 1, 5, 5)
    assert crop[0, 0, 0, 2, 2] == 1.0 and crop[0, 0].sum() == 1.0
    assert crop[0, 1, 0, 2, 2] == pytest.approx(0.5) and crop[0, 1, 0, 2, 3] == pytest.approx(0.5)


def test_unroll_shapes_and_batching():
    torch.manual_seed(0)
    model = ForwardModel(TINY).eval()
    images = torch.rand(2, 3, 64, 64)
    b = torch.tensor([[[20.0, 30.0], [40.0, 35.0]], [[15.0, 15.0], [50.0, 45.0]]])
    mask = torch.ones(2, 2, dtype=torch.bool)
    with torch.no_grad():
        state = model.encode(images, b, mask)
        assert state.f.shape == (2, 2, 8)
        actions = torch.rand(2, 5, 2, 2) * 64
        both = model.predict(state, actions)
        assert len(both) == 5 and both[-1].b.shape == (2, 2, 2) and both[-1].f.shape == (2, 2, 8)
        one = model.predict(ObjectStates(state.b[1:], state.f[1:], mask[1:]), actions[1:])
        torch.testing.assert_close(both[-1].b[1:], one[-1].b, rtol=1e-5, atol=1e-4)
        many = model.predict(
            ObjectStates(state.b[:1], state.f[:1], mask[:1]).expand(200),
            torch.rand(200, 5, 2, 2) * 64,
        )
        assert many[-1].b.shape == (200, 2, 2)
        assert model.decode(state).shape == (2, 3, 32, 32)


def test_absent_objects_stay_put_and_send_nothing():
    torch.manual_seed(0)
    model = ForwardModel(TINY).eval()
    s = _scene(B=1, N=3)
    action = torch.tensor([[[20.0, 20.0], [26.0, 24.0]]])
    ghost = ObjectStates(s.b.clone(), s.f.clone(), torch.tensor([[True, True, False]]))
    moved_ghost = ObjectStates(ghost.b.clone(), ghost.f.clone(), ghost.mask)
    moved_ghost.b[0, 2] += 10.0
    with torch.no_grad():
        a, b = model.step(ghost, action), model.step(moved_ghost, action)
    torch.testing.assert_close(a.b[0, :2], b.b[0, :2])
    torch.testing.assert_close(b.b[0, 2], moved_ghost.b[0, 2])


@pytest.mark.parametrize("rounds, coupled", [(0, False), (1, True)])
def test_without_in_objects_do_not_influence_each_other(rounds, coupled):
    torch.manual_seed(0)
    model = ForwardModel(ForwardModelConfig(**{**TINY.__dict__, "rounds": rounds})).eval()
    s = _scene(B=1, N=2)
    other = ObjectStates(s.b.clone(), s.f.clone(), s.mask)
    other.b[0, 1] += torch.tensor([5.0, -3.0])
    action = torch.tensor([[[20.0, 20.0], [26.0, 24.0]]])
    with torch.no_grad():
        diff = (model.step(s, action).b[0, 0] - model.step(other, action).b[0, 0]).abs().max()
    assert (diff > 1e-6) == coupled


def test_weights_round_trip_and_refusals(tmp_path):
    torch.manual_seed(0)
    model = ForwardModel(TINY).eval()
    model.save(tmp_path / "m")
    again = ForwardModel.load(tmp_path / "m")
    s = _scene(B=1)
    action = torch.tensor([[[20.0, 20.0], [26.0, 24.0]]])
    with torch.no_grad():
        torch.testing.assert_close(model.step(s, action).b, again.step(s, action).b)
    # a config whose shapes differ from the tensors
    ForwardModel(ForwardModelConfig(**{**TINY.__dict__, "feature_dim": 16})).save(
        tmp_path / "other"
    )
    (tmp_path / "m.json").write_text((tmp_path / "other.json").read_text())
    with pytest.raises(WeightsError, match="m.safetensors: tensor shapes do not match"):
        ForwardModel.load(tmp_path / "m")
    (tmp_path / "other.safetensors").write_bytes(
        (tmp_path / "other.safetensors").read_bytes()[:500]
    )
    with pytest.raises(WeightsError, match="other.safetensors: not a valid safetensors file"):
        ForwardModel.load(tmp_path / "other")
    torch.save(model.state_dict(), tmp_path / "pickled.safetensors")
    (tmp_path / "pickled.json").write_text((tmp_path / "other.json").read_text())
    with pytest.raises(WeightsError, match="refusing to load it"):
        ForwardModel.load(tmp_path / "pickled")
    (tmp_path / "x.json").write_text('{"kind": "ocmpc_correction_model"}')
    with pytest.raises(WeightsError, match="holds a 'ocmpc_correction_model' model"):
        ForwardModel.load(tmp_path / "x")
    with pytest.raises(WeightsError, match="not found"):
        ForwardModel.load(tmp_path / "missing")


def test_analytic_model_moves_only_the_object_on_the_stroke():
    model = AnalyticModel(contact_radius_px=5.0)
    b = torch.tensor([[[30.0, 20.0], [30.0, 50.0]]])
    mask = torch.ones(1, 2, dtype=torch.bool)
    action = torch.tensor([[[20.0, 20.0], [35.0, 20.0]]])  # contact at u = 25: moves 10 px
    out = model.step_b(b, mask, action)
    torch.testing.assert_close(out, torch.tensor([[[40.0, 20.0], [30.0, 50.0]]]))
    away = torch.tensor([[[40.0, 20.0], [50.0, 20.0]]])  # stroke moving away from both
    torch.testing.assert_close(model.step_b(b, mask, away), b)


def test_training_loss_falls_and_resume_continues(tiny_data, tmp_path):
    from ocmpc_training.train_forward import train

    train_data, val_data = tiny_data
    assert train_data.images.shape[2:4] == (64, 64) and train_data.mask.all()
    kwargs = dict(batch=16, lr=3e-3, device="cpu", seed=0, val_every=50, progress=False)
    model, history = train(
        TINY, train_data, val_data, steps=150, work=tmp_path / "a", resume=False, **kwargs
    )
    rows = [h for h in history if h["split"] == "train"]
    first, last = rows[0]["total"], rows[-1]["total"]
    assert last < 0.6 * first, f"training loss went {first:.3f} -> {last:.3f}"
    assert (tmp_path / "a" / "loss.png").stat().st_size > 1000
    # stopping at 100 and resuming to 150 gives the same weights as one run of 150
    _, first_run = train(TINY, train_data, val_data, steps=100, work=tmp_path / "b",
                         resume=False, **kwargs)
    resumed, history = train(
        TINY, train_data, val_data, steps=150, work=tmp_path / "b", resume=True, **kwargs
    )
    for (k, v), w in zip(model.state_dict().items(), resumed.state_dict().values()):
        torch.testing.assert_close(v, w, rtol=1e-4, atol=1e-5, msg=k)
    # the card's wall time is both runs' together, and it says there were two
    from ocmpc_training.trainer import TrainingTime

    one, two = TrainingTime.of(first_run), TrainingTime.of(history)
    assert TrainingTime.of(rows).runs == 1 and one.runs == 1 and two.runs == 2
    walls = [h["wall_s"] for h in history]
    assert walls == sorted(walls) and two.wall_s > one.wall_s > 0
    assert [h["run"] for h in history if h["step"] <= 100] == [1] * 4 and two.peak_rss_gb > 0.1
    assert "2 runs, resumed from checkpoints" in two.note()
    assert two.or_this_run(1.0) == two  # a timed history keeps its own time
    untimed = TrainingTime.of([]).or_this_run(90.0)  # none: this run's time and peak memory
    assert untimed.wall_s == 90.0 and untimed.peak_rss_gb > 0.1 and "1.5 min" in untimed.note()


def test_a_whole_frame_feature_reads_a_map_of_its_size_and_a_crop_feature_any_size():
    from ocmpc_models.crop_encoder import CropEncoder

    frame = CropEncoder(3, 4, 8, map_hw=2).eval()  # a 32 px input leaves a 2 x 2 map
    pooled = CropEncoder(3, 4, 8).eval()
    with torch.no_grad():
        assert frame(torch.rand(1, 3, 32, 32)).shape == (1, 8)
        assert frame.head.in_features == 4 * 32  # every cell of the 32-channel map, not a mean
        assert pooled(torch.rand(2, 3, 40, 40)).shape == (2, 8)
        with pytest.raises(ValueError, match=r"\(3, 3\) map, the head reads 2 x 2"):
            frame(torch.rand(1, 3, 48, 48))


def test_null_pushes_pass_clear_of_every_object_and_keep_the_batch_push_lengths():
    from ocmpc_models.implicit_model import ImplicitForwardModel, ImplicitModelConfig

    torch.manual_seed(0)
    model = ImplicitForwardModel(ImplicitModelConfig(image_size=64, input_size=32, encoder_width=4,
                                                     feature_dim=16, hidden=32, decoder_width=8))
    b = torch.tensor([[[20.0, 20.0], [44.0, 40.0]], [[32.0, 32.0], [0.0, 0.0]]])
    mask = torch.tensor([[True, True], [True, False]])  # the second scene's padding is no object
    pushes = torch.tensor([[[5.0, 5.0], [60.0, 60.0]], [[60.0, 5.0], [5.0, 60.0]]])
    found_any = False
    for _ in range(20):
        new, found = model.null_pushes(b, mask, pushes)
        for i in range(2):
            if not found[i]:
                assert torch.equal(new[i], pushes[i])
                continue
            found_any = True
            s, e = new[i]
            for n in range(2):
                if mask[i, n]:
                    t = ((b[i, n] - s) @ (e - s) / (e - s).pow(2).sum()).clamp(0, 1)
                    assert (b[i, n] - (s + t * (e - s))).norm() > 0.2 * 64
            assert torch.isclose((e - s).norm(), (pushes[:, 1] - pushes[:, 0]).norm(dim=-1),
                                 atol=1e-3).any()
            assert ((s >= 5.0) & (s <= 60.0)).all()  # starts within the batch's push extent
    assert found_any


@pytest.mark.parametrize("weight_inverse, null_push_fraction", [
    (0.0, 0.0), (1.0, 0.0), (1.0, 0.25)])  # no inverse head, Imp-Inv, Imp-Plan
def test_implicit_baseline_shapes_files_and_training(tiny_data, tmp_path, weight_inverse,
                                                     null_push_fraction):
    from ocmpc_models.implicit_model import ImplicitForwardModel, ImplicitModelConfig
    from ocmpc_training.train_forward import train

    config = ImplicitModelConfig(
        image_size=64, input_size=32, encoder_width=4, feature_dim=16, hidden=32, decoder_width=8,
        weight_inverse=weight_inverse, null_push_fraction=null_push_fraction,
    )
    train_data, val_data = tiny_data
    model, history = train(
        config,
        train_data,
        val_data,
        steps=60,
        batch=16,
        lr=3e-3,
        device="cpu",
        seed=0,
        val_every=30,
        progress=False,
        work=tmp_path / "w",
        resume=False,
    )
    rows = [h for h in history if h["split"] == "train"]
    # the pixel terms fall fast; the feature term (relative to the true change, ~1 at the start)
    # needs far longer than a test's 60 steps
    assert rows[-1]["recon"] < 0.8 * rows[0]["recon"]
    assert rows[-1]["pred_image"] < 0.8 * rows[0]["pred_image"]
    with torch.no_grad():
        g = model.encode(torch.rand(2, 3, 64, 64))
        assert g.shape == (2, 16) and len(model.predict(g, torch.rand(2, 5, 2, 2) * 64)) == 5
        assert model.decode(g).shape == (2, 3, 32, 32)
        if weight_inverse:
            assert model.infer_push(g, g.flip(0)).shape == (2, 2, 2)
            assert "inverse" in rows[-1] and rows[-1]["inverse"] < rows[0]["inverse"]
        else:
            with pytest.raises(RuntimeError, match="no inverse head"):
                model.infer_push(g, g)
    model.save(tmp_path / "imp")
    loaded = ImplicitForwardModel.load(tmp_path / "imp")
    assert loaded.config.weight_inverse == weight_inverse
    assert loaded.config.null_push_fraction == null_push_fraction
    with pytest.raises(WeightsError, match="expected 'ocmpc_forward_model'"):
        ForwardModel.load(tmp_path / "imp")


def test_the_dynamics_stage_trains_only_the_dynamics_and_learns_that_misses_change_nothing(
        tiny_data, tmp_path):
    from ocmpc_models.implicit_model import ImplicitForwardModel, ImplicitModelConfig
    from ocmpc_training.implicit_dynamics import train_dynamics

    torch.manual_seed(0)
    model = ImplicitForwardModel(ImplicitModelConfig(
        image_size=64, input_size=32, encoder_width=4, feature_dim=16, hidden=32, decoder_width=8,
        weight_inverse=1.0, null_push_fraction=0.5, null_clearance=0.15))
    before = {k: v.clone() for k, v in model.state_dict().items()}
    train_data, val_data = tiny_data
    model, history = train_dynamics(model, train_data, val_data, steps=300, batch=32, lr=3e-3,
                                    val_every=100, progress=False)
    val = [h for h in history if h["split"] == "val"]
    assert len(val) == 3 and val[-1]["null_change"] < 0.5 * val[0]["null_change"]
    for k, v in model.state_dict().items():  # the encoder, decoder and inverse head as they were
        moved = not torch.equal(v, before[k])
        assert moved == k.startswith(("dynamics.", "action_embedding.")) or "num_batches" in k, k


def test_train_cli_under_torchrun_ddp(tiny_folder, tmp_path):
    """Two gloo processes on CPU: the DDP path trains, rank 0 writes weights, card and curve."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    data = tiny_folder
    env = dict(
        os.environ,
        PYTHONPATH=":".join(
            [str(p) for p in sorted((root / "src").iterdir())] + [os.environ.get("PYTHONPATH", "")]
        ),
        OMP_NUM_THREADS="1",
    )
    out = tmp_path / "ddp_model"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "torch.distributed.run",
            "--nproc_per_node",
            "2",
            "--module",
            "ocmpc_training.train_forward",
            "--data",
            str(data / "train"),
            "--val-data",
            str(data / "val"),
            "--out",
            str(out),
            "--work",
            str(tmp_path / "work"),
            "--steps",
            "6",
            "--batch",
            "4",
            "--val-every",
            "3",
            "--encoder-width",
            "4",
            "--feature-dim",
            "8",
        ],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    assert '"world_size": 2' in out.with_suffix(".json").read_text()
    card = out.with_suffix(".md").read_text()
    assert "x2" in card and cpu_name() in card  # the card names the machine it trained on
    assert ForwardModel.load(out).config.feature_dim == 8


def test_weights_resolve_by_path_without_ros_installed(tmp_path, monkeypatch):
    """A GPU box without ROS runs the benchmark from the sources: no ament index to ask."""
    import sys

    from ocmpc_models.weights_file import resolve_weights

    ForwardModel(TINY).save(tmp_path / "m")
    monkeypatch.setitem(sys.modules, "ament_index_python", None)  # importing it fails
    monkeypatch.setitem(sys.modules, "ament_index_python.packages", None)
    assert resolve_weights(str(tmp_path / "m"), "ocmpc_planner") == tmp_path / "m"
    with pytest.raises(WeightsError, match="not found"):
        resolve_weights(str(tmp_path / "missing"), "ocmpc_planner")


def test_the_lr_stays_constant_then_decays_on_a_cosine_to_zero():
    from ocmpc_training.trainer import constant_then_cosine

    opt = torch.optim.Adam([torch.nn.Parameter(torch.zeros(1))], lr=1e-3)
    sched = constant_then_cosine(0.6)(opt, 100)
    lrs = []
    for _ in range(101):
        lrs.append(opt.param_groups[0]["lr"])
        opt.step()
        sched.step()
    assert lrs[:60] == [1e-3] * 60  # until the decay starts: as without a schedule
    assert all(a > b for a, b in zip(lrs[60:100], lrs[61:100]))
    assert abs(lrs[80] - 0.5e-3) < 1e-9 and lrs[100] == 0.0
    with pytest.raises(ValueError):
        constant_then_cosine(1.0)
