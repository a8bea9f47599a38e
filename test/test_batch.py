"""replay-batch and the batch runner (hand_retarget_ros.batch): each task equals `hand-retarget replay` of its bag and
setting, in-process and on a real Ray cluster on loopback; a corrupt bag is its own error row; a task whose worker
dies is retried; importing the package does not import Ray."""

from __future__ import annotations

import contextlib
import io
import json
import subprocess
import sys
from pathlib import Path

import pytest

from batch_helpers import TEST_DIR, die_always, die_once, failed
from hand_pose_estimator.operator.synth_bag import SynthResult, synthesize, write_synth_bag
from hand_pose_estimator.operator.synthetic_operator import OperatorConfig
from hand_retarget_ros.bags.read import read_topic_arrays
from hand_retarget_ros.batch.cluster import LoopbackCluster
from hand_retarget_ros.batch.grid import grid_settings, parse_axis
from hand_retarget_ros.batch.runner import RunConfig, map_tasks
from hand_retarget_ros.cli import main
from hand_retarget_ros.model.scene import SceneConfig
from hand_retarget_ros.model.skeleton import CameraExtrinsics

HAND = "hands/mpl_right.yaml"
CAM = CameraExtrinsics()
FRAME = "camera_depth_optical_frame"
#: a small Hybrid PSO (the method flags of every task here), swept over ω_task
FLAGS = ["--method", "hybrid", "--eval", "kinematic", "--swarm", "6", "--iters", "4"]
W_TASKS = ("0.5", "0.8")


def sliced(res: SynthResult, a: int, b: int) -> SynthResult:
    d = res.demo
    demo = type(d)(
        d.stamps_ns[a:b] - d.stamps_ns[a], d.skeleton_world[a:b], d.intent[a:b], d.object_pos, d.object_quat, d.shape
    )
    return SynthResult(demo, res.noisy_cam[a:b], res.dropped[a:b])


@pytest.fixture(scope="module")
def bags(tmp_path_factory) -> tuple[list[Path], Path]:
    """Three short operators (40 frames around the grasp, seeds 0..2) and one corrupt bag, in one folder."""
    root = tmp_path_factory.mktemp("bags")
    good = []
    for seed in range(3):
        res = synthesize(HAND, SceneConfig(), OperatorConfig(seed=seed), None, CAM)
        good.append(root / f"op{seed}.mcap")
        write_synth_bag(good[-1], sliced(res, 130, 170), CAM, FRAME)
    corrupt = root / "corrupt.mcap"
    corrupt.write_bytes(b"\x89MCAP0\r\n this is not a bag")
    return good, corrupt


def replay_json(*args: str) -> dict:
    """`hand-retarget replay ... --json` in this process: its metrics."""
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["replay", *args, "--json", "--no-progress"]) == 0
    return json.loads(out.getvalue().strip().splitlines()[-1])


@pytest.fixture(scope="module")
def ref_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("ref")


@pytest.fixture(scope="module")
def reference(bags, ref_dir) -> dict[tuple[str, str], dict]:
    """(bag name, setting) -> the metrics of a plain `replay` of it (and its output bag in ref_dir, for op0)."""
    good, _ = bags
    out = ref_dir
    ref = {}
    for bag in good:
        for w in W_TASKS:
            extra = [str(out / f"{bag.stem}_{w}.mcap")] if bag.stem == "op0" else []
            ref[bag.stem, f"w_task={w}"] = replay_json(str(bag), *extra, *FLAGS, "--w-task", w)
    return ref


def run_batch(*args: str) -> tuple[int, dict]:
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        rc = main(["replay-batch", *args, "--json", "--no-progress"])
    return rc, json.loads(out.getvalue().strip().splitlines()[-1])


