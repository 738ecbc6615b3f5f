"""The episode core (plan -> push -> observe -> done / failed) without DDS, a model or a
simulator.
"""

import numpy as np
import pytest

from ocmpc_core.push_answer import Outcome, PushAnswer, Verdict
from ocmpc_planner.episode import (
    DONE,
    ERROR,
    EXECUTING,
    FAILED,
    OBSERVING,
    PLANNING,
    WARN,
    EpisodeConfig,
    PlannedPush,
    PushEpisode,
    Report,
)


class ScriptedController:
    """Objects on a line: each push moves the estimate `gain` m towards the goal (1 px = 1 cm)."""

    def __init__(self, distances_m, gain=0.01, bad_plans=(), knows_distance=True):
        self.d = np.asarray(distances_m, float)
        self.gain, self.bad_plans, self.knows = gain, set(bad_plans), knows_distance
        self.plans = self.starts = 0
        self.observed = []

    def start(self, rgb, centres_px, goal_rgb, goal_px):
        self.starts += 1

    def plan(self):
        self.plans += 1
        if self.plans in self.bad_plans:
            return np.full((2, 2), np.nan), np.zeros((len(self.d), 2)), None
        return np.array([[0.5, 0.0], [0.52, 0.0]]), np.zeros((len(self.d), 2)), "record"

    def observe(self, rgb, predicted_px, detections_px=None):
        self.observed.append(("observe", predicted_px is not None))
        self.d = np.maximum(self.d - self.gain, 0.0)

    def set_observation(self, rgb, centres_px):
        self.observed.append(("set", True))
        self.d = np.maximum(self.d - self.gain, 0.0)

    def estimated_distances_m(self):
        return self.d.copy() if self.knows else None


IMG = np.zeros((4, 4, 3), np.uint8)
PX = np.zeros((2, 2))


def run(episode, observe="observe"):
    """Drive it as the benchmark does; returns the reports."""
    reports = [episode.start(IMG, PX, IMG, PX)]
    while not episode.finished:
        out = episode.plan()
        if isinstance(out, Report):
            reports.append(out)
            if episode.finished:
                break
        reports.append(
            getattr(episode, observe)(IMG, PX)
            if observe == "set_observation"
            else episode.observe(IMG, None if isinstance(out, Report) else out.predicted_px)
        )
    return reports


def test_done_when_the_estimate_has_every_object_within_success_m():
    ctrl = ScriptedController([0.045, 0.025])
    episode = PushEpisode(ctrl, EpisodeConfig(success_m=0.02, max_steps=10))
    reports = run(episode)
    assert episode.phase == DONE and reports[-1].state == DONE and reports[-1].level == "ok"
    assert episode.step == 3  # 0.045 -> 0.035 -> 0.025 -> 0.015: the farther object decides
    assert [r.state for r in reports[:-1]] == ["running"] * 3
    np.testing.assert_allclose(episode.mean_distances_m, [0.035, 0.025, 0.015, 0.0075])


def test_already_at_the_goal_means_done_without_a_push():
    ctrl = ScriptedController([0.001])
    episode = PushEpisode(ctrl, EpisodeConfig())
    assert episode.start(IMG, PX[:1], IMG, PX[:1]).state == DONE
    assert ctrl.plans == 0


def test_the_budget_ends_the_episode_as_failed_with_a_warning():
    ctrl = ScriptedController([0.5], gain=0.001)
    episode = PushEpisode(ctrl, EpisodeConfig(max_steps=4))
    reports = run(episode)
    assert (
        episode.phase == FAILED
        and reports[-1].level == WARN
        and "budget of 4" in reports[-1].message
    )
    assert ctrl.plans == 4 and episode.step == 4


def test_a_controller_that_cannot_say_when_it_is_done_runs_to_the_budget():
    ctrl = ScriptedController([0.0], knows_distance=False)
    episode = PushEpisode(ctrl, EpisodeConfig(max_steps=3))
    reports = run(episode)
    assert episode.phase == FAILED and ctrl.plans == 3 and reports[-1].distances_m is None


def test_a_goal_with_another_object_count_is_refused_before_the_controller_starts():
    ctrl = ScriptedController([0.1, 0.1])
    episode = PushEpisode(ctrl)
    report = episode.start(IMG, PX, IMG, np.zeros((3, 2)))
    assert (
        report.state == FAILED
        and report.level == ERROR
        and "goal has 3 object(s), the scene 2" in report.message
    )
    assert ctrl.starts == 0 and episode.finished
    nan_goal = PushEpisode(ScriptedController([0.1, 0.1])).start(
        IMG, PX, IMG, np.full((2, 2), np.nan)
    )
    assert nan_goal.state == FAILED


