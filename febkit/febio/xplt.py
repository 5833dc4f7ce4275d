"""FEBio binary plot file (``.xplt``, format version 0x0035) reader and writer.

Implemented from the layout description in ``febio-semantics.md`` §8.2 and by inspecting
FEBio 4.11-written files (no FEBio / FEBio Studio source used).

File layout (little-endian)::

    uint32 magic 0x00464542 ("FEB\\0")
    PLT_ROOT        header (version, compression, software) + dictionary
    PLT_MESH        nodes, domains, surfaces, node/element/facet sets, parts, objects
    PLT_STATE * n   one per saved time point (zlib-deflated, one stream per state, when
                    the header's compression flag is 1)

Every chunk is ``uint32 id, uint32 size, payload``; a branch's payload is its children.
Whether a chunk is a branch is not encoded in the file: it is known from its id (and, for
``PLT_OBJECT_DATA``, from its position).  ``PLT_STATE_VAR_DATA`` (and ``PLT_OBJECT_DATA``
inside a state) hold a *region list*: ``(uint32 region, uint32 nbytes, float32[...])``
records, which this module represents as children whose id is the region number.

Layers:

* :func:`read_chunks` / :func:`write_chunks` / :func:`dump` — the generic chunk tree;
* :func:`read_xplt` → :class:`PlotFile` (header, dictionary, :class:`PlotMesh`, states);
* :func:`write_xplt` from neutral dataclasses (:class:`PlotMesh`, :class:`DictItem`,
  :class:`State`) producing the same chunk structure FEBio writes.

A FEBio file read and written back through :func:`write_plotfile` is reproduced byte for
byte (the reader keeps the few things FEBio writes that are not data: the uninitialised
bytes after the NUL of fixed ``char[64]`` names and the padding of facet-set records).

What is carried / what is not:

* header: version, compression, author, software, units (units written as an int-length
  string like the software string — not present in the FEBio files inspected);
* dictionary items: type, format, array size, name; ``ARRAYNAME`` / ``UNITS`` children
  (absent from the inspected files) are read and written as char[64] — unverified layout;
* mesh: every section FEBio 4.11 writes (nodes, domains, surfaces, node sets, element
  sets, facet sets, parts, point/line objects).  Unknown mesh sections are kept verbatim in
  ``PlotMesh.extra``; edge sections (``PLT_EDGE_SECTION``) are not modelled and end up there;
* states: header (time, status, optional id), element status, global/node/element/face/
  edge data, object states.  Unknown chunks inside the header, dictionary items or states
  are dropped.
* element-set lists are kept as FEBio writes them: element IDs in the inspected files,
  except te01 (single element, id 1) where FEBio wrote 0.
* compression: each state is one zlib stream (deflate ... Z_FINISH), matching FEBio's
  per-flush streaming; no FEBio-written compressed file was available to confirm.
"""
from __future__ import annotations

import gzip
import os
import struct
import sys
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

# ---------------------------------------------------------------------------------------
# chunk ids
# ---------------------------------------------------------------------------------------
FEBIO_TAG = 0x00464542
PLT_VERSION = 0x0035

PLT_ROOT = 0x01000000
PLT_HEADER = 0x01010000
PLT_HDR_VERSION = 0x01010001
PLT_HDR_NODES = 0x01010002            # old (< 2.0)
PLT_HDR_MAX_FACET_NODES = 0x01010003  # old (< 2.0)
PLT_HDR_COMPRESSION = 0x01010004
PLT_HDR_AUTHOR = 0x01010005
PLT_HDR_SOFTWARE = 0x01010006
PLT_HDR_UNITS = 0x01010007

PLT_DICTIONARY = 0x01020000
PLT_DIC_ITEM = 0x01020001
PLT_DIC_ITEM_TYPE = 0x01020002
PLT_DIC_ITEM_FMT = 0x01020003
PLT_DIC_ITEM_NAME = 0x01020004
PLT_DIC_ITEM_ARRAYSIZE = 0x01020005
PLT_DIC_ITEM_ARRAYNAME = 0x01020006
PLT_DIC_ITEM_UNITS = 0x01020007
PLT_DIC_GLOBAL = 0x01021000
PLT_DIC_MATERIAL = 0x01022000         # obsolete
PLT_DIC_NODAL = 0x01023000
PLT_DIC_DOMAIN = 0x01024000
PLT_DIC_SURFACE = 0x01025000
PLT_DIC_EDGE = 0x01026000

PLT_MESH = 0x01040000
PLT_NODE_SECTION = 0x01041000
PLT_NODE_HEADER = 0x01041100
PLT_NODE_SIZE = 0x01041101
PLT_NODE_DIM = 0x01041102
PLT_NODE_NAME = 0x01041103
PLT_NODE_COORDS = 0x01041200
PLT_DOMAIN_SECTION = 0x01042000
PLT_DOMAIN = 0x01042100
PLT_DOMAIN_HDR = 0x01042101
PLT_DOM_ELEM_TYPE = 0x01042102
PLT_DOM_PART_ID = 0x01042103
PLT_DOM_ELEMS = 0x01032104            # sic (0x0103...), as FEBio writes it
PLT_DOM_NAME = 0x01032105             # sic
PLT_DOM_ELEM_LIST = 0x01042200
PLT_ELEMENT = 0x01042201
PLT_SURFACE_SECTION = 0x01043000
PLT_SURFACE = 0x01043100
PLT_SURFACE_HDR = 0x01043101
PLT_SURFACE_ID = 0x01043102
PLT_SURFACE_FACES = 0x01043103
PLT_SURFACE_NAME = 0x01043104
PLT_SURFACE_MAX_FACET_NODES = 0x01043105
PLT_FACE_LIST = 0x01043200
PLT_FACE = 0x01043201
PLT_NODESET_SECTION = 0x01044000
PLT_NODESET = 0x01044100
PLT_NODESET_HDR = 0x01044101
PLT_NODESET_ID = 0x01044102
PLT_NODESET_NAME = 0x01044103
PLT_NODESET_SIZE = 0x01044104
PLT_NODESET_LIST = 0x01044200
PLT_PARTS_SECTION = 0x01045000
PLT_PART = 0x01045100
PLT_PART_ID = 0x01045101
PLT_PART_NAME = 0x01045102
PLT_ELEMENTSET_SECTION = 0x01046000
PLT_ELEMENTSET = 0x01046100
PLT_ELEMENTSET_HDR = 0x01046101
PLT_ELEMENTSET_ID = 0x01046102
PLT_ELEMENTSET_NAME = 0x01046103
PLT_ELEMENTSET_SIZE = 0x01046104
PLT_ELEMENTSET_LIST = 0x01046200
PLT_FACETSET_SECTION = 0x01047000
PLT_FACETSET = 0x01047100
PLT_FACETSET_HDR = 0x01047101
PLT_FACETSET_ID = 0x01047102
PLT_FACETSET_NAME = 0x01047103
PLT_FACETSET_SIZE = 0x01047104
PLT_FACETSET_MAXNODES = 0x01047105
PLT_FACETSET_LIST = 0x01047200
PLT_FACET = 0x01047201
PLT_EDGE_SECTION = 0x01048000
PLT_EDGE = 0x01048100
PLT_EDGE_HDR = 0x01048101
PLT_EDGE_ID = 0x01048102
PLT_EDGE_LINES = 0x01048103
PLT_EDGE_NAME = 0x01048104
PLT_EDGE_MAX_NODES = 0x01048105
PLT_EDGE_LIST = 0x01048200
PLT_LINE = 0x01048201
PLT_OBJECTS_SECTION = 0x01050000
PLT_OBJECT_ID = 0x01050001
PLT_OBJECT_NAME = 0x01050002
PLT_OBJECT_TAG = 0x01050003
PLT_OBJECT_POS = 0x01050004
PLT_OBJECT_ROT = 0x01050005
PLT_OBJECT_DATA = 0x01050006
PLT_POINT_OBJECT = 0x01051000
PLT_POINT_COORD = 0x01051001
PLT_LINE_OBJECT = 0x01052000
PLT_LINE_COORDS = 0x01052001

PLT_STATE = 0x02000000
PLT_STATE_HEADER = 0x02010000
PLT_STATE_HDR_ID = 0x02010001
PLT_STATE_HDR_TIME = 0x02010002
PLT_STATE_STATUS = 0x02010003
PLT_STATE_DATA = 0x02020000
PLT_STATE_VARIABLE = 0x02020001
PLT_STATE_VAR_ID = 0x02020002
PLT_STATE_VAR_DATA = 0x02020003
PLT_GLOBAL_DATA = 0x02020100
PLT_MATERIAL_DATA = 0x02020200        # obsolete
PLT_NODE_DATA = 0x02020300
PLT_ELEMENT_DATA = 0x02020400
PLT_FACE_DATA = 0x02020500
PLT_EDGE_DATA = 0x02020600
PLT_MESH_STATE = 0x02030000
PLT_ELEMENT_STATE = 0x02030001
PLT_OBJECTS_STATE = 0x02040000

CHUNK_NAMES: dict[int, str] = {
    v: k for k, v in list(globals().items())
    if k.startswith("PLT_") and isinstance(v, int) and k != "PLT_VERSION"
}

