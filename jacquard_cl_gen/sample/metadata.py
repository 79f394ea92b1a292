"""A ShapeNetSem-style ``metadata.csv`` for the synthetic objects.

Same columns as ShapeNetSem's file; ``fullId`` is ``wss.<object_id>``,
``category`` a comma-separated list of CamelCase labels (some with ``_``
prefixed set names), ``wnsynset`` an ``n``-prefixed WordNet offset. Like the
real file it also lists models that have no Jacquard folder, some with a blank
category or synset.
"""

import csv
import io

from . import catalog

COLUMNS = (
    "fullId",
    "category",
    "wnsynset",
    "wnlemmas",
    "up",
    "front",
    "unit",
    "aligned.dims",
    "isContainerLike",
    "surfaceVolume",
    "solidVolume",
    "supportSurfaceArea",
    "weight",
    "staticFrictionForce",
    "name",
    "tags",
)

UNITS = (0.0254, 0.01, 0.001, 1.0)


def _vector(values):
    return ",".join(str(v) for v in values)


def _dims(rng):
    return _vector(round(float(d), 4) for d in rng.uniform(5, 60, 3))


def _row(rng, full_id, category, synset, lemmas, name, container):
    up, front = ("0,0,1", "0,-1,0") if rng.random() < 0.7 else ("0,1,0", "0,0,1")
    surface = float(rng.uniform(0.001, 0.2))
    return {
        "fullId": full_id,
        "category": category,
        "wnsynset": synset,
        "wnlemmas": lemmas,
        "up": up,
        "front": front,
        "unit": repr(UNITS[int(rng.integers(len(UNITS)))]),
        "aligned.dims": _dims(rng),
        "isContainerLike": "1" if container else "0",
        "surfaceVolume": repr(round(surface, 6)),
        "solidVolume": repr(round(surface * rng.uniform(0.05, 0.9), 6)),
        "supportSurfaceArea": repr(round(float(rng.uniform(0.001, 0.1)), 6)),
        "weight": repr(round(float(rng.uniform(0.01, 3.0)), 5)),
        "staticFrictionForce": repr(round(float(rng.uniform(0.01, 10.0)), 5)),
        "name": name,
        "tags": name.replace(" ", ","),
    }


def metadata_rows(objects, scale: str, seed: int) -> list:
    """The rows (dicts keyed by :data:`COLUMNS`), sorted by ``fullId``.

    Parameters
    ----------
    objects : list of catalog.ObjectSpec
        The objects written in the image folders.
    scale : {"tiny", "demo"}
        Decides how many extra rows (models without a folder) are added.
    seed : int
    """
    rows = []
    for spec in objects:
        cat = spec.category
        rng = catalog.rng_for(seed, cat.key, spec.number, "metadata")
        label = cat.labels[int(rng.integers(len(cat.labels)))]
        name = cat.lemmas.split(",")[0]
        rows.append(
            _row(rng, f"wss.{spec.object_id}", label, cat.synset, cat.lemmas, name, cat.container)
        )
    for number, (label, synset, lemmas, name) in enumerate(
        catalog.EXTRA_ROWS[: catalog.SCALES[scale].extra_rows]
    ):
        rng = catalog.rng_for(seed, "extra", number, "metadata")
        full_id = "wss." + catalog.object_id(seed, "extra", number)
        rows.append(_row(rng, full_id, label, synset, lemmas, name, False))
    return sorted(rows, key=lambda row: row["fullId"])


def format_metadata(rows) -> str:
    """CSV text with a header line, minimal quoting, LF line endings."""
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=COLUMNS, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    return buffer.getvalue()
