"""saltorch.tracking.cores: the spare core's parts run in a second thread and give the numbers of the parts run in
turn, bit for bit (the scale search's windows, the colour integral histogram, whole tracks); without a spare
core, or inside its own thread, the parts run in turn."""

from __future__ import annotations

import threading

import pytest
import torch
from helpers import zoomed

from saltorch.config import TemplateConfig, load_config
from saltorch.errors import ClipError
from saltorch.tracking import likelihood
from saltorch.tracking import tracker as tracker_module
from saltorch.tracking.cores import Beside, both, in_parts, in_turn, lent_core, may_lend, spare_core, spare_thread
from saltorch.tracking.likelihood import color_integral_histogram, compact_color_integral_histogram
from saltorch.tracking.protocol import track_frames
from saltorch.tracking.template import CorrelationTemplate
from saltorch.tracking.tracker import SalientTracker
from test_likelihood import _few_colors
from test_template import _scene
from test_tracker import moving_clip  # noqa: F401 (a fixture)


def _thread() -> str:
    return threading.current_thread().name


def test_without_a_spare_core_both_parts_run_here_in_order():
    order = []
    assert lent_core() is None
    assert both(lambda: order.append(("first", _thread())) or 1, lambda: order.append(("second", _thread())) or 2) == (1, 2)
    assert order == [("first", _thread()), ("second", _thread())]


def test_on_a_spare_core_the_second_part_runs_there_and_nothing_nests():
    here = _thread()
    with spare_core(1) as pool:
        assert lent_core() is pool
        seen, begun = {}, threading.Event()

        def first():
            seen["first"] = (_thread(), lent_core())
            assert begun.wait(10)  # the second is under way there (else it would be taken back at the end)
            return both(lambda: "inner-a", lambda: _thread())  # the spare core is busy: in turn, here

        def second():
            begun.set()
            seen["second"] = (_thread(), lent_core(), torch.get_num_threads())
            return "b"

        (inner, result) = both(first, second)
        assert result == "b" and inner == ("inner-a", here)
        assert seen["first"] == (here, None)
        name, lent, threads = seen["second"]
        assert name.startswith("spare-core") and lent is None and threads == 1  # the tracker's torch threads
        assert lent_core() is pool  # lent again once the parts are done
    assert lent_core() is None


def test_a_part_the_busy_spare_core_has_not_begun_is_taken_back_and_run_here():
    release = threading.Event()
    with spare_core(1) as pool:
        blocker = pool.submit(release.wait, 10)  # the spare core busy (a frame read ahead)
        seen = []
        result = both(lambda: 1, lambda: seen.append(_thread()) or 2)
        release.set()
        assert blocker.result() is True
    assert result == (1, 2) and seen == [_thread()]  # it did not wait for the spare core


def test_the_second_part_runs_in_the_callers_inference_mode():
    # torch's inference mode is thread-local: a part made to update the caller's inference tensors in place
    # must run in it on the spare core too (outside it, torch refuses the update)
    with spare_core(1):
        with torch.inference_mode():
            made = torch.zeros(4)
            _, second = both(lambda: None, lambda: (torch.is_inference_mode_enabled(), _thread(), made.add_(1)))
        assert second[0] and second[1].startswith("spare-core") and torch.equal(made, torch.ones(4))
        _, outside = both(lambda: None, lambda: torch.is_inference_mode_enabled())
    assert outside is False


@pytest.mark.parametrize("failing", ["first", "second"])
def test_an_error_in_either_part_is_raised_once_the_other_is_not_running(failing):
    started, ended = threading.Event(), threading.Event()

    def first():
        if failing == "first":
            raise ValueError("the first part failed")
        return 1

    def second():
        started.set()
        try:
            if failing == "second":
                raise ValueError("the second part failed")
            return 2
        finally:
            ended.set()

    with spare_core(1), pytest.raises(ValueError, match=f"the {failing} part failed"):
        both(first, second)
    assert started.is_set() == ended.is_set()  # the second ended, or was taken back before it began
    assert failing == "first" or ended.is_set()


def test_beside_without_a_spare_core_runs_at_once():
    order = []
    later = Beside(lambda: order.append("beside") or 3)
    order.append("after")
    assert order == ["beside", "after"] and later.result() == 3 and later.result() == 3


def test_beside_runs_on_the_spare_core_while_the_caller_goes_on():
    caller_went_on = threading.Event()

    def work():
        assert caller_went_on.wait(10)  # the caller was not held until it ended
        return _thread(), torch.is_inference_mode_enabled()

    with spare_core(1), torch.inference_mode():
        later = Beside(work)
        caller_went_on.set()
        name, in_inference_mode = later.result()
    assert name.startswith("spare-core") and in_inference_mode


