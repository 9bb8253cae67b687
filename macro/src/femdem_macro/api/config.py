"""The API's settings: one :class:`Settings` read from arguments or ``FEMDEM_API_*`` variables."""

from __future__ import annotations

from pathlib import Path

from pydantic import Field, SecretStr, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from femdem_protocol.scene import SceneLimits

__all__ = ["Settings", "default_scenes_dir"]

MIB = 1024 * 1024


def default_scenes_dir() -> Path:
    """The repository's ``scenes/`` folder when running from a checkout, else ``./scenes``."""
    checkout = Path(__file__).resolve().parents[4] / "scenes"
    return checkout if checkout.is_dir() else Path("scenes")


class Settings(BaseSettings):
    """Everything the API process is configured by.

    Every field can be set from the environment with the prefix ``FEMDEM_API_`` (for instance
    ``FEMDEM_API_TOKEN``, ``FEMDEM_API_DATA_DIR``).
    """

    model_config = SettingsConfigDict(env_prefix="FEMDEM_API_", extra="ignore")

    host: str = Field("127.0.0.1", description="Address to bind (loopback unless told otherwise).")
    port: int = Field(8000, ge=0, le=65535, description="TCP port to bind.")
    data_dir: Path = Field(Path("out/api"), description="Folder of the run database and the runs' output.")
    token: SecretStr | None = Field(None, description="Bearer token required by the mutating endpoints.")
    max_request_bytes: int = Field(MIB, gt=0, description="Largest accepted request body, bytes.")
    max_parallel_runs: int = Field(1, ge=1, description="Runs executed at the same time; the rest queue.")
    workers: int = Field(-1, description="Local RVE worker processes the executor may start (-1: its default).")
    store_url: str = Field("", description="Snapshot store URL handed to the executor.")
    broker_url: str = Field("tcp://127.0.0.1:5555", description="Broker URL handed to the executor.")
    scenes_dir: Path = Field(default_factory=default_scenes_dir, description="Folder of the example scenes.")
    input_dir: Path | None = Field(
        None,
        description="Operator's folder of input files (meshes, packings) that "
        "scenes may name besides the uploads (read only; none by default).",
    )
    max_input_file_bytes: int = Field(
        64 * MIB, gt=0, le=2**40, description="Largest input file (upload, mesh, packing), bytes."
    )
    max_upload_total_bytes: int = Field(
        1024 * MIB, gt=0, le=2**50, description="Largest total size of the upload area, bytes."
    )
    limits: SceneLimits = Field(
        default_factory=SceneLimits.from_env,
        description="Resource limits of a scene and a run's memory (mesh size, grains, "
        "DEM steps, max_run_memory_bytes); default: the schema's, or FEMDEM_MAX_* "
        "variables; FEMDEM_API_LIMITS='{\"max_grains\": 200000}' sets them here.",
    )
    sse_poll_s: float = Field(0.2, gt=0, description="How often an event stream looks for new events, s.")
    sse_heartbeat_s: float = Field(15.0, gt=0, description="Keep-alive comment interval of event streams, s.")

    @field_validator("token", mode="after")
    @classmethod
    def _empty_token_is_none(cls, token: SecretStr | None) -> SecretStr | None:
        """An empty ``FEMDEM_API_TOKEN`` means no token, not a token that is the empty string."""
        return token if token is not None and token.get_secret_value().strip() else None

    @property
    def db_path(self) -> Path:
        """The SQLite database of runs and events."""
        return self.data_dir / "runs.sqlite3"

    @property
    def uploads_dir(self) -> Path:
        """The upload area: files put with ``PUT /v1/files/{name}``."""
        return self.data_dir / "files"

    @property
    def input_roots(self) -> list[Path]:
        """Where a scene's file names are looked up, in order: the uploads, then ``input_dir``."""
        return [self.uploads_dir] + ([self.input_dir] if self.input_dir is not None else [])

    @property
    def runs_dir(self) -> Path:
        """Parent of every run's output folder."""
        return self.data_dir / "runs"
