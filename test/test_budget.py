"""The per-frame time budget (budget.py): the anytime PSO, the check cut to what fits, the state predictor.

No test here asserts how long anything takes: deadlines are set in the past (nothing fits) or far ahead (all
fits), and the check's cost model is set by hand, so the outcomes do not depend on the machine's speed."""

from __future__ import annotations

import time

import numpy as np
import pytest

from hand_pose_estimator.operator.synth_bag import synthesize
from hand_pose_estimator.operator.synthetic_operator import OperatorConfig
from hand_retarget_ros.method.budget import (
    WALL_CAP_FRACTION,
    BudgetConfig,
    CostModel,
    Deadline,
    Lateness,
    auto_fraction,
)
from hand_retarget_ros.method.in_flight import InFlight, StateClock
from hand_retarget_ros.method.pso import PSOConfig, pso_minimize
from hand_retarget_ros.method.retarget import RetargetConfig, Retargeter
from hand_retarget_ros.model.scene import SceneConfig
from hand_retarget_ros.model.sim import Simulator
from hand_retarget_ros.model.skeleton import CameraExtrinsics


def sphere(x: np.ndarray) -> np.ndarray:
    return np.sum((x - 0.3) ** 2, axis=1)


def test_pso_without_time_returns_the_initial_swarms_best() -> None:
    lo, hi = np.zeros(4), np.ones(4)
    init = np.full((1, 4), 0.3)  # the optimum, seeded
    r = pso_minimize(sphere, lo, hi, PSOConfig(swarm=8, iterations=50), np.random.default_rng(0), init, deadline=0.0)
    assert r.cut and r.iterations == 0 and r.evaluations == 8
    assert r.best_fitness == 0.0 and np.allclose(r.best, 0.3)


def test_pso_with_time_to_spare_is_the_unbudgeted_pso() -> None:
    lo, hi, cfg = np.zeros(4), np.ones(4), PSOConfig(swarm=8, iterations=30, patience=100)
    a = pso_minimize(sphere, lo, hi, cfg, np.random.default_rng(1))
    b = pso_minimize(sphere, lo, hi, cfg, np.random.default_rng(1), deadline=time.perf_counter() + 1e4)
    assert not b.cut and b.iterations == a.iterations == 30
    assert np.array_equal(a.best, b.best) and a.history == b.history


def test_budget_config_and_cost_model() -> None:
    assert BudgetConfig(fraction=0.6).seconds(1 / 60) == pytest.approx(0.6 / 60)
    assert BudgetConfig(budget_ms=7).seconds(1 / 60) == pytest.approx(0.007)
    assert BudgetConfig(fraction=0.6).seconds(None) == pytest.approx(0.6 / 30)  # before the rate is known
    # fraction 0: by the CPUs the process may use (one CPU: the other nodes share it and need their part)
    assert auto_fraction(1) < auto_fraction(2) == auto_fraction(16) <= 1
    assert BudgetConfig().seconds(1 / 60) == pytest.approx(auto_fraction() / 60)
    for bad in (dict(budget_ms=-1), dict(budget_ms=float("inf")), dict(fraction=-0.1), dict(fraction=1.5)):
        with pytest.raises(ValueError):
            BudgetConfig(**bad)
    c = CostModel()
    assert c.affordable(1e-6) == float("inf")  # unmeasured: the full work once
    c.update(0.01, 100)
    assert c.value == pytest.approx(1e-4) and c.affordable(0.005) == pytest.approx(50)
    c.update(0.02, 100)
    c.update(0.5, 100)  # one measurement the scheduler stretched: the median stays with the other two
    assert c.value == pytest.approx(2e-4)


@pytest.fixture(scope="module")
def grasp(hand):
    """Frames of a clean grasp where the hand is at the object (the check runs), and the sim state there."""
    res = synthesize("hands/mpl_right.yaml", SceneConfig(), OperatorConfig(seed=0), None, CameraExtrinsics())
    d = res.demo
    sim = Simulator(hand)
    sim.reset(d.object_pos, d.object_quat)
    rt = Retargeter(hand, RetargetConfig())
    dt = 1.0 / 60
    frames = []
    for k in range(len(d.skeleton_world)):
        target = rt.prepare(d.skeleton_world[k])
        state = sim.get_state()
        r = rt.refine(target, state)
        if r.checked and len(frames) < 3:
            frames.append((d.skeleton_world[k], state, rt.last.copy(), rt.pso.previous.copy()))
        sim.apply(r.actions)
        sim.step(dt)
        if len(frames) == 3:
            break
    assert frames, "the clean grasp reaches the object"
    return frames