def test_beside_not_begun_by_the_busy_spare_core_is_taken_back_and_its_error_raised():
    release = threading.Event()
    with spare_core(1) as pool:
        blocker = pool.submit(release.wait, 10)
        seen = []
        later = Beside(lambda: seen.append(_thread()) or 1 / 0)
        with pytest.raises(ZeroDivisionError):
            later.result()
        release.set()
        assert blocker.result() is True
    assert seen == [_thread()]


def test_beside_raises_the_error_of_work_done_on_the_spare_core():
    with spare_core(1):
        later = Beside(lambda: int("x"))
        later.end()  # ended, its error kept
        with pytest.raises(ValueError, match="invalid literal"):
            later.result()


@pytest.mark.parametrize("count", [1, 2, 5])
def test_in_parts_halves_the_rows_on_a_spare_core(count):
    rows = torch.arange(count * 3, dtype=torch.float64).view(count, 3)
    asked = []

    def square(part: slice) -> torch.Tensor:
        asked.append((part.start, part.stop))
        return rows[part] ** 2

    assert torch.equal(in_parts(square, count), rows ** 2) and asked == [(0, count)]
    asked.clear()
    with spare_core(1):
        assert torch.equal(in_parts(square, count), rows ** 2)
    half = (count + 1) // 2
    assert sorted(asked) == ([(0, 1)] if count == 1 else [(0, half), (half, count)])


@pytest.mark.parametrize("features, transform", [("fhog", "fft"), ("fhog_cn", "fft"), ("fhog_cn", "matrix")])
def test_the_scale_search_on_a_spare_core_is_the_search_in_turn(features, transform):
    # fhog reads the grey frame (made once, before the windows split), fhog_cn the colours
    frame, box = _scene()
    found = []
    for lent in (False, True):
        template = CorrelationTemplate(TemplateConfig(scales=5, features=features, transform=transform))
        template.fit(frame, box)
        moved = zoomed(frame, (80.0, 60.0), 1.02 ** 2)
        if lent:
            with spare_core(1):
                searched = template.search_scale(moved, box)
        else:
            searched = template.search_scale(moved, box)
        found.append((searched, template._searched[3]))
    (in_turn, spectrum), (on_spare, spare_spectrum) = found
    assert in_turn == on_spare and in_turn[0] > 1  # the zoom found (within a step, as in test_template)
    assert torch.equal(spectrum, spare_spectrum)  # the window kept for the update: the same numbers


@pytest.mark.parametrize("stride", [1, 2, 3])
def test_the_colour_integral_histogram_on_a_spare_core_is_the_one_in_turn(stride, monkeypatch):
    # torch's running sums, in halves (OpenCV's integral, used on the CPU, sums in one call)
    monkeypatch.setattr(likelihood, "_OPENCV_MAX_CHANNELS", 0)
    frames = _few_colors(2, 21, 26, seed=30)
    full = color_integral_histogram(frames, bins=4, stride=stride)  # counts by the definition, in turn
    with spare_core(1):
        compact, present = compact_color_integral_histogram(frames, bins=4, stride=stride)
    assert torch.equal(compact, full[:, present])


def test_a_run_lent_a_spare_core_gives_the_track_in_turn(moving_clip, monkeypatch):
    settings = load_config("configs/target_aware.yaml", ["tracker.init=groundtruth", "threads=1"])
    clip = moving_clip.slice(0, 8)
    with in_turn():
        in_turn_track = track_frames(SalientTracker(settings), clip.frames(), clip.groundtruth[0])
    lent = []
    search = CorrelationTemplate.search_scale

    def recorded(self, *args, **kwargs):
        lent.append(lent_core() is not None)
        return search(self, *args, **kwargs)

    monkeypatch.setattr(CorrelationTemplate, "search_scale", recorded)
    monkeypatch.setattr(SalientTracker, "reads_ahead", property(lambda self: True))  # as on a machine of 2 cores
    spare = SalientTracker(settings).run(clip)
    assert torch.equal(spare.boxes, in_turn_track.boxes) and torch.equal(spare.scores, in_turn_track.scores)
    assert spare.events == in_turn_track.events and spare.phases == in_turn_track.phases
    assert lent and all(lent)  # every scale search had the spare core
    assert lent_core() is None


