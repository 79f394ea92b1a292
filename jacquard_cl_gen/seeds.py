"""Every seed the package derives, in one place: sha256 of a text, never a library RNG's state.

A seed (or an ordering) computed from ``sha256`` of a fixed text is the same on every machine,
Python and numpy version, and independent of the number of workers and of the order in which
things are met. Each function below documents the exact text it hashes and the bytes it keeps:
those are part of what a published manifest promises, so they never change
(``tests/test_seeds.py`` pins a value of each).

Who uses which:

=======================  ======================================================================
:func:`hash_order`       selecting and splitting scenes (:mod:`.builder.select`), seeded orders
                         of a recipe (:mod:`.recipe.schema`)
:func:`task_seed`        the seed of a recipe task that names none
:func:`task_rng`         every random choice of one task on one scene (:mod:`.render`)
:func:`augmentation_words`  the rotation and zoom of one training item (:mod:`.items`)
:func:`sample_seed`      the synthetic Jacquard-format generator (:mod:`.sample`)
:func:`train_seed`       the reference trainer's seeds (:mod:`.train`)
=======================  ======================================================================
"""

from __future__ import annotations

import hashlib

import numpy as np

__all__ = ["hash_order", "task_seed", "task_rng", "augmentation_words", "sample_seed", "train_seed"]


def _sha256(text: str) -> bytes:
    return hashlib.sha256(text.encode("utf-8")).digest()


def hash_order(seed, keys) -> list:
    """``keys`` sorted by ``sha256(f"{seed}:{key}")`` (ties, which need equal keys, by the key).

    Parameters
    ----------
    seed : int or str
        Written into the hashed text with ``str``.
    keys : iterable
        Each written into the hashed text with ``str``.

    Returns
    -------
    list
        The keys, in the order of their digests.

    Examples
    --------
    >>> hash_order(0, ["a", "b", "c", "d"])
    ['d', 'a', 'c', 'b']
    """
    return sorted(keys, key=lambda key: (_sha256(f"{seed}:{key}"), str(key)))


def task_seed(task_id: str) -> int:
    """The seed of a task that names none: the first 4 bytes of ``sha256(f"task:{id}")``, little-endian.

    Examples
    --------
    >>> task_seed("T0")
    299237777
    """
    return int.from_bytes(_sha256(f"task:{task_id}")[:4], "little")


def task_rng(task_seed: int, sample_id: str) -> np.random.Generator:
    """The generator of one (task, scene): PCG64 seeded by ``sha256(f"{task_seed}:{sample_id}")``.

    The seed is the digest's first 16 bytes read little-endian (a 128-bit integer). Independent
    of worker count and scene order, identical on every machine.

    Examples
    --------
    >>> int(task_rng(7, "abc/0").integers(1000))
    342
    """
    digest = _sha256(f"{task_seed}:{sample_id}")
    return np.random.Generator(np.random.PCG64(int.from_bytes(digest[:16], "little")))


def augmentation_words(seed: int, epoch: int, key) -> tuple[int, int]:
    """Two 64-bit words from ``sha256(f"{seed}:{epoch}:{key}")``: bytes 0-7 and 8-15, big-endian.

    :func:`jacquard_cl_gen.items.augmentation` picks the quarter turns with the first and the zoom
    with the second (as a fraction ``word / 2**64``).

    Examples
    --------
    >>> augmentation_words(0, 1, "x/0")
    (14148067667418270964, 6009839552165332155)
    """
    digest = _sha256(f"{seed}:{epoch}:{key}")
    return int.from_bytes(digest[:8], "big"), int.from_bytes(digest[8:16], "big")


def sample_seed(*parts) -> int:
    """A 64-bit seed from ``sha256(":".join(parts))``, first 8 bytes little-endian (``sample``).

    Examples
    --------
    >>> sample_seed(0, "scene", 3)
    11977966936502614560
    """
    return int.from_bytes(_sha256(":".join(str(p) for p in parts))[:8], "little")


def train_seed(*parts) -> int:
    """A 63-bit seed from ``sha256(":".join(parts))``: the first 8 bytes little-endian, shifted right by 1.

    Examples
    --------
    >>> train_seed("finetune", 0, 1)
    637474453413655504
    """
    return int.from_bytes(_sha256(":".join(str(p) for p in parts))[:8], "little") >> 1
