"""saltorch.tracking.learning: the differentiable twin of the tracker, its clip loss and its parameters."""

from __future__ import annotations

import math

import pytest
import torch
from torch.func import functional_call

from saltorch.config import Config, load_config
from saltorch.data.synthetic import SyntheticClip
from saltorch.saliency.fusion import StaticSaliency, fuse_maps
from saltorch.tracking.filter import RESAMPLERS, ParticleFilter
from saltorch.tracking.learning import LearnableTracker, draw_noise, tracking_loss
from saltorch.tracking.likelihood import BoxScorer
from saltorch.tracking.protocol import StartBoxRequired
from saltorch.tracking.tracker import SalientTracker

PARAMETERS = {
    "fusion_logits",
    "log_object_gain",
    "log_spatial_gain",
    "log_displacement_gain",
    "log_histogram_gain",
    "log_motion_noise",
}


def twin(*overrides: str, alpha: float = 0.5) -> LearnableTracker:
    """The twin of the default config with ``key=value`` overrides."""
    return LearnableTracker(load_config(None, list(overrides)), alpha=alpha)


def synthetic_clip(frames: int = 12, seed: int = 0):
    """Frames, ground truth and three maps of a small moving-object clip: map 0 is the object's mask with a
    little noise (informative), maps 1 and 2 are noise (the paper's weights give them 0.7 of the fusion)."""
    clip = SyntheticClip("moving_object", seed=seed, frames=frames, size=(48, 64))
    masks = torch.stack([clip.mask(i) for i in range(frames)]).float().view(frames, 1, 48, 64)
    generator = torch.Generator().manual_seed(seed + 1)
    noise = torch.rand(frames, 3, 48, 64, generator=generator)
    maps = torch.cat([0.8 * masks + 0.2 * noise[:, :1], noise[:, 1:]], dim=1)
    return maps, clip.batch(), clip.groundtruth.double()


def gradcheck_track(tracker, maps, frames, start_box, **keywords) -> bool:
    """gradcheck of a whole track (the boxes after the first) in every parameter of ``tracker``, ``keywords``
    to its forward (fixed draws, tables)."""
    names = [name for name, _ in tracker.named_parameters()]
    values = tuple(p.detach().clone().requires_grad_(True) for p in tracker.parameters())

    def track(*values):
        return functional_call(tracker, dict(zip(names, values)), (maps, frames, start_box), keywords)[1:]

    return torch.autograd.gradcheck(track, values)


def test_alpha_one_tracks_like_the_plain_filter_and_scorer():
    # with hard resampling the twin is the plain pieces: ParticleFilter + BoxScorer with fixed fusion weights,
    # the same generator, the estimate's histogram carried to the next frame
    maps, frames, truth = synthetic_clip(10)
    boxes = twin("tracker.particles=20", alpha=1.0)(maps, frames, truth[0], torch.Generator().manual_seed(3))
    fused = fuse_maps(maps, torch.tensor([0.3, 0.45, 0.25]))
    config = load_config(None, ["tracker.particles=20"])
    plain = ParticleFilter.from_config(config, truth[:1].float(), (48, 64), torch.Generator().manual_seed(3))
    box = truth[0].float()
    histogram = BoxScorer(fused[:1], frames[:1]).histograms(box.view(1, 1, 4).double())[:, 0]
    expected = [box]
    for t in range(1, 10):
        scorer = BoxScorer(fused[t : t + 1], frames[t : t + 1], previous_box=box.view(1, 4),
                           previous_histogram=histogram)
        box = plain.step(scorer)[0]
        histogram = scorer.histograms(box.view(1, 1, 4).double())[:, 0]
        expected.append(box)
    assert boxes.shape == (10, 4) and boxes.dtype == torch.float64
    assert torch.allclose(boxes, torch.stack(expected).double(), atol=1e-4)


