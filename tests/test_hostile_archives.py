"""Untrusted FMU and SSP archives (orchestrator.archive): refused with a message naming the archive and
the member, never extracted outside the private cache, never loaded from a planted cache entry, and a
pinned FMU swapped between check and use never runs."""
from __future__ import annotations

import hashlib
import json
import os
import stat
import subprocess
import sys
import threading
import time
import zipfile
from pathlib import Path

import pytest
from conftest import SCENARIOS

from seaair.orchestrator import archive
from seaair.orchestrator.fmu import FmuError, Instance, describe
from seaair.orchestrator.runner import run_plain
from seaair.orchestrator.scenario import ScenarioError, load_scenario
from seaair.orchestrator.ssp import SspError, read_ssd
from seaair.orchestrator.trace import read_trace

ISOTHERM_SSD = SCENARIOS / "systems" / "isotherm.ssd"
BINARY = "binaries/linux64/USV.so"


@pytest.fixture
def cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A cache root of this test's own, so that nothing here touches (or is helped by) the shared one."""
    root = tmp_path / "cache"
    monkeypatch.setenv("SEAAIR_CACHE_DIR", str(root))
    return root


def repack(src: Path, dst: Path, *, extra: list[tuple[zipfile.ZipInfo | str, bytes]] = (),
           drop: set[str] = frozenset(), rename: dict[str, str] | None = None,
           compression: int = zipfile.ZIP_DEFLATED, comment: bytes = b"") -> Path:
    """A copy of the FMU `src` with members dropped, renamed or added."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", compression) as zout:
        zout.comment = comment
        for info in zin.infolist():
            if info.filename in drop:
                continue
            data = zin.read(info)
            info.filename = (rename or {}).get(info.filename, info.filename)
            info.compress_type = compression
            zout.writestr(info, data)
        for name, data in extra:
            zout.writestr(name, data)
    return dst


def sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def leftovers(root: Path) -> list[str]:
    """Staging folders (and half-made entries) left in a cache root."""
    return sorted(p.name for p in root.iterdir() if p.name.startswith(".tmp-")) if root.exists() else []


def assert_still_works(usv_fmu: Path, tmp_path: Path) -> None:
    """Nothing good was lost: a clean FMU still describes and runs from the same cache."""
    info = describe(repack(usv_fmu, tmp_path / "clean.fmu"))
    inst = Instance(info, "clean")
    inst.instantiate()
    inst.free()


# ---- limits -------------------------------------------------------------------------------------------


def test_a_zip_bomb_is_refused_before_extraction(tmp_path, cache, usv_fmu, monkeypatch):
    monkeypatch.setenv("SEAAIR_MAX_UNPACKED_MB", "1")
    bomb = repack(usv_fmu, tmp_path / "bomb.fmu", extra=[("resources/zeros.bin", bytes(5 << 20))])
    assert bomb.stat().st_size < 100_000, "5 MiB of zeros compress to a few KiB"
    with pytest.raises(ValueError, match=r"bomb\.fmu: unpacks to 5\.\d MiB, more than the limit of 1\.0 MiB "
                                         r"\(SEAAIR_MAX_UNPACKED_MB\); refused as a possible zip bomb"):
        describe(bomb)
    assert not (cache / sha(bomb)).exists() and leftovers(cache) == []
    assert_still_works(usv_fmu, tmp_path)  # 110 kB unpacked: under the 1 MiB limit


def test_too_many_entries_are_refused(tmp_path, cache, usv_fmu, monkeypatch):
    monkeypatch.setattr(archive, "MAX_ENTRIES", 20)
    many = repack(usv_fmu, tmp_path / "many.fmu", extra=[(f"resources/{i}.txt", b"x") for i in range(10)])
    with pytest.raises(archive.ArchiveError, match=r"many\.fmu: 26 entries, more than the limit of 20"):
        describe(many)
    assert_still_works(usv_fmu, tmp_path)


def test_an_oversized_archive_file_is_refused_unread(tmp_path, cache, usv_fmu, monkeypatch):
    monkeypatch.setenv("SEAAIR_MAX_ARCHIVE_MB", "0.02")
    with pytest.raises(ValueError, match=r"USV\.fmu: \d\d KiB is more than the limit of 20 KiB for an FMU"):
        describe(repack(usv_fmu, tmp_path / "USV.fmu"))


# ---- member names and kinds -----------------------------------------------------------------------------


@pytest.mark.parametrize(("name", "message"), [
    ("ABSOLUTE", "is an absolute path"),
    ("../escaped.txt", "has a '..' component and would extract outside the archive folder"),
    ("resources/../../escaped.txt", "has a '..' component"),
    ("..\\escaped.txt", "has a backslash in its name"),
    ("C:/escaped.txt", r"has a ':' in its name \(a drive letter"),
])
def test_members_that_could_escape_are_refused(tmp_path, cache, usv_fmu, name, message):
    name = str(tmp_path / "escaped.txt") if name == "ABSOLUTE" else name
    fmu = repack(usv_fmu, tmp_path / "escape.fmu", extra=[(name, b"pwned")])
    with pytest.raises(archive.ArchiveError, match=rf"escape\.fmu: member '.*' {message}.*; refusing to extract it"):
        describe(fmu)
    assert not any(p.name == "escaped.txt" for p in tmp_path.rglob("*")), "nothing was written anywhere"
    assert not (cache / sha(fmu)).exists()
    assert_still_works(usv_fmu, tmp_path)


def test_a_symlink_member_is_refused(tmp_path, cache, usv_fmu):
    link = zipfile.ZipInfo(BINARY)
    link.external_attr = (stat.S_IFLNK | 0o777) << 16
    fmu = repack(usv_fmu, tmp_path / "link.fmu", drop={BINARY}, extra=[(link, b"/etc/passwd")])
    with pytest.raises(archive.ArchiveError, match=rf"link\.fmu: member '{BINARY}' is a symbolic link"):
        describe(fmu)
    assert not (cache / sha(fmu)).exists()


def test_duplicate_names_are_refused(tmp_path, cache, usv_fmu):
    with pytest.warns(UserWarning, match="Duplicate name"):
        fmu = repack(usv_fmu, tmp_path / "dup.fmu", extra=[(BINARY, b"\x7fELF other")])
    with pytest.raises(archive.ArchiveError, match=rf"dup\.fmu: member '{BINARY}' has the same name as"):
        describe(fmu)


# ---- corrupt data ---------------------------------------------------------------------------------------


def _corrupt(fmu: Path, member: str) -> None:
    """Flip bytes in the middle of a member's compressed data (the central directory stays intact)."""
    with zipfile.ZipFile(fmu) as zf:
        info = zf.getinfo(member)
    data = bytearray(fmu.read_bytes())
    name_len, extra_len = int.from_bytes(data[info.header_offset + 26:info.header_offset + 28], "little"), \
        int.from_bytes(data[info.header_offset + 28:info.header_offset + 30], "little")
    start = info.header_offset + 30 + name_len + extra_len
    for i in range(start + info.compress_size // 2, start + info.compress_size // 2 + 16):
        data[i] ^= 0xFF
    fmu.write_bytes(bytes(data))


@pytest.mark.parametrize("compression", [zipfile.ZIP_DEFLATED, zipfile.ZIP_STORED], ids=["deflate", "crc"])
def test_corrupt_member_data_is_a_clear_error(tmp_path, cache, usv_fmu, compression):
    fmu = repack(usv_fmu, tmp_path / "corrupt.fmu", compression=compression)
    _corrupt(fmu, BINARY)
    with pytest.raises(archive.ArchiveError, match=rf"corrupt\.fmu: member '{BINARY}' is corrupt: "
                                                   r"(Error -3 while decompressing|Bad CRC-32)"):
        describe(fmu)
    assert not (cache / sha(fmu)).exists() and leftovers(cache) == [], "no half-extracted entry is kept"
    assert_still_works(usv_fmu, tmp_path)


def test_not_a_zip_file(tmp_path, cache):
    text = tmp_path / "text.fmu"
    text.write_text("not a zip")
    with pytest.raises(ValueError, match=r"text\.fmu: not an FMU \(zip file\)"):
        describe(text)


# ---- not regular files ----------------------------------------------------------------------------------


def scenario_with(tmp_path: Path, source: str | Path, sha256: str | None = None) -> Path:
    """The shipped isotherm system with usv_0 from `source` (usv_1, usv_2 off), run for a few steps."""
    lines = [f"system = {json.dumps(str(ISOTHERM_SSD))}", "step_size = 0.5", "duration = 2.0",
             "[components.usv_0]", f"source = {json.dumps(str(source))}",
             *([f'sha256 = "{sha256}"'] if sha256 else []),
             "[components.usv_1]", "enabled = false", "[components.usv_2]", "enabled = false"]
    path = tmp_path / "swap.toml"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def test_dev_zero_as_a_source_is_refused_at_once(tmp_path, cache):
    t0 = time.monotonic()
    with pytest.raises(ScenarioError, match=r"component usv_0: /dev/zero: is a device, not a regular file"):
        load_scenario(scenario_with(tmp_path, "/dev/zero"))
    assert time.monotonic() - t0 < 5.0


def test_a_fifo_is_refused_without_waiting_for_a_writer(tmp_path, cache):
    fifo = tmp_path / "usv.fmu"
    os.mkfifo(fifo)
    outcome: list[BaseException] = []

    def attempt() -> None:
        try:
            describe(fifo)
        except BaseException as exc:  # noqa: B036 - handed to the test thread
            outcome.append(exc)

    worker = threading.Thread(target=attempt, daemon=True)
    worker.start()
    worker.join(5.0)
    assert not worker.is_alive(), "describe() blocked on the FIFO"
    assert isinstance(outcome[0], archive.ArchiveError)
    assert "usv.fmu: is a FIFO, not a regular file" in str(outcome[0])


def test_a_directory_is_refused(tmp_path, cache):
    folder = tmp_path / "folder.fmu"
    folder.mkdir()
    with pytest.raises(archive.ArchiveError, match=r"folder\.fmu: is a directory, not a regular file"):
        describe(folder)


# ---- the cache ------------------------------------------------------------------------------------------


def test_a_good_entry_is_reused_and_holds_exactly_the_archive(tmp_path, cache, usv_fmu):
    info = describe(repack(usv_fmu, tmp_path / "a.fmu"))
    entry = cache / info.sha256
    assert stat.S_IMODE(cache.stat().st_mode) == 0o700 and stat.S_IMODE(entry.stat().st_mode) == 0o700
    with zipfile.ZipFile(tmp_path / "a.fmu") as zf:
        assert (entry / BINARY).read_bytes() == zf.read(BINARY)
    inode = entry.stat().st_ino
    again = describe(repack(usv_fmu, tmp_path / "b.fmu"))  # another file, the same bytes
    assert again.sha256 == info.sha256 and entry.stat().st_ino == inode, "verified and reused, not re-extracted"


@pytest.mark.parametrize("plant", ["other bytes", "extra file", "symlink"])
def test_a_planted_cache_entry_is_detected_and_not_used(tmp_path, cache, usv_fmu, plant):
    fmu = repack(usv_fmu, tmp_path / "usv.fmu")
    with zipfile.ZipFile(fmu) as zf:
        real = zf.read(BINARY)
    entry = cache / sha(fmu)
    if plant == "other bytes":  # another content under the expected hash
        (entry / "binaries/linux64").mkdir(parents=True, mode=0o700)
        (entry / "modelDescription.xml").write_text("<planted/>")
        (entry / BINARY).write_bytes(b"\x7fELF planted")
    else:  # the right content plus something more
        archive.cache_root()
        with zipfile.ZipFile(fmu) as zf:
            zf.extractall(entry)
        os.chmod(entry, 0o700)
        evil = entry / "binaries/linux64/evil.so"
        if plant == "extra file":
            evil.write_bytes(b"\x7fELF planted")
        else:
            (entry / BINARY).unlink()
            (tmp_path / "elsewhere.so").write_bytes(real)
            (entry / BINARY).symlink_to(tmp_path / "elsewhere.so")
    info = describe(fmu)
    assert info.sha256 == sha(fmu) and info.model_identifier == "USV"
    assert (entry / BINARY).read_bytes() == real and not (entry / BINARY).is_symlink()
    assert not (entry / "binaries/linux64/evil.so").exists()
    assert leftovers(cache) == []
    inst = Instance(info, "usv")  # loads the re-extracted binary
    inst.instantiate()
    inst.free()


def test_a_cache_root_others_can_write_is_refused(tmp_path, cache, usv_fmu):
    cache.mkdir()
    os.chmod(cache, 0o777)
    with pytest.raises(archive.ArchiveError, match=rf"cache folder {cache} has mode 0777: others can write into it"):
        describe(repack(usv_fmu, tmp_path / "usv.fmu"))
    os.chmod(cache, 0o700)
    assert_still_works(usv_fmu, tmp_path)


def test_a_cache_root_of_another_user_is_refused(tmp_path, cache, usv_fmu, monkeypatch):
    cache.mkdir(mode=0o700)
    monkeypatch.setattr(archive, "_uid", lambda: os.geteuid() + 1)  # as if someone else made it
    with pytest.raises(archive.ArchiveError, match=rf"cache folder {cache} is owned by uid {os.geteuid()}, "
                                                   r"not by this user"):
        describe(repack(usv_fmu, tmp_path / "usv.fmu"))


def test_a_symlinked_cache_root_is_refused(tmp_path, cache, usv_fmu):
    (tmp_path / "real").mkdir(mode=0o700)
    cache.symlink_to(tmp_path / "real")
    with pytest.raises(archive.ArchiveError, match="is a symbolic link"):
        describe(repack(usv_fmu, tmp_path / "usv.fmu"))


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_stale_staging_folders_are_swept_and_live_ones_kept(cache):
    cache.mkdir(mode=0o700)
    dead = cache / f".tmp-{_dead_pid()}-abc"
    old = cache / ".tmp-1-old"  # pid 1 is alive, but a day is far longer than any extraction
    fresh = cache / ".tmp-1-fresh"
    entry = cache / ("0" * 64)
    for folder in (dead, old, fresh, entry):
        (folder / "binaries").mkdir(parents=True)
    two_days_ago = time.time() - 2 * 86400
    os.utime(old, (two_days_ago, two_days_ago))
    archive.cache_root()
    assert not dead.exists() and not old.exists()
    assert fresh.exists() and entry.exists(), "live staging and entries are left alone"


def test_a_process_leaves_no_staging_on_exit_and_a_killed_one_is_swept(cache):
    code = ("import os, sys; from seaair.orchestrator import archive; root = archive.cache_root(); "
            "(root / f'.tmp-{os.getpid()}-x').mkdir(); sys.stdout.write(str(os.getpid())); sys.stdout.flush(); "
            "os.kill(os.getpid(), 9) if sys.argv[1] == 'kill' else None")
    env = {**os.environ, "SEAAIR_CACHE_DIR": str(cache)}
    subprocess.run([sys.executable, "-c", code, "exit"], env=env, check=True, capture_output=True)
    assert leftovers(cache) == [], "removed at exit"
    killed = subprocess.run([sys.executable, "-c", code, "kill"], env=env, capture_output=True)
    assert killed.returncode == -9 and leftovers(cache) == [f".tmp-{killed.stdout.decode()}-x"]
    subprocess.run([sys.executable, "-c", "from seaair.orchestrator import archive; archive.cache_root()"],
                   env=env, check=True)
    assert leftovers(cache) == [], "swept by the next process"


# ---- binaries -------------------------------------------------------------------------------------------


def test_a_missing_platform_binary_names_the_fmu_and_the_platforms_present(tmp_path, cache, usv_fmu):
    fmu = repack(usv_fmu, tmp_path / "winonly.fmu", rename={"binaries/linux64/": "binaries/win64/",
                                                           BINARY: "binaries/win64/USV.dll"})
    info = describe(fmu)  # the description is readable; only loading needs the binary
    with pytest.raises(FmuError, match=r"usv: load failed: .*winonly\.fmu: binaries/linux64/USV\.so is missing: the "
                                       r"FMU has no binary for this platform \(linux64\); platforms present: win64"):
        Instance(info, "usv")


# ---- a pinned FMU swapped between check and use -----------------------------------------------------------


def test_a_pinned_fmu_swapped_after_loading_never_runs(tmp_path, cache, usv_fmu):
    partner = repack(usv_fmu, tmp_path / "partner.fmu")
    scenario = load_scenario(scenario_with(tmp_path, partner, sha256=sha(partner)))
    # B: a working FMU with other bytes, written over A after the pin was checked.
    other = repack(usv_fmu, tmp_path / "other.fmu", extra=[("documentation/note.txt", b"not the pinned one")])
    os.replace(other, partner)
    with pytest.raises(ScenarioError, match=r"key 'components\.usv_0\.sha256'.*it changed after the scenario "
                                            r"was loaded.*not run"):
        scenario.master()
    with pytest.raises(ScenarioError, match="changed after the scenario was loaded"):
        run_plain(scenario, tmp_path / "run.mcap")
    assert not (tmp_path / "run.mcap").exists(), "no trace, let alone one with status ok"


def test_a_pinned_fmu_rewritten_in_place_with_its_mtime_put_back_never_runs(tmp_path, cache, usv_fmu):
    partner = repack(usv_fmu, tmp_path / "partner.fmu", comment=b"AAAA")
    scenario = load_scenario(scenario_with(tmp_path, partner, sha256=sha(partner)))
    st = partner.stat()
    other = repack(usv_fmu, tmp_path / "other.fmu", comment=b"BBBB").read_bytes()  # valid, same size
    assert len(other) == st.st_size
    with open(partner, "r+b") as f:  # same inode, same size, same mtime: only ctime tells
        f.write(other)
    os.utime(partner, ns=(st.st_atime_ns, st.st_mtime_ns))
    with pytest.raises(ScenarioError, match="changed after the scenario was loaded"):
        scenario.master()


def test_the_trace_records_the_hash_of_the_bytes_that_ran(tmp_path, cache, usv_fmu):
    partner = repack(usv_fmu, tmp_path / "partner.fmu")
    scenario = load_scenario(scenario_with(tmp_path, partner, sha256=sha(partner)))
    result = run_plain(scenario, tmp_path / "run.mcap")
    assert result.status == "ok"
    fmus = {n: json.loads(t) for n, t in read_trace(tmp_path / "run.mcap").metadata["seaair.fmus"].items()}
    assert fmus["usv_0"]["sha256"] == sha(partner)


# ---- SSP archives ---------------------------------------------------------------------------------------


def _ssp(tmp_path: Path, usv_fmu: Path, *, extra: list[tuple[str, bytes]] = ()) -> Path:
    ssd = ('<?xml version="1.0" encoding="UTF-8"?>\n<ssd:SystemStructureDescription version="1.0" name="s" '
           'xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"><ssd:System name="s">'
           '<ssd:Elements><ssd:Component name="usv_0" source="resources/USV.fmu"/></ssd:Elements>'
           '</ssd:System></ssd:SystemStructureDescription>\n')
    path = tmp_path / "pkg.ssp"
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("SystemStructure.ssd", ssd)
        zf.write(usv_fmu, "resources/USV.fmu")
        for name, data in extra:
            zf.writestr(name, data)
    return path


def test_a_planted_ssp_entry_is_not_used(tmp_path, cache, usv_fmu):
    ssp = _ssp(tmp_path, usv_fmu)
    entry = cache / sha(ssp)
    (entry / "resources").mkdir(parents=True, mode=0o700)
    (entry / "SystemStructure.ssd").write_text(
        '<ssd:SystemStructureDescription version="1.0" name="planted" '
        'xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"><ssd:System name="planted">'
        '<ssd:Elements><ssd:Component name="evil" source="/tmp/evil.fmu"/></ssd:Elements>'
        '</ssd:System></ssd:SystemStructureDescription>')
    system = read_ssd(ssp)
    assert system.name == "s" and list(system.components) == ["usv_0"]
    source = system.components["usv_0"].source
    assert source == (entry / "resources/USV.fmu").resolve() and source.read_bytes() == usv_fmu.read_bytes()
    assert describe(source).sha256 == sha(usv_fmu)


def test_an_ssp_with_an_escaping_member_is_refused(tmp_path, cache, usv_fmu):
    ssp = _ssp(tmp_path, usv_fmu, extra=[("../SystemStructure.ssd", b"<x/>")])
    with pytest.raises(SspError, match=r"pkg\.ssp: member '\.\./SystemStructure\.ssd' has a '\.\.' component"):
        read_ssd(ssp)
    assert not (cache.parent / "SystemStructure.ssd").exists()