@pytest.mark.parametrize("features", ["fhog_cn", "fhog"])  # fhog: the template's grey levels, made in both threads
def test_the_template_update_runs_on_into_the_next_frame_until_its_models_are_read(moving_clip, monkeypatch,
                                                                                 features):
    # each of the first updates on the spare core waits (10 s at most) until the next frame's window has been
    # made, which a tracker that waited for its update at the end of the frame would never do
    settings = load_config("configs/target_aware.yaml", ["tracker.init=groundtruth", "threads=1",
                                                         f"template.features={features}"])
    clip = moving_clip.slice(0, 8)
    with in_turn():
        expected = track_frames(SalientTracker(settings), clip.frames(), clip.groundtruth[0])
    made, waited, changed = [], [], threading.Condition()
    update, window_spectrum = CorrelationTemplate.update, CorrelationTemplate.window_spectrum

    def recorded_spectrum(self, frame, box):
        with changed:
            made.append(frame)
            changed.notify_all()
        return window_spectrum(self, frame, box)

    def waiting_update(self, frame, *args, **kwargs):
        if _thread().startswith("spare-core") and len(waited) < 3:
            with changed:
                waited.append(changed.wait_for(lambda: made[-1] is not frame, timeout=10))
        return update(self, frame, *args, **kwargs)

    monkeypatch.setattr(CorrelationTemplate, "window_spectrum", recorded_spectrum)
    monkeypatch.setattr(CorrelationTemplate, "update", waiting_update)
    monkeypatch.setattr(SalientTracker, "reads_ahead", property(lambda self: True))
    track = SalientTracker(settings).run(clip)
    assert waited and all(waited)  # (an update taken back from a busy spare core runs here, unrecorded)
    assert torch.equal(track.boxes, expected.boxes) and torch.equal(track.scores, expected.scores)


@pytest.mark.parametrize("frames", [2, 5])
@pytest.mark.parametrize("driven", ["run", "init and step"])
def test_an_error_in_the_template_update_on_the_spare_core_is_raised(moving_clip, monkeypatch, frames, driven):
    # the update of frame 1 fails (on the spare core, or here where that was still busy and it was taken back):
    # the next frame's step raises it, or with no next frame the run's end (or close, for a tracker driven frame
    # by frame)
    def failing_update(self, *args, **kwargs):
        raise RuntimeError("the update failed")

    monkeypatch.setattr(CorrelationTemplate, "update", failing_update)
    monkeypatch.setattr(SalientTracker, "reads_ahead", property(lambda self: True))
    clip = moving_clip.slice(0, frames)
    tracker = SalientTracker(load_config("configs/target_aware.yaml", ["tracker.init=groundtruth", "threads=1"]))
    with pytest.raises(RuntimeError, match="the update failed"):
        if driven == "run":
            tracker.run(clip)
        else:
            track_frames(tracker, clip.frames(), clip.groundtruth[0])
            tracker.close()
    tracker.close()


def test_a_run_on_the_tracker_threads_of_every_core_lends_no_spare_core(moving_clip, monkeypatch):
    monkeypatch.setattr(SalientTracker, "reads_ahead", property(lambda self: False))
    opened = []
    monkeypatch.setattr(tracker_module, "spare_core", lambda threads: opened.append(threads))
    SalientTracker(load_config("configs/target_aware.yaml", ["tracker.init=groundtruth", "threads=1"])).run(
        moving_clip.slice(0, 3))
    assert opened == []


def test_a_run_lent_a_spare_core_raises_a_frame_that_fails_to_read(moving_clip, monkeypatch):
    clip = moving_clip.slice(0, 6)

    def frames(*_):
        yield from moving_clip.frames(0, 3)
        raise ClipError("frame 4 does not decode")

    monkeypatch.setattr(clip, "frames", frames)
    monkeypatch.setattr(SalientTracker, "reads_ahead", property(lambda self: True))
    tracker = SalientTracker(load_config("configs/target_aware.yaml", ["tracker.init=groundtruth", "threads=1"]))
    with pytest.raises(ClipError, match="frame 4"):
        tracker.run(clip)
    assert lent_core() is None and tracker._ahead is None
    again = tracker.run(moving_clip.slice(0, 3))  # the same tracker runs again, lent a fresh spare core
    fresh = SalientTracker(load_config("configs/target_aware.yaml", ["tracker.init=groundtruth", "threads=1"]))
    with in_turn():
        expected = track_frames(fresh, moving_clip.frames(0, 3), moving_clip.groundtruth[0]).boxes
    assert torch.equal(again.boxes, expected)


def test_a_kept_pool_is_lent_inside_the_block_and_left_running():
    pool = spare_thread(1)
    try:
        for _ in range(2):
            with spare_core(1, pool) as lent:
                assert lent is pool and lent_core() is pool and not may_lend()
                begun = threading.Event()
                first, second = both(lambda: begun.wait(10), lambda: begun.set() or _thread())
                assert first and second.startswith("spare-core")
            assert lent_core() is None and may_lend()
        assert pool.submit(lambda: 2).result() == 2  # not shut down by the blocks
    finally:
        pool.shutdown()