def primed(hand, frame, cfg: RetargetConfig | None = None) -> Retargeter:
    """A retargeter with the warm start a replay had at ``frame``; its check at a 4 ms step (38 steps in 0.15 s)."""
    rt = Retargeter(hand, cfg or RetargetConfig(verify_timestep=0.004, verify_horizon=0.15))
    rt.last, rt.pso.previous = frame[2].copy(), frame[3].copy()
    return rt


def test_time_to_spare_changes_nothing(hand, grasp) -> None:
    x, state = grasp[0][:2]
    a, b = primed(hand, grasp[0]), primed(hand, grasp[0])
    ra = a.refine(a.prepare(x), state)
    dl = Deadline.after(1e4)
    rb = b.refine(b.prepare(x), state, deadline=dl)
    assert dl.cuts() == "none" and ra.checked == rb.checked >= 3  # the distinct candidates
    assert np.array_equal(ra.actions, rb.actions) and ra.iterations == rb.iterations


def test_no_time_left_still_answers_with_a_valid_pose(hand, grasp) -> None:
    x, state = grasp[0][:2]
    rt = primed(hand, grasp[0])
    rt.check_cost.value = 1.0  # one second per candidate-step: no check fits
    target = rt.prepare(x)
    dl = Deadline.after(0.0)
    r = rt.refine(target, state, deadline=dl)
    assert dl.cut == ["iterations", "horizon", "check"]
    assert r.iterations == 0 and r.checked == 0
    assert np.all(np.isfinite(r.actions)) and np.all(r.actions >= hand.lower) and np.all(r.actions <= hand.upper)


@pytest.mark.parametrize(
    ("share", "cut", "checked", "steps"),
    [
        (1.0, [], 4, 38),  # the whole check fits
        (0.75, ["horizon"], 4, 28),  # a shorter horizon: 4 x 28 of the 4 x 38 candidate-steps
        (0.3, ["horizon", "candidates"], 2, 19),  # half the horizon, the two candidates that come first
        (0.2, ["horizon", "check"], 0, 0),  # not even two at half the horizon: no check
    ],
)
def test_the_check_is_cut_to_what_fits(hand, grasp, share, cut, checked, steps) -> None:
    """The check's cost model says how many candidate-steps the time left affords (4 x 38 for the full one)."""
    x = grasp[0][0]
    rt = primed(hand, grasp[0])
    assert rt.verifier.nstep == 38  # 0.15 s at 4 ms
    per = 1e-3
    rt.check_cost.value = per
    ik = rt.prepare(x).center
    c = np.stack([ik, ik + 1e-3, rt.last, np.where(hand.is_base, ik, rt.last)])
    names = ["ik", "optimum", "previous", "grip"]
    dl = Deadline.after(share * 4 * 38 * per + 0.5 * per)  # that share of the full check, and half a step of slack
    fit = rt._fit_check(c, names, dl)
    assert dl.cut == cut
    if checked == 0:
        assert fit is None
        return
    got, got_names, k = fit
    assert len(got) == checked and k == steps
    if checked == 2:  # optimum and grip, in their original order
        assert np.array_equal(got, c[[1, 3]]) and got_names == ["optimum", "grip"]


def test_a_cpu_budget_counts_the_threads_cpu_not_the_wall_clock() -> None:
    """The automatic budget is of the thread's CPU time under a wall-clock cap: time the scheduler gives other
    processes (here: a sleep) does not use it up, and a fixed ``budget_ms`` stays a wall-clock budget."""
    wall_only, cpu = Deadline.after(0.05), Deadline.after(1e4, cpu_seconds=0.05)
    time.sleep(0.1)
    assert wall_only.left() < 0 and cpu.left() > 0.04 and cpu.cpu_left() > 0.04
    assert cpu.seconds() == pytest.approx(0.05) and cpu.used() < 0.2 and wall_only.cpu_left() == float("inf")
    assert Deadline.after(1e4, cpu_seconds=0.0).left() <= 0  # the CPU budget spent, wall time to spare
    auto = BudgetConfig(fraction=0.6).deadline(1 / 60)
    assert auto.seconds() == pytest.approx(0.6 / 60)
    assert auto.at - auto.start == pytest.approx(WALL_CAP_FRACTION / 60)  # the wall-clock cap
    fixed = BudgetConfig(budget_ms=7).deadline(1 / 60)
    assert fixed.cpu_at is None and fixed.seconds() == pytest.approx(0.007)