def test_clip_loss_gradient_reaches_every_parameter():
    maps, frames, truth = synthetic_clip(10)
    tracker = twin("tracker.particles=24", alpha=0.5)
    assert {name for name, _ in tracker.named_parameters()} == PARAMETERS
    for kind in ("iou", "center"):
        tracker.zero_grad()
        boxes = tracker(maps, frames, truth[0], torch.Generator().manual_seed(4))
        tracking_loss(boxes, truth, kind).backward()
        for name, parameter in tracker.named_parameters():
            assert parameter.grad is not None and torch.isfinite(parameter.grad).all(), (kind, name)
            assert (parameter.grad != 0).all(), (kind, name, parameter.grad)


@pytest.mark.parametrize("with_map_tables", [False, True])
def test_gradcheck_of_a_whole_track_in_every_parameter(with_map_tables):
    # float64 all through (soft colour bins on float64 frames give a float64 histogram integral); the noise is
    # fixed, so the track is a deterministic function of the parameters, smooth away from the resampling
    # thresholds, which a perturbation of 1e-6 does not cross here; eq. 12 from the fused map's integral image,
    # or from the map tables
    generator = torch.Generator().manual_seed(0)
    frames = torch.rand(3, 3, 16, 20, generator=generator, dtype=torch.float64)
    maps = torch.rand(3, 3, 16, 20, generator=generator, dtype=torch.float64)
    tracker = twin("tracker.particles=8", "likelihood.soft_histograms=true")
    draws = draw_noise(3, 8, torch.Generator().manual_seed(1))
    tables = tracker.frame_tables(frames)
    assert tables[1].dtype == torch.float64
    map_tables = tracker.map_tables(maps) if with_map_tables else None
    assert gradcheck_track(tracker, maps, frames, torch.tensor([6.0, 5.0, 9.0, 7.0]), draws=draws, tables=tables,
                           map_tables=map_tables)


def test_adam_steps_lower_the_loss_and_move_weight_to_the_informative_map():
    maps, frames, truth = synthetic_clip(12)
    tracker = twin("tracker.particles=24", alpha=0.5)
    draws = draw_noise(12, 24, torch.Generator().manual_seed(3))  # fixed: a deterministic objective
    optimizer = torch.optim.Adam(tracker.parameters(), lr=0.1)
    losses = []
    for _ in range(6):
        optimizer.zero_grad()
        loss = tracking_loss(tracker(maps, frames, truth[0], draws=draws), truth)
        loss.backward()
        optimizer.step()
        losses.append(loss.item())
    with torch.no_grad():
        final = tracking_loss(tracker(maps, frames, truth[0], draws=draws), truth).item()
    assert final < 0.8 * losses[0], (losses, final)
    assert tracker.fusion_weights[0] > 0.45  # from 0.3: the mask map gains, the noise maps lose
    assert tracker.fusion_weights.sum().item() == pytest.approx(1.0)


def test_a_learned_map_trains_through_the_tracker():
    # item 5 with item 3: a map computed with grad joins the fused map, and the clip loss reaches its weights
    maps, frames, truth = synthetic_clip(8)
    learned = torch.nn.Sequential(torch.nn.Conv2d(3, 1, 3, padding=1), torch.nn.Sigmoid())
    tracker = twin("tracker.particles=16", "fusion.learned.module=torch.nn:Identity", "fusion.learned.weight=0.25")
    boxes = tracker(torch.cat([maps, learned(frames)], dim=1), frames, truth[0], torch.Generator().manual_seed(5))
    tracking_loss(boxes, truth).backward()
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in learned.parameters())


def test_frame_tables_built_once_give_the_same_track():
    maps, frames, truth = synthetic_clip(6)
    tracker = twin("tracker.particles=16")
    draws = draw_noise(6, 16, torch.Generator().manual_seed(8))
    tables = tracker.frame_tables(frames)
    assert torch.equal(tracker(maps, frames, truth[0], draws=draws, tables=tables),
                       tracker(maps, frames, truth[0], draws=draws))
    with pytest.raises(ValueError, match="tables"):
        tracker(maps[:3], frames[:3], truth[0], draws=draw_noise(3, 16), tables=tables)


