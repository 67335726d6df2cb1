"""Type stubs of tactalign's compiled module (see python/src/lib.rs)."""

from os import PathLike
from typing import Any, Mapping, Sequence

import numpy as np
import numpy.typing as npt

__version__: str

_Floats = npt.NDArray[np.float32] | Sequence[float]

class TactalignError(Exception):
    """A tactalign error: bad input, named by file and field."""

class Dataset:
    """A LeRobot v3.0 dataset in tactalign's schema, read and checked."""

    @property
    def embodiment(self) -> str:
        """`"human"` or `"robot"`."""
    @property
    def fps(self) -> int:
        """Frames per second."""
    @property
    def action_names(self) -> list[str]:
        """One name per action dimension."""
    @property
    def fingers(self) -> list[str]:
        """The sensorised fingertips, in feature order."""
    @property
    def sensor(self) -> dict[str, Any]:
        """Model, fingers, taxel positions (m), units, contact threshold, clamp."""
    def __len__(self) -> int: ...
    def episode(self, index: int) -> dict[str, Any]:
        """Each feature as a `(T, width)` float32 array under its dataset name, and
        the episode's facts (`task`, `object`, `category`, `session_id`,
        `reset_id`, `goal_id`, `session_baseline`)."""

def read_dataset(path: str | PathLike[str]) -> Dataset:
    """Reads the dataset at `path`, refusing bad input naming the file and field."""

class Encoder:
    """A trained tactile encoder."""

    @staticmethod
    def load(path: str | PathLike[str]) -> Encoder:
        """Loads a run, checkpoint or `pretrained_model` directory."""
    @property
    def embodiment(self) -> str: ...
    @property
    def latent_dim(self) -> int: ...
    @property
    def window_shape(self) -> tuple[int, int]:
        """`(W, n)`: frames per window, taxels per fingertip."""
    def encode(self, windows: npt.NDArray[np.float32]) -> npt.NDArray[np.float32]:
        """Latents `(N, d)` of post-processed windows `(N, W, n, 3)`."""

class Flow:
    """A trained rectified flow from glove latents to the robot's latent space."""

    @staticmethod
    def load(path: str | PathLike[str]) -> Flow: ...
    @property
    def latent_dim(self) -> int: ...
    @property
    def euler_steps(self) -> int:
        """The Euler steps `align` takes by default (the flow's own)."""
    def align(self, latents: npt.NDArray[np.float32], steps: int | None = None) -> npt.NDArray[np.float32]:
        """Glove latents `(N, d)` carried into the robot's space with `steps` Euler
        steps (default the flow's own)."""

class Policy:
    """A trained ACT policy."""

    @staticmethod
    def load(path: str | PathLike[str]) -> Policy: ...
    @property
    def task(self) -> str: ...
    @property
    def action_names(self) -> list[str]: ...
    @property
    def control_hz(self) -> int:
        """Rate `PolicyRunner.next_action` is called at, Hz."""
    @property
    def robot_fps(self) -> int:
        """Rate `PolicyRunner.observe` is called at: the robot's frames per second."""
    @property
    def uses_tactile(self) -> bool: ...
    @property
    def robot_encoder(self) -> str | None:
        """The robot encoder its latents came from, as recorded."""

class PolicyRunner:
    """A policy running on one robot: `observe` every raw frame, `next_action` at
    the control rate."""

    def __init__(
        self,
        policy: Policy,
        baseline: _Floats,
        encoder: Encoder | None = None,
        temporal_ensemble: float | None = None,
    ) -> None: ...
    def observe(self, frame: Mapping[str, _Floats]) -> None:
        """One raw frame: `observation.tactile`, `observation.fingertip_pos`,
        `observation.wrist_pose` (and for a privileged policy
        `observation.object_pose`, `observation.force`)."""
    def next_action(self) -> npt.NDArray[np.float32]:
        """The next action `[A]`; runs the policy when its chunk queue is empty."""
    def chunk(self) -> npt.NDArray[np.float32]:
        """The whole chunk `(C, A)` predicted from the frames so far."""
    def reset(self, baseline: _Floats) -> None:
        """Forgets the history and the queue, for a new episode."""
    @property
    def stride(self) -> int:
        """Frames per control period."""
