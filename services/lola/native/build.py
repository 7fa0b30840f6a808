"""Compile a generated C unit with the system compiler and load it; cache it privately.

The cache is `$XDG_CACHE_HOME/argus/native` (else `~/.cache/argus/native`), a 0700 folder
owned by this user; a shared object is named by the SHA-256 of its source, the compiler's
identity and the flags, and is loaded only if it is a regular file owned by this user that
nobody else can write (never what another user could have put there). Built with
`-ffp-contract=off` and no fast-math: every floating-point operation stays the IEEE operation
the Python path performs. Beside the shared objects, `spec-KEY.cols` entries (same trust
rules) map a spec text, keyed with the digest of the compiler's own files, to its shared
object and input columns: `recall` finds a compiled replay without compiling the spec.
"""

from __future__ import annotations

import ctypes
import os
import stat
import sys

try:  # CPython's own SHA-256 (the same digests): hashlib loads OpenSSL first, 3-4 ms of a
    from _sha256 import sha256  # 0.1 s cached start
except ImportError:  # another Python: hashlib's
    from hashlib import sha256

# shutil, subprocess and tempfile are imported where a compile needs them: a cached start
# (`recall`) imports neither (they were a third of this module's import time); paths are
# strings (os.path), not pathlib: pathlib imports re, fnmatch and urllib.parse, ~4 ms of a
# cached start where nothing imported it before (a regular, not editable, install)

FLAGS = ("-O2", "-std=gnu11", "-shared", "-fPIC", "-ffp-contract=off", "-fno-fast-math",
         "-fno-strict-aliasing")
_LOADED: dict[str, ctypes.PyDLL] = {}


class BuildError(RuntimeError):
    """No compiler, a private cache that is not private, or a compile that failed."""


def compiler() -> str:
    import shutil

    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if not cc:
        raise BuildError("no C compiler (cc/gcc) on PATH")
    return cc


_IDS: dict[str, str] = {}


def _compiler_id(cc: str) -> str:
    """The first line of `cc --version`, asked once per compiler path in a process (each
    `load` asked again: a process start per replay, most of a cached load's time)."""
    if cc not in _IDS:
        _IDS[cc] = _ask_compiler_id(cc)
    return _IDS[cc]


def _ask_compiler_id(cc: str) -> str:
    import subprocess

    try:
        p = subprocess.run([cc, "--version"], capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.TimeoutExpired) as err:
        raise BuildError(f"{cc} --version: {err}") from None
    return p.stdout.splitlines()[0] if p.stdout else cc


def cache_dir() -> str:
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    d = os.path.join(base, "argus", "native")
    os.makedirs(d, mode=0o700, exist_ok=True)
    st = os.lstat(d)
    if not stat.S_ISDIR(st.st_mode) or st.st_uid != os.getuid() or st.st_mode & 0o077:
        raise BuildError(f"{d}: not a private folder of this user (want mode 0700, owner "
                         f"{os.getuid()}); the native tier will not load from it")
    return d


def _trusted(path: str) -> bool:
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return False
    return (stat.S_ISREG(st.st_mode) and st.st_uid == os.getuid()
            and not st.st_mode & 0o022)


def load(source: str) -> tuple[ctypes.PyDLL, str]:
    """The shared object of `source` and its path, compiled once per (source, compiler,
    flags)."""
    cc = compiler()
    key = sha256("\0".join([source, _compiler_id(cc), *FLAGS,
                                    sys.version]).encode()).hexdigest()[:32]
    d = cache_dir()
    so = os.path.join(d, f"replay-{key}.so")
    if key in _LOADED:
        return _LOADED[key], so
    if not _trusted(so):
        import subprocess
        import tempfile

        if os.path.lexists(so):
            os.unlink(so)
        with tempfile.TemporaryDirectory(dir=d) as tmp:
            c = os.path.join(tmp, "unit.c")
            with open(c, "w", encoding="utf-8") as fh:
                fh.write(source)
            out = os.path.join(tmp, "unit.so")
            try:
                p = subprocess.run([cc, *FLAGS, "-o", out, c, "-lm"],
                                   capture_output=True, text=True, timeout=300)
            except (OSError, subprocess.TimeoutExpired) as err:
                raise BuildError(f"{cc}: {err}") from None
            if p.returncode != 0:
                raise BuildError(f"{cc} failed: {p.stderr[-1500:]}")
            os.chmod(out, 0o700)
            os.replace(out, so)
    lib = _open(so)
    _LOADED[key] = lib
    return lib, so


