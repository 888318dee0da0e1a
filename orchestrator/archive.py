"""Safe reading and extraction of zip archives (FMUs, SSP packages) that may come from anyone.

`unpack(path)` reads the file once (regular files only, size-capped), hashes exactly those bytes and
extracts them from memory, so the SHA-256 a caller pins or records is the hash of what is extracted and
loaded; the file on disk is never read twice. Extractions live in a private per-user cache:

    <root>/<sha256>/              one entry per archive content, made by renaming a finished staging folder
    <root>/.tmp-<pid>-<random>/   staging (and discarded entries) of process <pid>

The root is `$SEAAIR_CACHE_DIR`, else `<tempdir>/seaair-<uid>`; it must be a real directory owned by the
user and not group- or world-writable (refused otherwise: someone else could plant binaries). It lives in
the temporary folder so that the system's cleaners bound its size (entries are never evicted here).

An entry is reused (by later processes of a batch, say) only after it compares equal, member by member and
byte by byte, with the archive's own decompressed content, with no file more and no symlink; one that does
not (planted, damaged, half cleaned) is moved aside, removed and extracted anew. Staging folders are removed
on every exit path; those of dead processes (SIGKILL, power loss) or older than a day are swept on first use.

Limits, each refused with an `ArchiveError` (a ValueError) naming the archive: the file's size
(`SEAAIR_MAX_ARCHIVE_MB`, default 256), the total unpacked size (`SEAAIR_MAX_UNPACKED_MB`, default 512),
the number of entries (`MAX_ENTRIES`); members with absolute paths, `..`, drive letters or backslashes,
duplicate names, symlinks or special files, encryption; corrupt data (bad deflate stream, CRC error).
"""
from __future__ import annotations

import atexit
import hashlib
import io
import os
import shutil
import stat
import tempfile
import threading
import time
import uuid
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path

__all__ = ["ArchiveError", "Unpacked", "cache_root", "read_file", "unpack"]

MiB = 1 << 20
DEFAULT_MAX_ARCHIVE_MB = 256
DEFAULT_MAX_UNPACKED_MB = 512
MAX_ENTRIES = 10_000
STALE_AGE_S = 24 * 3600
_CHUNK = 1 << 20
_STAGING = ".tmp-"


class ArchiveError(ValueError):
    """An archive that is refused: not a regular file, too large, unsafe member names, corrupt data."""


@dataclass(frozen=True)
class Unpacked:
    path: Path  # the archive file as the caller named it
    sha256: str  # of the bytes read, which are the bytes extracted
    folder: Path  # the verified extraction of exactly those bytes
    stat: os.stat_result  # of the file as it was read: identifies the file version
    members: tuple[str, ...]  # the files in the archive, normalized ("binaries/linux64/USV.so")


def _uid() -> int:
    return os.geteuid()


def _size(n: int) -> str:
    return f"{n / MiB:.1f} MiB" if n >= MiB else f"{n / 1024:.0f} KiB"


def _limit(env: str, default_mb: int) -> int:
    text = os.environ.get(env)
    if not text:
        return default_mb * MiB
    try:
        mb = float(text)
    except ValueError:
        mb = -1.0
    if not mb > 0:
        raise ArchiveError(f"{env}={text!r}: expected a positive number of MiB")
    return int(mb * MiB)