def test_map_tables_give_the_same_track_and_gradients_as_the_fused_maps_integral():
    # eq. 12 read from the maps' product integrals with coefficients of the weights, against the integral image
    # of the fused map itself: the same boxes and gradients, up to the plain path's fusion of the float32 maps
    # in float32 (the tables are float64)
    maps, frames, truth = synthetic_clip(10)
    tracker = twin("tracker.particles=24", alpha=0.5)
    draws = draw_noise(10, 24, torch.Generator().manual_seed(9))
    tables = tracker.frame_tables(frames)
    results = []
    for map_tables in (None, tracker.map_tables(maps)):
        tracker.zero_grad()
        boxes = tracker(maps, frames, truth[0], draws=draws, tables=tables, map_tables=map_tables)
        tracking_loss(boxes, truth).backward()
        results.append((boxes.detach(), [p.grad.clone() for p in tracker.parameters()]))
    (plain, plain_grads), (tabled, tabled_grads) = results
    assert (plain[1:] != plain[0]).any()
    assert torch.allclose(tabled, plain, atol=1e-4, rtol=0)
    for a, b in zip(plain_grads, tabled_grads):
        assert (a != 0).any() and torch.allclose(a, b, rtol=1e-3, atol=1e-6)
    with pytest.raises(ValueError, match="map_tables: expected"):
        tracker(maps, frames, truth[0], draws=draws, map_tables=tracker.map_tables(maps)[:, :4])
    with pytest.raises(ValueError, match="map_tables: the maps need a gradient"):
        tracker(maps.clone().requires_grad_(True), frames, truth[0], draws=draws, map_tables=tracker.map_tables(maps))


TARGET_AWARE = ["tracker.init=groundtruth", "fusion.weighting=fixed", "fusion.selection=static",
                "tracker.particles=60"]


@pytest.mark.parametrize("overrides", [[], ["fusion.target.mix=0.5", "likelihood.reference=first"],
                                       ["tracker.walk_draws=sobol"], ["template.translation_frames=every"],
                                       ["template.update_every=3"],
                                       ["likelihood.displacement_gain=5", "template.scale_interpolation=none"]])
def test_the_target_aware_twin_with_alpha_one_tracks_like_the_plain_tracker(overrides):
    # configs/target_aware.yaml (colour map, template term, its scale step and confidence, running reference)
    # against SalientTracker itself, whose ObjectAttention runs the same models frame by frame
    config = load_config("configs/target_aware.yaml", [*TARGET_AWARE, *overrides])
    clip = SyntheticClip("moving_object", seed=0, frames=30)
    plain = SalientTracker(config).run(clip)
    assert set(plain.phases[1:]) == {"following"}
    with torch.no_grad():
        maps = StaticSaliency.from_config(config).feature_maps(clip.batch()).double()
        tracker = LearnableTracker(config, alpha=1.0)
        boxes = tracker(maps, clip.batch(), clip.groundtruth[0], torch.Generator().manual_seed(config.seed))
    assert (plain.boxes[1:, 2:] != plain.boxes[0, 2:]).any()  # the scale step resized the box
    assert torch.allclose(boxes.float(), plain.boxes, atol=2e-3), (boxes.float() - plain.boxes).abs().max()