BRANCH_IDS = frozenset({
    PLT_ROOT, PLT_HEADER, PLT_DICTIONARY, PLT_DIC_ITEM, PLT_DIC_GLOBAL, PLT_DIC_MATERIAL,
    PLT_DIC_NODAL, PLT_DIC_DOMAIN, PLT_DIC_SURFACE, PLT_DIC_EDGE,
    PLT_MESH, PLT_NODE_SECTION, PLT_NODE_HEADER, PLT_DOMAIN_SECTION, PLT_DOMAIN,
    PLT_DOMAIN_HDR, PLT_DOM_ELEM_LIST, PLT_SURFACE_SECTION, PLT_SURFACE, PLT_SURFACE_HDR,
    PLT_FACE_LIST, PLT_NODESET_SECTION, PLT_NODESET, PLT_NODESET_HDR, PLT_PARTS_SECTION,
    PLT_PART, PLT_ELEMENTSET_SECTION, PLT_ELEMENTSET, PLT_ELEMENTSET_HDR,
    PLT_FACETSET_SECTION, PLT_FACETSET, PLT_FACETSET_HDR, PLT_FACETSET_LIST,
    PLT_EDGE_SECTION, PLT_EDGE, PLT_EDGE_HDR, PLT_EDGE_LIST,
    PLT_OBJECTS_SECTION, PLT_POINT_OBJECT, PLT_LINE_OBJECT,
    PLT_STATE, PLT_STATE_HEADER, PLT_STATE_DATA, PLT_STATE_VARIABLE, PLT_GLOBAL_DATA,
    PLT_MATERIAL_DATA, PLT_NODE_DATA, PLT_ELEMENT_DATA, PLT_FACE_DATA, PLT_EDGE_DATA,
    PLT_MESH_STATE, PLT_OBJECTS_STATE,
})
# payload = (uint32 region, uint32 nbytes, data) records; children ids are region numbers
REGION_LIST_IDS = frozenset({PLT_STATE_VAR_DATA})

# variable types / formats / classes ----------------------------------------------------
VAR_TYPES = {"FLOAT": 0, "VEC3F": 1, "MAT3FS": 2, "MAT3FD": 3, "TENS4FS": 4, "MAT3F": 5,
             "ARRAY": 6, "ARRAY_VEC3F": 7}
VAR_TYPE_NAMES = {v: k for k, v in VAR_TYPES.items()}
_TYPE_NCOMP = {"FLOAT": 1, "VEC3F": 3, "MAT3FS": 6, "MAT3FD": 3, "TENS4FS": 21, "MAT3F": 9}
VAR_FORMATS = {"NODE": 0, "ITEM": 1, "MULT": 2, "REGION": 3}
VAR_FORMAT_NAMES = {v: k for k, v in VAR_FORMATS.items()}
DIC_CLASS_IDS = {"global": PLT_DIC_GLOBAL, "node": PLT_DIC_NODAL, "domain": PLT_DIC_DOMAIN,
                 "surface": PLT_DIC_SURFACE, "edge": PLT_DIC_EDGE}
DIC_CLASS_NAMES = {v: k for k, v in DIC_CLASS_IDS.items()}
_CLASS_ALIASES = {"nodal": "node", "nodes": "node", "element": "domain", "elem": "domain",
                  "elements": "domain", "face": "surface", "faces": "surface",
                  "glob": "global"}
_STATE_DATA_IDS = {"global": PLT_GLOBAL_DATA, "node": PLT_NODE_DATA, "domain": PLT_ELEMENT_DATA,
                   "surface": PLT_FACE_DATA, "edge": PLT_EDGE_DATA}
_STATE_DATA_CLASS = {v: k for k, v in _STATE_DATA_IDS.items()}
CLASS_ORDER = ("global", "node", "domain", "surface", "edge")

# element types (PLT_DOM_ELEM_TYPE).  0..15 checked against FEBio files where available
# (hex8 0, penta6 1, tet4 2 seen); the rest follow the published enumeration order.
ELEM_TYPES = {"hex8": 0, "penta6": 1, "tet4": 2, "quad4": 3, "tri3": 4, "line2": 5,
              "hex20": 6, "tet10": 7, "tet15": 8, "hex27": 9, "tri6": 10, "quad8": 11,
              "quad9": 12, "penta15": 13, "tet20": 14, "tri10": 15, "pyra5": 16,
              "tet5": 17, "pyra13": 18}
ELEM_TYPE_NAMES = {v: k for k, v in ELEM_TYPES.items()}
_ELEM_ALIASES = {"hex": "hex8", "penta": "penta6", "wedge": "penta6", "tet": "tet4",
                 "quad": "quad4", "tri": "tri3", "truss": "line2", "truss2": "line2",
                 "line": "line2", "tri7": "tri6"}
ELEM_NODES = {"hex8": 8, "penta6": 6, "tet4": 4, "quad4": 4, "tri3": 3, "line2": 2,
              "hex20": 20, "tet10": 10, "tet15": 15, "hex27": 27, "tri6": 6, "quad8": 8,
              "quad9": 9, "penta15": 15, "tet20": 20, "tri10": 10, "pyra5": 5, "tet5": 5,
              "pyra13": 13}

STR_SIZE = 64  # fixed char[] size of dictionary, part and array names
FACETSET_MAX_NODES = 10  # FEBio writes facet-set records with room for 10 nodes


# ---------------------------------------------------------------------------------------
# generic chunk tree
# ---------------------------------------------------------------------------------------
@dataclass(eq=False)
class Chunk:
    """One chunk: ``id`` and either raw ``data`` (leaf) or ``children`` (branch)."""
    id: int
    data: bytes | None = None
    children: list["Chunk"] | None = None
    size: int = -1           # payload size as read from the file (-1 for built chunks)
    offset: int = -1         # file offset of the chunk header (in the decompressed stream)
    compressed: bool = False  # came from / goes to a zlib stream

    @property
    def is_branch(self) -> bool:
        return self.children is not None

    @property
    def name(self) -> str:
        return chunk_name(self.id)

    def payload_size(self) -> int:
        if self.children is None:
            return len(self.data or b"")
        return sum(8 + c.payload_size() for c in self.children)

    def find(self, cid: int) -> "Chunk | None":
        for c in self.children or ():
            if c.id == cid:
                return c
        return None

    def find_all(self, cid: int) -> list["Chunk"]:
        return [c for c in (self.children or ()) if c.id == cid]

    def value(self, fmt: str = "<I") -> Any:
        return struct.unpack_from(fmt, self.data)[0]

    def to_bytes(self) -> bytes:
        out = bytearray()
        _serialize(self, out)
        return bytes(out)

    def __repr__(self) -> str:  # pragma: no cover - debugging aid
        kind = f"{len(self.children)} children" if self.is_branch else f"{len(self.data or b'')} B"
        return f"Chunk({self.name}, {kind})"


def chunk_name(cid: int) -> str:
    return CHUNK_NAMES.get(cid, f"0x{cid:08x}")


def _looks_like_chunks(buf: bytes, off: int, end: int) -> bool:
    if end - off < 8:
        return False
    while off < end:
        if off + 8 > end:
            return False
        cid, sz = struct.unpack_from("<II", buf, off)
        if (cid >> 24) not in (1, 2) or off + 8 + sz > end:
            return False
        off += 8 + sz
    return off == end


def _branch_kind(cid: int, path: tuple[int, ...], buf: bytes, off: int, end: int) -> str:
    """'branch', 'regions' or 'leaf'."""
    if cid in BRANCH_IDS:
        return "branch"
    if cid in REGION_LIST_IDS:
        return "regions"
    if cid == PLT_OBJECT_DATA:
        # mesh: a dictionary item (TYPE/FMT/ARRAYSIZE/NAME); state: a region list
        return "regions" if PLT_STATE in path else "branch"
    if path and path[-1] in REGION_LIST_IDS:
        return "leaf"
    if cid not in CHUNK_NAMES and _looks_like_chunks(buf, off, end):
        return "branch"  # unknown id whose payload parses as chunks
    return "leaf"


def _parse(buf: bytes, off: int, end: int, path: tuple[int, ...], out: list[Chunk],
           compressed: bool = False) -> int:
    while off + 8 <= end:
        cid, sz = struct.unpack_from("<II", buf, off)
        p0, p1 = off + 8, off + 8 + sz
        if p1 > end:
            raise ValueError(f"chunk {chunk_name(cid)} at offset {off} overruns its parent "
                             f"({p1} > {end})")
        kind = _branch_kind(cid, path, buf, p0, p1)
        ch = Chunk(cid, size=sz, offset=off, compressed=compressed)
        if kind == "branch":
            ch.children = []
            _parse(buf, p0, p1, path + (cid,), ch.children, compressed)
        elif kind == "regions":
            ch.children = []
            o = p0
            while o + 8 <= p1:
                rid, rs = struct.unpack_from("<II", buf, o)
                if o + 8 + rs > p1:
                    raise ValueError(f"region record overruns {chunk_name(cid)} at {o}")
                ch.children.append(Chunk(rid, data=bytes(buf[o + 8:o + 8 + rs]), size=rs,
                                         offset=o, compressed=compressed))
                o += 8 + rs
            if o != p1:
                raise ValueError(f"trailing bytes in {chunk_name(cid)} at {o}")
        else:
            ch.data = bytes(buf[p0:p1])
        out.append(ch)
        off = p1
    if off != end:
        raise ValueError(f"{end - off} trailing bytes at offset {off}")
    return off


