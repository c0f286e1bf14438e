"""Reading back a parquet file whose writer was killed before it wrote its footer.

pyarrow's ``ParquetWriter`` writes each row group when it is given one (its column chunks one after the
other, in schema order) and the footer, the only index of where they are, when it closes. Every page
starts with a header (a Thrift compact struct) that gives the page's length, so walking the headers from
the start finds every complete row group; with the arrow schema the file was written with, a new footer
makes them readable, and pyarrow then decodes every page as a check. A row group the kill cut short is
dropped and its bytes counted.

How column chunks are told apart: a writer with ``use_dictionary=True`` (LeRobot's) starts every chunk of
a non-boolean column with a dictionary page (after a dictionary overflow too); booleans have none, so
their pages run on after the previous column's. A chunk of a flat column holds exactly one value per row,
which gives the row count and splits such runs. A row group ends after its last column's chunk; when
that column is a list (not in LeRobot's files), the last complete row group before a cut cannot be told
from a cut one and is dropped with it. fastparquet provides the Thrift structs and their codec; its
reader trusts the bytes it is given (garbage can crash it), so each page header is first checked to be a
well-formed compact struct that ends inside the data.
"""

from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from fastparquet import parquet_thrift
from fastparquet.cencoding import ThriftObject, from_buffer

MAGIC = b"PAR1"
FOOTER_LENGTH_BYTES = 4
PAGE = parquet_thrift.PageType
# Thrift compact protocol type codes (what fastparquet reads; it reads no maps, sets or long field ids)
T_TRUE, T_FALSE, T_BYTE, T_I16, T_I32, T_I64, T_DOUBLE, T_BINARY, T_LIST, T_STRUCT = 1, 2, 3, 4, 5, 6, 7, 8, 9, 12
VARINT_TYPES = (T_I16, T_I32, T_I64)
MAX_VARINT_BYTES = 10
MAX_NESTING = 8  # a page header nests 3 deep (its statistics)
WRITER_OPTIONS = {"compression": "snappy", "use_dictionary": True}  # LeRobot's ParquetWriter (0.6.1, 0.7.1)


class ParquetRecoveryError(ValueError):
    """A footer-less parquet file whose row groups cannot be told apart or decoded."""


class _CutShort(Exception):
    """The data ends inside this row group: the writer was killed while writing it."""


@dataclass(frozen=True)
class Page:
    offset: int  # of its header
    header_size: int
    compressed_size: int
    uncompressed_size: int
    kind: int  # parquet PageType
    num_values: int  # 0 for a dictionary page: its entries are not column values
    encodings: frozenset[int]

    @property
    def end(self) -> int:
        return self.offset + self.header_size + self.compressed_size

    @property
    def is_dictionary(self) -> bool:
        return self.kind == PAGE.DICTIONARY_PAGE


@dataclass(frozen=True)
class Leaf:
    """A leaf column of the schema, in the order its chunks are written."""

    path: tuple[str, ...]
    physical_type: int
    repeated: bool  # inside a list: more than one value per row

    @property
    def has_dictionary_page(self) -> bool:
        return self.physical_type != parquet_thrift.Type.BOOLEAN  # booleans are never dictionary-encoded


@dataclass(frozen=True)
class LeafGroup:
    """A leaf with a dictionary page and the boolean leaves after it: their pages run on from its
    dictionary page to the next leaf's (a schema that starts with booleans has a first group without)."""

    leaves: tuple[Leaf, ...]

    @property
    def starts_with_dictionary(self) -> bool:
        return self.leaves[0].has_dictionary_page

    @property
    def flat(self) -> bool:
        return not any(leaf.repeated for leaf in self.leaves)

    @property
    def name(self) -> str:
        return ", ".join(".".join(leaf.path) for leaf in self.leaves)


def leaf_groups(leaves: list[Leaf]) -> list[LeafGroup]:
    groups: list[list[Leaf]] = []
    for leaf in leaves:
        if leaf.has_dictionary_page or not groups:
            groups.append([leaf])
        else:
            groups[-1].append(leaf)
    return [LeafGroup(tuple(group)) for group in groups]


@dataclass
class RecoveredParquet:
    row_groups: list[pa.Table]  # every complete row group, decoded
    cut_bytes: int  # bytes of a last row group the kill cut short, dropped


def has_footer(path: Path) -> bool:
    """Whether ``path`` ends with a parquet footer (the cheap check pyarrow's 'magic bytes' error makes)."""
    size = path.stat().st_size
    if size < 2 * len(MAGIC) + FOOTER_LENGTH_BYTES:
        return False
    with path.open("rb") as f:
        head = f.read(len(MAGIC))
        f.seek(-len(MAGIC), 2)
        return head == MAGIC and f.read(len(MAGIC)) == MAGIC