def test_the_twin_learns_lcts_translation_filter_on_every_frame_and_the_judging_one_on_confident_frames(monkeypatch):
    # a partial occlusion the template doubts for a dozen frames, followed throughout (patience): the models the
    # twin answers with each frame, against their running means worked out here from each frame's own filter at
    # the twin's box, the judging one blended only where the frame was judged confident
    from saltorch.tracking.template import CorrelationTemplate

    config = load_config("configs/target_aware.yaml", [*TARGET_AWARE, "attention.patience=1000",
                                                       "template.translation_frames=every"])
    clip = SyntheticClip("partial_occlusion", seed=0, frames=30)
    frames = clip.batch()
    answered, verdicts = [], []
    respond, judge = CorrelationTemplate.respond, CorrelationTemplate.judge

    def recorded_respond(self, frame, box, model=None, translation=None):
        answered.append((model, translation))
        return respond(self, frame, box, model, translation)

    def recorded_judge(self, response, remember=True):
        verdicts.append(judge(self, response, remember))
        return verdicts[-1]

    monkeypatch.setattr(CorrelationTemplate, "respond", recorded_respond)
    monkeypatch.setattr(CorrelationTemplate, "judge", recorded_judge)
    with torch.no_grad():
        maps = StaticSaliency.from_config(config).feature_maps(frames).double()
        boxes = LearnableTracker(config, alpha=1.0)(maps, frames, clip.groundtruth[0], torch.Generator().manual_seed(0))
    monkeypatch.undo()
    assert len(answered) == len(frames) - 1 and False in verdicts and True in verdicts
    template = CorrelationTemplate(config.template)
    template.fit(frames[:1], clip.groundtruth[0])
    judging = translation = (template.numerator, template.denominator)
    rate = config.template.update

    def close(model, expected):
        return all(torch.allclose(a.to(b.dtype), b, rtol=1e-4, atol=1e-6) for a, b in zip(model, expected))

    for t in range(1, len(frames)):
        assert close(answered[t - 1][0], judging) and close(answered[t - 1][1], translation), t
        learnt = template.learnt(frames[t : t + 1], boxes[t].float())
        translation = tuple((1 - rate) * old + rate * new for old, new in zip(translation, learnt))
        if verdicts[t - 1]:
            judging = tuple((1 - rate) * old + rate * new for old, new in zip(judging, learnt))
    assert not close(translation, judging)  # the doubted frames taught the translation filter alone


def test_a_term_the_config_leaves_out_is_no_parameter_of_the_twin():
    # target_aware leaves out the displacement term; with it (the paper's 5) every other term is a parameter
    for key, parameter, gain, other in (("displacement_gain", "log_displacement_gain", "beta1", "histogram_gain=60"),
                                        ("histogram_gain", "log_histogram_gain", "beta2", "displacement_gain=5")):
        config = load_config("configs/target_aware.yaml", [*TARGET_AWARE, f"likelihood.{key}=0", f"likelihood.{other}"])
        tracker = LearnableTracker(config)
        assert parameter not in dict(tracker.named_parameters())
        assert {name for name, _ in tracker.named_parameters()} == (PARAMETERS - {parameter}) | {
            "log_template_gain", "template_update_logit", "target_update_logit", "reference_rate_logit"}
        assert float(tracker.gains[gain]) == 0.0 and tracker.learned_values()[f"likelihood.{key}"] == 0.0
        overlay = load_config("configs/target_aware.yaml", tracker.config_overrides()).likelihood
        assert getattr(overlay, key) == 0.0


def test_the_target_aware_terms_are_parameters_the_clip_loss_reaches():
    config = load_config("configs/target_aware.yaml", [*TARGET_AWARE, "fusion.target.mix=0.5",
                                                       "tracker.particles=24"])
    clip = SyntheticClip("moving_object", seed=1, frames=10)
    frames, truth = clip.batch(), clip.groundtruth.double()
    maps = StaticSaliency.from_config(config).feature_maps(frames).double()
    tracker = LearnableTracker(config, alpha=0.5)
    new = {"mix_logit", "target_update_logit", "log_template_gain", "template_update_logit", "reference_rate_logit"}
    # target_aware leaves eq. 14's displacement term out: no parameter for it
    assert {name for name, _ in tracker.named_parameters()} == (PARAMETERS - {"log_displacement_gain"}) | new
    for kind in ("iou", "center"):
        tracker.zero_grad()
        tracking_loss(tracker(maps, frames, truth[0], torch.Generator().manual_seed(2)), truth, kind).backward()
        for name, parameter in tracker.named_parameters():
            assert parameter.grad is not None and torch.isfinite(parameter.grad).all(), (kind, name)
            # target_aware's walk leaves the size still (the scale search sizes the box): no gradient reaches w, h
            reached = parameter.grad[:2] if name == "log_motion_noise" else parameter.grad
            assert (reached != 0).all(), (kind, name, parameter.grad)
            assert name != "log_motion_noise" or (parameter.grad[2:] == 0).all()
    values = tracker.learned_values()
    assert values["fusion.target.mix"] == pytest.approx(0.5) and values["template.update"] == pytest.approx(0.01)
    assert values["likelihood.template_gain"] == pytest.approx(93.33)
    assert values["fusion.target.update"] == pytest.approx(0.05) == values["likelihood.reference_rate"]
    overlay = load_config("configs/target_aware.yaml", tracker.config_overrides())
    assert overlay.fusion.target.mix == pytest.approx(0.5) and overlay.template.update == pytest.approx(0.01)
    with pytest.raises(ValueError, match="forward over the whole clip"):
        tracker.init(clip.frame(0), clip.groundtruth[0])