def test_non_finite_plans_skip_the_step_and_end_the_episode_after_max_plan_failures():
    ctrl = ScriptedController([0.5], bad_plans={2, 3, 5, 6, 7})
    episode = PushEpisode(ctrl, EpisodeConfig(max_plan_failures=3, max_steps=50))
    episode.start(IMG, PX[:1], IMG, PX[:1])
    assert isinstance(episode.plan(), PlannedPush) and episode.phase == EXECUTING
    episode.observe(IMG, PX[:1])
    skipped = episode.plan(now_s=7.0)
    assert isinstance(skipped, Report) and skipped.state == PLANNING and skipped.level == ERROR
    assert "step skipped, nothing published" in skipped.message and "(1/3)" in skipped.message
    assert episode.phase == OBSERVING and episode.step == 1  # a skipped step is no push
    assert not episode.wants(6.9) and episode.wants(7.0)  # the node waits for a later frame
    episode.observe(IMG, None)
    assert "(2/3)" in episode.plan().message
    episode.observe(IMG, None)
    assert isinstance(episode.plan(), PlannedPush)  # a finite plan resets the count
    episode.observe(IMG, PX[:1])
    for k in (1, 2):
        assert f"({k}/3)" in episode.plan().message
        episode.observe(IMG, None)
    final = episode.plan()
    assert (
        final.state == FAILED
        and "not finite in 3 plans in a row" in final.message
        and episode.finished
    )


def test_a_planner_exception_for_all_infinite_costs_counts_as_a_non_finite_plan():
    class Refusing(ScriptedController):
        def plan(self):
            raise RuntimeError("every sampled sequence had a non-finite cost")

    episode = PushEpisode(Refusing([0.3]), EpisodeConfig(max_plan_failures=1))
    episode.start(IMG, PX[:1], IMG, PX[:1])
    report = episode.plan()
    assert report.state == FAILED and "every sampled sequence" in report.message


def answer(frame_s: float | None, push_s: float | None = None,
           outcome: Outcome = Outcome.DONE) -> PushAnswer:
    return PushAnswer(outcome, push_s, frame_s, outcome.value)


def test_after_a_push_only_frames_from_the_executors_frame_stamp_on_are_observed():
    episode = PushEpisode(ScriptedController([0.3]), EpisodeConfig(push_timeout_s=5.0))
    episode.start(IMG, PX[:1], IMG, PX[:1])
    assert episode.push_answered(answer(1.0), 1.0) is Verdict.IGNORED  # nothing was sent
    episode.plan(now_s=10.0)
    episode.push_sent(10.0, now_s=10.0)
    assert not episode.wants(11.0)  # still executing
    assert episode.push_answered(answer(12.5, 10.0), 11.0) is Verdict.ANSWERED
    assert episode.phase == OBSERVING
    assert episode.push_answered(answer(13.0, 10.0), 13.0) is Verdict.IGNORED  # one per push
    assert not episode.wants(12.4) and episode.wants(12.5) and episode.wants(20.0)
    episode.set_observation(IMG, PX[:1])
    episode.plan(now_s=30.0)
    episode.push_sent(30.0, now_s=30.0)
    assert episode.push_answered(answer(None), 31.0) is Verdict.ANSWERED  # names no frame
    assert not episode.wants(30.9) and episode.wants(31.0)


@pytest.mark.parametrize(
    ("answer_names", "verdict"),
    [
        (20.0, Verdict.ANSWERED),  # the push in flight's own answer
        (20.0 + 5e-7, Verdict.ANSWERED),  # the same stamp through a decimal string
        (10.0, Verdict.IGNORED),  # a late answer to an earlier push (it timed out)
        (25.0, Verdict.HELD),  # another executor's, for a push this planner never sent
        (None, Verdict.ANSWERED),  # an answer that names no push: taken as this one's
    ],
)
def test_only_the_answer_naming_the_push_in_flight_ends_it(answer_names, verdict):
    episode = PushEpisode(ScriptedController([0.3, 0.2]), EpisodeConfig(push_timeout_s=5.0))
    episode.start(IMG, PX[:1], IMG, PX[:1])
    episode.plan(now_s=20.0)
    episode.push_sent(20.0, now_s=20.0)
    assert episode.push_answered(answer(21.0, answer_names), 21.0) is verdict
    ends_the_push = verdict is Verdict.ANSWERED
    assert episode.phase == (OBSERVING if ends_the_push else EXECUTING)
    if not ends_the_push:  # the push in flight still takes its own answer afterwards
        assert episode.push_answered(answer(22.0, 20.0), 22.0) is Verdict.ANSWERED
        assert not episode.wants(21.9) and episode.wants(22.0)


def test_without_an_answer_the_timeout_observes_frames_after_the_push():
    episode = PushEpisode(ScriptedController([0.3]), EpisodeConfig(push_timeout_s=5.0))
    episode.start(IMG, PX[:1], IMG, PX[:1])
    episode.plan(now_s=100.0)
    episode.push_sent(100.0, now_s=100.0)
    assert not episode.timed_out(104.9) and episode.phase == EXECUTING
    assert episode.timed_out(105.1) and episode.phase == OBSERVING
    assert not episode.wants(99.0) and episode.wants(100.0)
    assert not episode.timed_out(200.0)  # only once
    # the late answer to the push that timed out changes nothing
    assert episode.push_answered(answer(106.0, 100.0), 106.0) is Verdict.IGNORED