def read_file(path: str | Path, *, what: str = "archive", limit: int | None = None) -> tuple[bytes, os.stat_result]:
    """The bytes of a regular file, read once, and the fstat of what was read.

    FIFOs, devices (/dev/zero) and directories are refused before anything is read; a file larger than
    `limit` bytes (default SEAAIR_MAX_ARCHIVE_MB) is refused without reading it into memory."""
    limit = _limit("SEAAIR_MAX_ARCHIVE_MB", DEFAULT_MAX_ARCHIVE_MB) if limit is None else limit
    # O_NONBLOCK: opening a FIFO must not wait for a writer; it has no effect on regular files.
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(path, flags)
    except OSError as exc:
        raise ArchiveError(f"{path}: cannot be read: {exc.strerror}") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            kind = ("a directory" if stat.S_ISDIR(st.st_mode) else "a FIFO" if stat.S_ISFIFO(st.st_mode)
                    else "a device" if stat.S_ISCHR(st.st_mode) or stat.S_ISBLK(st.st_mode) else "a special file")
            raise ArchiveError(f"{path}: is {kind}, not a regular file; an {what} is read only from a regular file")
        if st.st_size > limit:
            raise ArchiveError(f"{path}: {_size(st.st_size)} is more than the limit of {_size(limit)} "
                               f"for an {what} (SEAAIR_MAX_ARCHIVE_MB)")
        data = bytearray()
        while len(data) <= limit:
            block = os.read(fd, min(_CHUNK, limit + 1 - len(data)))
            if not block:
                break
            data += block
        if len(data) > limit:  # grew while being read
            raise ArchiveError(f"{path}: more than the limit of {_size(limit)} for an {what} "
                               f"(SEAAIR_MAX_ARCHIVE_MB)")
        return bytes(data), st
    except OSError as exc:
        raise ArchiveError(f"{path}: cannot be read: {exc.strerror}") from None
    finally:
        os.close(fd)


# ---- the cache root ---------------------------------------------------------------------------------------

_swept: set[str] = set()
_swept_lock = threading.Lock()


def cache_root() -> Path:
    """The private cache folder, created 0700 if missing; refused if someone else could write into it."""
    env = os.environ.get("SEAAIR_CACHE_DIR")
    # The user's own cache folder (XDG), not a name in the shared /tmp that another user could take first.
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg) if xdg and Path(xdg).is_absolute() else Path.home() / ".cache"
    root = Path(env).absolute() if env else base / "seaair"
    try:
        root.mkdir(mode=0o700, parents=True)
    except FileExistsError:
        pass
    except OSError as exc:
        raise ArchiveError(f"cache folder {root}: cannot be created: {exc.strerror} (set SEAAIR_CACHE_DIR)") from None
    _check_private(root, "cache folder")
    with _swept_lock:
        if str(root) not in _swept:
            _swept.add(str(root))
            _sweep(root)
            atexit.register(_remove_own_staging, root)
    return root


def _check_private(folder: Path, label: str) -> None:
    st = os.lstat(folder)
    how = "set SEAAIR_CACHE_DIR to a private folder, or remove it"
    if stat.S_ISLNK(st.st_mode):
        raise ArchiveError(f"{label} {folder} is a symbolic link; refusing to extract into it ({how})")
    if not stat.S_ISDIR(st.st_mode):
        raise ArchiveError(f"{label} {folder} is not a directory ({how})")
    if st.st_uid != _uid():
        raise ArchiveError(f"{label} {folder} is owned by uid {st.st_uid}, not by this user (uid {_uid()}); "
                           f"refusing to load binaries from it ({how})")
    if st.st_mode & 0o022:
        raise ArchiveError(f"{label} {folder} has mode {stat.S_IMODE(st.st_mode):04o}: others can write into it; "
                           f"refusing to load binaries from it (chmod 700 it, or {how})")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _sweep(root: Path) -> None:
    """Remove staging folders left by processes that died (or older than a day: the pid may be reused)."""
    now = time.time()
    for child in root.iterdir():
        if not child.name.startswith(_STAGING):
            continue
        try:
            pid = int(child.name[len(_STAGING):].split("-", 1)[0])
            old = now - child.lstat().st_mtime > STALE_AGE_S
        except (ValueError, OSError):
            continue
        if pid != os.getpid() and (old or not _alive(pid)):
            _remove(child)


def _remove_own_staging(root: Path) -> None:
    for child in root.glob(f"{_STAGING}{os.getpid()}-*"):
        _remove(child)


def _remove(path: Path) -> None:
    if path.is_symlink() or not path.is_dir():  # rmtree refuses a symlink; a planted one is just unlinked
        path.unlink(missing_ok=True)
    else:
        shutil.rmtree(path, ignore_errors=True)


# ---- members ----------------------------------------------------------------------------------------------