def test_gradcheck_of_a_target_aware_track_in_every_parameter():
    generator = torch.Generator().manual_seed(3)
    frames = torch.rand(4, 3, 24, 32, generator=generator, dtype=torch.float64)
    # a textured object for the colour model and the filter: a flat area has gradients of exactly 0, whose
    # orientation (atan2 of a perturbation) jumps between HOG bins, votes of 1e-6 (the magnitude's floor) that
    # a finite difference sees and no derivative can
    frames[:, :, 8:16, 10:20] = 0.6 + 0.3 * torch.rand(4, 3, 8, 10, generator=generator, dtype=torch.float64)
    maps = torch.rand(4, 3, 24, 32, generator=generator, dtype=torch.float64)
    # the scale step is a choice the twin passes no gradient through: in whole steps, a finite difference does not
    # see it either (the interpolated size moves with every input, so one would)
    config = load_config("configs/target_aware.yaml", [*TARGET_AWARE, "tracker.particles=8", "fusion.target.mix=0.5",
                                                       "likelihood.soft_histograms=true", "template.area_side=32",
                                                       "template.scale_interpolation=none"])
    tracker = LearnableTracker(config)
    draws = draw_noise(4, 8, torch.Generator().manual_seed(1))
    assert gradcheck_track(tracker, maps, frames, torch.tensor([10.0, 8.0, 10.0, 8.0]), draws=draws,
                           tables=tracker.frame_tables(frames))


def test_target_aware_parts_the_twin_does_not_model_are_refused():
    with pytest.raises(ValueError, match="fusion.target.distractors"):
        LearnableTracker(load_config("configs/ablations/target_aware_distractors.yaml"))
    with pytest.raises(ValueError, match="tracker.speed_noise_gain"):
        LearnableTracker(load_config("configs/target_aware.yaml", ["tracker.speed_noise_gain=1.0"]))
    with pytest.raises(ValueError, match="template.update"):
        LearnableTracker(load_config("configs/target_aware.yaml", ["template.update=0"]))
    with pytest.raises(ValueError, match="template.reliability: CSR-DCF's constrained filter is not in the twin"):
        LearnableTracker(load_config("configs/ablations/target_aware_reliability_map.yaml"))
    with pytest.raises(ValueError, match="template.mode_reach: MCPF's move of the particles"):
        LearnableTracker(load_config("configs/ablations/target_aware_mode_moves.yaml"))


def test_tracking_loss_by_hand():
    truth = torch.tensor([[0.0, 0.0, 2.0, 2.0], [0.0, 0.0, 4.0, 4.0], [math.nan] * 4], dtype=torch.float64)
    boxes = torch.tensor([[1.0, 0.0, 2.0, 2.0], [0.0, 0.0, 4.0, 4.0], [9.0, 9.0, 1.0, 1.0]], dtype=torch.float64)
    boxes.requires_grad_(True)
    loss = tracking_loss(boxes, truth)  # IoU 1/3 and 1; the NaN frame is skipped
    assert loss.item() == pytest.approx((2 / 3 + 0) / 2)
    loss.backward()
    assert torch.isfinite(boxes.grad).all() and torch.equal(boxes.grad[2], torch.zeros(4, dtype=torch.float64))
    # d(1 - IoU)/dx at x = 1 for 2x2 boxes: inter = 2 (2 - x), union = 8 - inter -> d IoU/dx = -16/36 / 2 frames
    assert boxes.grad[0, 0].item() == pytest.approx(16 / 36 / 2)
    center = tracking_loss(boxes.detach(), truth, "center")  # centres 1 px apart, then 0
    assert center.item() == pytest.approx(0.5)
    nothing = tracking_loss(boxes.detach(), torch.full_like(truth, math.nan))
    assert nothing.item() == 0.0
    with pytest.raises(ValueError, match="kind"):
        tracking_loss(boxes, truth, "giou")
    with pytest.raises(ValueError, match=r"\(T, 4\)"):
        tracking_loss(boxes[:2], truth)


