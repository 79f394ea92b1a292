"""Category metadata (ShapeNetSem, ShapeNetCore, plain CSV) and category resolution."""

import json

import pytest

from jacquard_cl_gen.errors import SourceError
from jacquard_cl_gen.source import (
    PAPER_CATEGORIES,
    CategorySpec,
    ObjectLabels,
    normalize_synset,
    read_object_labels,
    resolve_categories,
    top_categories,
)

SEM_HEADER = (
    "fullId,category,wnsynset,wnlemmas,up,front,unit,aligned.dims,isContainerLike,"
    "surfaceVolume,solidVolume,supportSurfaceArea,weight,staticFrictionForce,name,tags"
)
PLANE = "a" * 32
LAMP = "b" * 32
BOWL = "0" + "c" * 31  # Jacquard drops the leading zero: folder "c" * 31
CAN = "d" * 32
CHAIR = "e" * 32


def sem_row(object_id, category, synset, lemmas, name="thing", tags=""):
    rest = '"0,0,1","0,-1,0",0.0254,"1\\,2\\,3",false,1.0,0.5,0.1,2.0,0.3'
    return f'wss.{object_id},"{category}",{synset},"{lemmas}",{rest},{name},"{tags}"'


@pytest.fixture()
def sem(tmp_path):
    rows = [
        sem_row(PLANE, "Airplane", "n2691156", "airplane,aeroplane,plane", tags="a,b"),
        sem_row(LAMP, "DeskLamp,Lamp", "n4380533", "table lamp"),
        sem_row(BOWL, "_StanfordSceneDBModels,Bowl", "n02880940", "bowl"),
        sem_row(CHAIR, "", "", ""),
    ]
    path = tmp_path / "metadata.csv"
    path.write_text(SEM_HEADER + "\r\n" + "\r\n".join(rows) + "\r\n", encoding="utf-8")
    return path


def write_core(folder, rows):
    folder.mkdir(parents=True, exist_ok=True)
    taxonomy = [
        {
            "synsetId": "02691156",
            "name": "airplane,aeroplane,plane",
            "children": ["02690373"],
            "numInstances": 4045,
        },
        {"synsetId": "02946921", "name": "can,tin,tin can", "children": []},
        {"synsetId": "03636649", "name": "lamp", "children": ["04380533"]},
        {"synsetId": "04380533", "name": "table lamp", "children": []},
    ]
    (folder / "taxonomy.json").write_text(json.dumps(taxonomy))
    (folder / "all.csv").write_text(
        "id,synsetId,subSynsetId,modelId,split\n" + "\n".join(rows) + "\n"
    )
    return folder


def test_shapenetsem_metadata(sem):
    labels = read_object_labels(sem)
    assert list(labels) == sorted([PLANE, LAMP, BOWL, CHAIR])
    assert labels[PLANE] == ObjectLabels(
        PLANE,
        synsets=("02691156",),
        labels=("Airplane",),
        lemmas=("airplane", "aeroplane", "plane"),
    )
    assert labels[LAMP].labels == ("DeskLamp", "Lamp")
    assert labels[BOWL].labels == ("Bowl",)  # the `_` collection tag is dropped
    assert labels[BOWL].synsets == ("02880940",)
    assert labels[CHAIR] == ObjectLabels(CHAIR)  # blank metadata: known, unlabelled
    assert read_object_labels(sem.parent) == labels  # the folder holding metadata.csv


@pytest.mark.parametrize(
    "text, what",
    [
        (
            SEM_HEADER + "\n" + sem_row(PLANE, "Airplane", "nXYZ", "") + "\n",
            r":2: wnsynset 'nXYZ' is not a WordNet synset offset",
        ),
        (
            SEM_HEADER + "\n\n" + sem_row(PLANE, "A", "n1", "") + "\nwss.x,A,n2\n",
            r":4: 3 fields, the header has 16",
        ),
        ("fullId,category,wnsynset\n,Airplane,n2691156\n", r":2: empty fullId"),
        ("fullId,category\nwss.abc,Airplane\n", r":1: missing column\(s\) wnsynset"),
        ("id,label\nabc,Airplane\n", r":1: unrecognised metadata header 'id,label'"),
        ("fullId,category,wnsynset,x\nwss.a,A,n1,1\nwss.a,B,n1,1\n", r":3: object a listed again"),
        ("", r": metadata file is empty"),
    ],
)
def test_malformed_shapenetsem_names_file_and_line(tmp_path, text, what):
    path = tmp_path / "metadata.csv"
    path.write_text(text)
    with pytest.raises(SourceError, match=what) as info:
        read_object_labels(path)
    assert str(path) in str(info.value)


