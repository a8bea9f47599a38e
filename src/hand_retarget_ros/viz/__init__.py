"""Pictures and exports: videos, plots, scene markers, frames and URDF (no ROS messages).

- ``episode_video``: ``EpisodeVideo``, offscreen MuJoCo video of a simulated episode.
- ``sim_render``: ``RenderWorker``, offscreen camera images of a running simulation in a thread of their own.
- ``bag_video``: ``write_bag_video``, the side-by-side video of a recorded bag.
- ``plots``: a recorded episode over time as one PNG.
- ``markers``: the scene's collision geoms as display primitives.
- ``frames``: the scene's coordinate frames as a TF tree.
- ``urdf_export``: a compiled hand as URDF.
- ``foxglove_scene``: the graph's messages as Foxglove messages (foxglove_node's live view).
"""

__all__ = ["bag_video", "episode_video", "foxglove_scene", "frames", "markers", "plots", "sim_render", "urdf_export"]
