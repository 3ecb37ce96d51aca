"""Zip archives read safely (FMUs, SSPs): member names checked, inflated sizes bounded, and
members unpacked only on demand into a private temporary folder (mkdtemp, mode 0700, a new
one every time) that is removed with its owner.

A reference from inside an archive (an SSP's `source`, an FMU's modelIdentifier) is resolved
by `member`: after normalisation it must name a member of the same archive (no `..` out of
it, no absolute path, no scheme).  Limits (README, section Limits): at most MAX_MEMBERS
members, MAX_MEMBER_BYTES inflated per member, MAX_TOTAL_BYTES for all members together,
and a member above RATIO_FROM bytes inflates at most MAX_RATIO times its compressed size;
member names of at most MAX_NAME characters, without control characters.
"""
import os
import posixpath
import shutil
import stat
import tempfile
import weakref
import zipfile
import zlib

from cosim.errors import CosimError

MAX_MEMBERS = 10_000
MAX_MEMBER_BYTES = 512 * 2**20      # 512 MiB inflated, one member
MAX_TOTAL_BYTES = 2**30             # 1 GiB inflated, all members together
MAX_RATIO = 200                     # inflated / compressed size ...
RATIO_FROM = 2**20                  # ... checked for members above 1 MiB
MAX_NAME = 1024                     # characters of a member's name (no control characters)
METHODS = {zipfile.ZIP_STORED: "stored", zipfile.ZIP_DEFLATED: "deflate",
           zipfile.ZIP_BZIP2: "bzip2", zipfile.ZIP_LZMA: "lzma"}
_CHUNK = 2**20


class ArchiveError(CosimError):
    """An archive that is damaged, hostile or beyond the limits (one line naming it)."""


def _mib(n):
    return f"{n / 2**20:.0f} MiB"


