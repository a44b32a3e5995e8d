"""Client side of the Meta-Controller service: `Client`, control `Session`s and the `drive` loop.

The wire types are generated from `proto/metacontroller/v1/controller.proto` into `metacontroller.v1`
(regenerate with `python -m grpc_tools.protoc -I proto --python_out=clients/python
--grpc_python_out=clients/python --pyi_out=clients/python proto/metacontroller/v1/controller.proto`).
"""

from metacontroller.client.client import Client, Job
from metacontroller.client.drive import DriveResult, drive
from metacontroller.client.errors import ApiError
from metacontroller.client.session import Session, SessionSpec
from metacontroller.v1 import controller_pb2, controller_pb2_grpc

__all__ = ["ApiError", "Client", "DriveResult", "Job", "Session", "SessionSpec", "controller_pb2",
           "controller_pb2_grpc", "drive"]  # fmt: skip
