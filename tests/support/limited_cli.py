"""Running ``jcl-gen`` in a subprocess under memory, time and file-size limits, and checking that it
failed the way the CLI promises: one line ``jcl-gen: error: ...``, exit 2."""

import os
import resource
import shutil
import subprocess
import sys
from pathlib import Path

import pytest


def _limits(memory, file_size):
    def apply():
        resource.setrlimit(resource.RLIMIT_AS, (memory, memory))  # a runaway allocation fails fast
        if file_size is not None:  # a full disk as the kernel reports it to a writer (EFBIG)
            resource.setrlimit(resource.RLIMIT_FSIZE, (file_size, file_size))

    return apply


def unprivileged_prefix() -> list:
    """``setpriv`` words that run a command as the unprivileged user 65534 (skips the test where
    that cannot be done: not root, no ``setpriv``, or a package that user cannot read)."""
    if os.geteuid() != 0 or shutil.which("setpriv") is None:
        pytest.skip("needs root and setpriv to run a command as an unprivileged user")
    prefix = ["setpriv", "--reuid=65534", "--regid=65534", "--clear-groups", "--"]
    probe = subprocess.run(
        [*prefix, sys.executable, "-c", "import jacquard_cl_gen.cli"],
        capture_output=True,
        env={**os.environ, "HOME": "/tmp"},
    )
    if probe.returncode != 0:
        pytest.skip("the package is not readable by an unprivileged user here")
    return prefix


def package_pythonpath() -> str:
    """``PYTHONPATH`` for a subprocess with a fresh environment: the tested package first."""
    import jacquard_cl_gen

    here = str(Path(jacquard_cl_gen.__file__).resolve().parent.parent)
    return os.pathsep.join(p for p in (here, os.environ.get("PYTHONPATH", "")) if p)


def open_to_all(root) -> None:
    """Make ``root`` and everything under it readable and writable by an unprivileged user."""
    for path in [Path(root), *Path(root).rglob("*")]:
        path.chmod(0o777 if path.is_dir() else 0o666)


def run_jcl(args, *, memory, timeout, file_size=None, quiet=True, prefix=(), **popen):
    """``jcl-gen [-q] ARGS`` in a subprocess limited to ``memory`` bytes of address space and
    ``timeout`` seconds (a hang fails the test); ``popen`` goes to :func:`subprocess.run`;
    ``prefix``: words before the command (:func:`unprivileged_prefix`)."""
    cmd = [
        *prefix,
        sys.executable,
        "-c",
        "from jacquard_cl_gen.cli import main; main()",
        *(["-q"] if quiet else []),
        *map(str, args),
    ]
    try:
        return subprocess.run(
            cmd,
            capture_output=True,
            text=True,
            errors="replace",
            timeout=timeout,
            preexec_fn=_limits(memory, file_size),
            **popen,
        )
    except subprocess.TimeoutExpired:
        pytest.fail(f"jcl-gen {' '.join(map(str, args))} ran past {timeout} s (hung?)")


def assert_one_line(proc, *needles):
    """The process exited 2 with one stderr line ``jcl-gen: error: ...`` holding every needle."""
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2, (proc.returncode, proc.stderr[-2000:])
    assert len(lines) == 1 and lines[0].startswith("jcl-gen: error: "), proc.stderr[-2000:]
    for needle in needles:
        assert str(needle) in lines[0], (needle, lines[0])
    return lines[0]


def corrupt_first_chunk(h5_path, dataset):
    """Overwrite 48 bytes inside the first stored chunk of ``dataset`` in the file at ``h5_path``
    (the file still opens; reading that sample fails in the deflate filter)."""
    import h5py

    with h5py.File(h5_path, "r") as handle:
        info = handle[dataset].id.get_chunk_info(0)
    with open(h5_path, "r+b") as raw:
        raw.seek(info.byte_offset + 16)
        raw.write(b"\xff" * 48)


# --- hostile predictions files (issue 25: scoring reads what a file declares only after checking it) --


def npy_header(shape, dtype) -> bytes:
    """The bytes of a ``.npy`` header (format 1.0) declaring ``shape`` and ``dtype``."""
    import io

    import numpy as np

    stream = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        stream,
        {
            "descr": np.lib.format.dtype_to_descr(np.dtype(dtype)),
            "fortran_order": False,
            "shape": tuple(shape),
        },
    )
    return stream.getvalue()


def deflate_bomb(prefix: bytes, zero_mib: int) -> tuple:
    """(raw deflate stream, inflated size) of ``prefix`` followed by ``zero_mib`` MiB of zeros, built
    in milliseconds: after a full flush the compressor starts afresh, so one compressed MiB of zeros
    repeats (a 2 GiB member is ~2 MiB)."""
    import zlib

    compressor = zlib.compressobj(9, zlib.DEFLATED, -15)
    head = compressor.compress(prefix) + compressor.flush(zlib.Z_FULL_FLUSH)
    block = compressor.compress(bytes(1 << 20)) + compressor.flush(zlib.Z_FULL_FLUSH)
    return head + block * zero_mib + compressor.flush(zlib.Z_FINISH), len(prefix) + (zero_mib << 20)


def write_raw_zip(path, members) -> None:
    """A zip archive of ``members``: (name, raw deflate bytes, inflated size, crc32) each, written
    byte by byte so that a member may inflate to gigabytes (zipfile would compress them itself)."""
    import struct

    local, central = bytearray(), bytearray()
    for name, raw, size, crc in members:
        encoded = name.encode()
        offset = len(local)
        fields = (20, 0, 8, 0, 33, crc, len(raw), size, len(encoded), 0)  # deflate, 1980-01-01
        local += struct.pack("<IHHHHHIIIHH", 0x04034B50, *fields) + encoded + raw
        central += (
            struct.pack("<IHHHHHHIIIHHHHHII", 0x02014B50, 20, *fields, 0, 0, 0, 0, offset) + encoded
        )
    end = struct.pack(
        "<IHHHHIIH", 0x06054B50, 0, 0, len(members), len(members), len(central), len(local), 0
    )
    with open(path, "wb") as stream:
        stream.write(bytes(local) + bytes(central) + end)


def flipped_copies(path, out_dir, count: int, seed: int = 0) -> list:
    """``count`` copies of the file at ``path`` in ``out_dir``, each with one byte inverted at an
    offset spread over the whole file (headers, b-trees, chunks, zip directory); returns their paths."""
    import random
    from pathlib import Path

    data = Path(path).read_bytes()
    rng = random.Random(seed)
    offsets = sorted({rng.randrange(len(data)) for _ in range(count)} | {len(data) - 5, 3, 40})
    copies = []
    for offset in offsets:
        copy = Path(out_dir) / f"flip{offset}{Path(path).suffix}"
        copy.write_bytes(data[:offset] + bytes([data[offset] ^ 0xFF]) + data[offset + 1 :])
        copies.append(copy)
    return copies