def check_batch(rc: int, doc: dict, out: Path, bags, reference, ref_dir: Path | None = None) -> None:
    """The batch's rows equal the plain replays; the corrupt bag has its error; summary.json holds it all."""
    good, corrupt = bags
    assert rc == 1  # a task failed
    rows = {(Path(r["bag"]).stem, r["setting"]): r for r in doc["results"]}
    assert len(rows) == 4 * len(W_TASKS) == len(doc["results"])
    assert [s["name"] for s in doc["settings"]] == [f"w_task={w}" for w in W_TASKS]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"]
    full = {(Path(r["bag"]).stem, r["setting"]): r for r in summary["results"]}
    for key, m in reference.items():
        row = rows[key]
        assert row["error"] is None, row
        assert (row["lifting_ratio"], row["success"], row["max_lift"]) == (
            m["lifting_ratio"],
            m["success"],
            m["max_lift"],
        )
        same = {k: v for k, v in full[key]["metrics"].items() if k != "fps"}
        assert same == {k: v for k, v in m.items() if k != "fps"}, key
        assert (out / key[0] / key[1] / "metrics.json").is_file()
    for w in W_TASKS:
        bad = rows["corrupt", f"w_task={w}"]
        assert bad["lifting_ratio"] is None and "BagError" in bad["error"] and str(corrupt) in bad["error"]
        assert (out / "corrupt" / f"w_task={w}" / "error.json").is_file()
    if ref_dir is not None:  # the output bag too: the same actions, frame by frame
        ours = read_topic_arrays(out / "op0" / "w_task=0.8" / "replay.mcap", "/hand_model/actions")
        theirs = read_topic_arrays(ref_dir / "op0_0.8.mcap", "/hand_model/actions")
        assert [(t, list(m.position)) for t, m in ours] == [(t, list(m.position)) for t, m in theirs]


def test_in_process_batch_equals_replay(tmp_path: Path, bags, reference, ref_dir) -> None:
    """--workers 1 (no Ray): bags x ω_task each equal to `replay`; the corrupt bag reported, the others complete."""
    good, corrupt = bags
    out = tmp_path / "batch"
    rc, doc = run_batch(str(good[0].parent), "--out", str(out), *FLAGS, "--grid", "w_task=" + ",".join(W_TASKS))
    assert doc["workers"] == 1
    check_batch(rc, doc, out, bags, reference, ref_dir)


@pytest.fixture(scope="module")
def cluster():
    """A real Ray head on 127.0.0.1 with 2 CPUs, test/ on its workers' path; stopped (by process id) at the end."""
    with LoopbackCluster(cpus=2, pythonpath=(str(TEST_DIR),)) as head:
        yield head


def test_loopback_cluster(tmp_path: Path, bags, reference, ref_dir, cluster: LoopbackCluster) -> None:
    """A real Ray head on 127.0.0.1 (2 CPUs): replay-batch --ray of three bags + a corrupt one equals in-process
    replay; a task whose worker dies is retried (max_retries), one that always dies becomes an error result."""
    good, corrupt = bags
    out = tmp_path / "batch"
    args = [*map(str, good), str(corrupt), "--out", str(out), *FLAGS, "--grid", "w_task=" + ",".join(W_TASKS)]
    rc, doc = run_batch(*args, "--ray", cluster.address)
    assert doc["workers"] == 2  # the cluster's CPUs
    check_batch(rc, doc, out, bags, reference, ref_dir)

    cfg = RunConfig(address=cluster.address, max_retries=1, progress=False)
    markers = [str(tmp_path / "once"), str(tmp_path / "always")]
    got = dict(map_tasks(die_once, markers[:1], cfg, failed))
    assert got == {0: "ok"} and Path(markers[0]).read_text() == "died once"
    cfg0 = RunConfig(address=cluster.address, max_retries=0, progress=False)
    got = dict(map_tasks(die_always, markers[1:], cfg0, failed))
    assert got[0].startswith("failed: ") and "Error" in got[0], got


def policy_eval_json(*args: str) -> dict:
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["policy", "eval", "--episodes", "3", "--max-episode-steps", "12", "--json", *args]) == 0
    return json.loads(out.getvalue().strip().splitlines()[-1])