def schema_footer(schema: pa.Schema) -> ThriftObject:
    """The footer pyarrow writes for ``schema`` with no row group: the parquet schema and its metadata
    (the arrow schema, and Hugging Face's features) that the rebuilt footer reuses."""
    sink = pa.BufferOutputStream()
    pq.ParquetWriter(sink, schema, **WRITER_OPTIONS).close()
    data = sink.getvalue().to_pybytes()
    length = int.from_bytes(data[-len(MAGIC) - FOOTER_LENGTH_BYTES : -len(MAGIC)], "little")
    start = len(data) - len(MAGIC) - FOOTER_LENGTH_BYTES - length
    return from_buffer(np.frombuffer(data[start:], dtype=np.uint8).copy(), "FileMetaData")


def leaves_of(footer: ThriftObject) -> list[Leaf]:
    """The leaf columns of a footer's flattened schema tree (depth first, as parquet stores it)."""
    elements = footer.schema
    leaves: list[Leaf] = []

    def walk(index: int, path: tuple[str, ...], repeated: bool) -> int:
        element = elements[index]
        here = (*path, element.name.decode()) if index else path
        repeated = repeated or element.repetition_type == parquet_thrift.FieldRepetitionType.REPEATED
        if not element.num_children:
            leaves.append(Leaf(here, element.type, repeated))
            return index + 1
        index += 1
        for _ in range(element.num_children):
            index = walk(index, here, repeated)
        return index

    walk(0, (), False)
    return leaves


def _page_encodings(header: ThriftObject) -> frozenset[int]:
    if header.type == PAGE.DICTIONARY_PAGE:
        return frozenset({header.dictionary_page_header.encoding})
    if header.type == PAGE.DATA_PAGE_V2:
        return frozenset({header.data_page_header_v2.encoding, parquet_thrift.Encoding.RLE})
    page = header.data_page_header
    return frozenset({page.encoding, page.definition_level_encoding, page.repetition_level_encoding})


def _page_values(header: ThriftObject) -> int:
    if header.type == PAGE.DATA_PAGE:
        return header.data_page_header.num_values
    if header.type == PAGE.DATA_PAGE_V2:
        return header.data_page_header_v2.num_values
    return 0


def _is_page_header(header: ThriftObject) -> bool:
    sizes = (header.uncompressed_page_size, header.compressed_page_size)
    if header.type not in (PAGE.DATA_PAGE, PAGE.DICTIONARY_PAGE, PAGE.DATA_PAGE_V2):
        return False
    if not all(isinstance(size, int) and size >= 0 for size in sizes):
        return False
    body = {
        PAGE.DATA_PAGE: header.data_page_header,
        PAGE.DICTIONARY_PAGE: header.dictionary_page_header,
        PAGE.DATA_PAGE_V2: header.data_page_header_v2,
    }[header.type]
    return body is not None and isinstance(body.num_values, int) and body.num_values >= 0


def _varint(data: bytes, offset: int, end: int) -> tuple[int, int] | None:
    """An unsigned LEB128 varint at ``offset``: (value, next offset), or None if it does not end before ``end``."""
    value = 0
    for k in range(MAX_VARINT_BYTES):
        if offset + k >= end:
            return None
        byte = data[offset + k]
        value |= (byte & 0x7F) << (7 * k)
        if not byte & 0x80:
            return value, offset + k + 1
    return None


def _skip_value(data: bytes, offset: int, end: int, kind: int, depth: int) -> int | None:
    """The offset after one compact-protocol value of type ``kind``, or None when it is not well formed."""
    if kind in (T_TRUE, T_FALSE):
        return offset
    if kind == T_BYTE:
        return offset + 1 if offset < end else None
    if kind in VARINT_TYPES:
        read = _varint(data, offset, end)
        return read and read[1]
    if kind == T_DOUBLE:
        return offset + 8 if offset + 8 <= end else None
    if kind == T_BINARY:
        read = _varint(data, offset, end)
        return read[1] + read[0] if read and read[1] + read[0] <= end else None
    if kind == T_LIST:
        return _skip_list(data, offset, end, depth)
    if kind == T_STRUCT:
        return struct_end(data, offset, end, depth + 1)
    return None


def _skip_list(data: bytes, offset: int, end: int, depth: int) -> int | None:
    if offset >= end:
        return None
    size, element = data[offset] >> 4, data[offset] & 0x0F
    offset += 1
    if size == 0x0F:
        read = _varint(data, offset, end)
        if read is None:
            return None
        size, offset = read
    if element not in (T_I32, T_I64, T_BINARY, T_STRUCT):
        return None
    for _ in range(size):
        offset = _skip_value(data, offset, end, element, depth)
        if offset is None:
            return None
    return offset


