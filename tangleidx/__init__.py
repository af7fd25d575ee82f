"""tangleidx: index and search motions of two characters in close contact by topology.

The core (pure numpy/numba, no I/O) turns the joint positions of two characters into
per-frame TangleLists (Ho & Komura 2009) and compares frames by them::

    import tangleidx
    table = tangleidx.describe(positions_a, positions_b)   # (F, 22, 3) each, body.JOINTS order
    print(tangleidx.format_frame(table, 0))
    s, d = tangleidx.similarities(table.take([0]), table, swap=True, mirror=True)

Stages: :mod:`.bvh_io` and :mod:`.kinematics` (BVH -> joint positions), :mod:`.skeleton`
(mapping onto :mod:`.body`), :mod:`.gli`, :mod:`.subtangles`, :mod:`.tanglelist`,
:mod:`.descriptor`, :mod:`.distance`, then :mod:`.sources` (a clip's files), :mod:`.index`,
:mod:`.build` and :mod:`.search`.
"""

from .body import JOINTS, PATH_NAMES, PATH_PAIR_NAMES
from .descriptor import describe, format_frame
from .distance import distances, query_variants, similarities, tanglelist_distance
from .gli import segment_gli
from .tanglelist import KIND_NAMES, TWIST_NAMES, TangleTable, untangle

__version__ = "0.1.0"

__all__ = [
    "JOINTS", "PATH_NAMES", "PATH_PAIR_NAMES", "KIND_NAMES", "TWIST_NAMES", "TangleTable",
    "describe", "format_frame", "distances", "similarities", "query_variants",
    "tanglelist_distance", "segment_gli", "untangle", "__version__",
]
