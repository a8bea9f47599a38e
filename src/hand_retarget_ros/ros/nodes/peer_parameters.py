"""Other nodes' parameters for the recorder's episode metadata: fetched by service, and what they say of the run."""

from __future__ import annotations

import time
from typing import Any

from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import GetParameters, ListParameters
from rclpy.node import Node

from hand_retarget_ros.config import load_scene


def param_value(v: Any) -> Any:
    """Python value of an rcl_interfaces/ParameterValue."""
    t = v.type
    if t == ParameterType.PARAMETER_BOOL:
        return bool(v.bool_value)
    if t == ParameterType.PARAMETER_INTEGER:
        return int(v.integer_value)
    if t == ParameterType.PARAMETER_DOUBLE:
        return float(v.double_value)
    if t == ParameterType.PARAMETER_STRING:
        return str(v.string_value)
    if t == ParameterType.PARAMETER_BYTE_ARRAY:
        return [int(b) if not isinstance(b, bytes) else b[0] for b in v.byte_array_value]
    if t == ParameterType.PARAMETER_BOOL_ARRAY:
        return [bool(b) for b in v.bool_array_value]
    if t == ParameterType.PARAMETER_INTEGER_ARRAY:
        return [int(b) for b in v.integer_array_value]
    if t == ParameterType.PARAMETER_DOUBLE_ARRAY:
        return [float(b) for b in v.double_array_value]
    if t == ParameterType.PARAMETER_STRING_ARRAY:
        return [str(b) for b in v.string_array_value]
    return None


class ParameterFetcher:
    """The parameters of the ``names`` nodes (relative names resolve in ``node``'s namespace), in ``params``.

    :meth:`fetch` asks every node that is up for its parameters (list, then get); :meth:`poll`, called from a
    timer, collects the answers and asks again, at most once a second, until every node answered once (no
    done-callbacks: no executor tasks to outlive a shutdown).
    """

    def __init__(self, node: Node, names: list[str]) -> None:
        self.node = node
        self.names = names
        self.params: dict[str, dict[str, Any]] = {}  # node name -> parameter name -> value
        self._clients: dict[str, tuple[Any, Any]] = {}
        self._pending: dict[str, tuple[str, Any, list[str], float]] = {}  # node -> (stage, future, names, t)
        self._last_fetch = 0.0

    def fetch(self) -> None:
        """Ask every node that is up and not already asked for its parameter list."""
        for name in self.names:
            if name in self._pending:
                continue
            clients = self._clients.get(name)
            if clients is None:  # a relative node name resolves in this node's namespace
                clients = (
                    self.node.create_client(ListParameters, f"{name}/list_parameters"),
                    self.node.create_client(GetParameters, f"{name}/get_parameters"),
                )
                self._clients[name] = clients
            if not clients[0].service_is_ready():
                continue
            self._pending[name] = ("list", clients[0].call_async(ListParameters.Request()), [], time.monotonic())

    def poll(self) -> None:
        """Take the answers that arrived: a list asks for the values, the values go into ``params``."""
        now = time.monotonic()
        for name, (stage, fut, names, t0) in list(self._pending.items()):
            if not fut.done():
                if now - t0 > 5.0:  # the node went away mid-call
                    self._pending.pop(name)
                continue
            self._pending.pop(name)
            try:
                res = fut.result()
            except Exception:  # noqa: BLE001 - the node went away
                continue
            if stage == "list":
                names = [n for n in res.result.names if n != "use_sim_time"]
                req = GetParameters.Request(names=names)
                self._pending[name] = ("get", self._clients[name][1].call_async(req), names, now)
            else:
                self.params[name] = {n: param_value(v) for n, v in zip(names, res.values)}
        if not self._pending and not all(n in self.params for n in self.names):
            if now - self._last_fetch >= 1.0:  # retry until every node answered once
                self._last_fetch = now
                self.fetch()


def _scene_object(scene_yaml: str) -> str | None:
    """Object shape named by a scene YAML (as the sim node resolves it), or None."""
    try:
        return load_scene(scene_yaml).scene.object.shape
    except Exception:  # noqa: BLE001 - metadata only
        return None


def describe_run(node_params: dict[str, dict[str, Any]], info: dict[str, Any], namespace: str) -> dict[str, Any]:
    """object / method / eval / parameters / info / namespace for the episode metadata (what is known now).

    A key of ``info`` (the ``episode_info`` parameter) wins; else the sim's and the retargeter's parameters.
    """
    # the sim and the retargeter by their parameters, so that renamed nodes (launch arguments) still count
    sim = next((p for p in node_params.values() if "physics_dt" in p), {})
    ret = next((p for p in node_params.values() if "eval_mode" in p), {})

    def pick(key: str, *cands: tuple[dict[str, Any], str]) -> Any:
        if key in info:
            return info[key]
        for params, name in cands:
            if name in params:
                return params[name]
        return None

    obj = pick("object", (sim, "object"), (sim, "object_shape"), (ret, "object"))
    if obj is None and sim.get("scene_yaml"):
        obj = _scene_object(str(sim["scene_yaml"]))
    return {
        "object": obj,
        "method": pick("method", (ret, "method")),
        "eval": pick("eval", (ret, "eval"), (ret, "eval_mode")),
        "parameters": dict(node_params),
        "info": dict(info),
        "namespace": namespace,
    }