def test_the_check_fits_the_cpu_budget(hand, grasp) -> None:
    """With a CPU budget, what the check affords is the less of the wall-clock and the CPU-time cost models."""
    x = grasp[0][0]
    rt = primed(hand, grasp[0])
    per = 1e-3
    rt.check_cost.value, rt.check_cpu_cost.value = 1e-9, per  # the wall clock has time for all, the CPU does not
    ik = rt.prepare(x).center
    c = np.stack([ik, ik + 1e-3, rt.last, np.where(hand.is_base, ik, rt.last)])
    dl = Deadline.after(1e4, cpu_seconds=0.75 * 4 * 38 * per + 0.5 * per)
    got, _, k = rt._fit_check(c, ["ik", "optimum", "previous", "grip"], dl)
    assert dl.cut == ["horizon"] and len(got) == 4 and 19 <= k < 38


def test_the_check_has_a_window_of_its_own_past_the_budget(hand, grasp) -> None:
    """The automatic deadline lets the physics check run until ``check_latency_ms`` after the frame arrived
    (at most two intervals, never before the budget's own end): with the budget spent on both clocks, the
    full check still fits there; a frame that arrived late gets less of it."""
    period = 1 / 60
    on_time = BudgetConfig(fraction=0.6).deadline(period, start=100.0)
    assert on_time.check_at == pytest.approx(100.0 + 0.028)
    slow = BudgetConfig(fraction=0.6).deadline(1 / 10, start=100.0)
    assert slow.check_at == slow.at  # at 10 Hz the budget's own cap (95 ms) is later than the window
    assert BudgetConfig(fraction=0.6, check_latency_ms=50).deadline(period, start=100.0).check_at == pytest.approx(
        100.0 + 2 * period
    )
    late = BudgetConfig(fraction=0.6).deadline(period, start=100.0, waited_s=0.01)
    assert late.check_at == pytest.approx(100.0 + 0.018)
    very_late = BudgetConfig(fraction=0.6).deadline(period, start=100.0, waited_s=1.0)
    assert very_late.check_at == very_late.at  # never less than the budget's own wall-clock cap
    assert BudgetConfig(fraction=0.6, check_latency_ms=0).deadline(period).check_at is None
    assert BudgetConfig(budget_ms=7).deadline(period).check_at is None  # a fixed budget holds the check too
    with pytest.raises(ValueError, match="check_latency_ms"):
        BudgetConfig(check_latency_ms=-1)

    x = grasp[0][0]
    rt = primed(hand, grasp[0])
    per = 1e-4
    rt.check_cost.value = rt.check_cpu_cost.value = per
    ik = rt.prepare(x).center
    c = np.stack([ik, ik + 1e-3, rt.last, np.where(hand.is_base, ik, rt.last)])
    names = ["ik", "optimum", "previous", "grip"]
    spent = Deadline.after(0.0, cpu_seconds=0.0)
    assert rt._fit_check(c, names, spent) is None and spent.cut == ["horizon", "check"]
    window = Deadline.after(0.0, cpu_seconds=0.0)
    window.check_at = time.perf_counter() + 10.0
    got, _, k = rt._fit_check(c, names, window)
    assert window.cut == [] and len(got) == 4 and k == rt.verifier.nstep


def test_a_cut_check_ranks_and_returns_a_candidate(hand, grasp) -> None:
    x, state = grasp[1][:2]
    rt = primed(hand, grasp[1])
    per = 0.01  # s per candidate-step, as if the machine were very slow: the PSO's reserve is in the past
    rt.check_cost.value = per
    target = rt.prepare(x)
    dl = Deadline.after(2.5 * 19 * per)  # two candidates at half the horizon fit, three do not
    r = rt.refine(target, state, deadline=dl)
    assert dl.cut == ["iterations", "horizon", "candidates"] and r.checked == 2 and r.check_steps == 19
    assert np.all(np.isfinite(r.actions)) and np.all(r.actions >= hand.lower) and np.all(r.actions <= hand.upper)
    assert np.array_equal(rt.pso.previous, r.actions)  # the checked winner is the next frame's warm start


