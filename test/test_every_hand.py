"""What lets a hand other than the default grasp from the same demonstrations, each derived from the hand's model:
contact measured from the fingertip pads' surface, and a physics check whose previous answer cannot hold the hand
away from the operator's arm."""

from __future__ import annotations

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")
pytest.importorskip("gymnasium_robotics")

from hand_retarget_ros.config import ConfigError, load_scene  # noqa: E402
from hand_retarget_ros.method.particles import KinematicEvaluator  # noqa: E402
from hand_retarget_ros.method.retarget import RetargetConfig, Retargeter  # noqa: E402
from hand_retarget_ros.model.hand_model import HandMapping, HandModel  # noqa: E402
from hand_retarget_ros.model.reach import REACH_TOLERANCE, palm_reach  # noqa: E402
from hand_retarget_ros.model.sim import Simulator  # noqa: E402

SCENE = load_scene().scene


@pytest.fixture(scope="module")
def hands() -> dict[str, HandModel]:
    return {n: HandModel(f"hands/{n}_right.yaml", SCENE) for n in ("mpl", "shadow", "adroit")}


def test_pad_depths_come_from_the_fingertip_geoms(hands) -> None:
    """The MPL hand's tip sites sit on its pads; the Shadow's and Adroit's S_*tip sites sit ~5 mm (the thumb's
    ~8 mm) inside them. The optimiser's contact distances are measured from the pads' surface."""
    mpl, shadow, adroit = (hands[n].task_pad_depth[1:] for n in ("mpl", "shadow", "adroit"))
    assert mpl.max() < 0.004 and np.all(mpl[1:] < 1e-3), mpl
    for depth in (shadow, adroit):
        assert np.all((depth > 0.004) & (depth < 0.01)) and depth[0] > depth[1:].max(), depth
    hand = hands["shadow"]
    sim = Simulator(hand)
    sim.reset()
    ev = KinematicEvaluator(hand)
    ev.set_state(sim.get_state())
    np.testing.assert_allclose(ev.state_distances(), sim.signed_distances() - hand.task_pad_depth, atol=1e-9)


def test_a_previous_answer_keeps_to_the_box_around_this_frames_ik(hands) -> None:
    """The check's 'previous' candidate used to keep its global DoFs wherever they were: once it won, it could win
    every frame and hold the hand at the table while the operator lifted (the Adroit hand, 0 of 9 lifts)."""
    hand = hands["adroit"]
    sim = Simulator(hand)
    sim.reset()
    rt = Retargeter(hand, RetargetConfig())
    target = rt.prepare(hand.keypoints(sim.data))
    ik = hand.clip(target.center)
    stuck = ik.copy()
    up = hand.actuator_names.index("ARTy")
    stuck[up] -= 0.2  # 20 cm below where the operator's arm is now (the box: 8 cm, 20 % of ARTy's range)
    rt.last = stuck
    cands, names = rt._candidates(target, ik + 1e-3)
    previous = cands[names.index("previous")]
    half = rt.pso.half
    assert np.all(np.abs(previous - ik)[hand.is_base] <= half[hand.is_base] + 1e-12)
    assert previous[up] == pytest.approx(ik[up] - half[up])
    np.testing.assert_array_equal(previous[~hand.is_base], stuck[~hand.is_base])  # the fingers stay the grip's
    rt.close()


def test_a_base_that_cannot_reach_the_object_is_refused_at_load(hands) -> None:
    """Each shipped hand's base brings its palm point to the ball; a mapping whose base ranges keep the hand 25 cm
    up is refused when it is loaded into the scene, with the reason, and loads without a scene (nothing to reach).
    A joint range narrower than its actuator's ctrlrange (``joint_ranges``) bounds the actions too."""
    for name, hand in hands.items():
        dist, actions = palm_reach(hand)
        assert dist <= REACH_TOLERANCE, (name, dist)
        assert np.all((actions >= hand.lower) & (actions <= hand.upper)), name
    mp = HandMapping.from_yaml("config/hands/mpl_right.yaml")
    high = HandMapping(**{**mp.__dict__, "joint_ranges": {"base_z": [0.25, 0.3]}})
    with pytest.raises(ConfigError, match="cannot bring the palm point within 4 cm of the object") as e:
        HandModel(high, SCENE)
    assert "base_z [0.25, 0.3]" in str(e.value) and e.value.key == "joint_ranges"
    free = HandModel(high)
    k = free.actuator_names.index("base_z")
    assert (free.lower[k], free.upper[k]) == (0.25, 0.3)