def test_in_turn_refuses_a_tracker_its_own_core_but_not_one_lent_inside():
    with in_turn():
        assert not may_lend() and lent_core() is None
        with spare_core(1) as pool:
            assert lent_core() is pool
    assert may_lend()


def _lent_and_threads(monkeypatch, wait_for_bins=False):
    """Records, of each scale search, whether a spare core was lent; of each frame's edge map and bins, the
    thread that made it. ``wait_for_bins``: the edge map ends only once the bins are begun (so that the spare
    core, lent, is never too late to take them)."""
    lent, made = [], {"edges": [], "bins": []}
    begun = threading.Event()
    search = CorrelationTemplate.search_scale

    def recorded_search(self, *args, **kwargs):
        lent.append(lent_core() is not None)
        return search(self, *args, **kwargs)

    edge_map, joint_bins = tracker_module.edge_map, tracker_module.joint_color_bins

    def recorded_edges(*args):
        made["edges"].append(_thread())
        if wait_for_bins:
            assert begun.wait(10)
            begun.clear()
        return edge_map(*args)

    def recorded_bins(*args):
        made["bins"].append(_thread())
        begun.set()
        return joint_bins(*args)

    monkeypatch.setattr(CorrelationTemplate, "search_scale", recorded_search)
    monkeypatch.setattr(tracker_module, "edge_map", recorded_edges)
    monkeypatch.setattr(tracker_module, "joint_color_bins", recorded_bins)
    return lent, made


def test_a_tracker_driven_frame_by_frame_lends_itself_a_kept_spare_core(moving_clip, monkeypatch):
    # init and step outside run (a toolkit's adapter): the same track as in turn, each step's parts split
    # with one spare thread kept across the calls, and the frame's edge map beside its bins
    settings = load_config("configs/target_aware.yaml", ["tracker.init=groundtruth", "threads=1"])
    clip = moving_clip.slice(0, 8)
    with in_turn():
        expected = track_frames(SalientTracker(settings), clip.frames(), clip.groundtruth[0])
    monkeypatch.setattr(SalientTracker, "reads_ahead", property(lambda self: True))  # as on a machine of 2 cores
    lent, made = _lent_and_threads(monkeypatch, wait_for_bins=True)
    tracker = SalientTracker(settings)
    streamed = track_frames(tracker, clip.frames(), clip.groundtruth[0])
    assert torch.equal(streamed.boxes, expected.boxes) and torch.equal(streamed.scores, expected.scores)
    assert streamed.events == expected.events and streamed.phases == expected.phases
    assert len(lent) == len(clip) - 1 and all(lent)  # every step's scale search had the spare core
    assert len(made["edges"]) == len(made["bins"]) == len(clip)  # each frame's once, not again in the scorer
    assert all(name == _thread() for name in made["edges"])
    assert all(name.startswith("spare-core") for name in made["bins"])
    assert len({name for name in made["bins"]}) == 1  # the one thread, kept
    assert lent_core() is None and tracker._spare is not None
    pool = tracker._spare
    tracker.init(clip.frame(0), clip.groundtruth[0])  # a new track keeps the thread
    assert tracker._spare is pool
    kept = list(pool._threads)  # the executor's worker
    tracker.close()  # its thread ends; the tracker goes on, lent a new one
    assert len(kept) == 1 and not kept[0].is_alive() and tracker._spare is None
    assert torch.equal(tracker.step(clip.frame(1)).box, expected.boxes[1]) and tracker._spare is not None
    tracker.close()


def test_in_turn_or_on_the_tracker_threads_of_every_core_a_tracker_lends_itself_none(moving_clip, monkeypatch):
    settings = load_config("configs/target_aware.yaml", ["tracker.init=groundtruth", "threads=1"])
    clip = moving_clip.slice(0, 4)
    lent, made = _lent_and_threads(monkeypatch)
    monkeypatch.setattr(SalientTracker, "reads_ahead", property(lambda self: True))
    with in_turn():
        tracker = SalientTracker(settings)
        track_frames(tracker, clip.frames(), clip.groundtruth[0])
    monkeypatch.setattr(SalientTracker, "reads_ahead", property(lambda self: False))
    other = SalientTracker(settings)
    track_frames(other, clip.frames(), clip.groundtruth[0])
    assert lent == [False] * 2 * (len(clip) - 1) and tracker._spare is None and other._spare is None
    assert made["bins"] == []  # in turn each step makes the bins of its particles' region alone