def test_predict_rolls_the_state_forward_through_the_commands_in_flight(hand, grasp) -> None:
    _, state, last, _ = grasp[2]
    rt = primed(hand, grasp[2])
    assert np.array_equal(rt.predict(state, []), state)
    assert np.array_equal(rt.predict(state, [(0.0, last)]), state)  # less than a step: the state itself
    ahead = rt.predict(state, [(0.02, last)])
    step = rt._predictor.model.opt.timestep
    assert ahead[0] == pytest.approx(state[0] + 5 * step)  # FULLPHYSICS starts with the time
    assert not np.allclose(ahead[1:], state[1:])
    # the same command in two segments is the same roll (up to the solver's warm start); another second command
    # is not, and short segments add up to whole steps instead of each being rounded away
    assert np.allclose(rt.predict(state, [(0.01, last), (0.01, last)]), ahead, atol=1e-4)
    assert not np.allclose(rt.predict(state, [(0.01, last), (0.01, hand.neutral_actions)])[1:], ahead[1:])
    assert rt.predict(state, [(0.4 * step, last)] * 5)[0] == pytest.approx(state[0] + 2 * step)
    capped = rt.predict(state, [(10.0, last)])
    assert capped[0] == pytest.approx(state[0] + 0.2, abs=step)  # at most MAX_LOOKAHEAD_S


def test_in_flight_schedule_is_the_state_ctrl_then_each_answer_from_its_publication() -> None:
    f = InFlight(keep_s=0.5)
    a, b, c = np.zeros(2), np.ones(2), np.full(2, 2.0)
    f.add(10.000, a)
    f.add(10.010, b)
    f.add(10.020, c)
    ctrl = np.full(2, -1.0)
    sched = f.schedule(10.005, ctrl, 10.030)  # a was sent before the state: its ctrl already
    assert [round(d, 6) for d, _ in sched] == [0.005, 0.010, 0.010]
    assert [x.tolist() for _, x in sched] == [ctrl.tolist(), b.tolist(), c.tolist()]
    sched = f.schedule(10.005, ctrl, 10.015)  # lands before c is sent: c is not in it
    assert [round(d, 6) for d, _ in sched] == [0.005, 0.005] and sched[-1][1].tolist() == b.tolist()
    assert f.schedule(10.030, ctrl, 10.030) == []
    f.add(11.0, a)  # older than keep_s is forgotten
    assert len(f.sent) == 1


def test_lateness_backs_the_budget_off_and_restores_it() -> None:
    lat, period = Lateness(), 1 / 60
    assert lat.update(5.0, period) == 1.0  # the first frame sets the clock offset: 5 s is no lateness
    for _ in range(20):
        lat.update(5.0 + 0.5 * period, period)  # every frame half an interval late
    assert lat.scale == lat.floor and lat.excess == pytest.approx(0.5 * period)
    assert BudgetConfig().seconds(period, lat.scale) == pytest.approx(lat.floor * auto_fraction() * period)
    assert BudgetConfig(budget_ms=7).seconds(period, lat.scale) == pytest.approx(0.007)  # a fixed budget is kept
    for _ in range(100):
        lat.update(5.0, period)  # on time again
    assert lat.scale == 1.0
    lat.update(float("nan"), period)
    assert lat.scale == 1.0


def test_state_clock_dates_a_state_by_its_least_delayed_delivery() -> None:
    c = StateClock(window_s=1.0)
    assert c.update(1.000, 101.002) == pytest.approx(101.002)  # the first: its receipt
    assert c.update(1.010, 101.011) == pytest.approx(101.011)  # a faster delivery sets the offset (100.001)
    # a state that waited 15 ms for a busy callback is dated when it was taken, not when it was read
    assert c.update(1.020, 101.036) == pytest.approx(101.021)
    assert c.update(2.500, 102.520) == pytest.approx(102.520)  # the fast one left the window: this one's offset
    assert c.update(0.010, 103.000) == pytest.approx(103.000)  # simulated time went back (a reset): starts over