class Archive:
    """An open zip archive whose members were checked; `where` names it in messages and
    `error` is the CosimError class raised. Use as a context manager or call close();
    the folder of unpacked members lives until cleanup() (or until the Archive is
    collected)."""

    def __init__(self, path, where, error=ArchiveError):
        self.path, self.where, self.error = os.fspath(path), where, error
        self._folder = None
        self._finalizer = None
        self._unpacked = {}                 # member -> its path in the folder
        try:
            self.zip = zipfile.ZipFile(self.path)
        except (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, EOFError, ValueError) as exc:
            raise error(f"{where}: not a readable zip archive ({exc})") from None
        try:
            self.members = self._check(self.zip.infolist())
        except BaseException:
            self.zip.close()
            raise

    def _fail(self, message):
        raise self.error(f"{self.where}: {message}")

    def _check(self, infos):
        if len(infos) > MAX_MEMBERS:
            self._fail(f"the archive has {len(infos)} members (at most {MAX_MEMBERS} are read)")
        members, total = {}, 0
        for info in infos:
            name = info.filename
            if len(name) > MAX_NAME:
                self._fail(f"member {name[:40]!r}...: a name of {len(name)} characters (at most "
                           f"{MAX_NAME})")
            if any(ord(c) < 32 or ord(c) == 127 for c in name):
                self._fail(f"member {name!r}: a name with a control character: refused")
            if not _safe_name(name):
                self._fail(f"member '{name}' has an unsafe path (absolute, '..', a drive or a "
                           f"backslash): refused")
            if name in members:
                self._fail(f"member '{name}' appears twice")
            if stat.S_ISLNK(info.external_attr >> 16):
                self._fail(f"member '{name}' is a symbolic link: refused")
            if info.flag_bits & 0x1:
                self._fail(f"member '{name}' is encrypted (not supported)")
            if info.compress_type not in METHODS:
                self._fail(f"member '{name}' uses compression method {info.compress_type} "
                           f"(supported: {', '.join(METHODS.values())})")
            if info.file_size > MAX_MEMBER_BYTES:
                self._fail(f"member '{name}' inflates to {_mib(info.file_size)} "
                           f"(at most {_mib(MAX_MEMBER_BYTES)} per member)")
            if info.file_size > RATIO_FROM and info.file_size > MAX_RATIO * max(info.compress_size, 1):
                self._fail(f"member '{name}' inflates {info.file_size // max(info.compress_size, 1)} "
                           f"times its compressed size (a zip bomb? at most {MAX_RATIO} times "
                           f"above {_mib(RATIO_FROM)})")
            total += info.file_size
            if total > MAX_TOTAL_BYTES:
                self._fail(f"the archive inflates to more than {_mib(MAX_TOTAL_BYTES)}")
            members[name] = info
        return members

    # -- members ----------------------------------------------------------------------------
    def has(self, name):
        return name in self.members

    def names(self):
        return list(self.members)

    def member(self, reference, base="", what="reference"):
        """The member named by a relative `reference` from the folder `base` of the archive
        (posix, '' the top); refused, naming it (`what` says where it was found), unless it
        stays inside the archive and exists."""
        text = reference or ""
        if "\\" in text or "\0" in text or text.startswith("/") or ":" in text.split("/")[0]:
            raise self.error(f"{what} '{reference}' is not a relative path inside the archive")
        name = posixpath.normpath(posixpath.join(base, text))
        if name == ".." or name.startswith("../") or name.startswith("/"):
            raise self.error(f"{what} '{reference}' points outside the archive {self.path}")
        if name not in self.members:
            raise self.error(f"{what} '{reference}' names no file in the archive {self.path}")
        return name

    def read(self, name, limit=MAX_MEMBER_BYTES):
        """The inflated bytes of a member, at most `limit` of them (else refused)."""
        info = self.members[name]
        if info.file_size > limit:
            self._fail(f"'{name}' is {_mib(info.file_size)} (at most {_mib(limit)} are read)")
        with self._open(name) as fh:
            data = self._guarded(fh.read, name, limit + 1)
        if len(data) > limit:
            self._fail(f"'{name}' is larger than {_mib(limit)}")
        return data

    def extract(self, name):
        """Unpack one member into the private folder (once); returns its path there."""
        if name in self._unpacked:
            return self._unpacked[name]
        target = os.path.join(self.folder, *name.split("/"))
        try:
            if name.endswith("/"):
                os.makedirs(target, exist_ok=True)
            else:
                self._copy_out(name, target)
        except OSError as exc:
            self._fail(f"cannot unpack '{name}' ({exc.strerror or exc})")
        self._unpacked[name] = target
        return target

    def _copy_out(self, name, target):
        os.makedirs(os.path.dirname(target), exist_ok=True)
        left = self.members[name].file_size
        with self._open(name) as src, open(target, "xb") as dst:
            while True:
                chunk = self._guarded(src.read, name, _CHUNK)
                if not chunk:
                    break
                left -= len(chunk)
                if left < 0:
                    self._fail(f"'{name}' inflates beyond its declared size")
                dst.write(chunk)

    def extract_under(self, prefix):
        """Unpack every member whose name starts with `prefix` (a folder such as 'resources/')."""
        for name in self.members:
            if name.startswith(prefix):
                self.extract(name)

    def _open(self, name):
        try:
            return self.zip.open(name)
        except (zipfile.BadZipFile, NotImplementedError, RuntimeError, OSError, EOFError,
                ValueError) as exc:
            self._fail(f"member '{name}' cannot be read ({exc})")

    def _guarded(self, read, name, size):
        try:
            return read(size)
        except zipfile.BadZipFile as exc:
            self._fail(f"member '{name}' is corrupted ({exc})")
        except (zlib.error, EOFError, OSError, NotImplementedError, RuntimeError, ValueError) as exc:
            self._fail(f"member '{name}' is corrupted ({type(exc).__name__}: {exc})")

    # -- the private folder -----------------------------------------------------------------
    @property
    def folder(self):
        """The private folder of the unpacked members (created on first use, mode 0700)."""
        if self._folder is None:
            self._folder = tempfile.mkdtemp(prefix="cosim_unpacked_")
            self._finalizer = weakref.finalize(self, shutil.rmtree, self._folder, ignore_errors=True)
        return self._folder

    def close(self):
        """Close the zip file (the unpacked folder stays until cleanup())."""
        self.zip.close()

    def cleanup(self):
        """Close and remove the unpacked folder."""
        self.close()
        if self._finalizer is not None:
            self._finalizer()
        self._folder = None
        self._unpacked = {}

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


def _safe_name(name):
    if not name or "\\" in name or "\0" in name or name.startswith("/") or ":" in name:
        return False
    return all(part not in ("..",) for part in name.split("/"))
