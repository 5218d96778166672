"""The binary test-vector files of the packages: one definition of their layout.

A file is an 8-byte magic, a header of int32 sizes (the number of vectors n first), then n
records of little-endian float64, the fields of each record one after the other in the order
of the format's ``fields`` (each flattened row-major, or column-major for the fields named in
``column_major``: CasADi matrices). The C readers (``templates/vectors.h``,
``templates/adapt/vectors.h``) read a record as a struct of doubles in that order. The formats
are `workbench.codegen.vectors.FORMAT` (``CPMPCV1``), and `adapt_vectors.FORMAT` (``CPMPCA1``)
and `adapt_vectors.TIMING_FORMAT` (``CPMPCT1``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


@dataclass(frozen=True)
class RecordFormat:
    """The layout of a test-vector file.

    Args:
        magic: the first 8 bytes of a file.
        header: names of the int32 header fields, ``"n"`` (the number of records) first.
        fields: the header's sizes after n (in header order) -> {field: shape of one record's
            field}, in record order.
        column_major: fields of two dimensions stored column-major.
        ints: fields read back as int (stored as doubles).
        what: what a file of the format is (the error of reading another file).
    """

    magic: bytes
    header: tuple[str, ...]
    fields: Callable[..., dict[str, tuple]]
    column_major: frozenset = field(default=frozenset())
    ints: tuple[str, ...] = ("status",)
    what: str = "test vectors file"

    def sizes_of(self, v: dict) -> dict[str, int]:
        """The header sizes after n of the vectors v (their keys ``M``, ``Np``, ...)."""
        return {h: int(v[h]) for h in self.header[1:]}

    def layout(self, sizes: dict[str, int]) -> list[tuple[str, tuple, int]]:
        """(field, shape, offset in doubles) of each field of a record, in record order."""
        out, o = [], 0
        for name, shape in self.fields(*(sizes[h] for h in self.header[1:])).items():
            out.append((name, shape, o))
            o += int(np.prod(shape))
        return out

    def write(self, path: Path, v: dict) -> None:
        """Write the vectors v: the stacked fields (n, *shape) and the sizes of the header."""
        sizes = self.sizes_of(v)
        lay = self.layout(sizes)
        n = len(v[lay[0][0]])
        cols = []
        for name, _, _ in lay:
            a = np.asarray(v[name], float)
            if name in self.column_major and a.ndim == 3:
                a = np.transpose(a, (0, 2, 1))  # each vector's matrix column-major
            cols.append(a.reshape(n, -1))
        rec = np.concatenate(cols, axis=1)
        with open(path, "wb") as f:
            f.write(self.magic)
            f.write(np.array([n, *sizes.values()], "<i4").tobytes())
            f.write(np.ascontiguousarray(rec, "<f8").tobytes())

    def is_file(self, raw: bytes) -> bool:
        return raw[:8] == self.magic

    def read(self, path: Path, raw: bytes | None = None) -> dict:
        """The vectors of a file written by `write`: the fields (n, *shape), those of ``ints``
        as int, and the header's sizes after n."""
        raw = Path(path).read_bytes() if raw is None else raw
        if not self.is_file(raw):
            raise ValueError(f"{path}: not a {self.what}")
        nh = len(self.header)
        hdr = [int(x) for x in np.frombuffer(raw[8:8 + 4 * nh], "<i4")]
        n, sizes = hdr[0], dict(zip(self.header[1:], hdr[1:], strict=True))
        rec = np.frombuffer(raw[8 + 4 * nh:], "<f8").reshape(n, -1)
        out: dict = dict(sizes)
        for name, shape, o in self.layout(sizes):
            a = rec[:, o:o + int(np.prod(shape))]
            if name in self.column_major and len(shape) == 2:
                a = np.transpose(a.reshape((n, shape[1], shape[0])), (0, 2, 1))
            out[name] = a.reshape((n,) + shape)
        for k in self.ints:
            if k in out:
                out[k] = out[k].astype(int)
        return out
