"""An FMU archive (or an SSP package) is untrusted input: what makes one unsafe to extract,
and the extraction.

Its members must stay inside the extraction folder and its extracted size is bounded, in
total and as a ratio to the compressed size (a small archive that unpacks to a huge one is
a zip bomb). zipfile never writes more than a member's declared size, so the declared sizes
bound what extraction writes. :func:`archive_problems` lists every reason to refuse an
archive; :func:`extract_fmu` checks again and extracts. ``kind`` names the archive in the
messages (``"FMU"``, ``"SSP package"``).
"""

from __future__ import annotations

import zipfile
from pathlib import Path

from catenary_fe.errors import InputError

MAX_EXTRACT_BYTES = 1 << 30  # 1 GiB: far above any pantograph FMU (ours: under 1 MB)
MAX_MEMBERS = 10_000
# Above RATIO_FROM_BYTES extracted, an archive may unpack to at most MAX_RATIO times its
# compressed size: binaries and XML compress 3-10 times, a zip bomb a thousand times
MAX_RATIO = 200
RATIO_FROM_BYTES = 64 << 20
_S_IFMT, _S_IFLNK = 0o170000, 0o120000


def archive_problems(path: Path, zf: zipfile.ZipFile, *, max_bytes: int | None = None,
                     kind: str = "FMU") -> list[str]:
    """Why an FMU archive (an archive of ``kind``) must not be extracted: members with an
    absolute path, a drive, ``..`` or a backslash, symbolic links, too many members, more
    than ``max_bytes`` (default :data:`MAX_EXTRACT_BYTES`) once extracted, or more than
    :data:`MAX_RATIO` times the compressed size."""
    max_bytes = MAX_EXTRACT_BYTES if max_bytes is None else max_bytes
    p: list[str] = []
    infos = zf.infolist()
    if len(infos) > MAX_MEMBERS:
        p.append(f"{path}: refused: the archive has {len(infos)} members, more than the "
                 f"{MAX_MEMBERS} an {kind} may have")
    total = 0
    for info in infos:
        name = info.filename
        parts = name.replace("\\", "/").split("/")
        if name.startswith(("/", "\\")) or (len(name) > 1 and name[1] == ":"):
            p.append(f"{path}: refused: member '{name}' has an absolute path (an {kind}'s "
                     f"members must lie inside the folder it is extracted to)")
        elif ".." in parts:
            p.append(f"{path}: refused: member '{name}' contains '..' and would be written "
                     f"outside the folder the {kind} is extracted to")
        elif "\\" in name:
            p.append(f"{path}: refused: member '{name}' contains a backslash ({kind} paths "
                     f"use '/')")
        if (info.external_attr >> 16) & _S_IFMT == _S_IFLNK:
            p.append(f"{path}: refused: member '{name}' is a symbolic link (it could point "
                     f"outside the folder the {kind} is extracted to)")
        total += info.file_size
    packed = sum(i.compress_size for i in infos)
    if total > max_bytes:
        p.append(f"{path}: refused: the archive would extract to {total:,} bytes from "
                 f"{packed:,} compressed, more than the limit of {max_bytes:,} bytes "
                 f"(a zip bomb, or not an {kind})")
    elif total > RATIO_FROM_BYTES and total > MAX_RATIO * max(packed, 1):
        p.append(f"{path}: refused: the archive would extract to {total:,} bytes from "
                 f"{packed:,} compressed, {total / max(packed, 1):,.0f} times its size, "
                 f"more than the limit of {MAX_RATIO} times (a zip bomb)")
    return p


def extract_fmu(path: Path, dest: Path, *, kind: str = "FMU") -> Path:
    """Extract an FMU archive (an archive of ``kind``) into the existing folder ``dest``
    after :func:`archive_problems` found nothing; returns ``dest``.

    Raises
    ------
    InputError
        If the archive is unsafe (checked again here: the file may have changed since).
    """
    path, dest = Path(path), Path(dest)
    root = dest.resolve()
    try:
        with zipfile.ZipFile(path) as zf:
            problems = archive_problems(path, zf, kind=kind)
            if problems:
                raise InputError(problems)
            for info in zf.infolist():
                target = (root / info.filename).resolve()
                if target != root and root not in target.parents:  # belt and braces
                    raise InputError(f"{path}: refused: member '{info.filename}' would be "
                                     f"written outside {root}")
                zf.extract(info, root)
    except (zipfile.BadZipFile, OSError) as exc:
        raise InputError(f"{path}: cannot extract the {kind} ({exc})") from None
    return dest