def test_config_round_trip_and_clipping():
    config = Config()
    tracker = LearnableTracker.from_config(config, alpha=0.25)
    assert tracker.alpha == 0.25 and tracker.num_particles == config.tracker.particles
    assert torch.allclose(tracker.fusion_weights, torch.tensor([0.3, 0.45, 0.25], dtype=torch.float64))
    with torch.no_grad():
        tracker.fusion_logits.copy_(torch.tensor([0.0, 1.0, 2.0]))
        tracker.log_object_gain.fill_(math.log(12.5))
        tracker.log_motion_noise.copy_(torch.tensor([0.05, 0.06, 0.01, 2.0]).log())  # 2.0 is over the bound 1
    loaded = load_config(None, tracker.config_overrides(config))
    weights = torch.softmax(torch.tensor([0.0, 1.0, 2.0], dtype=torch.float64), 0).tolist()
    assert loaded.fusion.weights == pytest.approx(weights)
    assert loaded.likelihood.object_gain == pytest.approx(12.5)
    assert loaded.likelihood.spatial_gain == pytest.approx(config.likelihood.spatial_gain)
    assert loaded.tracker.motion_noise == pytest.approx([0.05, 0.06, 0.01, 1.0])
    # a configured learned map: its weight is the last, and goes back to fusion.learned.weight
    with_map = load_config(None, ["fusion.learned.module=saltorch.saliency.models:TinySaliencyNet",
                                  "fusion.learned.weight=0.5"])
    learned = LearnableTracker.from_config(with_map)
    assert learned.fusion_weights.numel() == 4 and learned.fusion_weights[3].item() == pytest.approx(0.5 / 1.5)
    overrides = dict(line.split("=", 1) for line in learned.config_overrides(with_map))
    assert float(overrides["fusion.learned.weight"]) == pytest.approx(0.5 / 1.5)


def test_bad_input():
    with pytest.raises(ValueError, match="likelihood.object_gain"):
        twin("likelihood.object_gain=0")
    with pytest.raises(ValueError, match="tracker.motion_noise"):
        twin("tracker.motion_noise=[0.1, 0.1, -0.01, 0.1]")
    with pytest.raises(ValueError, match="alpha"):
        twin(alpha=2.0)
    tracker = twin("tracker.particles=8")
    maps, frames, truth = synthetic_clip(3)
    with pytest.raises(ValueError, match=r"maps: expected \(T, K=3"):
        tracker(maps[:, :2], frames, truth[0])
    with pytest.raises(ValueError, match="frames"):
        tracker(maps, frames[:2], truth[0])
    with pytest.raises(ValueError, match="start_box"):
        tracker(maps, frames, torch.tensor([1.0, 1.0, 0.0, 5.0]))
    with pytest.raises(ValueError, match="draws"):
        tracker(maps, frames, truth[0], draws=draw_noise(2, 8))


