"""An FMU archive is untrusted input: what makes one unsafe to extract, and the extraction.

Its members must stay inside the extraction folder and its extracted size is bounded.
zipfile never writes more than a member's declared size, so the declared sizes bound what
extraction writes. :func:`archive_problems` lists every reason to refuse an archive;
:func:`extract_fmu` checks again and extracts.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

from catenary_fe.errors import InputError

MAX_EXTRACT_BYTES = 1 << 30  # 1 GiB: far above any pantograph FMU (ours: under 1 MB)
MAX_MEMBERS = 10_000
_S_IFMT, _S_IFLNK = 0o170000, 0o120000


def archive_problems(path: Path, zf: zipfile.ZipFile, *,
                     max_bytes: int | None = None) -> list[str]:
    """Why an FMU archive must not be extracted: members with an absolute path, a drive,
    ``..`` or a backslash, symbolic links, too many members, or more than ``max_bytes``
    (default :data:`MAX_EXTRACT_BYTES`) once extracted."""
    max_bytes = MAX_EXTRACT_BYTES if max_bytes is None else max_bytes
    p: list[str] = []
    infos = zf.infolist()
    if len(infos) > MAX_MEMBERS:
        p.append(f"{path}: refused: the archive has {len(infos)} members, more than the "
                 f"{MAX_MEMBERS} an FMU may have")
    total = 0
    for info in infos:
        name = info.filename
        parts = name.replace("\\", "/").split("/")
        if name.startswith(("/", "\\")) or (len(name) > 1 and name[1] == ":"):
            p.append(f"{path}: refused: member '{name}' has an absolute path (an FMU's members "
                     f"must lie inside the folder it is extracted to)")
        elif ".." in parts:
            p.append(f"{path}: refused: member '{name}' contains '..' and would be written "
                     f"outside the folder the FMU is extracted to")
        elif "\\" in name:
            p.append(f"{path}: refused: member '{name}' contains a backslash (FMU paths use "
                     f"'/')")
        if (info.external_attr >> 16) & _S_IFMT == _S_IFLNK:
            p.append(f"{path}: refused: member '{name}' is a symbolic link (it could point "
                     f"outside the folder the FMU is extracted to)")
        total += info.file_size
    if total > max_bytes:
        packed = sum(i.compress_size for i in infos)
        p.append(f"{path}: refused: the archive would extract to {total:,} bytes from "
                 f"{packed:,} compressed, more than the limit of {max_bytes:,} bytes "
                 f"(a zip bomb, or not an FMU)")
    return p


def extract_fmu(path: Path, dest: Path) -> Path:
    """Extract an FMU archive into the existing folder ``dest`` after :func:`archive_problems`
    found nothing; returns ``dest``.

    Raises
    ------
    InputError
        If the archive is unsafe (checked again here: the file may have changed since).
    """
    path, dest = Path(path), Path(dest)
    root = dest.resolve()
    try:
        with zipfile.ZipFile(path) as zf:
            problems = archive_problems(path, zf)
            if problems:
                raise InputError(problems)
            for info in zf.infolist():
                target = (root / info.filename).resolve()
                if target != root and root not in target.parents:  # belt and braces
                    raise InputError(f"{path}: refused: member '{info.filename}' would be "
                                     f"written outside {root}")
                zf.extract(info, root)
    except (zipfile.BadZipFile, OSError) as exc:
        raise InputError(f"{path}: cannot extract the FMU ({exc})") from None
    return dest

