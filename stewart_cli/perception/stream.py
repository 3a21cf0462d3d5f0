"""The camera on the hardware backend: capture and perception on their own thread.

The control loop is synchronous, but a 90 Hz camera cannot wait for it: a background thread
reads every frame, runs the perception pipeline (about 5 ms a frame) and keeps the latest
*published* observation (45 Hz), stamped on the platform's clock at the moment the frame was
read. ``latest()`` never blocks and never returns a value the pipeline did not publish. Recorded
footage (a video, a folder of frames or one image) is paced at its frame rate, so it stands in
for a camera; at its end the frames not yet published are, and the last observation stays.

``start()`` returns once the first observation is published (or the camera failed), waiting at
most ``FIRST_OBSERVATION_S``: a command that reads once right after connecting (`stewart
status`) then reports what the camera sees, not an empty "not seen" from before the first frame;
a camera that delivers nothing by then is reported as not seeing the plate.
"""

from __future__ import annotations

import logging
import threading
import time

from stewart_cli.errors import StewartError
from stewart_cli.perception.camera_config import CameraConfig
from stewart_cli.perception.pipeline import Perception
from stewart_cli.platform.camera import FrameSource
from stewart_cli.platform.types import Clock, Observation

log = logging.getLogger(__name__)
FIRST_OBSERVATION_S = 1.0


class CameraStream:
    def __init__(self, source: int | str, config: CameraConfig, clock: Clock):
        self._source_name = source
        self._config = config
        self._clock = clock
        self._latest = Observation(stamp=0.0, plate_pose=None)
        self._stop = threading.Event()
        self._first = threading.Event()  # set at the first publication, or when the thread ends
        self._thread: threading.Thread | None = None
        self._source: FrameSource | None = None
        self.error: Exception | None = None  # why the thread stopped early, if it did
        self.frames = 0

    def start(self, wait_s: float = FIRST_OBSERVATION_S) -> None:
        """Open the source (raises a one-line BackendError if it cannot), start the thread and
        wait up to ``wait_s`` for its first published observation; raises what stopped the
        thread if it failed in that time."""
        perception = Perception(self._config)
        width, height = self._config.image_size
        self._source = FrameSource(self._source_name, width, height, self._config.image.fps)
        self._thread = threading.Thread(target=self._run, args=(perception,), name="camera",
                                        daemon=True)
        self._thread.start()
        self._first.wait(wait_s)
        if self.error is not None:
            self.stop()
            raise self.error

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        if self._source is not None:
            self._source.close()

    def latest(self) -> Observation:
        """The newest published observation; raises what stopped the thread, if anything did."""
        if self.error is not None:
            raise self.error
        return self._latest

    @property
    def dropped(self) -> int:
        return 0 if self._source is None else self._source.dropped

    def _run(self, perception: Perception) -> None:
        period = 1.0 / self._source.fps
        next_frame = time.perf_counter()
        dropped = 0
        try:
            while not self._stop.is_set():
                frame = self._source.read()
                if frame is None:  # end of recorded footage: its last frames are seen too
                    perception.flush()
                    self._take_published(perception)
                    return
                if not self._source.live:  # pace footage like a camera
                    next_frame += period
                    time.sleep(max(0.0, next_frame - time.perf_counter()))
                try:
                    perception.process(frame.image, self._clock.now())
                except StewartError as exc:  # a frame the pipeline refuses: say whose
                    raise type(exc)(f"camera {self._source_name}: {exc}") from None
                self.frames += 1
                if self._source.dropped > dropped:
                    log.info("camera: %d frame(s) dropped before frame %d",
                             self._source.dropped - dropped, frame.index)
                    dropped = self._source.dropped
                self._take_published(perception)
        except Exception as exc:  # noqa: BLE001 - reported through `error`, never silently
            self.error = exc
        finally:
            self._first.set()

    def _take_published(self, perception: Perception) -> None:
        """Make the pipeline's latest publication the stream's, and end start()'s wait."""
        if perception.published is not None:
            self._latest = perception.published
            self._first.set()