@pytest.mark.slow
def test_compiled_step_gives_the_same_boxes():
    # inductor on CPU: 20 to 40 s to compile this step on 2 cores with a cold cache
    maps, frames, truth = synthetic_clip(6)
    tracker = twin("tracker.particles=16", alpha=0.5)
    draws = draw_noise(6, 16, torch.Generator().manual_seed(6))
    with torch.no_grad():
        eager = tracker(maps, frames, truth[0], draws=draws)
        tracker.compile_step(fullgraph=True)
        compiled = tracker(maps, frames, truth[0], draws=draws)
    assert torch.allclose(compiled, eager, atol=1e-4), (compiled - eager).abs().max()
    assert (eager[1:] != eager[0]).any()  # the track moved: the comparison is not of constants


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_cuda_track_matches_cpu_without_host_synchronization():
    maps, frames, truth = synthetic_clip(8)
    draws = draw_noise(8, 32, torch.Generator().manual_seed(7))
    cpu_tracker = twin("tracker.particles=32")
    cpu = cpu_tracker(maps, frames, truth[0], draws=draws)
    tracker = twin("tracker.particles=32").cuda()
    inputs = tracker.prepare(maps.cuda(), frames.cuda())
    walk, offsets = draws.walk.cuda(), draws.offsets.cuda()
    state = tracker.initial_state(inputs, truth[0].cuda(), walk[0])
    boxes = [state.previous_box]
    torch.cuda.synchronize()
    torch.cuda.set_sync_debug_mode("error")  # any host synchronisation inside the steps raises
    try:
        for t in range(1, 8):
            state, box = tracker.filter_step(state, inputs.object_integral[t : t + 1], inputs.edge_integral[t : t + 1],
                                      inputs.histogram_integral[t : t + 1], walk[t], offsets[t])
            boxes.append(box)
    finally:
        torch.cuda.set_sync_debug_mode("default")
    cuda = torch.cat(boxes)
    assert cuda.device.type == "cuda" and torch.allclose(cuda.cpu(), cpu, atol=1e-3)
    tracking_loss(tracker(maps.cuda(), frames.cuda(), truth[0], draws=draws), truth.cuda()).backward()
    assert all(torch.isfinite(p.grad).all() for p in tracker.parameters())


def test_the_twin_follows_the_tracker_protocol():
    # streamed frame by frame from the config's seed, it is the batched twin fed the same draws and maps
    clip = SyntheticClip("moving_object", seed=2, frames=6, size=(48, 64))
    tracker = twin("tracker.particles=16", "seed=4", alpha=1.0)
    result = tracker.run(clip)
    assert result.boxes.shape == (6, 4) and result.phases[0] == "establishing"
    assert set(result.phases[1:]) == {"following"}
    maps = StaticSaliency.from_config(tracker.config).feature_maps(clip.batch()).double()
    draws = draw_noise(6, 16, torch.Generator().manual_seed(4))
    batched = tracker(maps, clip.batch().double(), clip.groundtruth[0], draws=draws)
    assert torch.allclose(result.boxes.double(), batched, atol=1e-4)
    assert (result.boxes[1:] != result.boxes[0]).any()
    with pytest.raises(StartBoxRequired):
        tracker.init(clip.frame(0))


def test_the_twin_swaps_the_resampler_through_the_registry():
    maps, frames, truth = synthetic_clip(6)
    for name in RESAMPLERS:
        tracker = twin("tracker.particles=16", f"tracker.resample={name}")
        assert tracker.resampler is RESAMPLERS[name]
        boxes = tracker(maps, frames, truth[0], torch.Generator().manual_seed(1))
        assert torch.isfinite(boxes).all() and (boxes[1:] != boxes[0]).any(), name


def test_a_walk_component_the_config_leaves_still_stays_still_and_unlearned():
    # target_aware's walk moves the position only (the scale search sizes the box): the twin keeps w, h at 0
    config = load_config("configs/target_aware.yaml", ["tracker.init=groundtruth"])
    twin = LearnableTracker(config)
    assert twin.motion_noise.tolist() == [0.25, 0.25, 0.0, 0.0]
    twin.motion_noise.sum().backward()
    assert twin.log_motion_noise.grad.tolist() == [0.25, 0.25, 0.0, 0.0]  # d exp(x) / dx on the walked ones only
    assert "tracker.motion_noise=[0.25, 0.25, 0.0, 0.0]" in twin.config_overrides()
    with pytest.raises(ValueError, match="tracker.motion_noise: expected finite values >= 0"):
        LearnableTracker(load_config(None, ["tracker.motion_noise=[0.0, 0.0, 0.0, 0.0]"]))
