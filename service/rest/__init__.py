"""The REST transport: thin FastAPI routes over `metacontroller.service.core.Core`."""
