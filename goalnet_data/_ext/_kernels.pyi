from typing import Any

SOURCE_SHA256: str

def project(
    b: int, t: int, s: int, l: int, q: Any, origin: Any, seg_start: Any, seg_vec: Any, seg_len: Any, cum: Any,
    n_valid: Any, extend_ends: bool, along: Any, cross: Any, segment: Any, /,
) -> None: ...
def project_masked(
    p: int, k: int, r: int, b: int, s: int, l: int, q: Any, mask: Any, rows: Any, prep_rows: Any, origin: Any,
    seg_start: Any, seg_vec: Any, seg_len: Any, cum: Any, n_valid: Any, extend_ends: bool, along: Any, cross: Any,
    segment: Any, /,
) -> None: ...