def _header_compression(root: Chunk) -> int:
    hdr = root.find(PLT_HEADER)
    c = hdr.find(PLT_HDR_COMPRESSION) if hdr is not None else None
    return c.value() if c is not None else 0


def _inflate_streams(buf: bytes) -> bytes:
    """Concatenated zlib streams (FEBio deflates each state separately) → raw bytes."""
    out = bytearray()
    rest = buf
    while rest:
        if len(rest) < 2 or (rest[0] & 0x0F) != 8:
            out += rest  # not (or no longer) zlib: keep the raw tail
            break
        d = zlib.decompressobj()
        out += d.decompress(rest)
        if not d.eof:
            raise ValueError("truncated zlib stream in the state section")
        rest = d.unused_data
    return bytes(out)


def read_chunks(data: bytes) -> list[Chunk]:
    """Parse a plot file (with or without the 4-byte magic) into its top-level chunks.

    When the header's compression flag is set, everything after ``PLT_MESH`` is inflated
    (each state is its own zlib stream) and the resulting chunks get ``compressed=True``.
    Offsets of those chunks refer to the inflated byte stream."""
    off = 4 if len(data) >= 4 and struct.unpack_from("<I", data)[0] == FEBIO_TAG else 0
    top: list[Chunk] = []
    compression = 0
    n = len(data)
    while off + 8 <= n:
        cid, sz = struct.unpack_from("<II", data, off)
        if off + 8 + sz > n:
            raise ValueError(f"chunk {chunk_name(cid)} at offset {off} overruns the file")
        _parse(data, off, off + 8 + sz, (), top)
        off += 8 + sz
        if cid == PLT_ROOT:
            compression = _header_compression(top[-1])
        if cid == PLT_MESH and compression:
            raw = _inflate_streams(bytes(data[off:]))
            _parse(raw, 0, len(raw), (), top, compressed=True)
            return top
    if off != n:
        raise ValueError(f"{n - off} trailing bytes at offset {off}")
    return top


def _serialize(ch: Chunk, out: bytearray) -> None:
    # the size is patched in once the payload is written: asking each branch for its
    # payload_size() walks its subtree again at every level (the knee sample's header:
    # 18 ms that way, 9 ms this way, the same bytes)
    start = len(out)
    out += _NO_HEADER
    if ch.children is None:
        out += ch.data or b""
    else:
        for c in ch.children:
            _serialize(c, out)
    struct.pack_into("<II", out, start, ch.id, len(out) - start - 8)


_NO_HEADER = bytes(8)


def write_chunks(chunks: Sequence[Chunk], compress: bool = False) -> bytes:
    """Serialise top-level chunks (magic first).  With ``compress`` every ``PLT_STATE`` (and
    anything after the mesh) is written as its own zlib stream."""
    out = bytearray(struct.pack("<I", FEBIO_TAG))
    after_mesh = False
    for ch in chunks:
        b = ch.to_bytes()
        if compress and after_mesh:
            out += zlib.compress(b)
        else:
            out += b
        if ch.id == PLT_MESH:
            after_mesh = True
    return bytes(out)


INT_ARRAY_IDS = frozenset({PLT_ELEMENT, PLT_FACE, PLT_FACET, PLT_NODESET_LIST,
                           PLT_ELEMENTSET_LIST, PLT_ELEMENT_STATE, PLT_LINE})


