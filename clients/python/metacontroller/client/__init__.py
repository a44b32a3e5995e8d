"""Client side of the Meta-Controller service.

The wire types are generated from `proto/metacontroller/v1/controller.proto` into `metacontroller.v1`
(regenerate with `python -m grpc_tools.protoc -I proto --python_out=clients/python
--grpc_python_out=clients/python --pyi_out=clients/python proto/metacontroller/v1/controller.proto`).
"""

from metacontroller.v1 import controller_pb2, controller_pb2_grpc

__all__ = ["controller_pb2", "controller_pb2_grpc"]
