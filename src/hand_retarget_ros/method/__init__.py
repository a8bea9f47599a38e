"""The method: skeleton -> actuator targets (the paper's Algorithm 1, no ROS).

- ``ik``: damped least-squares inverse kinematics of the rescaled skeleton (the Hybrid's starting point).
- ``particles``: the swarm's particle evaluators, kinematic or physics (batched ``mujoco.rollout``).
- ``pso``: PSO updates (eq. 1-2), the anytime ``pso_minimize`` and the Hybrid PSO.
- ``budget``: the live per-frame time budget: deadline, cost model, lateness control.
- ``retarget``: ``RetargetConfig`` and the one stateful ``Retargeter`` that live nodes, replay and benches share.
- ``parameters``: the one table of the retarget parameters (name, default, description, range, read-only), from
  which retarget_node's declarations, ``retarget_config``, the diagnostics listing, ``replay``'s flags and the
  YAML check are generated.
- ``replay_flags``: ``replay``'s flags from that table, and the parameter sets and configs they give.
"""

__all__ = ["budget", "ik", "parameters", "particles", "pso", "replay_flags", "retarget"]
