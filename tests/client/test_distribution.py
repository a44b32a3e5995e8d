"""The client distribution: generated stubs match the proto, and it installs without torch."""

import subprocess
import venv
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PROTO = ROOT / "proto" / "metacontroller" / "v1" / "controller.proto"
GENERATED = ROOT / "clients" / "python" / "metacontroller" / "v1"


def test_generated_stubs_are_up_to_date(tmp_path):
    from grpc_tools import protoc

    args = ["protoc", f"-I{ROOT / 'proto'}", f"--python_out={tmp_path}", f"--grpc_python_out={tmp_path}",
            f"--pyi_out={tmp_path}", str(PROTO)]  # fmt: skip
    assert protoc.main(args) == 0
    for name in ("controller_pb2.py", "controller_pb2.pyi", "controller_pb2_grpc.py"):
        fresh = (tmp_path / "metacontroller" / "v1" / name).read_text()
        assert fresh == (GENERATED / name).read_text(), f"{name} is stale: regenerate it"


@pytest.mark.slow
def test_client_installs_and_imports_without_torch(tmp_path):
    env_dir = tmp_path / "client-env"
    venv.create(env_dir, with_pip=True)
    python = env_dir / "bin" / "python"
    install = [str(python), "-m", "pip", "install", "-q", "-c", str(ROOT / "constraints.txt"),
               str(ROOT / "clients" / "python")]  # fmt: skip
    subprocess.run(install, check=True, timeout=600, capture_output=True)
    probe = "import importlib.util as u, metacontroller.client; print(u.find_spec('torch') is None)"
    out = subprocess.run([str(python), "-c", probe], capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert out.stdout.strip() == "True", out.stderr