def struct_end(data: bytes, offset: int, end: int, depth: int = 0) -> int | None:
    """Where the compact-protocol struct at ``offset`` ends, or None when its bytes are not one that
    fastparquet reads safely: its reader trusts lengths and types, and garbage can crash it."""
    if depth > MAX_NESTING:
        return None
    while offset < end:
        byte = data[offset]
        offset += 1
        if byte == 0:
            return offset
        if byte >> 4 == 0:  # a long-form field id, which fastparquet misreads
            return None
        offset = _skip_value(data, offset, end, byte & 0x0F, depth)
        if offset is None:
            return None
    return None


def read_page(data: bytes, offset: int, end: int) -> Page:
    """The page whose header starts at ``offset``; ``_CutShort`` when it does not end before ``end``."""
    header_end = struct_end(data, offset, end)
    if header_end is None:
        raise _CutShort  # a header cut by the end of the data (or bytes that are no header)
    header = from_buffer(np.frombuffer(data, dtype=np.uint8, count=header_end - offset, offset=offset), "PageHeader")
    if not _is_page_header(header):
        raise _CutShort
    page = Page(
        offset,
        header_end - offset,
        header.compressed_page_size,
        header.uncompressed_page_size,
        header.type,
        _page_values(header),
        _page_encodings(header),
    )
    if page.end > end:
        raise _CutShort
    return page


def _next_is_dictionary(data: bytes, offset: int, end: int) -> bool:
    """Whether the next run starts at ``offset``: the end of the data, or a dictionary page there."""
    return offset == end or read_page(data, offset, end).is_dictionary


def _values(pages: list[Page]) -> int:
    return sum(p.num_values for p in pages)


def read_run(data: bytes, offset: int, end: int, group: LeafGroup, rows: int | None) -> list[Page]:
    """The pages of one leaf group's column chunks, starting at ``offset``: up to the values of its flat
    leaves when the row count is known, else up to the next dictionary page."""
    pages = []
    if group.starts_with_dictionary:
        first = read_page(data, offset, end)
        if not first.is_dictionary:
            raise ParquetRecoveryError(f"column {group.name} at byte {offset} has no dictionary page")
        pages.append(first)
    counted = group.flat and rows is not None
    while True:
        position = pages[-1].end if pages else offset
        values = _values(pages)
        if counted and values >= rows * len(group.leaves):
            if values > rows * len(group.leaves):
                raise ParquetRecoveryError(f"columns {group.name} have {values} values for {rows} rows")
            return pages
        if not counted and values and _next_is_dictionary(data, position, end):
            return pages
        page = read_page(data, position, end)
        if page.is_dictionary:
            raise ParquetRecoveryError(f"column {group.name} has a second dictionary page at byte {position}")
        pages.append(page)


def split_run(group: LeafGroup, pages: list[Page], rows: int) -> list[list[Page]]:
    """A run's pages per leaf, in order: a flat leaf holds one value per row, a repeated one the rest."""
    repeated = sum(leaf.repeated for leaf in group.leaves)
    if repeated > 1:
        raise ParquetRecoveryError(f"cannot tell apart the pages of the list columns {group.name}")
    rest = list(pages)
    chunks = []
    for leaf in group.leaves:
        wanted = _values(pages) - rows * (len(group.leaves) - 1) if leaf.repeated else rows
        chunk = [rest.pop(0)] if rest and rest[0].is_dictionary else []
        while _values(chunk) < wanted and rest:
            chunk.append(rest.pop(0))
        if _values(chunk) != wanted or all(p.is_dictionary for p in chunk):
            raise ParquetRecoveryError(f"the pages of column {'.'.join(leaf.path)} do not hold {wanted} values")
        chunks.append(chunk)
    return chunks


def read_row_group(data: bytes, offset: int, end: int, groups: list[LeafGroup]) -> tuple[list[list[Page]], int]:
    """The column chunks of the row group starting at ``offset``, one per leaf, and its row count (from
    the first group of flat leaves, each of which holds one value per row)."""
    runs: list[list[Page]] = []
    rows = None
    for group in groups:
        pages = read_run(data, runs[-1][-1].end if runs else offset, end, group, rows)
        runs.append(pages)
        if rows is None and group.flat:
            rows, remainder = divmod(_values(pages), len(group.leaves))
            if remainder:
                raise ParquetRecoveryError(f"columns {group.name} hold {_values(pages)} values, not a row count")
    if rows is None:
        raise ParquetRecoveryError("the schema has no flat column to count rows by")
    return [chunk for group, pages in zip(groups, runs, strict=True) for chunk in split_run(group, pages, rows)], rows


