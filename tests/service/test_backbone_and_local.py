"""Backbone selection through load_backbone, readiness while it loads or fails, and the local-server
helpers behind `quickstart` and `bench`."""

import httpx
import pytest

from metacontroller.model.embodiment import EmbodimentSpec
from metacontroller.model.suite import EMBODIMENTS, embodiment_spec
from metacontroller.model.weights import SHIPPED
from metacontroller.service.app import Server
from metacontroller.service.errors import NotReadyError
from metacontroller.service.local import few_shot_demos, portable_mjcf
from metacontroller.service.runtime import BackboneHolder
from metacontroller.service.settings import load_settings


def test_default_backbone_is_shipped_when_committed():
    expected = "shipped" if (SHIPPED / "config.json").exists() else "random"
    assert load_settings().backbone == expected


def test_holder_loads_through_load_backbone(backbone_dir):
    holder = BackboneHolder(str(backbone_dir))
    holder.load()
    assert holder.ready and holder.status == "ready" and holder.get().config.hidden == 32


def test_readyz_is_503_with_the_reason_when_the_backbone_is_missing(tmp_path):
    settings = load_settings(data_dir=tmp_path / "data", backbone=str(tmp_path / "nowhere"),
                             http_port=0, grpc_port=0)  # fmt: skip
    server = Server(settings)
    try:
        server.start()
        with pytest.raises(NotReadyError):
            server.backbone.wait(30)  # returns once loading has finished, here by failing
        response = httpx.get(f"http://127.0.0.1:{server.http_port}/readyz")
        assert response.status_code == 503 and "no backbone at" in response.json()["status"]
    finally:
        server.stop()


@pytest.mark.parametrize("name", sorted(EMBODIMENTS))
def test_portable_mjcf_is_self_contained_and_the_same_robot(name):
    xml = portable_mjcf(name)
    assert "<include" not in xml and "file=" not in xml
    spec = EmbodimentSpec.from_mjcf(xml, name=name, extras_dim=EMBODIMENTS[name].extras_dim)
    assert spec.id == embodiment_spec(name).id


def test_few_shot_demos_are_the_committed_five():
    ids, arrays = few_shot_demos("reacher_four-easy")
    spec = embodiment_spec("reacher_four")
    assert ids == (0, 1, 2, 3, 4) and len(arrays) == 5
    assert arrays[0]["qpos"].shape[1] == spec.nq and arrays[0]["extras"].shape[1] == spec.extras_dim
