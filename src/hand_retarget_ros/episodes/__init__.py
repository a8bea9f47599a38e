"""Episodes: replaying, recording and scoring demonstrations (no ROS).

- ``replay``: a skeleton bag through the retargeter and the simulator, offline.
- ``metrics``: the paper's §6.2 grasp metrics: lifting frames, lifting ratio, success.
- ``fidelity``: how closely a retargeted motion follows the human's finger flexion.
- ``metadata``: the episode metadata and statistics written beside a bag.
- ``recorder``: the recorder node's episode state machine.
- ``splits``: limits on how often the recorder splits episodes.
"""

__all__ = ["fidelity", "metadata", "metrics", "recorder", "replay", "splits"]
