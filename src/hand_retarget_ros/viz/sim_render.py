"""``RenderWorker``: offscreen camera images of a running simulation, rendered in a thread of their own."""

from __future__ import annotations

import os
import threading
from collections.abc import Callable

import mujoco
import numpy as np


class RenderWorker(threading.Thread):
    """Renders snapshots of the sim in its own thread (the GL context lives there), so that a slow
    (software) renderer does not hold up the physics; a frame is skipped while the last one renders."""

    def __init__(
        self,
        model: mujoco.MjModel,
        width: int,
        height: int,
        camera: str,
        publish: Callable[[np.ndarray], None],
        logger: object,
    ):
        super().__init__(daemon=True, name="sim_render")
        self.model, self.size, self.camera = model, (height, width), camera
        self.publish, self.logger = publish, logger
        self.snap = mujoco.MjData(model)
        self.lock = threading.Lock()
        self.fresh = threading.Event()
        self.stopping = False
        vis = model.vis.global_
        vis.offwidth, vis.offheight = max(vis.offwidth, width), max(vis.offheight, height)
        self.start()

    def offer(self, data: mujoco.MjData) -> None:
        if self.lock.acquire(blocking=False):
            try:
                mujoco.mj_copyData(self.snap, self.model, data)
            finally:
                self.lock.release()
            self.fresh.set()

    def stop(self) -> None:
        self.stopping = True
        self.fresh.set()
        self.join(timeout=2.0)

    def run(self) -> None:
        try:
            renderer = mujoco.Renderer(self.model, *self.size)
        except Exception as e:  # noqa: BLE001 - no usable GL here: run without images
            self.logger.error(f"offscreen rendering disabled (MUJOCO_GL={os.environ.get('MUJOCO_GL')}): {e}")
            return
        try:
            while not self.stopping:
                if not self.fresh.wait(0.5):
                    continue
                self.fresh.clear()
                with self.lock:
                    renderer.update_scene(self.snap, camera=self.camera)
                    rgb = renderer.render()
                self.publish(rgb)
        except Exception as e:  # noqa: BLE001
            if not self.stopping:
                self.logger.error(f"offscreen rendering failed, disabled: {e}")
        finally:
            renderer.close()