def test_missing_sources(tmp_path):
    with pytest.raises(SourceError, match="metadata file does not exist"):
        read_object_labels(tmp_path / "metadata.csv")
    with pytest.raises(SourceError, match="neither metadata.csv"):
        read_object_labels(tmp_path)
    (tmp_path / "bin.csv").write_bytes(b"\xff\xfe\xfa")
    with pytest.raises(SourceError, match=r"bin.csv:\d+: metadata is not UTF-8"):
        read_object_labels(tmp_path / "bin.csv")


def test_shapenetcore_folder_and_files(tmp_path):
    core = write_core(
        tmp_path / "core",
        [
            f"1,02691156,02690373,{PLANE},train",
            f"2,03636649,04380533,{LAMP},test",
            f"3,02946921,2946921,{CAN},val",
        ],
    )
    labels = read_object_labels(core)
    assert labels[PLANE].synsets == ("02690373", "02691156")  # most specific first
    assert labels[PLANE].labels == ("airplane", "aeroplane", "plane")
    assert labels[LAMP].synsets == ("04380533", "03636649")
    assert labels[LAMP].labels == ("table lamp", "lamp")
    assert labels[LAMP].lemmas == ("table lamp",)
    assert labels[CAN].synsets == ("02946921",)  # padded, deduplicated
    assert read_object_labels(core / "all.csv") == labels
    assert read_object_labels(core / "taxonomy.json") == labels


def test_shapenetcore_errors(tmp_path):
    core = write_core(tmp_path / "core", [f"1,02691156,x9,{PLANE},train"])
    with pytest.raises(SourceError, match="all.csv:2: subSynsetId 'x9' is not a WordNet"):
        read_object_labels(core)
    (core / "taxonomy.json").unlink()
    with pytest.raises(SourceError, match="needs taxonomy.json beside it"):
        read_object_labels(core / "all.csv")
    (core / "taxonomy.json").write_text("{not json")
    with pytest.raises(SourceError, match="taxonomy.json: not valid JSON"):
        read_object_labels(core)
    (core / "taxonomy.json").write_text(json.dumps([{"name": "plane"}]))
    with pytest.raises(SourceError, match="taxonomy.json: node 0 lacks synsetId"):
        read_object_labels(core)


def test_plain_csv(tmp_path):
    path = tmp_path / "labels.csv"
    path.write_text(
        f"object_id,category\n{PLANE},airplane\n\n{LAMP},Desk_Lamp\n"
        f"{CAN},n04255586\n{BOWL},bowl\n{BOWL},bowl\n"
    )
    labels = read_object_labels(path)
    assert labels[PLANE] == ObjectLabels(PLANE, labels=("airplane",))
    assert labels[CAN] == ObjectLabels(CAN, synsets=("04255586",))  # a synset, not a label
    headless = tmp_path / "headless.csv"
    headless.write_text(f"{PLANE.upper()},airplane\n")
    assert read_object_labels(headless) == {PLANE: ObjectLabels(PLANE, labels=("airplane",))}
    path.write_text(f"object_id,category\n{PLANE},airplane\n{PLANE},bowl\n")
    with pytest.raises(SourceError, match="labels.csv:3: object a+ listed again"):
        read_object_labels(path)
    path.write_text(f"object_id,category\n{PLANE},airplane\n{LAMP}\n")
    with pytest.raises(SourceError, match="labels.csv:3: expected 'object_id,category'"):
        read_object_labels(path)


def test_combined_sources_prefer_shapenetsem(tmp_path, sem):
    core = write_core(
        tmp_path / "core",
        [
            f"1,02946921,02946921,{PLANE},train",
            f"2,02946921,02946921,{CAN},train",
            f"3,03636649,03636649,{CHAIR},train",
        ],
    )
    plain = tmp_path / "plain.csv"
    plain.write_text(f"{CAN},soda can\n{'f' * 32},pencil\n")
    labels = read_object_labels(plain, core, sem)
    assert labels[PLANE].synsets == ("02691156",)  # ShapeNetSem wins the conflict
    assert labels[CAN].synsets == ("02946921",)  # ShapeNetCore over plain
    assert labels[CHAIR].synsets == ("03636649",)  # blank ShapeNetSem row gives way
    assert labels["f" * 32].labels == ("pencil",)  # only the plain CSV knows it


def test_normalize_synset_and_spec():
    assert normalize_synset("n2691156") == "02691156"
    assert normalize_synset(" N02691156 ") == "02691156"
    assert normalize_synset(4380533) == "04380533"
    for bad in ("", "n", "lamp", "123456789", "n-1"):
        with pytest.raises(ValueError):
            normalize_synset(bad)
    spec = CategorySpec("lamp", synsets=["n3636649"], labels=["DeskLamp"])
    assert spec.synsets == ("03636649",) and spec.labels == ("DeskLamp",)
    with pytest.raises(ValueError):
        CategorySpec("x", synsets=("plane",))
    with pytest.raises(ValueError):
        CategorySpec(" ")


