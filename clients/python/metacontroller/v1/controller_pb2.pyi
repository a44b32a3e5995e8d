from google.protobuf.internal import containers as _containers
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class CreateSessionRequest(_message.Message):
    __slots__ = ("adapter_id",)
    ADAPTER_ID_FIELD_NUMBER: _ClassVar[int]
    adapter_id: str
    def __init__(self, adapter_id: _Optional[str] = ...) -> None: ...

class SessionSpec(_message.Message):
    __slots__ = ("embodiment_id", "task", "nq", "nv", "extras_dim", "actuators", "ctrl_low", "ctrl_high")
    EMBODIMENT_ID_FIELD_NUMBER: _ClassVar[int]
    TASK_FIELD_NUMBER: _ClassVar[int]
    NQ_FIELD_NUMBER: _ClassVar[int]
    NV_FIELD_NUMBER: _ClassVar[int]
    EXTRAS_DIM_FIELD_NUMBER: _ClassVar[int]
    ACTUATORS_FIELD_NUMBER: _ClassVar[int]
    CTRL_LOW_FIELD_NUMBER: _ClassVar[int]
    CTRL_HIGH_FIELD_NUMBER: _ClassVar[int]
    embodiment_id: str
    task: str
    nq: int
    nv: int
    extras_dim: int
    actuators: _containers.RepeatedScalarFieldContainer[str]
    ctrl_low: _containers.RepeatedScalarFieldContainer[float]
    ctrl_high: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, embodiment_id: _Optional[str] = ..., task: _Optional[str] = ..., nq: _Optional[int] = ..., nv: _Optional[int] = ..., extras_dim: _Optional[int] = ..., actuators: _Optional[_Iterable[str]] = ..., ctrl_low: _Optional[_Iterable[float]] = ..., ctrl_high: _Optional[_Iterable[float]] = ...) -> None: ...

class CreateSessionResponse(_message.Message):
    __slots__ = ("session_id", "spec")
    SESSION_ID_FIELD_NUMBER: _ClassVar[int]
    SPEC_FIELD_NUMBER: _ClassVar[int]
    session_id: str
    spec: SessionSpec
    def __init__(self, session_id: _Optional[str] = ..., spec: _Optional[_Union[SessionSpec, _Mapping]] = ...) -> None: ...

class Observation(_message.Message):
    __slots__ = ("session_id", "qpos", "qvel", "extras", "reset")
    SESSION_ID_FIELD_NUMBER: _ClassVar[int]
    QPOS_FIELD_NUMBER: _ClassVar[int]
    QVEL_FIELD_NUMBER: _ClassVar[int]
    EXTRAS_FIELD_NUMBER: _ClassVar[int]
    RESET_FIELD_NUMBER: _ClassVar[int]
    session_id: str
    qpos: _containers.RepeatedScalarFieldContainer[float]
    qvel: _containers.RepeatedScalarFieldContainer[float]
    extras: _containers.RepeatedScalarFieldContainer[float]
    reset: bool
    def __init__(self, session_id: _Optional[str] = ..., qpos: _Optional[_Iterable[float]] = ..., qvel: _Optional[_Iterable[float]] = ..., extras: _Optional[_Iterable[float]] = ..., reset: _Optional[bool] = ...) -> None: ...

class Action(_message.Message):
    __slots__ = ("action", "step", "server_time_ms")
    ACTION_FIELD_NUMBER: _ClassVar[int]
    STEP_FIELD_NUMBER: _ClassVar[int]
    SERVER_TIME_MS_FIELD_NUMBER: _ClassVar[int]
    action: _containers.RepeatedScalarFieldContainer[float]
    step: int
    server_time_ms: float
    def __init__(self, action: _Optional[_Iterable[float]] = ..., step: _Optional[int] = ..., server_time_ms: _Optional[float] = ...) -> None: ...

class CloseSessionRequest(_message.Message):
    __slots__ = ("session_id",)
    SESSION_ID_FIELD_NUMBER: _ClassVar[int]
    session_id: str
    def __init__(self, session_id: _Optional[str] = ...) -> None: ...

class CloseSessionResponse(_message.Message):
    __slots__ = ()
    def __init__(self) -> None: ...
