"""The chunk codec of the index's compressed datasets (HDF5's shuffle + deflate filters).

In: an h5py group and an array (writing), or a chunked 1-D dataset (reading). Out: the
dataset, its chunks filtered here on all cores (zlib releases the GIL) and stored as they are
(``write_direct_chunk``), the same file as h5py's own one-core filter pipeline makes; and
back, the dataset's values, its chunks inflated on all cores. The layout that uses it is in
:mod:`tangleidx.index`; docs/INDEX_FORMAT.md describes the file, docs/PERFORMANCE.md the
figures.
"""

from __future__ import annotations

import zlib
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from numba import njit

from .parallel import threads

# gzip (deflate) is in every HDF5 build, so any HDF5 tool reads the file; level 1 with the
# shuffle filter (docs/INDEX_FORMAT.md gives the bytes a frame).
COMPRESSION = "gzip"
COMPRESSION_OPTS = 1

SHUFFLE, DEFLATE = 2, 1      # HDF5's filter ids (H5Z_FILTER_SHUFFLE, H5Z_FILTER_DEFLATE)


def shuffle_deflate(chunk: np.ndarray) -> bytes:
    """One chunk as HDF5's shuffle + deflate filters store it.

    Parameters
    ----------
    chunk : numpy.ndarray
        The chunk's values, already padded to the full chunk shape.

    Returns
    -------
    bytes
        The elements' first bytes, then their second bytes, ..., as one zlib stream.
    """
    raw = np.ascontiguousarray(chunk).view(np.uint8).reshape(chunk.size, chunk.dtype.itemsize)
    return zlib.compress(raw.T.tobytes(), COMPRESSION_OPTS)


def chunked_dataset(group, name: str, shape: tuple, dtype, chunks: tuple):
    """An empty dataset ``group[name]`` declared with this codec's filters.

    Parameters
    ----------
    group : h5py.Group
        Where the dataset is created.
    name : str
        Its name in ``group``.
    shape, dtype, chunks
        As for ``h5py.Group.create_dataset``.

    Returns
    -------
    h5py.Dataset
        The dataset, its chunks to be written with ``write_direct_chunk``.
    """
    return group.create_dataset(name, shape=shape, dtype=dtype, chunks=chunks, compression=COMPRESSION,
                                compression_opts=COMPRESSION_OPTS, shuffle=True, track_times=False)


def write_dataset(group, name: str, data: np.ndarray, chunk_rows: int, compress: bool = True) -> None:
    """Write ``data`` as ``group[name]``, chunked by ``chunk_rows`` rows with shuffle + gzip.

    Parameters
    ----------
    group : h5py.Group
        Where the dataset is created.
    name : str
        Its name in ``group``.
    data : numpy.ndarray
        The values; rows along the first axis.
    chunk_rows : int
        Rows per chunk (fewer when ``data`` has fewer rows).
    compress : bool
        False: a plain contiguous dataset.

    Notes
    -----
    Edge chunks are zero-padded to the full chunk shape, as HDF5 does.
    """
    data = np.asarray(data)
    if not compress or data.shape[0] == 0:
        group.create_dataset(name, data=data, track_times=False)
        return
    rows = min(chunk_rows, data.shape[0])
    dset = chunked_dataset(group, name, data.shape, data.dtype, (rows,) + data.shape[1:])
    starts = range(0, data.shape[0], rows)

    def chunk(r0: int) -> bytes:
        part = data[r0:r0 + rows]
        if len(part) < rows:
            part = np.concatenate([part, np.zeros((rows - len(part),) + part.shape[1:], dtype=data.dtype)])
        return shuffle_deflate(part)

    with ThreadPoolExecutor(max_workers=threads(len(starts))) as pool:
        for r0, payload in zip(starts, pool.map(chunk, starts)):
            dset.id.write_direct_chunk((r0,) + (0,) * (data.ndim - 1), payload)


@njit(cache=True, nogil=True)
def unshuffle(planes, count, out):
    """HDF5's shuffle filter undone.

    Parameters
    ----------
    planes : numpy.ndarray
        uint8 (itemsize, rows): every element's first bytes, then their second bytes, ...
    count : int
        How many elements to take (the last chunk is zero-padded).
    out : numpy.ndarray
        uint8 (count * itemsize,): receives the elements' bytes in order.
    """
    itemsize = planes.shape[0]
    for k in range(itemsize):
        for i in range(count):
            out[i * itemsize + k] = planes[k, i]


def inflate_chunks(ds, dtype) -> np.ndarray | None:
    """All of the 1-D dataset ``ds`` as ``dtype``, its chunks inflated on all cores.

    Parameters
    ----------
    ds : h5py.Dataset
        A 1-D dataset, as :func:`write_dataset` writes it.
    dtype : numpy.dtype
        The dtype of the result.

    Returns
    -------
    numpy.ndarray or None
        The values; None when the layout is not one this module writes (other filters, a
        chunk missing or stored with a filter skipped): h5py's own pipeline reads it then.

    Raises
    ------
    ValueError, zlib.error
        A chunk does not inflate to its declared size.
    """
    n = ds.shape[0] if ds.ndim == 1 else 0
    if n == 0 or ds.chunks is None:
        return None
    rows, stored = ds.chunks[0], ds.dtype
    starts = range(0, n, rows)
    try:
        plist = ds.id.get_create_plist()
        filters = [plist.get_filter(i)[0] for i in range(plist.get_nfilters())]
        if filters != [SHUFFLE, DEFLATE] or ds.id.get_num_chunks() != len(starts):
            return None
    except AttributeError:                 # an h5py or HDF5 without the chunk queries
        return None
    out = np.empty(n, dtype=dtype)

    def inflate(start: int, payload: bytes) -> None:
        planes = np.frombuffer(zlib.decompress(payload), dtype=np.uint8)
        if planes.size != rows * stored.itemsize:
            raise ValueError(f"the chunk at {start} inflates to {planes.size} bytes, not {rows * stored.itemsize}")
        stop = min(n, start + rows)        # (the last chunk is zero-padded)
        if stored.itemsize == 1:
            out[start:stop] = planes[:stop - start].view(stored)
            return
        values = np.empty((stop - start) * stored.itemsize, dtype=np.uint8)
        unshuffle(planes.reshape(stored.itemsize, rows), stop - start, values)
        out[start:stop] = values.view(stored)

    with ThreadPoolExecutor(max_workers=threads(len(starts))) as pool:
        pending = []
        for start in starts:
            skipped, payload = ds.id.read_direct_chunk((start,))
            if skipped:
                return None
            pending.append(pool.submit(inflate, start, payload))
        for job in pending:
            job.result()
    return out