def _column_chunk(leaf: Leaf, pages: list[Page], codec: int) -> ThriftObject:
    data_pages = [p for p in pages if not p.is_dictionary]
    meta = ThriftObject.from_fields(
        "ColumnMetaData",
        type=leaf.physical_type,
        encodings=sorted(set().union(*(p.encodings for p in pages))),
        path_in_schema=list(leaf.path),
        codec=codec,
        num_values=sum(p.num_values for p in pages),
        total_uncompressed_size=sum(p.header_size + p.uncompressed_size for p in pages),
        total_compressed_size=sum(p.header_size + p.compressed_size for p in pages),
        data_page_offset=data_pages[0].offset,
        dictionary_page_offset=pages[0].offset if pages[0].is_dictionary else None,
        i32list=[1, 4],  # type and codec are Thrift i32 fields, the rest i64
    )
    return ThriftObject.from_fields("ColumnChunk", file_offset=0, meta_data=meta)


def _row_group(leaves: list[Leaf], chunks: list[list[Page]], rows: int, codec: int) -> ThriftObject:
    columns = [_column_chunk(leaf, pages, codec) for leaf, pages in zip(leaves, chunks, strict=True)]
    sizes = [c.meta_data.total_uncompressed_size for c in columns]
    return ThriftObject.from_fields("RowGroup", columns=columns, total_byte_size=sum(sizes), num_rows=rows)


def footer_bytes(template: ThriftObject, row_groups: list[ThriftObject]) -> bytes:
    """A footer with ``template``'s schema and metadata over ``row_groups``, with its length and magic."""
    footer = ThriftObject.from_fields(
        "FileMetaData",
        version=template.version,
        schema=template.schema,
        num_rows=sum(rg.num_rows for rg in row_groups),
        row_groups=row_groups,
        key_value_metadata=template.key_value_metadata,
        created_by=template.created_by,
        column_orders=template.column_orders,
        i32list=[1],  # version is a Thrift i32
    )
    body = bytes(footer.to_bytes())
    return body + len(body).to_bytes(FOOTER_LENGTH_BYTES, "little") + MAGIC


def find_row_groups(data: bytes, leaves: list[Leaf], codec: int) -> tuple[list[ThriftObject], int]:
    """Every complete row group of a footer-less file's bytes, and where the complete ones end."""
    if data[: len(MAGIC)] != MAGIC:
        raise ParquetRecoveryError("it does not start with parquet's magic bytes")
    groups = leaf_groups(leaves)
    row_groups, offset = [], len(MAGIC)
    while offset < len(data):
        try:
            chunks, rows = read_row_group(data, offset, len(data), groups)
        except _CutShort:
            break
        row_groups.append(_row_group(leaves, chunks, rows, codec))
        offset = chunks[-1][-1].end
    return row_groups, offset


def _decoded(parquet: pq.ParquetFile, expected_rows: Iterable[int]) -> list[pa.Table]:
    """Every row group decoded and validated: pyarrow reads each page and checks the levels add up."""
    tables = []
    for i, rows in enumerate(expected_rows):
        try:
            table = parquet.read_row_group(i)
            table.validate(full=True)
        except (OSError, pa.ArrowException) as err:
            raise ParquetRecoveryError(f"row group {i} does not decode: {err}") from err
        if table.num_rows != rows:
            raise ParquetRecoveryError(f"row group {i} decodes to {table.num_rows} rows, not {rows}")
        tables.append(table)
    return tables


def recover_row_groups(path: Path, schema: pa.Schema) -> RecoveredParquet:
    """The complete row groups of the footer-less parquet file at ``path``, written by pyarrow with
    ``schema`` and LeRobot's writer options; raises ``ParquetRecoveryError`` when they do not decode."""
    data = path.read_bytes()
    template = schema_footer(schema)
    codec = getattr(parquet_thrift.CompressionCodec, WRITER_OPTIONS["compression"].upper())
    try:
        row_groups, complete_end = find_row_groups(data, leaves_of(template), codec)
    except ParquetRecoveryError as err:
        raise ParquetRecoveryError(f"{path}: {err}") from err
    rebuilt = pa.py_buffer(data[:complete_end] + footer_bytes(template, row_groups))
    try:
        tables = _decoded(pq.ParquetFile(pa.BufferReader(rebuilt)), [rg.num_rows for rg in row_groups])
    except ParquetRecoveryError as err:
        raise ParquetRecoveryError(f"{path}: {err}") from err
    return RecoveredParquet(tables, len(data) - complete_end)


def write_row_groups(path: Path, schema: pa.Schema, tables: list[pa.Table]) -> None:
    """Write ``tables`` as one row group each, as LeRobot's writer does (one ``write_table`` per episode)."""
    with pq.ParquetWriter(path, schema, **WRITER_OPTIONS) as writer:
        for table in tables:
            writer.write_table(table)
