"""The one definition of the test-vector files (`workbench.codegen.records`): a written record
read back field by field at the offsets of its layout, the layout against the structs the C
readers read, and the comparison of a compiled result with its vector (`max_diff`). No C is
compiled: fast."""

import re

import numpy as np
import pytest

from workbench.codegen import adapt_vectors, vectors
from workbench.codegen.emit import TEMPLATES
from workbench.codegen.library import max_diff

SIZES = {"M": 3, "Np": 5, "NR": 4, "K": 2, "NTX": 3}
#: format, its header sizes, the C header of its record struct (and of the structs inside it),
#: whether the C reader is compiled with CPMPC_TIMING
FORMATS = {
    "CPMPCV1": (vectors.FORMAT, ("M", "Np", "NR"), ["vectors.h"], False),
    "CPMPCA1": (adapt_vectors.FORMAT, ("M", "Np", "NR", "K"),
                ["adapt/vectors.h", "adapt/cpmpc.h"], False),
    "CPMPCT1": (adapt_vectors.TIMING_FORMAT, ("M", "Np", "NR", "K", "NTX"),
                ["adapt/vectors.h", "adapt/cpmpc.h", "adapt/cpmpc_timing.h.in"], True),
}
#: the C names of the Python fields that are named otherwise
C_NAMES = {"t_active": "active", "t_r0": "r0", "t_lo": "r_lo", "t_hi": "r_hi",
           "t_extra": "extra"}


def _c_fields(text: str, struct: str, timing: bool, sizes: dict) -> list[tuple[str, int]]:
    """(name, doubles) of each member of the C struct `struct` in `text`, the structs it holds
    expanded (the C reader's record, in order)."""
    text = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
    body = re.search(r"typedef struct \{([^{}]*)\}\s*" + struct + ";", text).group(1)
    kept, on = [], [True]
    for line in body.splitlines():
        s = line.strip()
        if s.startswith("#ifdef"):
            on.append(on[-1] and (s.split()[1] != "CPMPC_TIMING" or timing))
        elif s.startswith("#endif"):
            on.pop()
        elif on[-1]:
            kept.append(s)
    env = {f"CPMPC_{k.upper()}": v for k, v in sizes.items()}
    out = []
    for decl in " ".join(kept).split(";"):
        decl = decl.strip()
        if not decl:
            continue
        ctype, rest = decl.split(None, 1)
        if ctype != "double":       # a struct member: its own members
            out += _c_fields(text, ctype, timing, sizes)
            continue
        for d in rest.split(","):
            m = re.fullmatch(r"\s*(\w+)\s*(?:\[(.*)\])?\s*", d)
            out.append((m.group(1), eval(m.group(2), {}, env) if m.group(2) else 1))
    return out


@pytest.mark.parametrize("magic", FORMATS)
def test_the_layout_is_the_c_readers_struct(magic):
    fmt, header, files, timing = FORMATS[magic]
    assert fmt.magic == magic.encode() + b"\0" and fmt.header == ("n", *header)
    text = "\n".join((TEMPLATES / f).read_text() for f in files)
    sizes = {k: SIZES[k] for k in header}
    c = _c_fields(text, "cpmpc_vector", timing, sizes)
    py = [(C_NAMES.get(name, name), int(np.prod(shape))) for name, shape, _ in fmt.layout(sizes)]
    assert py == c
    # the offsets are the running sums of the sizes (the struct's, doubles without padding)
    offsets = [o for _, _, o in fmt.layout(sizes)]
    assert offsets == list(np.cumsum([0] + [n for _, n in c[:-1]]))


@pytest.mark.parametrize("magic", FORMATS)
def test_a_written_record_reads_back_field_by_field(magic, tmp_path):
    fmt, header, _, _ = FORMATS[magic]
    sizes = {k: SIZES[k] for k in header}
    lay = fmt.layout(sizes)
    n = 4
    rng = np.random.default_rng(1)
    v = {name: rng.normal(size=(n,) + shape) for name, shape, _ in lay}
    for k in fmt.ints:
        v[k] = rng.integers(-1, 5, n)
    v[lay[0][0]][1, 0] = np.nan
    path = tmp_path / "v.bin"
    fmt.write(path, {**v, **sizes})
    raw = path.read_bytes()
    assert raw[:8] == fmt.magic
    nh = len(fmt.header)
    assert np.frombuffer(raw[8:8 + 4 * nh], "<i4").tolist() == [n, *sizes.values()]
    width = lay[-1][2] + int(np.prod(lay[-1][1]))
    assert len(raw) == 8 + 4 * nh + 8 * n * width
    rec = np.frombuffer(raw[8 + 4 * nh:], "<f8").reshape(n, width)
    for name, shape, o in lay:
        a = np.asarray(v[name], float)
        if name in fmt.column_major and len(shape) == 2:
            a = np.transpose(a, (0, 2, 1))              # CasADi matrices: column-major
        np.testing.assert_array_equal(rec[:, o:o + int(np.prod(shape))], a.reshape(n, -1),
                                      err_msg=name)
    back = fmt.read(path)
    assert {k: back[k] for k in sizes} == sizes
    for name, _, _ in lay:
        np.testing.assert_array_equal(back[name], v[name], err_msg=name)
        assert back[name].dtype.kind == ("i" if name in fmt.ints else "f"), name
    # the package readers pick the format by the magic and refuse another file
    reader = vectors.read_vectors if magic == "CPMPCV1" else adapt_vectors.read_adapt_vectors
    np.testing.assert_array_equal(reader(path)["P"], v["P"])
    other = vectors.read_vectors if magic != "CPMPCV1" else adapt_vectors.read_adapt_vectors
    with pytest.raises(ValueError, match="not a test vectors file"):
        other(path)


def test_max_diff_is_nan_aware():
    a = np.array([1.0, np.nan, 3.0])
    assert max_diff(a, np.array([1.5, np.nan, 2.0])) == (1.0, True)
    assert max_diff(a, np.array([1.0, 0.0, 3.0])) == (0.0, False)    # a NaN where none was
    assert max_diff(np.zeros(0), np.zeros(0)) == (0.0, True)
    assert max_diff(np.zeros((2, 2)), np.full((2, 2), -0.25)) == (0.25, True)