def _open(so: str) -> ctypes.PyDLL:
    # PyDLL: calls keep the GIL (the unit calls CPython's float formatting)
    lib = ctypes.PyDLL(so)
    lib.argus_replay.restype = ctypes.c_longlong
    lib.argus_replay.argtypes = [ctypes.c_char_p, ctypes.c_char_p,
                                 ctypes.POINTER(ctypes.c_int), ctypes.c_int, ctypes.c_int]
    lib.argus_fail_line.restype = ctypes.c_longlong
    lib.argus_fail_col.restype = ctypes.c_int
    lib.argus_repr.restype = ctypes.c_int
    lib.argus_repr.argtypes = [ctypes.c_double, ctypes.c_char_p, ctypes.c_int]
    lib.argus_fixed.restype = ctypes.c_int
    lib.argus_fixed.argtypes = [ctypes.c_double, ctypes.c_int, ctypes.c_char_p]
    return lib


# ---- the start-up shortcut: spec text -> its compiled replay, without the spec compiler ----
# services/lola: everything that shapes the output
_LOLA = os.path.dirname(os.path.dirname(os.path.realpath(__file__)))
_DIGEST: list[str] = []


def compiler_digest() -> str:
    """SHA-256 of the spec compiler's own files (every .py, .lark and .lola under
    services/lola) as the file system describes them: path, size and modification time in
    ns, what CPython checks its own bytecode caches against. A changed compiler never reuses
    what an older one compiled (an edit, a checkout, an install all write new times);
    hashing the files' 450 kB of text instead was 3-6 ms of every cached start."""
    if not _DIGEST:
        h = sha256()
        for rel, st in sorted(_compiler_files(_LOLA, "")):
            h.update(f"{rel}\0{st.st_size}\0{st.st_mtime_ns}\0".encode())
        _DIGEST.append(h.hexdigest())
    return _DIGEST[0]


def _compiler_files(folder: str, rel: str) -> list[tuple[str, os.stat_result]]:
    found = []
    with os.scandir(folder) as it:
        for e in it:
            if e.is_dir(follow_symlinks=False):
                if e.name != "__pycache__":
                    found += _compiler_files(e.path, f"{rel}{e.name}/")
            elif e.name.endswith((".py", ".lark", ".lola")):
                found.append((rel + e.name, e.stat()))
    return found


def fast_key(spec_source: str) -> str:
    return sha256("\0".join([spec_source, compiler_digest(), *FLAGS,
                                     sys.version]).encode()).hexdigest()[:32]


# a cache entry: this line, the shared object's name, then one input column per line (plain
# text: json's import was ~2 ms of a cached start)
ENTRY_MAGIC = "argus-native-entry 1"


def remember(spec_source: str, so: str, cols: list[str]) -> None:
    """Note that this spec text compiles to `so` reading these columns (best effort: a
    cache that cannot be written only costs the next run its compile)."""
    import tempfile

    try:
        d = cache_dir()
        if any("\n" in c or "\r" in c for c in cols):  # a line per column: not writable
            return
        entry = os.path.join(d, f"spec-{fast_key(spec_source)}.cols")
        fd, tmp = tempfile.mkstemp(dir=d, suffix=".cols")
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as fh:
            fh.write("".join(f"{line}\n" for line in [ENTRY_MAGIC, os.path.basename(so), *cols]))
        os.replace(tmp, entry)
    except (OSError, BuildError):
        return


def recall(spec_source: str) -> tuple[ctypes.PyDLL, list[str]] | None:
    """(loaded replay, input columns) of a spec text compiled before, or None. Both the
    entry and the shared object must be this user's and unwritable by others."""
    d = cache_dir()
    entry = os.path.join(d, f"spec-{fast_key(spec_source)}.cols")
    if not _trusted(entry):
        return None
    try:
        with open(entry, encoding="utf-8") as fh:
            text = fh.read()
    except (OSError, ValueError):
        return None
    magic, _, rest = text.partition("\n")
    if magic != ENTRY_MAGIC or not rest.endswith("\n"):  # another format, or cut short
        return None
    name, *cols = rest[:-1].split("\n")
    if "/" in name or not name.startswith("replay-") or not name.endswith(".so"):
        return None
    so = os.path.join(d, name)
    if not _trusted(so):
        return None
    return _open(so), cols
