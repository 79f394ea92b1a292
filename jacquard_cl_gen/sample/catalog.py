"""What the synthetic release contains: categories, scales, object ids and seeds.

Every random choice of the generator is drawn from a numpy ``Generator``
seeded by sha256 of a string naming the thing it is for (``"<seed>:<category>:
<index>:..."``), never from a shared stream, so an object comes out the same
whatever the number of workers or the order they run in.
"""

import hashlib
from dataclasses import dataclass

import numpy as np

from jacquard_cl_gen.seeds import sample_seed

#: Pixels per metre of the synthetic camera (1024 px cover about 41 cm of table).
METRES_PER_PIXEL = 0.0004
IMAGE_SIZE = 1024
SCENES_PER_OBJECT = 5


@dataclass(frozen=True)
class Category:
    """One object category of the synthetic release.

    Attributes
    ----------
    key : str
        Shape generator name (``jacquard_cl_gen.sample.shapes.SHAPES``).
    synset : str
        WordNet noun synset with the ``n`` prefix, as ShapeNetSem writes it.
    labels : tuple of str
        Variants of ShapeNetSem's comma-separated CamelCase ``category`` field;
        one is picked per object.
    lemmas : str
        ``wnlemmas`` field.
    benchmark : bool
        True for the paper's five categories, False for distractors.
    container : bool
        ``isContainerLike`` field.
    """

    key: str
    synset: str
    labels: tuple
    lemmas: str
    benchmark: bool
    container: bool = False


CATEGORIES = (
    Category(
        "airplane",
        "n02691156",
        ("Airplane", "Airplane,_StanfordSceneDBModels", "Airplane"),
        "airplane,aeroplane,plane",
        True,
    ),
    Category(
        "desk_lamp",
        "n04380533",
        ("Lamp,DeskLamp", "DeskLamp,Lamp", "Lamp,DeskLamp,_Attributes"),
        "table lamp",
        True,
    ),
    Category("bowl", "n02880940", ("Bowl", "Bowl,_GeoAutotagEvalSet", "Bowl"), "bowl", True, True),
    Category(
        "soda_can",
        "n04255586",
        ("SodaCan", "SodaCan,_StanfordSceneDBModels", "SodaCan"),
        "soda can",
        True,
        True,
    ),
    Category("pencil", "n03908204", ("Pencil", "Pencil", "Pencil,_Attributes"), "pencil", True),
    Category("mug", "n03797390", ("Mug", "Cup,Mug", "Mug"), "mug", False, True),
    Category(
        "bottle", "n02876657", ("Bottle", "WineBottle,Bottle", "Bottle"), "bottle", False, True
    ),
)

#: Metadata rows for models that have no image folder, as in the real ShapeNetSem
#: metadata (which covers all of ShapeNetSem, not only Jacquard's objects):
#: (category, wnsynset, wnlemmas, name).
EXTRA_ROWS = (
    ("Chair,OfficeChair", "n03001627", "chair", "office chair"),
    ("Table,DeskTable", "n04379243", "table", "desk"),
    ("", "", "", ""),
    ("_StanfordSceneDBModels", "", "", "scene model"),
    ("Airplane", "n02691156", "airplane,aeroplane,plane", "glider"),
    ("Chair", "n3001627", "chair", "stool"),
    ("Bowl,_GeoAutotagEvalSet", "n02880940", "bowl", "salad bowl"),
    ("Laptop,Computer", "n03642806", "laptop,laptop computer", "laptop"),
)


@dataclass(frozen=True)
class Scale:
    """Object counts of one scale: ``benchmark`` per paper category, ``distractor`` per other one."""

    benchmark: int
    distractor: int
    parts: int
    extra_rows: int


SCALES = {
    "tiny": Scale(benchmark=2, distractor=1, parts=3, extra_rows=4),
    "demo": Scale(benchmark=32, distractor=8, parts=4, extra_rows=len(EXTRA_ROWS)),
}


@dataclass(frozen=True)
class ObjectSpec:
    """One object of the release: everything a worker needs to write its folder.

    Attributes
    ----------
    index : int
        Global position of the object (0-based), decides its part folder.
    category : Category
    number : int
        Position of the object inside its category.
    object_id : str
        Lowercase hex ShapeNetSem-like id, 32 or 31 characters.
    part : int
        ``k`` of the ``Jacquard_Dataset_<k>`` folder holding it.
    seed : int
        The user's seed.
    """

    index: int
    category: Category
    number: int
    object_id: str
    part: int
    seed: int


def derived_seed(*parts) -> int:
    """A 64-bit seed from sha256 of ``":".join(parts)``: :func:`jacquard_cl_gen.seeds.sample_seed`."""
    return sample_seed(*parts)


def rng_for(*parts) -> np.random.Generator:
    """An independent numpy generator for the thing named by ``parts``."""
    return np.random.default_rng(derived_seed(*parts))


def object_id(seed: int, category: str, number: int) -> str:
    """ShapeNetSem-like model id: 32 lowercase hex digits, 31 for some objects.

    Some real Jacquard folders have 31 characters because a leading zero was
    dropped; every third object of a category (``number % 3 == 1``) gets such
    an id here, so that readers cannot assume 32.
    """
    digest = hashlib.sha256(f"{seed}:object-id:{category}:{number}".encode("utf-8")).hexdigest()[
        :32
    ]
    if number % 3 == 1:
        return digest[1:]
    if digest[0] == "0":  # a 32-digit id never starts with a zero
        return "a" + digest[1:]
    return digest


def plan_objects(scale: str, seed: int, objects_per_category=None) -> list:
    """The objects of a release, in a fixed order.

    Parameters
    ----------
    scale : {"tiny", "demo"}
    seed : int
    objects_per_category : int, optional
        Override the per-category count of benchmark categories (tests); distractors
        keep at most this many as well.

    Returns
    -------
    list of ObjectSpec
    """
    spec = SCALES[scale]
    objects = []
    for category in CATEGORIES:
        count = spec.benchmark if category.benchmark else spec.distractor
        if objects_per_category is not None:
            wanted = int(objects_per_category)
            count = wanted if category.benchmark else min(count, wanted)
        for number in range(count):
            index = len(objects)
            objects.append(
                ObjectSpec(
                    index=index,
                    category=category,
                    number=number,
                    object_id=object_id(seed, category.key, number),
                    part=index % spec.parts,
                    seed=seed,
                )
            )
    return objects
