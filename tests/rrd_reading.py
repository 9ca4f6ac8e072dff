"""Reading a rerun recording back with rerun's own reader (shared by the recording tests)."""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import pyarrow as pa
from rerun.chunk import RrdReader


@dataclass
class Entity:
    archetypes: set[str] = field(default_factory=set)
    static: set[str] = field(default_factory=set)  # archetypes logged static
    rows: dict[str, int] = field(default_factory=lambda: defaultdict(int))  # temporal rows per archetype
    times: dict[str, set] = field(default_factory=lambda: defaultdict(set))  # timeline -> values
    columns: dict[str, list] = field(default_factory=dict)  # component -> rows, in file order


def read_recording(path: Path) -> dict[str, Entity]:
    """Entity path -> what the recording holds there, from rerun's RRD reader."""
    entities: dict[str, Entity] = defaultdict(Entity)
    for chunk in RrdReader(path).stream():
        batch = chunk.to_record_batch()
        entity = entities[chunk.entity_path.lstrip("/")]
        archetypes = set()
        for column in batch.schema:
            metadata = column.metadata or {}
            archetype = metadata.get(b"rerun:archetype", b"").decode().removeprefix("rerun.archetypes.")
            if archetype:
                archetypes.add(archetype)
                entity.columns.setdefault(column.name, []).extend(batch.column(column.name).to_pylist())
        entity.archetypes |= archetypes
        for archetype in archetypes:
            if chunk.is_static:
                entity.static.add(archetype)
            else:
                entity.rows[archetype] += batch.num_rows
        for timeline in chunk.timeline_names:
            entity.times[timeline].update(batch.column(timeline).cast(pa.int64()).to_pylist())
    return dict(entities)


def blueprint_views(path: Path) -> dict[str, str]:
    """View name -> space origin of the blueprint saved in a recording."""
    reader = RrdReader(path)
    (store,) = reader.blueprints()
    views = {}
    for chunk in reader.stream(store=store):
        for row in chunk.to_record_batch().to_pylist():
            if row.get("ViewBlueprint:display_name"):
                views[row["ViewBlueprint:display_name"][0]] = row["ViewBlueprint:space_origin"][0]
    return views