def _safe_name(path: Path, raw: str) -> str:
    """The member's name as a relative POSIX path inside the archive folder; refused if it could escape."""
    def refuse(why: str) -> ArchiveError:
        return ArchiveError(f"{path}: member {raw!r} {why}; refusing to extract it")

    if "\x00" in raw:
        raise refuse("has a NUL character in its name")
    if "\\" in raw:
        raise refuse("has a backslash in its name (zip names use '/'; '\\' can escape on Windows)")
    if raw.startswith("/"):
        raise refuse("is an absolute path")
    if ":" in raw:
        raise refuse("has a ':' in its name (a drive letter or an alternate data stream)")
    parts = raw.split("/")
    if ".." in parts:
        raise refuse("has a '..' component and would extract outside the archive folder")
    parts = [p for p in parts if p not in ("", ".")]
    if not parts and not raw.endswith("/"):
        raise refuse("has an empty name")
    return "/".join(parts)  # "" for "./": the archive folder itself


def _members(zf: zipfile.ZipFile, path: Path) -> list[tuple[zipfile.ZipInfo, str]]:
    infos = zf.infolist()
    if len(infos) > MAX_ENTRIES:
        raise ArchiveError(f"{path}: {len(infos)} entries, more than the limit of {MAX_ENTRIES}; refused")
    limit = _limit("SEAAIR_MAX_UNPACKED_MB", DEFAULT_MAX_UNPACKED_MB)
    total = sum(i.file_size for i in infos)
    if total > limit:  # zipfile never yields more than the declared sizes, so this bounds the extraction
        raise ArchiveError(f"{path}: unpacks to {_size(total)}, more than the limit of {_size(limit)} "
                           f"(SEAAIR_MAX_UNPACKED_MB); refused as a possible zip bomb")
    out: list[tuple[zipfile.ZipInfo, str]] = []
    seen: dict[str, str] = {}
    for info in infos:
        name = _safe_name(path, info.filename)
        kind = stat.S_IFMT(info.external_attr >> 16)
        if kind == stat.S_IFLNK:
            raise ArchiveError(f"{path}: member {info.filename!r} is a symbolic link; refusing to extract it")
        if kind not in (0, stat.S_IFREG, stat.S_IFDIR):
            raise ArchiveError(f"{path}: member {info.filename!r} is a special file (mode {kind:o}); refused")
        if info.flag_bits & 0x1:
            raise ArchiveError(f"{path}: member {info.filename!r} is encrypted; refused")
        key = name.casefold()  # a case-insensitive file system would merge these
        if key in seen:
            raise ArchiveError(f"{path}: member {info.filename!r} has the same name as {seen[key]!r}; "
                               f"an archive with duplicate names is refused")
        seen[key] = info.filename
        if name:
            out.append((info, name))
    return out


def _corrupt(path: Path, info: zipfile.ZipInfo, exc: Exception) -> ArchiveError:
    return ArchiveError(f"{path}: member {info.filename!r} is corrupt: {exc}")


_READ_ERRORS = (zipfile.BadZipFile, zlib.error, EOFError, NotImplementedError, RuntimeError)


def _chunks(zf: zipfile.ZipFile, info: zipfile.ZipInfo, path: Path):
    try:
        with zf.open(info) as src:
            while block := src.read(_CHUNK):
                yield block
    except _READ_ERRORS as exc:  # bad deflate stream, CRC mismatch, truncated data, unknown compression
        raise _corrupt(path, info, exc) from None


# ---- extraction and verification --------------------------------------------------------------------------


def _extract(zf: zipfile.ZipFile, members: list[tuple[zipfile.ZipInfo, str]], folder: Path, path: Path) -> None:
    limit = _limit("SEAAIR_MAX_UNPACKED_MB", DEFAULT_MAX_UNPACKED_MB)
    total = 0
    for info, name in members:
        parts = name.split("/")
        target = folder.joinpath(*parts)
        try:
            for k in range(1, len(parts) + info.is_dir()):  # each folder 0700 (parents=True would use the umask)
                folder.joinpath(*parts[:k]).mkdir(mode=0o700, exist_ok=True)
            if info.is_dir():
                continue
            mode = 0o700 if (info.external_attr >> 16) & 0o111 else 0o600  # keep executables executable
            fd = os.open(target, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC, mode)
            with os.fdopen(fd, "wb") as out:
                for block in _chunks(zf, info, path):
                    total += len(block)
                    if total > limit:  # the declared sizes already bound this; a second guard costs nothing
                        raise ArchiveError(f"{path}: unpacks to more than the limit of {_size(limit)} "
                                           f"(SEAAIR_MAX_UNPACKED_MB); refused as a possible zip bomb")
                    out.write(block)
        except OSError as exc:
            raise ArchiveError(f"{path}: member {info.filename!r} cannot be extracted: {exc}") from None


