"""EmbodimentSpec: the joint-level token layout of a robot, its actuators and its kinematics.

A spec is derived from the robot's MJCF (`derive.py`, which needs MuJoCo) and travels as JSON; everything
that reads one (the tokenizer, the action codec, a client) needs NumPy alone.
"""

import dataclasses
import json
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from metacontroller.model.embodiment.kinematics import Kinematics

if TYPE_CHECKING:
    import mujoco

TOKEN_FEATURES = 3
"""Features per token: slide [pos, vel, 0], hinge [sin, cos, omega], global [extras..., 0-padded]."""

MAX_TOKENS = 32
"""Most tokens one embodiment may have (the model's positional embedding table is this long)."""

TokenKind = Literal["slide", "hinge", "global"]
KIND_IDS: dict[str, int] = {"slide": 0, "hinge": 1, "global": 2}


@dataclass(frozen=True)
class Token:
    """One joint-level token (or the global extras token, which has no joint)."""

    kind: TokenKind
    name: str
    """Joint name (or "extras" for the global token)."""
    joint: int = -1
    qpos_adr: int = -1
    qvel_adr: int = -1
    axis: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Canonical world-frame joint axis at the reference pose: its largest component is positive."""
    sign: float = 1.0
    """+1 if the MJCF axis equals `axis`, -1 if it was flipped to make it canonical."""
    body: str = ""
    """Child body: the link this joint moves."""
    parent: str = ""
    translation_invariant: bool = False
    """Slide joint along which the whole robot translates freely: its position feature is always 0."""
    actuated: bool = False


@dataclass(frozen=True)
class Actuator:
    name: str
    ctrlrange: tuple[float, float]
    moment: tuple[float, ...]
    """Generalized force per unit control on each token (0 for the global token)."""


@dataclass(frozen=True)
class EmbodimentSpec:
    """Everything the tokenizer, the action codec and a client need to know about one robot."""

    id: str
    name: str
    mjcf: str
    """Canonical MJCF (MuJoCo's own serialization of the parsed model)."""
    nq: int
    nv: int
    nu: int
    extras_dim: int
    tokens: tuple[Token, ...]
    actuators: tuple[Actuator, ...]
    kinematics: Kinematics

    @property
    def num_tokens(self) -> int:
        return len(self.tokens)

    @property
    def kind_ids(self) -> np.ndarray:
        return np.array([KIND_IDS[t.kind] for t in self.tokens], dtype=np.int64)

    @property
    def actuated_mask(self) -> np.ndarray:
        return np.array([t.actuated for t in self.tokens], dtype=bool)

    @property
    def ctrlrange(self) -> np.ndarray:
        return np.array([a.ctrlrange for a in self.actuators], dtype=np.float64).reshape(self.nu, 2)

    def build_model(self) -> "mujoco.MjModel":
        import mujoco

        return mujoco.MjModel.from_xml_string(self.mjcf)

    @classmethod
    def from_mjcf(
        cls,
        xml: str | bytes,
        name: str = "",
        extras_dim: int = 0,
        assets: Mapping[str, bytes] | None = None,
    ) -> "EmbodimentSpec":
        """Compile `xml` and derive its token layout. Raises InvalidMJCFError / UnsupportedEmbodimentError."""
        # MuJoCo is imported only to compile: a spec read back from JSON needs NumPy alone.
        from metacontroller.model.embodiment.derive import spec_from_mjcf

        return spec_from_mjcf(xml, name, extras_dim, assets)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def to_json(self) -> str:
        return json.dumps(self.to_dict())

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "EmbodimentSpec":
        tokens = tuple(Token(**{**t, "axis": tuple(t["axis"])}) for t in d["tokens"])
        actuators = tuple(
            Actuator(name=a["name"], ctrlrange=tuple(a["ctrlrange"]), moment=tuple(a["moment"]))
            for a in d["actuators"]
        )
        if "kinematics" in d:
            kinematics = Kinematics.from_dict(d["kinematics"])
        else:  # stored before specs carried their kinematics: derive them from the MJCF again
            import mujoco

            from metacontroller.model.embodiment.derive import kinematics_of

            kinematics = kinematics_of(mujoco.MjModel.from_xml_string(d["mjcf"]))
        return cls(**{**d, "tokens": tokens, "actuators": actuators, "kinematics": kinematics})

    @classmethod
    def from_json(cls, text: str) -> "EmbodimentSpec":
        return cls.from_dict(json.loads(text))
