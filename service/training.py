"""What a fine-tuning job does: load its embodiment and demonstrations, train, publish the adapter.

The adapter file is written atomically first, then one store transaction marks the job succeeded and
makes the adapter visible; a crash between the two leaves an orphan file that `remove_orphans` deletes.
"""

import dataclasses
import secrets
import time
from pathlib import Path

from metacontroller.model.data.format import Trajectory, load
from metacontroller.model.embodiment import EmbodimentSpec
from metacontroller.model.train.adapter import Adapter
from metacontroller.model.train.finetune import FinetuneConfig, finetune
from metacontroller.model.train.loop import TrainingCancelled
from metacontroller.service.errors import NotFoundError
from metacontroller.service.jobs import JobContext
from metacontroller.service.runtime import BackboneHolder
from metacontroller.service.stores.base import BlobStore, JobStore, RegistryStore
from metacontroller.service.stores.records import AdapterRecord, JobRecord

BACKBONE_WAIT_SECONDS = 600.0


def demonstrations_key(id: str) -> str:
    return f"demonstrations/{id}"


def adapter_key(id: str) -> str:
    return f"adapters/{id}.safetensors"


def load_demonstrations(blobs: BlobStore, id: str) -> list[Trajectory]:
    folder = blobs.path(demonstrations_key(id))
    return [load(path) for path in sorted(folder.glob("*.npz"))]


def config_from(hyperparameters: dict) -> FinetuneConfig:
    """Validated FinetuneConfig (raises InvalidInputError quoting the bad value)."""
    known = {f.name for f in dataclasses.fields(FinetuneConfig)}
    return FinetuneConfig(**{k: v for k, v in hyperparameters.items() if k in known and v is not None})


class FinetuneExecutor:
    """The `execute` callable of a JobRunner for fine-tuning jobs."""

    def __init__(self, registry: RegistryStore, jobs: JobStore, blobs: BlobStore, backbone: BackboneHolder):
        self.registry = registry
        self.jobs = jobs
        self.blobs = blobs
        self.backbone = backbone

    def __call__(self, job: JobRecord, context: JobContext) -> None:
        backbone = self.backbone.wait(BACKBONE_WAIT_SECONDS)
        embodiment = self.registry.get_embodiment(job.owner, job.embodiment_id)
        if embodiment is None:
            raise NotFoundError(f"embodiment {job.embodiment_id!r} no longer exists")
        spec = EmbodimentSpec.from_dict(embodiment.spec)
        demos = load_demonstrations(self.blobs, job.demonstrations_id)
        try:
            adapter = finetune(
                backbone,
                spec,
                demos,
                job.task,
                config_from(job.hyperparameters),
                on_event=context.emit,
                should_stop=context.should_stop,
            )
        except TrainingCancelled:
            raise context.stop_error() from None
        if context.should_stop():  # cancelled after the last step: publish nothing
            raise context.stop_error()
        adapter.metadata.update(job_id=job.id, demonstrations_id=job.demonstrations_id)
        adapter_id = "adp_" + secrets.token_hex(8)
        size = self.blobs.write(adapter_key(adapter_id), adapter.save)
        record = AdapterRecord(
            id=adapter_id,
            owner=job.owner,
            embodiment_id=job.embodiment_id,
            demonstrations_id=job.demonstrations_id,
            job_id=job.id,
            task=job.task,
            backbone_hash=backbone.hash,
            metadata={k: v for k, v in adapter.metadata.items() if k != "normalizer"},
            size_bytes=size,
            created_at=time.time(),
        )
        self.jobs.finish_with_adapter(job.id, record)


def load_adapter(blobs: BlobStore, id: str, backbone_hash: str) -> Adapter:
    """Raises AdapterMismatchError when the file was trained on another backbone."""
    return Adapter.load(Path(blobs.path(adapter_key(id))), backbone_hash=backbone_hash)


def remove_orphans(registry: RegistryStore, blobs: BlobStore) -> None:
    """Delete adapter files that no record points to (a crash between writing and publishing)."""
    known = {adapter_key(id) for id in registry.adapter_ids()}
    for key in blobs.keys("adapters"):
        if key not in known:
            blobs.delete(key)