def test_policy_eval_on_the_cluster_equals_in_process(cluster: LoopbackCluster) -> None:
    """`policy eval --ray`: the shipped checkpoint's episodes on the loopback cluster, the serial result."""
    serial = policy_eval_json()
    on_ray = policy_eval_json("--ray", cluster.address)
    assert on_ray == serial and serial["episodes"] == 3


def test_demos_collect_on_the_cluster_equals_serial(tmp_path: Path, cluster: LoopbackCluster) -> None:
    """`demos collect --ray`: the same episodes kept, with the same actions, as in this process."""
    out = {}
    for name, extra in (("serial", []), ("ray", ["--ray", cluster.address])):
        out[name] = tmp_path / name
        args = ["demos", "collect", "--episodes", "2", "--out", str(out[name]), "--keep-failed", "--seed", "3"]
        assert main([*args, *extra]) == 0
    names = sorted(p.name for p in out["serial"].iterdir())
    assert names == sorted(p.name for p in out["ray"].iterdir()) and len(names) == 2
    for n in names:
        a, b = (read_topic_arrays(out[k] / n, "/hand_model/actions") for k in ("serial", "ray"))
        assert len(a) > 50 and [(t, list(m.position)) for t, m in a] == [(t, list(m.position)) for t, m in b], n


def test_import_does_not_import_ray() -> None:
    code = (
        "import sys, hand_retarget_ros, hand_retarget_ros.cli, hand_retarget_ros.batch.runner;"
        "print('ray' in sys.modules)"
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == "False"


def test_grid_settings_follow_replay_flags() -> None:
    """ω_pose follows each ω_task unless given; a field path or flag name names the same parameter."""
    base = {"w_task": 0.8, "w_pose": None, "swarm": 15}
    s = grid_settings(base, [parse_axis("weights.w_task=0,0.5"), parse_axis("iters=3")])
    assert [x.name for x in s] == ["w_task=0,iterations=3", "w_task=0.5,iterations=3"]
    assert [(x.config.weights.w_task, x.config.weights.w_pose, x.config.pso.iterations) for x in s] == [
        (0.0, 1.0, 3),
        (0.5, 0.5, 3),
    ]
    fixed = grid_settings({**base, "w_pose": 0.3}, [parse_axis("w_task=0.5")])
    assert fixed[0].config.weights.w_pose == 0.3
    assert parse_axis("gating=true,false").values == (True, False)
    assert parse_axis("method=ik,hybrid").values == ("ik", "hybrid")


@pytest.mark.parametrize(
    ("grid", "message"),
    [
        ("bogus=1,2", "unknown parameter 'bogus'"),
        ("swarm=0,4", "swarm must be in [1, 10000]"),
        ("method=ik,magic", "method must be one of"),
        ("w_task", "expected KEY=V1,V2"),
        ("seed=1,1", "a value given twice"),
    ],
)
def test_bad_grid_is_an_argparse_error(tmp_path: Path, capsys, grid: str, message: str) -> None:
    with pytest.raises(SystemExit) as e:
        main(["replay-batch", str(tmp_path), "--out", str(tmp_path / "o"), "--grid", grid])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert "--grid" in err and message in err, err


def test_batch_refusals(tmp_path: Path, bags, capsys) -> None:
    """An axis swept twice, a folder without bags, an earlier batch's OUT: one error line, exit 2, nothing run."""
    good, _ = bags
    cases = [
        ([str(good[0]), "--grid", "w_task=0.5", "--grid", "weights.w_task=0.8"], "w_task swept twice"),
        ([str(tmp_path)], "no bags in this folder"),
    ]
    for args, message in cases:
        assert main(["replay-batch", *args, "--out", str(tmp_path / "o")]) == 2
        assert message in capsys.readouterr().err
    (tmp_path / "o").mkdir(exist_ok=True)
    (tmp_path / "o" / "summary.json").write_text("{}")
    assert main(["replay-batch", str(good[0]), "--out", str(tmp_path / "o"), "--method", "ik"]) == 2
    assert "pass --overwrite" in capsys.readouterr().err