def _leaf_repr(ch: Chunk) -> str:
    d = ch.data or b""
    if len(d) == 4:
        i = struct.unpack("<i", d)[0]
        f = struct.unpack("<f", d)[0]
        return f"int {i} / float {f:.6g}"
    if len(d) >= 4:
        k = struct.unpack_from("<I", d)[0]
        if k == len(d) - 4 and all(32 <= b < 127 for b in d[4:]):
            return repr(d[4:].decode())
    if len(d) == STR_SIZE and d[:1].isalpha():
        return repr(d.split(b"\0")[0].decode(errors="replace")) + " (char[64])"
    n = min(len(d) // 4, 8)
    if ch.id in INT_ARRAY_IDS:
        vals = struct.unpack_from(f"<{n}i", d) if n else ()
        return "ints " + " ".join(str(v) for v in vals) + (" ..." if len(d) > 32 else "")
    n = min(n, 6)
    vals = struct.unpack_from(f"<{n}f", d) if n else ()
    return "floats " + " ".join(f"{v:.4g}" for v in vals) + (" ..." if len(d) > 24 else "")


def dump(chunks: Sequence[Chunk] | bytes | str | os.PathLike, out=None, max_repeat: int = 3,
         values: bool = True) -> None:
    """Print the nested chunk tree (id, name, payload size); runs of more than
    ``max_repeat`` sibling chunks with the same id are elided."""
    out = out or sys.stdout
    if isinstance(chunks, (str, os.PathLike)):
        chunks = read_chunks(_read_bytes(chunks))
    elif isinstance(chunks, (bytes, bytearray)):
        chunks = read_chunks(chunks)

    def rec(lst, depth, in_regions):
        seen: dict[int, int] = {}
        for c in lst:
            k = seen[c.id] = seen.get(c.id, 0) + 1
            if k > max_repeat:
                if k == max_repeat + 1:
                    total = sum(1 for x in lst if x.id == c.id)
                    print("  " * depth + f"... ({total} x {chunk_name(c.id)})", file=out)
                continue
            nm = f"region {c.id}" if in_regions else c.name
            line = "  " * depth + f"{c.id:08x} {nm} [{c.payload_size()}]"
            if c.compressed and depth == 0:
                line += " (zlib)"
            if not c.is_branch and values:
                line += "  " + _leaf_repr(c)
            print(line, file=out)
            if c.is_branch:
                rec(c.children, depth + 1, c.id in REGION_LIST_IDS or
                    (c.id == PLT_OBJECT_DATA and all(not x.is_branch and x.id < 0x01000000
                                                     for x in c.children)))
    rec(chunks, 0, False)


# ---------------------------------------------------------------------------------------
# neutral data model
# ---------------------------------------------------------------------------------------
@dataclass
class DictItem:
    """Dictionary entry (variable metadata)."""
    name: str
    type: str = "FLOAT"        # FLOAT VEC3F MAT3FS MAT3FD TENS4FS MAT3F ARRAY ARRAY_VEC3F
    format: str = "ITEM"       # NODE ITEM MULT REGION
    cls: str = "node"          # global node domain surface edge
    array_size: int = 0
    array_names: list[str] = field(default_factory=list)
    units: str | None = None
    raw_name: bytes | None = None  # exact char[64] as read (FEBio leaves stack bytes after NUL)

    def __post_init__(self):
        if isinstance(self.type, (int, np.integer)):
            self.type = VAR_TYPE_NAMES.get(int(self.type), str(int(self.type)))
        self.type = str(self.type).upper()
        if isinstance(self.format, (int, np.integer)):
            self.format = VAR_FORMAT_NAMES.get(int(self.format), str(int(self.format)))
        self.format = str(self.format).upper()
        c = str(self.cls).lower()
        self.cls = _CLASS_ALIASES.get(c, c)
        if self.cls not in DIC_CLASS_IDS and self.cls != "object":
            raise ValueError(f"unknown dictionary class {self.cls!r}")

    @property
    def ncomp(self) -> int:
        if self.type == "ARRAY":
            return max(self.array_size, 1)
        if self.type == "ARRAY_VEC3F":
            return 3 * max(self.array_size, 1)
        return _TYPE_NCOMP.get(self.type, 1)


@dataclass
class Domain:
    elem_type: str                 # 'hex8', 'tet4', ...
    part_id: int                   # material id (1-based), PLT_DOM_PART_ID
    elem_ids: np.ndarray           # (ne,) element ids
    conn: np.ndarray               # (ne, nen) 0-based node indices
    name: str = ""

    def __post_init__(self):
        if isinstance(self.elem_type, (int, np.integer)):
            self.elem_type = ELEM_TYPE_NAMES.get(int(self.elem_type), f"type{int(self.elem_type)}")
        et = str(self.elem_type).lower()
        self.elem_type = _ELEM_ALIASES.get(et, et)
        self.conn = np.asarray(self.conn, dtype=np.int32)
        if self.conn.ndim == 1:
            self.conn = self.conn.reshape(1, -1) if self.conn.size else self.conn.reshape(0, 0)
        self.elem_ids = np.asarray(self.elem_ids, dtype=np.int32).reshape(-1)
        if len(self.elem_ids) != len(self.conn):
            raise ValueError(f"domain {self.name!r}: {len(self.elem_ids)} ids for "
                             f"{len(self.conn)} elements")

    @property
    def n_elems(self) -> int:
        return len(self.elem_ids)


def _as_facets(facets, nnodes=None) -> tuple[np.ndarray, np.ndarray]:
    if isinstance(facets, np.ndarray) and facets.ndim == 2:
        arr = facets.astype(np.int32)
        nn = (np.full(len(arr), arr.shape[1], np.int32) if nnodes is None
              else np.asarray(nnodes, np.int32))
        return arr, nn
    lst = [np.asarray(f, dtype=np.int32).reshape(-1) for f in facets]
    k = max((len(f) for f in lst), default=0)
    arr = np.zeros((len(lst), k), np.int32)
    for i, f in enumerate(lst):
        arr[i, :len(f)] = f
    nn = (np.array([len(f) for f in lst], np.int32) if nnodes is None
          else np.asarray(nnodes, np.int32))
    return arr, nn


@dataclass
class Surface:
    """A surface (PLT_SURFACE; also used for facet sets).  ``facets`` is (nf, k) 0-based
    node indices, padded beyond ``nnodes[i]`` (padding is kept as read)."""
    name: str
    facets: Any
    ids: np.ndarray | None = None       # facet numbers (FEBio: 1..nf)
    nnodes: np.ndarray | None = None    # nodes per facet
    max_facet_nodes: int | None = None  # record width - 2 (FEBio surfaces: max over facets)
    id: int | None = None               # 1-based surface id

    def __post_init__(self):
        self.facets, self.nnodes = _as_facets(self.facets, self.nnodes)
        nf = len(self.facets)
        self.ids = (np.arange(1, nf + 1, dtype=np.int32) if self.ids is None
                    else np.asarray(self.ids, np.int32).reshape(-1))
        if self.max_facet_nodes is None:
            self.max_facet_nodes = int(self.facets.shape[1]) if nf else 0

    def facet_list(self) -> list[np.ndarray]:
        return [self.facets[i, :self.nnodes[i]] for i in range(len(self.facets))]


@dataclass
class NodeSet:
    name: str
    nodes: np.ndarray          # 0-based node indices
    id: int | None = None

    def __post_init__(self):
        self.nodes = np.asarray(self.nodes, np.int32).reshape(-1)


@dataclass
class ElementSet:
    name: str
    elems: np.ndarray          # as FEBio writes them (element ids in the files inspected)
    id: int | None = None

    def __post_init__(self):
        self.elems = np.asarray(self.elems, np.int32).reshape(-1)


@dataclass
class Part:
    id: int                    # material id
    name: str
    raw_name: bytes | None = None


@dataclass
class PlotObject:
    """Point (rigid body) or line object of PLT_OBJECTS_SECTION."""
    id: int
    name: str
    tag: int = 0
    pos: np.ndarray = field(default_factory=lambda: np.zeros(3, np.float32))
    rot: np.ndarray = field(default_factory=lambda: np.array([0, 0, 0, 1], np.float32))
    data: list[DictItem] = field(default_factory=list)   # per-object variables
    kind: str = "point"        # 'point' or 'line'

    def __post_init__(self):
        self.pos = np.asarray(self.pos, np.float32).reshape(-1)
        self.rot = np.asarray(self.rot, np.float32).reshape(-1)
        for d in self.data:
            d.cls = "object"


@dataclass
class ObjectState:
    id: int
    pos: np.ndarray
    rot: np.ndarray
    coord: np.ndarray | None = None      # PLT_POINT_COORD / PLT_LINE_COORDS
    data: dict[int, np.ndarray] = field(default_factory=dict)  # data index → values
    kind: str = "point"


@dataclass
class PlotMesh:
    node_ids: np.ndarray            # (N,) node ids
    coords: np.ndarray              # (N, 3)
    domains: list[Domain] = field(default_factory=list)
    surfaces: list[Surface] = field(default_factory=list)
    node_sets: list[NodeSet] = field(default_factory=list)
    element_sets: list[ElementSet] = field(default_factory=list)
    facet_sets: list[Surface] = field(default_factory=list)
    parts: list[Part] = field(default_factory=list)
    objects: list[PlotObject] = field(default_factory=list)
    node_dim: int = 3
    extra: list[Chunk] = field(default_factory=list)  # unknown mesh chunks, written verbatim

    def __post_init__(self):
        self.coords = np.asarray(self.coords, np.float32).reshape(-1, 3)
        self.node_ids = np.asarray(self.node_ids, np.int32).reshape(-1)
        if len(self.node_ids) != len(self.coords):
            raise ValueError("node_ids and coords differ in length")

    @property
    def n_nodes(self) -> int:
        return len(self.node_ids)

    @property
    def n_elems(self) -> int:
        return sum(d.n_elems for d in self.domains)


@dataclass
class State:
    """One saved state.  ``data``: variable name → {region: float32 array}; region is 0 for
    nodal data, domain index + 1 for element data, surface index + 1 for face data."""
    time: float
    data: dict[str, Any] = field(default_factory=dict)
    status: int = 0
    element_status: np.ndarray | None = None   # PLT_ELEMENT_STATE (uint per element)
    objects: list[ObjectState] | None = None
    state_id: int | None = None                # PLT_STATE_HDR_ID if present


@dataclass
class PlotFile:
    version: int
    compression: int
    software: str | None
    dictionary: list[DictItem]
    mesh: PlotMesh
    states: list[State]
    author: str | None = None
    units: str | None = None
    path: str | None = None

    # -- lookups --------------------------------------------------------------------
    @property
    def times(self) -> np.ndarray:
        return np.array([s.time for s in self.states], dtype=np.float32)

    def variables(self, cls: str | None = None) -> list[str]:
        return [d.name for d in self.dictionary if cls is None or d.cls == cls]

    def item(self, var: str, cls: str | None = None) -> DictItem:
        for d in self.dictionary:
            if d.name == var and (cls is None or d.cls == cls):
                return d
        raise KeyError(f"variable {var!r} not in the dictionary "
                       f"({', '.join(self.variables())})")

    def _key(self, var: str, cls: str) -> str:
        names = [d.name for d in self.dictionary if d.name == var]
        return var if len(names) <= 1 else f"{cls}:{var}"

    def nodal(self, var: str = "displacement", state: int = -1) -> np.ndarray:
        """Nodal variable at a state: (N, ncomp) (or (N,) for scalars), in mesh node order
        (``mesh.node_ids``)."""
        self.item(var, "node")          # KeyError naming the known variables
        reg = self.states[state].data.get(self._key(var, "node"))
        if reg is None:
            raise KeyError(f"{var!r} not stored in state {state}")
        return next(iter(reg.values()))

    def element(self, var: str = "stress", state: int = -1) -> tuple[np.ndarray, np.ndarray]:
        """Element variable at a state concatenated over the domains that carry it:
        ``(element_ids, values)`` with values (ne, ncomp) or (ne,)."""
        it = self.item(var, "domain")
        reg = self.states[state].data.get(self._key(var, "domain"))
        if reg is None:
            raise KeyError(f"{var!r} not stored in state {state}")
        ids, vals = [], []
        for r, a in reg.items():
            dom = self.mesh.domains[r - 1]
            if it.format == "REGION":  # one value per domain → repeated per element
                a = a.reshape(-1)
                a = np.broadcast_to(a[0] if it.ncomp == 1 else a,
                                    (dom.n_elems,) + (() if it.ncomp == 1 else a.shape))
            elif it.format == "NODE":
                raise ValueError(f"{var!r} is stored per domain node (FMT_NODE); use "
                                 f"pf.states[i].data[{var!r}]")
            ids.append(dom.elem_ids)
            vals.append(a)
        if not ids:
            return np.zeros(0, np.int32), np.zeros((0, it.ncomp), np.float32)
        return np.concatenate(ids), np.concatenate(vals)

    def surface(self, var: str, state: int = -1) -> dict[str, np.ndarray]:
        """Surface variable: {surface name: values}."""
        self.item(var, "surface")
        reg = self.states[state].data.get(self._key(var, "surface"), {})
        return {self.mesh.surfaces[r - 1].name: a for r, a in reg.items()}

    def to_dataframes(self) -> dict[str, Any]:
        """pandas DataFrames: 'nodes' (state, time, node, <var>_<comp>...) for nodal ITEM/NODE
        variables, 'elements' (state, time, domain, element, ...) for element ITEM variables,
        'faces' (state, time, surface, facet, ...) for surface ITEM variables, and 'states'."""
        import pandas as pd

        comps = {1: [""], 3: ["x", "y", "z"], 6: ["xx", "yy", "zz", "xy", "yz", "xz"],
                 9: ["xx", "xy", "xz", "yx", "yy", "yz", "zx", "zy", "zz"]}

        def colnames(it: DictItem):
            base = it.name.replace(" ", "_")
            c = comps.get(it.ncomp, [str(i) for i in range(it.ncomp)])
            if it.type == "MAT3FD":
                c = ["xx", "yy", "zz"]
            return [base if not s else f"{base}_{s}" for s in c]

        out = {"states": pd.DataFrame({"state": np.arange(len(self.states)),
                                       "time": self.times,
                                       "status": [s.status for s in self.states]})}
        # nodes
        frames = []
        nvars = [d for d in self.dictionary if d.cls == "node" and d.format in ("NODE", "ITEM")]
        for i, s in enumerate(self.states):
            cols: dict[str, Any] = {"state": np.full(self.mesh.n_nodes, i),
                                    "time": np.full(self.mesh.n_nodes, s.time, np.float32),
                                    "node": self.mesh.node_ids}
            for d in nvars:
                reg = s.data.get(self._key(d.name, "node"))
                if not reg:
                    continue
                a = next(iter(reg.values())).reshape(self.mesh.n_nodes, -1)
                for j, cn in enumerate(colnames(d)):
                    cols[cn] = a[:, j]
            frames.append(pd.DataFrame(cols))
        out["nodes"] = pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()
        # elements / faces
        for cls, label, groups, idname in (("domain", "elements", self.mesh.domains, "element"),
                                            ("surface", "faces", self.mesh.surfaces, "facet")):
            evars = [d for d in self.dictionary if d.cls == cls and d.format == "ITEM"]
            frames = []
            for i, s in enumerate(self.states):
                for r, g in enumerate(groups, start=1):
                    ids = g.elem_ids if cls == "domain" else g.ids
                    cols = {"state": np.full(len(ids), i),
                            "time": np.full(len(ids), s.time, np.float32),
                            ("domain" if cls == "domain" else "surface"): g.name,
                            idname: ids}
                    got = False
                    for d in evars:
                        reg = s.data.get(self._key(d.name, cls), {})
                        if r not in reg:
                            continue
                        a = reg[r].reshape(len(ids), -1)
                        for j, cn in enumerate(colnames(d)):
                            cols[cn] = a[:, j]
                        got = True
                    if got:
                        frames.append(pd.DataFrame(cols))
            out[label] = pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()
        return out


# ---------------------------------------------------------------------------------------
# reading
# ---------------------------------------------------------------------------------------
def _read_bytes(path) -> bytes:
    p = str(path)
    with open(p, "rb") as f:
        head = f.read(2)
        f.seek(0)
        if head == b"\x1f\x8b":
            return gzip.decompress(f.read())
        return f.read()


def _u32(ch: Chunk | None, default=0) -> int:
    return default if ch is None else struct.unpack_from("<I", ch.data)[0]


def _i32(ch: Chunk | None, default=0) -> int:
    return default if ch is None else struct.unpack_from("<i", ch.data)[0]


def _lstr(ch: Chunk | None) -> str | None:
    """int-length-prefixed string (no NUL); falls back to a NUL-terminated char[]."""
    if ch is None:
        return None
    d = ch.data
    if len(d) >= 4:
        n = struct.unpack_from("<I", d)[0]
        if n == len(d) - 4:
            return d[4:4 + n].decode("utf-8", errors="replace")
    return d.split(b"\0")[0].decode("utf-8", errors="replace")


def _fstr(ch: Chunk | None) -> tuple[str | None, bytes | None]:
    """fixed char[64] string → (text, raw bytes if not the canonical zero padding)."""
    if ch is None:
        return None, None
    d = ch.data
    txt = d.split(b"\0")[0].decode("utf-8", errors="replace")
    raw = None if d == _fixed(txt, None) else d
    return txt, raw


def _ints(ch: Chunk) -> np.ndarray:
    return np.frombuffer(ch.data, dtype="<i4").astype(np.int32)


def _floats(ch: Chunk) -> np.ndarray:
    return np.frombuffer(ch.data, dtype="<f4").astype(np.float32)


def _read_dict_item(c: Chunk, cls: str) -> DictItem:
    name, raw = _fstr(c.find(PLT_DIC_ITEM_NAME))
    arrnames = [_fstr(x)[0] for x in c.find_all(PLT_DIC_ITEM_ARRAYNAME)]
    uc = c.find(PLT_DIC_ITEM_UNITS)
    units = (_fstr(uc)[0] if uc is not None and len(uc.data) == STR_SIZE else _lstr(uc))
    return DictItem(name=name or "", type=_u32(c.find(PLT_DIC_ITEM_TYPE)),
                    format=_u32(c.find(PLT_DIC_ITEM_FMT)), cls=cls,
                    array_size=_u32(c.find(PLT_DIC_ITEM_ARRAYSIZE)),
                    array_names=arrnames, units=units, raw_name=raw)


def _read_mesh(m: Chunk) -> PlotMesh:
    node_ids = np.zeros(0, np.int32)
    coords = np.zeros((0, 3), np.float32)
    dim = 3
    ns = m.find(PLT_NODE_SECTION)
    if ns is not None:
        hdr = ns.find(PLT_NODE_HEADER)
        nn = _u32(hdr.find(PLT_NODE_SIZE)) if hdr is not None else 0
        dim = _u32(hdr.find(PLT_NODE_DIM), 3) if hdr is not None else 3
        cc = ns.find(PLT_NODE_COORDS)
        rec = np.frombuffer(cc.data, dtype="<f4").reshape(-1, dim + 1)
        if nn and len(rec) != nn:
            raise ValueError(f"PLT_NODE_COORDS holds {len(rec)} nodes, header says {nn}")
        node_ids = rec[:, 0].copy().view("<i4").astype(np.int32)
        coords = rec[:, 1:].astype(np.float32)
        if dim < 3:
            coords = np.hstack([coords, np.zeros((len(coords), 3 - dim), np.float32)])
    mesh = PlotMesh(node_ids=node_ids, coords=coords, node_dim=dim)
    known = {PLT_NODE_SECTION, PLT_DOMAIN_SECTION, PLT_SURFACE_SECTION, PLT_NODESET_SECTION,
             PLT_PARTS_SECTION, PLT_ELEMENTSET_SECTION, PLT_FACETSET_SECTION,
             PLT_OBJECTS_SECTION}
    for sec in m.children:
        if sec.id not in known:
            mesh.extra.append(sec)
    ds = m.find(PLT_DOMAIN_SECTION)
    for d in (ds.find_all(PLT_DOMAIN) if ds is not None else ()):
        h = d.find(PLT_DOMAIN_HDR)
        et = _u32(h.find(PLT_DOM_ELEM_TYPE))
        lst = d.find(PLT_DOM_ELEM_LIST)
        recs = [_ints(e) for e in (lst.find_all(PLT_ELEMENT) if lst is not None else ())]
        if recs:
            arr = np.vstack(recs)
            eids, conn = arr[:, 0], arr[:, 1:]
        else:
            eids = np.zeros(0, np.int32)
            conn = np.zeros((0, ELEM_NODES.get(ELEM_TYPE_NAMES.get(et, ""), 0)), np.int32)
        ne = _u32(h.find(PLT_DOM_ELEMS), len(eids))
        if ne != len(eids):
            raise ValueError(f"domain header says {ne} elements, list has {len(eids)}")
        mesh.domains.append(Domain(elem_type=et, part_id=_u32(h.find(PLT_DOM_PART_ID)),
                                   elem_ids=eids, conn=conn,
                                   name=_lstr(h.find(PLT_DOM_NAME)) or ""))

    def read_faces(sec_id, item_id, hdr_id, ids, list_id, face_id):
        out = []
        sec = m.find(sec_id)
        for s in (sec.find_all(item_id) if sec is not None else ()):
            h = s.find(hdr_id)
            sid, nf_id, name_id, max_id = ids
            maxn = _u32(h.find(max_id), 0)
            lst = s.find(list_id)
            recs = [_ints(f) for f in (lst.find_all(face_id) if lst is not None else ())]
            if recs:
                width = max(len(r) for r in recs)
                arr = np.zeros((len(recs), width), np.int32)
                for i, r in enumerate(recs):
                    arr[i, :len(r)] = r
                fids, nnodes, facets = arr[:, 0], arr[:, 1], arr[:, 2:]
            else:
                fids = nnodes = np.zeros(0, np.int32)
                facets = np.zeros((0, maxn), np.int32)
            out.append(Surface(name=_lstr(h.find(name_id)) or "", facets=facets, ids=fids,
                               nnodes=nnodes, max_facet_nodes=maxn or facets.shape[1],
                               id=_u32(h.find(sid))))
            nf = _u32(h.find(nf_id), len(fids))
            if nf != len(fids):
                raise ValueError(f"surface header says {nf} facets, list has {len(fids)}")
        return out

    mesh.surfaces = read_faces(PLT_SURFACE_SECTION, PLT_SURFACE, PLT_SURFACE_HDR,
                               (PLT_SURFACE_ID, PLT_SURFACE_FACES, PLT_SURFACE_NAME,
                                PLT_SURFACE_MAX_FACET_NODES), PLT_FACE_LIST, PLT_FACE)
    mesh.facet_sets = read_faces(PLT_FACETSET_SECTION, PLT_FACETSET, PLT_FACETSET_HDR,
                                 (PLT_FACETSET_ID, PLT_FACETSET_SIZE, PLT_FACETSET_NAME,
                                  PLT_FACETSET_MAXNODES), PLT_FACETSET_LIST, PLT_FACET)
    sec = m.find(PLT_NODESET_SECTION)
    for s in (sec.find_all(PLT_NODESET) if sec is not None else ()):
        h = s.find(PLT_NODESET_HDR)
        lst = s.find(PLT_NODESET_LIST)
        mesh.node_sets.append(NodeSet(name=_lstr(h.find(PLT_NODESET_NAME)) or "",
                                      nodes=_ints(lst) if lst is not None else [],
                                      id=_u32(h.find(PLT_NODESET_ID))))
    sec = m.find(PLT_ELEMENTSET_SECTION)
    for s in (sec.find_all(PLT_ELEMENTSET) if sec is not None else ()):
        h = s.find(PLT_ELEMENTSET_HDR)
        lst = s.find(PLT_ELEMENTSET_LIST)
        mesh.element_sets.append(ElementSet(name=_lstr(h.find(PLT_ELEMENTSET_NAME)) or "",
                                            elems=_ints(lst) if lst is not None else [],
                                            id=_u32(h.find(PLT_ELEMENTSET_ID))))
    sec = m.find(PLT_PARTS_SECTION)
    for p in (sec.find_all(PLT_PART) if sec is not None else ()):
        name, raw = _fstr(p.find(PLT_PART_NAME))
        mesh.parts.append(Part(id=_u32(p.find(PLT_PART_ID)), name=name or "", raw_name=raw))
    sec = m.find(PLT_OBJECTS_SECTION)
    for o in (sec.children if sec is not None else ()):
        if o.id not in (PLT_POINT_OBJECT, PLT_LINE_OBJECT):
            continue
        items = [_read_dict_item(x, "object") for x in o.find_all(PLT_OBJECT_DATA)]
        pos = o.find(PLT_OBJECT_POS)
        rot = o.find(PLT_OBJECT_ROT)
        mesh.objects.append(PlotObject(
            id=_u32(o.find(PLT_OBJECT_ID)), name=_lstr(o.find(PLT_OBJECT_NAME)) or "",
            tag=_i32(o.find(PLT_OBJECT_TAG)),
            pos=_floats(pos) if pos is not None else np.zeros(3, np.float32),
            rot=_floats(rot) if rot is not None else np.array([0, 0, 0, 1], np.float32),
            data=items, kind="point" if o.id == PLT_POINT_OBJECT else "line"))
    return mesh


def _shape_region(a: np.ndarray, it: DictItem, cls: str, region: int,
                  mesh: PlotMesh) -> np.ndarray:
    k = it.ncomp
    if it.format == "REGION":
        return a.reshape(-1) if k > 1 else a.reshape(-1)
    if it.format == "MULT":
        nen = None
        if cls == "domain" and 0 < region <= len(mesh.domains):
            nen = mesh.domains[region - 1].conn.shape[1]
        elif cls == "surface" and 0 < region <= len(mesh.surfaces):
            nen = mesh.surfaces[region - 1].max_facet_nodes
        if nen and a.size % (nen * k) == 0:
            return a.reshape(-1, nen, k) if k > 1 else a.reshape(-1, nen)
        return a.reshape(-1, k) if k > 1 else a
    if a.size % k:
        return a
    return a.reshape(-1, k) if k > 1 else a


def _read_state(st: Chunk, dic: dict[str, list[DictItem]], mesh: PlotMesh,
                keyf) -> State:
    h = st.find(PLT_STATE_HEADER)
    t = struct.unpack_from("<f", h.find(PLT_STATE_HDR_TIME).data)[0] if h is not None else 0.0
    s = State(time=float(np.float32(t)), status=_i32(h.find(PLT_STATE_STATUS)) if h else 0)
    if h is not None and h.find(PLT_STATE_HDR_ID) is not None:
        s.state_id = _i32(h.find(PLT_STATE_HDR_ID))
    ms = st.find(PLT_MESH_STATE)
    if ms is not None and ms.find(PLT_ELEMENT_STATE) is not None:
        s.element_status = np.frombuffer(ms.find(PLT_ELEMENT_STATE).data, "<u4").astype(np.uint32)
    sd = st.find(PLT_STATE_DATA)
    for sec in (sd.children if sd is not None else ()):
        cls = _STATE_DATA_CLASS.get(sec.id)
        if cls is None:
            continue
        items = dic.get(cls, [])
        for var in sec.find_all(PLT_STATE_VARIABLE):
            vid = _u32(var.find(PLT_STATE_VAR_ID))
            if not 1 <= vid <= len(items):
                raise ValueError(f"state variable id {vid} out of range for class {cls}")
            it = items[vid - 1]
            vd = var.find(PLT_STATE_VAR_DATA)
            regs = {}
            for r in (vd.children if vd is not None else ()):
                a = np.frombuffer(r.data, dtype="<f4").astype(np.float32)
                regs[r.id] = _shape_region(a, it, cls, r.id, mesh)
            s.data[keyf(it)] = regs
    os_ = st.find(PLT_OBJECTS_STATE)
    if os_ is not None:
        s.objects = []
        for o in os_.children:
            if o.id not in (PLT_POINT_OBJECT, PLT_LINE_OBJECT):
                continue
            kind = "point" if o.id == PLT_POINT_OBJECT else "line"
            coord = o.find(PLT_POINT_COORD if kind == "point" else PLT_LINE_COORDS)
            dd = o.find(PLT_OBJECT_DATA)
            data = {}
            for r in (dd.children if dd is not None else ()):
                data[r.id] = np.frombuffer(r.data, "<f4").astype(np.float32)
            pos, rot = o.find(PLT_OBJECT_POS), o.find(PLT_OBJECT_ROT)
            s.objects.append(ObjectState(
                id=_u32(o.find(PLT_OBJECT_ID)),
                pos=_floats(pos) if pos is not None else None,
                rot=_floats(rot) if rot is not None else None,
                coord=_floats(coord) if coord is not None else None, data=data, kind=kind))
    return s


def read_xplt(path: str | os.PathLike) -> PlotFile:
    """Read a FEBio plot file (``.xplt`` or gzip-compressed ``.xplt.gz``)."""
    return plotfile_from_chunks(read_chunks(_read_bytes(path)), path=str(path))


def plotfile_from_chunks(chunks: Sequence[Chunk], path: str | None = None) -> PlotFile:
    root = next((c for c in chunks if c.id == PLT_ROOT), None)
    if root is None:
        raise ValueError("no PLT_ROOT chunk: not an FEBio plot file")
    hdr = root.find(PLT_HEADER)
    version = _u32(hdr.find(PLT_HDR_VERSION))
    if not (0x0030 <= version <= 0x0035):
        raise ValueError(f"unsupported xplt version 0x{version:04x} (reader handles 0x30-0x35)")
    units = _lstr(hdr.find(PLT_HDR_UNITS))
    dictionary: list[DictItem] = []
    by_cls: dict[str, list[DictItem]] = {}
    dch = root.find(PLT_DICTIONARY)
    for sec in (dch.children if dch is not None else ()):
        cls = DIC_CLASS_NAMES.get(sec.id)
        if cls is None:
            continue
        for c in sec.find_all(PLT_DIC_ITEM):
            it = _read_dict_item(c, cls)
            dictionary.append(it)
            by_cls.setdefault(cls, []).append(it)
    names = [d.name for d in dictionary]
    dup = {n for n in names if names.count(n) > 1}

    def keyf(it: DictItem) -> str:
        return f"{it.cls}:{it.name}" if it.name in dup else it.name

    mch = next((c for c in chunks if c.id == PLT_MESH), None)
    mesh = _read_mesh(mch) if mch is not None else PlotMesh(np.zeros(0), np.zeros((0, 3)))
    states = [_read_state(c, by_cls, mesh, keyf) for c in chunks if c.id == PLT_STATE]
    return PlotFile(version=version, compression=_u32(hdr.find(PLT_HDR_COMPRESSION)),
                    software=_lstr(hdr.find(PLT_HDR_SOFTWARE)),
                    author=_lstr(hdr.find(PLT_HDR_AUTHOR)), units=units,
                    dictionary=dictionary, mesh=mesh, states=states, path=path)


# ---------------------------------------------------------------------------------------
# writing
# ---------------------------------------------------------------------------------------
def _leaf(cid: int, data: bytes) -> Chunk:
    return Chunk(cid, data=bytes(data))


def _br(cid: int, children: Iterable[Chunk]) -> Chunk:
    return Chunk(cid, children=list(children))


def _u(cid: int, v: int) -> Chunk:
    return _leaf(cid, struct.pack("<I", int(v) & 0xFFFFFFFF))


def _s(cid: int, text: str) -> Chunk:
    b = (text or "").encode("utf-8")
    return _leaf(cid, struct.pack("<I", len(b)) + b)


def _fixed(text: str | None, raw: bytes | None) -> bytes:
    b = (text or "").encode("utf-8")[:STR_SIZE - 1]
    if raw is not None and len(raw) == STR_SIZE and raw.split(b"\0")[0] == b:
        return raw
    return b + b"\0" * (STR_SIZE - len(b))


def _f32(a) -> bytes:
    return np.ascontiguousarray(np.asarray(a, dtype="<f4")).tobytes()


def _i32b(a) -> bytes:
    return np.ascontiguousarray(np.asarray(a, dtype="<i4")).tobytes()


def _dict_item_children(it: DictItem) -> list[Chunk]:
    ch = [_u(PLT_DIC_ITEM_TYPE, VAR_TYPES[it.type] if it.type in VAR_TYPES else int(it.type)),
          _u(PLT_DIC_ITEM_FMT, VAR_FORMATS[it.format] if it.format in VAR_FORMATS
             else int(it.format)),
          _u(PLT_DIC_ITEM_ARRAYSIZE, it.array_size),
          _leaf(PLT_DIC_ITEM_NAME, _fixed(it.name, it.raw_name))]
    # not present in the FEBio files inspected; layout assumed to be char[64] like NAME
    ch += [_leaf(PLT_DIC_ITEM_ARRAYNAME, _fixed(n, None)) for n in it.array_names]
    if it.units:
        ch.append(_leaf(PLT_DIC_ITEM_UNITS, _fixed(it.units, None)))
    return ch


def normalize_dictionary(dictionary) -> list[DictItem]:
    """Accept DictItem objects, dicts (name/type/format/class) or a {class: [items]} map."""
    if isinstance(dictionary, dict):
        lst = []
        for cls, items in dictionary.items():
            for it in items:
                if isinstance(it, DictItem):
                    lst.append(it)
                else:
                    d = dict(it)
                    d.setdefault("cls", cls)
                    lst.append(_dictitem_from_mapping(d))
        dictionary = lst
    out = []
    for it in dictionary:
        out.append(it if isinstance(it, DictItem) else _dictitem_from_mapping(dict(it)))
    return out


def _dictitem_from_mapping(d: dict) -> DictItem:
    d = dict(d)
    if "class" in d:
        d["cls"] = d.pop("class")
    if "fmt" in d:
        d["format"] = d.pop("fmt")
    return DictItem(**d)


def _mesh_chunk(mesh: PlotMesh) -> Chunk:
    n = mesh.n_nodes
    rec = np.zeros((n, mesh.node_dim + 1), dtype="<f4")
    rec[:, 0] = mesh.node_ids.astype("<i4").view("<f4")
    rec[:, 1:] = mesh.coords[:, :mesh.node_dim]
    secs = [_br(PLT_NODE_SECTION, [
        _br(PLT_NODE_HEADER, [_u(PLT_NODE_SIZE, n), _u(PLT_NODE_DIM, mesh.node_dim)]),
        _leaf(PLT_NODE_COORDS, rec.tobytes())])]
    doms = []
    for d in mesh.domains:
        et = ELEM_TYPES.get(d.elem_type)
        if et is None:
            if d.elem_type.startswith("type") and d.elem_type[4:].isdigit():
                et = int(d.elem_type[4:])
            else:
                raise ValueError(f"unknown element type {d.elem_type!r}")
        nen = ELEM_NODES.get(d.elem_type)
        if nen is not None and d.n_elems and d.conn.shape[1] != nen:
            raise ValueError(f"domain {d.name!r}: {d.elem_type} needs {nen} nodes per element,"
                             f" got {d.conn.shape[1]}")
        if d.n_elems and (d.conn.min() < 0 or d.conn.max() >= n):
            raise ValueError(f"domain {d.name!r}: connectivity outside 0..{n - 1} "
                             f"(it must be 0-based node indices)")
        rec = np.hstack([d.elem_ids.reshape(-1, 1), d.conn]).astype("<i4")
        doms.append(_br(PLT_DOMAIN, [
            _br(PLT_DOMAIN_HDR, [_u(PLT_DOM_ELEM_TYPE, et), _u(PLT_DOM_PART_ID, d.part_id),
                                 _u(PLT_DOM_ELEMS, d.n_elems), _s(PLT_DOM_NAME, d.name)]),
            _br(PLT_DOM_ELEM_LIST, [_leaf(PLT_ELEMENT, r.tobytes()) for r in rec])]))
    secs.append(_br(PLT_DOMAIN_SECTION, doms))

    def facets_chunk(s: Surface, i: int, kind: str) -> Chunk:
        nf = len(s.facets)
        width = int(s.max_facet_nodes if kind == "surface" else
                    max(s.max_facet_nodes or 0, FACETSET_MAX_NODES))
        arr = np.zeros((nf, width + 2), "<i4")
        arr[:, 0] = s.ids
        arr[:, 1] = s.nnodes
        k = min(width, s.facets.shape[1]) if nf else 0
        arr[:, 2:2 + k] = s.facets[:, :k]
        sid = s.id if s.id is not None else i + 1
        if kind == "surface":
            hdr = _br(PLT_SURFACE_HDR, [_u(PLT_SURFACE_ID, sid), _u(PLT_SURFACE_FACES, nf),
                                        _s(PLT_SURFACE_NAME, s.name),
                                        _u(PLT_SURFACE_MAX_FACET_NODES, width)])
            return _br(PLT_SURFACE, [hdr, _br(PLT_FACE_LIST,
                                              [_leaf(PLT_FACE, r.tobytes()) for r in arr])])
        hdr = _br(PLT_FACETSET_HDR, [_u(PLT_FACETSET_ID, sid), _u(PLT_FACETSET_SIZE, nf),
                                     _s(PLT_FACETSET_NAME, s.name),
                                     _u(PLT_FACETSET_MAXNODES, width)])
        return _br(PLT_FACETSET, [hdr, _br(PLT_FACETSET_LIST,
                                           [_leaf(PLT_FACET, r.tobytes()) for r in arr])])

    if mesh.surfaces:
        secs.append(_br(PLT_SURFACE_SECTION,
                        [facets_chunk(s, i, "surface") for i, s in enumerate(mesh.surfaces)]))
    if mesh.node_sets:
        secs.append(_br(PLT_NODESET_SECTION, [
            _br(PLT_NODESET, [
                _br(PLT_NODESET_HDR, [_u(PLT_NODESET_ID, s.id if s.id is not None else i + 1),
                                      _u(PLT_NODESET_SIZE, len(s.nodes)),
                                      _s(PLT_NODESET_NAME, s.name)]),
                _leaf(PLT_NODESET_LIST, _i32b(s.nodes))])
            for i, s in enumerate(mesh.node_sets)]))
    if mesh.element_sets:
        secs.append(_br(PLT_ELEMENTSET_SECTION, [
            _br(PLT_ELEMENTSET, [
                _br(PLT_ELEMENTSET_HDR, [
                    _u(PLT_ELEMENTSET_ID, s.id if s.id is not None else i + 1),
                    _u(PLT_ELEMENTSET_SIZE, len(s.elems)), _s(PLT_ELEMENTSET_NAME, s.name)]),
                _leaf(PLT_ELEMENTSET_LIST, _i32b(s.elems))])
            for i, s in enumerate(mesh.element_sets)]))
    if mesh.facet_sets:
        secs.append(_br(PLT_FACETSET_SECTION,
                        [facets_chunk(s, i, "facet") for i, s in enumerate(mesh.facet_sets)]))
    if mesh.parts:
        secs.append(_br(PLT_PARTS_SECTION, [
            _br(PLT_PART, [_u(PLT_PART_ID, p.id),
                           _leaf(PLT_PART_NAME, _fixed(p.name, p.raw_name))])
            for p in mesh.parts]))
    if mesh.objects:
        objs = []
        for o in mesh.objects:
            cid = PLT_POINT_OBJECT if o.kind == "point" else PLT_LINE_OBJECT
            objs.append(_br(cid, [_u(PLT_OBJECT_ID, o.id), _s(PLT_OBJECT_NAME, o.name),
                                  _u(PLT_OBJECT_TAG, o.tag), _leaf(PLT_OBJECT_POS, _f32(o.pos)),
                                  _leaf(PLT_OBJECT_ROT, _f32(o.rot))] +
                             [_br(PLT_OBJECT_DATA, _dict_item_children(it)) for it in o.data]))
        secs.append(_br(PLT_OBJECTS_SECTION, objs))
    secs += list(mesh.extra)
    return _br(PLT_MESH, secs)


def _split_regions(val, it: DictItem, mesh: PlotMesh) -> dict[int, np.ndarray]:
    """Normalise a state value to {region: array}."""
    if isinstance(val, dict):
        return {int(k): np.asarray(v, np.float32) for k, v in val.items()}
    if isinstance(val, (list, tuple)) and it.cls in ("domain", "surface"):
        return {i + 1: np.asarray(v, np.float32) for i, v in enumerate(val) if v is not None}
    a = np.asarray(val, np.float32)
    if it.cls in ("node", "global"):
        return {0: a}
    groups = mesh.domains if it.cls == "domain" else mesh.surfaces
    counts = [g.n_elems if it.cls == "domain" else len(g.facets) for g in groups]
    if it.format == "ITEM" and len(groups) > 1 and a.shape[0] == sum(counts):
        out, o = {}, 0
        for i, c in enumerate(counts):
            out[i + 1] = a[o:o + c]
            o += c
        return out
    if len(groups) == 1:
        return {1: a}
    raise ValueError(f"cannot assign {it.name!r} of shape {a.shape} to regions; pass "
                     f"{{region: array}} (region = domain/surface index + 1)")


def _state_chunk(s: State, dic: list[DictItem], mesh: PlotMesh) -> Chunk:
    hdr = []
    if s.state_id is not None:
        hdr.append(_u(PLT_STATE_HDR_ID, s.state_id))
    hdr += [_leaf(PLT_STATE_HDR_TIME, struct.pack("<f", s.time)),
            _u(PLT_STATE_STATUS, s.status)]
    ch = [_br(PLT_STATE_HEADER, hdr)]
    es = (np.ones(mesh.n_elems, np.uint32) if s.element_status is None
          else np.asarray(s.element_status, np.uint32))
    ch.append(_br(PLT_MESH_STATE, [_leaf(PLT_ELEMENT_STATE, es.astype("<u4").tobytes())]))
    names = [d.name for d in dic]
    secs = []
    for cls in CLASS_ORDER:
        items = [d for d in dic if d.cls == cls]
        if not items:
            continue
        vars_ = []
        for vid, it in enumerate(items, start=1):
            key = f"{cls}:{it.name}"
            if key in s.data:
                val = s.data[key]
            elif it.name in s.data and names.count(it.name) == 1:
                val = s.data[it.name]
            else:
                continue  # not stored in this state
            regs = _split_regions(val, it, mesh)
            vars_.append(_br(PLT_STATE_VARIABLE, [
                _u(PLT_STATE_VAR_ID, vid),
                _br(PLT_STATE_VAR_DATA, [_leaf(r, _f32(a)) for r, a in regs.items()])]))
        secs.append(_br(_STATE_DATA_IDS[cls], vars_))
    ch.append(_br(PLT_STATE_DATA, secs))
    if s.objects is not None or mesh.objects:
        objs = []
        byid = {o.id: o for o in mesh.objects}
        ostates = s.objects if s.objects is not None else [
            ObjectState(id=o.id, pos=o.pos, rot=o.rot, kind=o.kind) for o in mesh.objects]
        for os_ in ostates:
            kind = os_.kind
            cid = PLT_POINT_OBJECT if kind == "point" else PLT_LINE_OBJECT
            mo = byid.get(os_.id)
            pos = os_.pos if os_.pos is not None else (mo.pos if mo else np.zeros(3))
            rot = os_.rot if os_.rot is not None else (mo.rot if mo else np.array([0, 0, 0, 1]))
            c = [_u(PLT_OBJECT_ID, os_.id), _leaf(PLT_OBJECT_POS, _f32(pos)),
                 _leaf(PLT_OBJECT_ROT, _f32(rot))]
            if os_.coord is not None:
                c.append(_leaf(PLT_POINT_COORD if kind == "point" else PLT_LINE_COORDS,
                               _f32(os_.coord)))
            c.append(_br(PLT_OBJECT_DATA, [_leaf(int(k), _f32(v)) for k, v in os_.data.items()]))
            objs.append(_br(cid, c))
        ch.append(_br(PLT_OBJECTS_STATE, objs))
    return _br(PLT_STATE, ch)


def _normalize_state(s) -> State:
    if isinstance(s, State):
        return s
    if isinstance(s, dict):
        return State(**s)
    t, data = s
    return State(time=float(t), data=dict(data))


def build_chunks(mesh: PlotMesh, dictionary, states, compress: bool = False,
                 software: str | None = "febkit", author: str | None = None,
                 units: str | None = None, version: int = PLT_VERSION) -> list[Chunk]:
    """The chunk tree :func:`write_xplt` writes."""
    dic = normalize_dictionary(dictionary)
    hdr = [_u(PLT_HDR_VERSION, version), _u(PLT_HDR_COMPRESSION, 1 if compress else 0)]
    if author:
        hdr.append(_s(PLT_HDR_AUTHOR, author))
    if software:
        hdr.append(_s(PLT_HDR_SOFTWARE, software))
    if units:
        hdr.append(_s(PLT_HDR_UNITS, units))
    dsecs = []
    for cls in CLASS_ORDER:
        items = [d for d in dic if d.cls == cls]
        if items:
            dsecs.append(_br(DIC_CLASS_IDS[cls],
                             [_br(PLT_DIC_ITEM, _dict_item_children(it)) for it in items]))
    root = _br(PLT_ROOT, [_br(PLT_HEADER, hdr), _br(PLT_DICTIONARY, dsecs)])
    out = [root, _mesh_chunk(mesh)]
    for s in states:
        st = _state_chunk(_normalize_state(s), dic, mesh)
        st.compressed = bool(compress)
        out.append(st)
    return out


def write_xplt(path: str | os.PathLike, mesh: PlotMesh, dictionary, states,
               compress: bool = False, software: str | None = "febkit",
               author: str | None = None, units: str | None = None,
               version: int = PLT_VERSION) -> Path:
    """Write a plot file with FEBio's chunk structure (version 0x0035).

    ``dictionary``: DictItem list (or dicts with name/type/format/class); ``states``:
    :class:`State` objects, ``(time, {var: value})`` pairs or dicts.  A value is
    ``{region: array}``, or an array (nodal: (N, k); element: a single domain, or all
    elements concatenated in domain order), or a list of per-domain arrays.
    ``compress`` deflates each state (one zlib stream per state, flag 1 in the header).
    A path ending in ``.gz`` is gzip-compressed as a whole."""
    chunks = build_chunks(mesh, dictionary, states, compress=compress, software=software,
                          author=author, units=units, version=version)
    data = write_chunks(chunks, compress=compress)
    p = Path(path)
    if p.suffix == ".gz":
        with gzip.open(p, "wb") as f:
            f.write(data)
    else:
        p.write_bytes(data)
    return p


def write_plotfile(path: str | os.PathLike, pf: PlotFile, compress: bool | None = None) -> Path:
    """Write a :class:`PlotFile` back (same header fields as read)."""
    return write_xplt(path, pf.mesh, pf.dictionary, pf.states,
                      compress=bool(pf.compression) if compress is None else compress,
                      software=pf.software, author=pf.author, units=pf.units,
                      version=pf.version)


# ---------------------------------------------------------------------------------------
# chunk-tree comparison
# ---------------------------------------------------------------------------------------
def compare_chunks(a: Sequence[Chunk], b: Sequence[Chunk], data: bool = True,
                   max_diffs: int = 20) -> list[str]:
    """Differences between two chunk trees (ids, nesting, kind, sizes, and — with
    ``data`` — leaf bytes).  Empty list = identical."""
    diffs: list[str] = []

    def rec(x: Sequence[Chunk], y: Sequence[Chunk], path: str):
        if len(diffs) >= max_diffs:
            return
        if len(x) != len(y):
            diffs.append(f"{path}: {len(x)} vs {len(y)} children "
                         f"({[chunk_name(c.id) for c in x][:8]} vs "
                         f"{[chunk_name(c.id) for c in y][:8]})")
        for i, (p, q) in enumerate(zip(x, y)):
            here = f"{path}/{chunk_name(p.id)}[{i}]"
            if p.id != q.id:
                diffs.append(f"{here}: id {chunk_name(p.id)} vs {chunk_name(q.id)}")
                continue
            if p.is_branch != q.is_branch:
                diffs.append(f"{here}: branch/leaf mismatch")
                continue
            if p.payload_size() != q.payload_size():
                diffs.append(f"{here}: size {p.payload_size()} vs {q.payload_size()}")
            if p.is_branch:
                rec(p.children, q.children, here)
            elif data and p.data != q.data:
                diffs.append(f"{here}: data differ")
            if len(diffs) >= max_diffs:
                return
    rec(list(a), list(b), "")
    return diffs


# ---------------------------------------------------------------------------------------
# CLI
# ---------------------------------------------------------------------------------------
def _summary(pf: PlotFile, out=None) -> None:
    out = out or sys.stdout
    print(f"version 0x{pf.version:04x}  compression {pf.compression}  software "
          f"{pf.software!r}", file=out)
    for d in pf.dictionary:
        print(f"  {d.cls:8s} {d.name!r:24s} {d.type:8s} {d.format}", file=out)
    m = pf.mesh
    print(f"nodes {m.n_nodes}; domains " + ", ".join(
        f"{d.name}({d.elem_type} x{d.n_elems}, mat {d.part_id})" for d in m.domains), file=out)
    print(f"surfaces {[s.name for s in m.surfaces]}; node sets {[s.name for s in m.node_sets]};"
          f" element sets {[s.name for s in m.element_sets]}; facet sets "
          f"{[s.name for s in m.facet_sets]}; parts {[p.name for p in m.parts]}; objects "
          f"{[o.name for o in m.objects]}", file=out)
    print(f"states {len(pf.states)}: times {', '.join(f'{t:g}' for t in pf.times[:10])}"
          + (" ..." if len(pf.states) > 10 else ""), file=out)


def main(argv: Sequence[str] | None = None) -> int:
    import argparse
    ap = argparse.ArgumentParser(prog="python -m febkit.febio.xplt")
    sub = ap.add_subparsers(dest="cmd", required=True)
    d = sub.add_parser("dump", help="print the chunk tree")
    d.add_argument("file")
    d.add_argument("--all", action="store_true", help="do not elide repeated chunks")
    d.add_argument("--no-values", action="store_true")
    i = sub.add_parser("info", help="print a summary")
    i.add_argument("file")
    args = ap.parse_args(argv)
    if args.cmd == "dump":
        dump(args.file, max_repeat=10 ** 9 if args.all else 3, values=not args.no_values)
    else:
        _summary(read_xplt(args.file))
    return 0


if __name__ == "__main__":
    sys.exit(main())