def test_a_push_given_up_when_its_executor_left_observes_frames_after_it_at_once():
    episode = PushEpisode(ScriptedController([0.3, 0.2]), EpisodeConfig(push_timeout_s=30.0))
    episode.start(IMG, PX[:1], IMG, PX[:1])
    assert not episode.give_up_push()  # nothing in flight
    episode.plan(now_s=100.0)
    episode.push_sent(100.0, now_s=100.0)
    assert episode.give_up_push() and episode.phase == OBSERVING  # 1 s later, not 30
    assert not episode.wants(99.0) and episode.wants(100.0)
    assert not episode.give_up_push() and not episode.timed_out(200.0)  # only once


def test_events_out_of_order_are_refused():
    episode = PushEpisode(ScriptedController([0.3]))
    with pytest.raises(RuntimeError, match="plan"):
        episode.plan()
    episode.start(IMG, PX[:1], IMG, PX[:1])
    with pytest.raises(RuntimeError, match="observation"):
        episode.observe(IMG, None)
    episode.plan()
    with pytest.raises(RuntimeError, match="plan"):
        episode.plan()


def test_external_estimates_drive_it_as_the_node_does():
    ctrl = ScriptedController([0.03], gain=0.02)
    reports = run(PushEpisode(ctrl, EpisodeConfig(success_m=0.02)), observe="set_observation")
    assert reports[-1].state == DONE and ctrl.observed == [("set", True)]


def test_config_is_validated():
    for bad in (
        dict(max_steps=0),
        dict(max_plan_failures=0),
        dict(push_timeout_s=0),
        dict(success_m=-1),
    ):
        with pytest.raises(ValueError):
            EpisodeConfig(**bad)


class LocatingController(ScriptedController):
    """Estimates on a line at x = distance (1 px = 1 m here), so detections can disagree."""

    def estimated_xy_m(self):
        return np.column_stack([self.d, np.zeros_like(self.d)])

    def pixels_to_metres(self, pixels):
        return np.asarray(pixels, float)

    def set_observation(self, rgb, centres_px):
        super().set_observation(rgb, centres_px)
        self.d = np.asarray(centres_px, float)[:, 0] if self.take_centres else self.d

    take_centres = False


def test_detections_that_contradict_done_keep_the_episode_running_and_say_why():
    ctrl = LocatingController([0.03, 0.03], gain=0.02)  # the estimate reaches 0.01 after 1 push
    episode = PushEpisode(ctrl, EpisodeConfig(success_m=0.02))
    episode.start(IMG, PX, IMG, PX)
    episode.plan()
    far = np.array([[0.01, 0.0], [0.15, 0.0]])  # object 1 is seen 0.14 m from its estimate
    report = episode.set_observation(IMG, PX, far)
    assert report.state == "running" and report.level == WARN and episode.phase == PLANNING
    assert "object 1's detection is 0.140 m from its estimate; not done" in report.message
    np.testing.assert_allclose(report.disagreement_m, [0.0, 0.14], atol=1e-9)
    episode.plan()
    unseen = np.array([[0.01, 0.0], [np.nan, np.nan]])  # an object not seen cannot veto
    assert episode.set_observation(IMG, PX, unseen).state == DONE


def test_reinitialise_takes_the_detections_as_the_estimate():
    ctrl = LocatingController([0.03], gain=0.02)
    ctrl.take_centres = False
    episode = PushEpisode(ctrl, EpisodeConfig(success_m=0.02, on_disagreement="reinitialise"))
    episode.start(IMG, PX[:1], IMG, PX[:1])
    episode.plan()
    ctrl.take_centres = True  # from now on set_observation takes the given centres as the estimate
    report = episode.set_observation(IMG, np.array([[0.01, 0.0]]), np.array([[0.2, 0.0]]))
    assert report.reinitialised and "re-initialised from the detections" in report.message
    assert report.state == "running" and abs(ctrl.d[0] - 0.2) < 1e-9
    with pytest.raises(ValueError, match="on_disagreement"):
        EpisodeConfig(on_disagreement="ignore")


def test_done_can_require_a_frame_whose_detections_were_checked():
    ctrl = LocatingController([0.03], gain=0.02)
    episode = PushEpisode(ctrl, EpisodeConfig(success_m=0.02, done_needs_detections=True))
    episode.start(IMG, PX[:1], IMG, PX[:1])
    episode.plan(now_s=1.0)
    waiting = episode.set_observation(IMG, PX[:1])  # no detections with this frame
    assert waiting.state == "running" and "waiting for a frame with detections" in waiting.message
    assert episode.phase == OBSERVING and episode.wants(2.0)
    assert episode.set_observation(IMG, PX[:1], np.array([[0.01, 0.0]])).state == DONE


def test_a_widened_search_is_said_in_the_running_status():
    controller = ScriptedController([0.05, 0.05])
    episode = PushEpisode(controller, EpisodeConfig(success_m=0.01, max_steps=3))
    episode.start(IMG, PX, IMG, PX)
    episode.plan()
    episode.push_sent(1.0, now_s=1.0)
    episode.push_answered(answer(None), 1.0)
    controller.widened = True  # as ObjectCentricMPC reports after a stall
    report = episode.set_observation(IMG, PX)
    assert report.state == "running" and "searched wider" in report.message
