"""Reading category metadata: ShapeNetSem, ShapeNetCore, or a plain CSV.

Every reader returns ``{object_id: ObjectLabels}``; :func:`read_object_labels`
detects the format of each path and merges several sources (ShapeNetSem
first, then ShapeNetCore, then a plain CSV).
"""

from __future__ import annotations

import csv
import io
import json
import re
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

from ..errors import ArgumentError, SourceError
from ..fileio import read_regular_text

_SYNSET_RE = re.compile(r"^n?0*(\d{1,8})$")


def normalize_synset(text: str) -> str:
    """A WordNet noun offset as 8 digits: ``"n2691156"`` -> ``"02691156"``.

    Raises
    ------
    ArgumentError
        ``text`` is not an offset (optionally ``n``-prefixed) of at most 8 digits.
    """
    match = _SYNSET_RE.match(str(text).strip().lower())
    if match is None:
        raise ArgumentError(f"not a WordNet synset offset: {text!r}")
    return match.group(1).zfill(8)


@dataclass(frozen=True)
class ObjectLabels:
    """What the metadata says about one object.

    Attributes
    ----------
    object_id : str
        The ShapeNet model id (= Jacquard object folder name).
    synsets : tuple[str, ...]
        WordNet noun offsets, 8 digits, most specific first.
    labels : tuple[str, ...]
        Category labels (ShapeNetSem ``category``, ShapeNetCore taxonomy
        names, or the plain CSV category).
    lemmas : tuple[str, ...]
        WordNet lemmas of the synset (ShapeNetSem ``wnlemmas``).
    """

    object_id: str
    synsets: tuple[str, ...] = ()
    labels: tuple[str, ...] = ()
    lemmas: tuple[str, ...] = ()


_PRIORITY = {"shapenetsem": 0, "shapenetcore": 1, "plain": 2}


def _split(text) -> list[str]:
    return [part.strip() for part in (text or "").split(",") if part.strip()]


def _rows(path: Path):
    """Yield ``(line_number, fields)`` of a CSV file, blank rows skipped."""
    text = read_regular_text(path, "metadata", encoding="utf-8-sig")
    reader = csv.reader(io.StringIO(text, newline=""))
    try:
        for fields in reader:
            if any(field.strip() for field in fields):
                yield reader.line_num, [field.strip() for field in fields]
    except csv.Error as exc:
        raise SourceError(f"{path}:{reader.line_num}: malformed CSV: {exc}") from None


def _table(path: Path, required: tuple[str, ...]):
    """Yield ``(line_number, {column: value})``, checking columns and field counts."""
    rows = _rows(path)
    header = next(rows, (0, None))[1]
    if header is None:
        raise SourceError(f"{path}: metadata file is empty")
    missing = [c for c in required if c not in header]
    if missing:
        raise SourceError(f"{path}:1: missing column(s) {', '.join(missing)}")
    count = 0
    for line, fields in rows:
        if len(fields) != len(header):
            raise SourceError(f"{path}:{line}: {len(fields)} fields, the header has {len(header)}")
        count += 1
        yield line, dict(zip(header, fields))
    if count == 0:
        raise SourceError(f"{path}: metadata has a header but no rows (no object has a category)")


def _synsets(path, line, column, text) -> tuple[str, ...]:
    try:
        return tuple(dict.fromkeys(normalize_synset(part) for part in _split(text)))
    except ValueError:
        raise SourceError(
            f"{path}:{line}: {column} {text!r} is not a WordNet synset offset"
        ) from None


def _add(table: dict, path, line, labels: ObjectLabels) -> None:
    previous = table.get(labels.object_id)
    if previous is not None and previous != labels:
        raise SourceError(
            f"{path}:{line}: object {labels.object_id} listed again with different categories"
        )
    table[labels.object_id] = labels


def _read_shapenetsem(path: Path) -> dict:
    table: dict = {}
    for line, row in _table(path, ("fullId", "wnsynset")):
        object_id = row["fullId"].lower()
        object_id = object_id[4:] if object_id.startswith("wss.") else object_id
        if not object_id:
            raise SourceError(f"{path}:{line}: empty fullId")
        # `_`-prefixed entries are collection tags (_StanfordSceneDBModels), not categories.
        labels = tuple(x for x in _split(row.get("category")) if not x.startswith("_"))
        _add(
            table,
            path,
            line,
            ObjectLabels(
                object_id,
                synsets=_synsets(path, line, "wnsynset", row["wnsynset"]),
                labels=labels,
                lemmas=tuple(_split(row.get("wnlemmas"))),
            ),
        )
    return table


def _read_taxonomy(path: Path) -> dict[str, list[str]]:
    """``{synset: names}`` from a ShapeNetCore ``taxonomy.json``."""
    try:
        nodes = json.loads(read_regular_text(path, "taxonomy"))
    except RecursionError:
        raise SourceError(f"{path}: JSON nested too deep for a taxonomy") from None
    except json.JSONDecodeError as exc:
        raise SourceError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(nodes, list):
        raise SourceError(f"{path}: expected a JSON list of taxonomy nodes")
    names = {}
    for number, node in enumerate(nodes):
        if not isinstance(node, dict) or "synsetId" not in node or "name" not in node:
            raise SourceError(f"{path}: node {number} lacks synsetId or name")
        try:
            names[normalize_synset(node["synsetId"])] = _split(str(node["name"]))
        except ValueError:
            raise SourceError(
                f"{path}: node {number}: synsetId {node['synsetId']!r} is not a WordNet offset"
            ) from None
    return names


