"""`hand-retarget synth`: a synthetic operator's grasp demonstration (or free hand motion) as a bag."""

from __future__ import annotations

import argparse

from hand_pose_estimator.accuracy import joint_errors
from hand_pose_estimator.noise_registry import NOISE_NAMES, make_noise, noise_arg
from hand_pose_estimator.operator.free_motion import (
    SEQUENCE_NAMES,
    concatenate,
    free_motion_sequences,
    write_motion_bag,
)
from hand_pose_estimator.operator.synth_bag import scene_for_object, synthesize, synthesize_depth_hpe, write_synth_bag
from hand_pose_estimator.operator.synthetic_operator import PLAN_ON, OperatorConfig
from hand_retarget_ros.cli.arguments import OBJECT_SHAPES, add_hand_scene_arguments
from hand_retarget_ros.config import load_scene


def add_synth_arguments(sub: argparse._SubParsersAction) -> None:
    s = sub.add_parser("synth", help="write a synthetic operator's grasp-and-lift demonstration as a rosbag2 (mcap)")
    s.add_argument("out_bag", help="output bag: a .mcap file or a rosbag2 directory")
    s.add_argument("--seed", type=int, default=0, help="randomises object placement, approach, timing, hand shape")
    s.add_argument("--object", choices=OBJECT_SHAPES, default="sphere", help="object to grasp")
    s.add_argument(
        "--noise",
        type=synth_noise_arg,
        default="hpe",
        help="a skeleton noise model on the ground truth, NAME or NAME:key=value,... or A+B "
        f"({', '.join(NOISE_NAMES)}; docs/noise_models.md); 'hpe' (default): depth-HPE-like jitter, drifting "
        "bias, fingertip outliers, dropped frames; 'depth-hpe': the real front end -- every frame rendered by the "
        "synthetic depth camera (sensor noise on) and estimated by the shipped HPE network (~30 ms/frame on CPU)",
    )
    s.add_argument("--rate", type=float, default=60.0, help="skeleton rate in Hz (default 60, the paper's)")
    s.add_argument(
        "--motion",
        choices=["grasp", "free"],
        default="grasp",
        help="grasp: reach, grasp and lift the object (the default); free: an independent human hand moving through "
        "its range of motion (finger by finger, thumb opposition, fist, spread, wrist, a random mix), no object, "
        "for fidelity checks (`replay --method ik` and bench/bench_fidelity.py)",
    )
    s.add_argument(
        "--sequences",
        default="",
        help=f"--motion free: comma-separated subset of {','.join(SEQUENCE_NAMES)} (default: all, in that order)",
    )
    s.add_argument(
        "--operator",
        choices=PLAN_ON,
        default="robot",
        help="where the grasp is planned: robot (default) = on the --hand model, played on human bone lengths "
        "(eq. 7's rescale gives that hand its planned grasp back; the human's longer fingers reach 9-18 mm into the "
        "object) | human = on the operator's own hand, fingertips on the object's surface as a person's rest, the "
        "same demonstration whatever --hand (docs/hands.md)",
    )
    s.add_argument("--overwrite", action="store_true", help="replace OUT_BAG if it exists")
    add_hand_scene_arguments(s)
    s.set_defaults(func=cmd_synth)


def synth_noise_arg(spec: str) -> str:
    """``synth --noise``: 'depth-hpe' or a skeleton noise spec (:func:`noise_arg`)."""
    if spec == "depth-hpe":
        return spec
    try:
        return noise_arg(spec)
    except argparse.ArgumentTypeError as e:
        unknown_model = spec.partition(":")[0] not in NOISE_NAMES
        raise argparse.ArgumentTypeError(f"{e}, or depth-hpe" if unknown_model else str(e)) from None


def synth_free_motion(a: argparse.Namespace) -> int:
    """``synth --motion free``: the free-motion sequences of one subject (independent human hand), no object task."""
    if a.noise == "depth-hpe":
        raise ValueError("--motion free takes a skeleton noise model (depth-hpe renders the grasp demonstration only)")
    setup = load_scene(a.scene)
    names = tuple(a.sequences.split(",")) if a.sequences else SEQUENCE_NAMES
    unknown = sorted(set(names) - set(SEQUENCE_NAMES))
    if unknown:
        raise ValueError(f"--sequences: unknown {', '.join(unknown)}; choose from {', '.join(SEQUENCE_NAMES)}")
    seq = concatenate(free_motion_sequences(a.rate, a.seed, names=names))
    noise = make_noise(a.noise)
    dropped = write_motion_bag(
        a.out_bag, seq, setup.camera, setup.camera_frame_id, overwrite=a.overwrite, noise=noise, seed=a.seed
    )
    n = len(seq.keypoints)
    print(
        f"wrote {a.out_bag}: {n} skeleton frames at {a.rate:g} Hz ({n / a.rate:.1f} s), free motion "
        f"({', '.join(names)}), noise {a.noise}, {dropped} dropped frames"
    )
    return 0


def cmd_synth(a: argparse.Namespace) -> int:
    if a.motion == "free":
        return synth_free_motion(a)
    setup = load_scene(a.scene)
    scene, camera, frame_id = scene_for_object(setup.scene, a.object), setup.camera, setup.camera_frame_id
    op = OperatorConfig(seed=a.seed, rate_hz=a.rate, plan_on=a.operator)
    if a.noise == "depth-hpe":
        res = synthesize_depth_hpe(a.hand, scene, op, camera, progress=True)
        err = joint_errors(res.noisy_cam[~res.dropped], camera.to_camera(res.demo.skeleton_world)[~res.dropped])
        hpe = f" (HPE mean joint error {err.mean():.1f} mm)" if err.size else ""
    else:
        res = synthesize(a.hand, scene, op, make_noise(a.noise), camera)
        hpe = ""
    write_synth_bag(a.out_bag, res, camera, frame_id, overwrite=a.overwrite)
    n = len(res.demo.stamps_ns)
    print(
        f"wrote {a.out_bag}: {n} skeleton frames at {a.rate:g} Hz ({n / a.rate:.1f} s), object {a.object}, "
        f"noise {a.noise}, {int(res.dropped.sum())} dropped frames{hpe}"
    )
    return 0