def _file_sha256(file: Path) -> str | None:
    try:
        fd = os.open(file, os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC)
    except OSError:
        return None
    h = hashlib.sha256()
    with os.fdopen(fd, "rb") as f:
        while block := f.read(_CHUNK):
            h.update(block)
    return h.hexdigest()


def _matches(entry: Path, zf: zipfile.ZipFile, members: list[tuple[zipfile.ZipInfo, str]], path: Path) -> bool:
    """Whether a cache entry holds exactly the archive's content: same files, same bytes, nothing more."""
    try:
        _check_private(entry, "cache entry")
    except (ArchiveError, OSError):
        return False
    files = {name: info for info, name in members if not info.is_dir()}
    dirs = {name for info, name in members if info.is_dir()}
    dirs |= {"/".join(n.split("/")[:k]) for n in files for k in range(1, n.count("/") + 1)}
    found_files, found_dirs = set(), set()
    try:
        for top, dirnames, filenames in os.walk(entry):
            rel = Path(top).relative_to(entry)
            for name, found in [(d, found_dirs) for d in dirnames] + [(f, found_files) for f in filenames]:
                st = os.lstat(os.path.join(top, name))
                if not (stat.S_ISDIR(st.st_mode) if found is found_dirs else stat.S_ISREG(st.st_mode)):
                    return False  # a symlink or a special file: never ours
                found.add((rel / name).as_posix())
        if found_files != set(files) or found_dirs != dirs:
            return False
        for name, info in files.items():
            if os.lstat(entry / name).st_size != info.file_size:
                return False
            h = hashlib.sha256()
            for block in _chunks(zf, info, path):
                h.update(block)
            if _file_sha256(entry / name) != h.hexdigest():
                return False
    except OSError:  # changed or removed while being checked
        return False
    return True


def _discard(entry: Path, root: Path) -> None:
    """Move a bad entry aside (so no one else picks it up) and remove it."""
    trash = root / f"{_STAGING}{os.getpid()}-bad-{uuid.uuid4().hex[:8]}"
    try:
        os.rename(entry, trash)
    except FileNotFoundError:
        return
    except OSError as exc:
        raise ArchiveError(f"cache entry {entry} does not match its archive and cannot be removed: {exc}") from None
    _remove(trash)


def unpack(path: str | Path, *, what: str = "archive") -> Unpacked:
    """Read `path` once, hash it, and return the verified extraction of those very bytes in the cache."""
    path = Path(path)
    data, st = read_file(path, what=what)
    digest = hashlib.sha256(data).hexdigest()
    try:
        zf = zipfile.ZipFile(io.BytesIO(data))
    except (zipfile.BadZipFile, zipfile.LargeZipFile, ValueError, EOFError, OSError) as exc:
        raise ArchiveError(f"{path}: not an {what} (zip file): {exc}") from None
    with zf:
        members = _members(zf, path)
        root = cache_root()
        entry = root / digest
        for _ in range(2):
            if entry.exists() or entry.is_symlink():
                if _matches(entry, zf, members, path):
                    break
                _discard(entry, root)  # planted or damaged: never used
            staging = Path(tempfile.mkdtemp(prefix=f"{_STAGING}{os.getpid()}-", dir=root))
            try:
                _extract(zf, members, staging, path)
                try:
                    os.rename(staging, entry)  # atomic: no one sees a half-extracted entry
                    break
                except OSError:
                    pass  # another process made the entry first: verified on the next round
            finally:
                shutil.rmtree(staging, ignore_errors=True)
        else:
            if not _matches(entry, zf, members, path):
                raise ArchiveError(f"{path}: cache entry {entry} keeps changing while it is extracted; refused")
    return Unpacked(path, digest, entry, st, tuple(name for info, name in members if not info.is_dir()))