def _read_shapenetcore(all_csv: Path, taxonomy: Path) -> dict:
    if not taxonomy.is_file():
        raise SourceError(
            f"{all_csv}: ShapeNetCore all.csv needs taxonomy.json beside it ({taxonomy} not found)"
        )
    if not all_csv.is_file():
        raise SourceError(
            f"{taxonomy}: ShapeNetCore taxonomy.json needs all.csv beside it ({all_csv} not found)"
        )
    names = _read_taxonomy(taxonomy)
    synsets: dict[str, list[str]] = {}
    for line, row in _table(all_csv, ("synsetId", "subSynsetId", "modelId")):
        object_id = row["modelId"].lower()
        if not object_id:
            raise SourceError(f"{all_csv}:{line}: empty modelId")
        found = _synsets(all_csv, line, "subSynsetId", row["subSynsetId"]) + _synsets(
            all_csv, line, "synsetId", row["synsetId"]
        )
        synsets.setdefault(object_id, []).extend(found)
    table = {}
    for object_id, found in synsets.items():
        found = tuple(dict.fromkeys(found))
        labels = tuple(dict.fromkeys(n for s in found for n in names.get(s, [])))
        table[object_id] = ObjectLabels(
            object_id,
            synsets=found,
            labels=labels,
            lemmas=tuple(names.get(found[0], [])) if found else (),
        )
    return table


def _read_plain(path: Path) -> dict:
    table: dict = {}
    header = False
    for line, fields in _rows(path):
        if line == 1 and not re.fullmatch(r"[0-9a-fA-F]+", fields[0]):
            if [f.lower() for f in fields] != ["object_id", "category"]:
                raise SourceError(
                    f"{path}:1: unrecognised metadata header {','.join(fields)!r}: "
                    "expected ShapeNetSem metadata.csv (fullId,...,wnsynset), "
                    "ShapeNetCore all.csv or 'object_id,category'"
                )
            header = True
            continue
        if len(fields) != 2 or not fields[0]:
            raise SourceError(
                f"{path}:{line}: expected 'object_id,category', found {len(fields)} field(s)"
            )
        object_id, category = fields[0].lower(), fields[1]
        if re.fullmatch(r"n?\d{7,8}", category):
            labels = ObjectLabels(object_id, synsets=(normalize_synset(category),))
        else:
            labels = ObjectLabels(object_id, labels=(category,) if category else ())
        _add(table, path, line, labels)
    if not table:
        what = "a header but no rows" if header else "no rows"
        raise SourceError(f"{path}: metadata has {what} (no object has a category)")
    return table


def _read_source(path) -> tuple[str, dict]:
    path = Path(path)
    if not path.exists():
        raise SourceError(f"{path}: metadata file does not exist")
    if path.is_dir():
        if (path / "taxonomy.json").is_file() and (path / "all.csv").is_file():
            return "shapenetcore", _read_shapenetcore(path / "all.csv", path / "taxonomy.json")
        if (path / "metadata.csv").is_file():
            return "shapenetsem", _read_shapenetsem(path / "metadata.csv")
        raise SourceError(
            f"{path}: folder holds neither metadata.csv (ShapeNetSem) nor "
            "taxonomy.json + all.csv (ShapeNetCore)"
        )
    if path.name == "taxonomy.json":
        return "shapenetcore", _read_shapenetcore(path.parent / "all.csv", path)
    header = next(_rows(path), (0, None))[1]
    if header is None:
        raise SourceError(f"{path}: metadata file is empty")
    if "fullId" in header:
        return "shapenetsem", _read_shapenetsem(path)
    if "modelId" in header or "synsetId" in header:
        return "shapenetcore", _read_shapenetcore(path, path.parent / "taxonomy.json")
    return "plain", _read_plain(path)


def read_object_labels(*paths) -> dict[str, ObjectLabels]:
    """Read object categories from one or more metadata sources.

    Parameters
    ----------
    *paths : str or os.PathLike
        Each one of: a ShapeNetSem ``metadata.csv`` (or its folder); a
        ShapeNetCore folder with ``taxonomy.json`` + ``all.csv`` (or either
        file, the other beside it); a plain CSV ``object_id,category`` (header
        optional; a category like ``n02691156`` is taken as a synset).

    Returns
    -------
    dict[str, ObjectLabels]
        Object id -> labels, sorted by id. When sources disagree on an
        object, ShapeNetSem wins over ShapeNetCore over plain CSV (then the
        earlier path); a source that knows nothing of the object (no synset,
        no label) gives way to one that does.

    Raises
    ------
    SourceError
        A file is missing, unreadable or malformed; the message names the
        file and, where relevant, the line.
    """
    if not paths:
        raise ArgumentError("read_object_labels needs at least one path")
    candidates: dict[str, list] = defaultdict(list)
    for order, path in enumerate(paths):
        kind, table = _read_source(path)
        for object_id, labels in table.items():
            candidates[object_id].append((_PRIORITY[kind], order, labels))
    merged = {}
    for object_id in sorted(candidates):
        ranked = sorted(
            candidates[object_id], key=lambda c: (not (c[2].synsets or c[2].labels), c[0], c[1])
        )
        merged[object_id] = ranked[0][2]
    return merged