def test_paper_categories():
    names = [c.name for c in PAPER_CATEGORIES]
    assert names == ["airplane", "desk lamp", "bowl", "soda can", "pencil"]
    assert PAPER_CATEGORIES[1].synsets == ("03636649", "04380533")
    assert "04255586" in PAPER_CATEGORIES[3].synsets
    assert PAPER_CATEGORIES[4].synsets == ("03908204",)


def test_resolve_paper_categories(sem, tmp_path):
    plain = tmp_path / "plain.csv"
    plain.write_text(
        f"{CAN},Soda Can\n{'1' * 32},Desk_Lamp\n{'2' * 32},DESKLAMP\n{'3' * 32},n3908204\n"
    )
    labels = read_object_labels(sem, plain)
    both = "4" * 32  # synset of airplane, label of bowl: ambiguous
    labels[both] = ObjectLabels(both, synsets=("02691156",), labels=("Bowl",))
    jacquard_ids = [PLANE, LAMP, BOWL[1:], CAN, CHAIR, "1" * 32, "2" * 32, "3" * 32, both, "9" * 32]
    result = resolve_categories(PAPER_CATEGORIES, labels, jacquard_ids)
    assert result.label == {
        PLANE: 0,
        LAMP: 1,
        BOWL[1:]: 2,
        CAN: 3,
        "1" * 32: 1,
        "2" * 32: 1,
        "3" * 32: 4,
    }
    assert result.ambiguous == {both: ("airplane", "bowl")}
    assert result.unlabelled == ("9" * 32,)
    assert CHAIR not in result.label  # known, matches nothing
    with pytest.raises(ValueError, match="repeat"):
        resolve_categories([CategorySpec("a"), CategorySpec("a")], labels, [])


def test_resolve_by_label_only_and_order():
    labels = {
        "x": ObjectLabels("x", labels=("DeskLamp",)),
        "y": ObjectLabels("y", synsets=("03636649",)),
    }
    specs = (
        CategorySpec("bowl", synsets=("02880940",)),
        CategorySpec("lights", labels=("desklamp",)),
    )
    result = resolve_categories(specs, labels, ["y", "x"])
    assert result.label == {"x": 1}  # y's synset is not in these specs


def test_top_categories():
    labels = {
        "p1": ObjectLabels("p1", synsets=("02691156",), lemmas=("airplane", "plane")),
        "p2": ObjectLabels("p2", synsets=("02691156",), lemmas=("plane",)),
        "b1": ObjectLabels("b1", synsets=("02880940",), lemmas=("bowl",)),
        "m1": ObjectLabels("m1", synsets=("03797390",), lemmas=("mug",)),
        "k1": ObjectLabels("k1", labels=("Kettle",)),
        "n1": ObjectLabels("n1", synsets=("04255586",)),
        "e1": ObjectLabels("e1"),
    }
    counts = {"p1": 5, "p2": 2, "b1": 4, "m1": 4, "k1": 3, "n1": 1, "e1": 9, "zz": 50}
    top = top_categories(4, labels, counts)
    # airplane 7 scenes (lemma voted by scenes), bowl and mug tie at 4 (by name), Kettle 3.
    assert [(c.name, c.synsets, c.labels) for c in top] == [
        ("airplane", ("02691156",), ()),
        ("bowl", ("02880940",), ()),
        ("mug", ("03797390",), ()),
        ("Kettle", (), ("Kettle",)),
    ]
    assert [c.name for c in top_categories(10, labels, counts)][-1] == "04255586"
    assert top_categories(0, labels, counts) == []
    # The result feeds resolve_categories directly.
    result = resolve_categories(top, labels, labels)
    assert result.label == {"p1": 0, "p2": 0, "b1": 1, "m1": 2, "k1": 3}


def test_top_categories_same_lemma_two_synsets():
    labels = {
        "a": ObjectLabels("a", synsets=("03636649",), lemmas=("lamp",)),
        "b": ObjectLabels("b", synsets=("04380533",), lemmas=("lamp",)),
    }
    top = top_categories(2, labels, {"a": 2, "b": 1})
    assert [c.name for c in top] == ["lamp (03636649)", "lamp (04380533)"]


def test_top_categories_lemma_equal_to_a_label():
    labels = {
        "a": ObjectLabels("a", synsets=("02880940",), lemmas=("bowl",)),
        "b": ObjectLabels("b", labels=("bowl",)),
    }
    top = top_categories(2, labels, {"a": 1, "b": 1})
    assert sorted(c.name for c in top) == ["bowl (02880940)", "bowl (label)"]
