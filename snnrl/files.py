"""Every file snnrl writes goes through `write_atomic`, every .npz it reads back through
`read_npz`: one writer, one reader for the whole package.

- A write goes to a temporary file beside its target, then is renamed over it, so a
  crash or a full disk never leaves a half-written file, and a failed write leaves the
  previous file as it was and no temporary file behind.
- A read turns whatever makes a file unusable (missing, empty, truncated, not an .npz,
  an array of Python objects, no header, a header of another kind, a missing array)
  into one error, `UnreadableFile`, that names the path and what is wrong with it.

An snnrl .npz holds named float/int/bool arrays and one "header": a JSON string whose
"format" names its kind ("snnrl.training", "snnrl.records").
"""

import io
import json
import os
import zipfile

import numpy as np

ZIP_MAGIC = b"PK\x03\x04"   # how every .npz (a zip archive) starts


class UnreadableFile(ValueError):
    """A file that cannot be read back: `path` and `reason` say which and why."""

    def __init__(self, path, reason):
        self.path, self.reason = os.fspath(path), reason
        super().__init__(f"{self.path}: {reason}")


def write_atomic(path, data):
    """Write `data` (str or bytes) to `path`: a temporary file beside it, flushed to disk,
    then renamed over it. On failure the temporary file goes and OSError names the path."""
    path = os.fspath(path)
    folder, name = os.path.split(path)
    tmp = os.path.join(folder, f".{name}.{os.getpid()}.tmp")
    mode = "w" if isinstance(data, str) else "wb"
    try:
        with open(tmp, mode) as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException as err:
        if os.path.exists(tmp):
            os.remove(tmp)
        if isinstance(err, OSError):
            raise OSError(err.errno, f"could not write {path}: {err.strerror or err}") from err
        raise


def save_npz(path, arrays, header):
    """np.savez of `arrays` and the JSON `header` (a dict with "format"), atomically."""
    buffer = io.BytesIO()
    np.savez(buffer, header=np.array(json.dumps(header)), **arrays)
    write_atomic(path, buffer.getvalue())


def read_npz(path, format, require=()):
    """(header, {name: array}) of an .npz that `save_npz` wrote with header["format"] ==
    `format` and arrays named in `require`; UnreadableFile otherwise."""
    path = os.fspath(path)
    try:
        with open(path, "rb") as f:
            start = f.read(len(ZIP_MAGIC))
    except OSError as err:
        raise UnreadableFile(path, err.strerror or str(err)) from None
    if not start:
        raise UnreadableFile(path, "empty (0 bytes)")
    if start != ZIP_MAGIC:
        raise UnreadableFile(path, f"not an .npz file (it starts with {start!r})")
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}   # reads (and CRC-checks) every array
    except zipfile.BadZipFile:
        raise UnreadableFile(path, "truncated or damaged (not a complete zip archive)") from None
    except ValueError as err:
        if "pickle" in str(err):
            raise UnreadableFile(path, "holds an array of Python objects, which snnrl never "
                                 "writes (refused unread)") from None
        raise UnreadableFile(path, f"damaged array data ({err})") from None
    except (EOFError, OSError, KeyError, zipfile.LargeZipFile) as err:
        raise UnreadableFile(path, f"damaged array data ({type(err).__name__}: {err})") from None
    if "header" not in arrays:
        raise UnreadableFile(path, "not an snnrl file (no header)")
    try:
        header = json.loads(str(arrays.pop("header")))
    except ValueError:
        raise UnreadableFile(path, "its header is not JSON") from None
    found = header.get("format") if isinstance(header, dict) else None
    if found != format:
        raise UnreadableFile(path, f"its header is not an {format} header (format {found!r})")
    missing = [k for k in require if k not in arrays]
    if missing:
        raise UnreadableFile(path, f"missing arrays {missing}")
    return header, arrays


def remove_stale_temporaries(folder):
    """Delete the temporary files that writers killed mid-write left under folder (their
    pid, in the name, is dead): the files they were writing were never replaced."""
    for root, _, names in os.walk(folder):
        for name in names:
            parts = name.rsplit(".", 2)
            if name.startswith(".") and len(parts) == 3 and parts[2] == "tmp" and parts[1].isdigit() \
                    and not _alive(int(parts[1])):
                os.remove(os.path.join(root, name))


class FolderLocked(RuntimeError):
    """Another live process holds the folder's lock."""


def _alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True        # it exists, under another user
    return True


class FolderLock:
    """One run per output folder: `folder/.lock` holds the owner's pid. A lock whose pid is
    dead (a run killed with -9) is taken over; a live one raises FolderLocked."""

    def __init__(self, folder):
        self.path = os.path.join(os.fspath(folder), ".lock")

    def __enter__(self):
        for _ in range(3):
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
            except FileExistsError:
                try:
                    with open(self.path) as f:
                        owner = int(f.read().strip() or 0)
                except (OSError, ValueError):
                    owner = 0
                if owner and owner != os.getpid() and _alive(owner):
                    raise FolderLocked(f"another run (pid {owner}) is writing to "
                                       f"{os.path.dirname(self.path) or '.'}; wait for it to end or "
                                       "choose another --out") from None
                os.remove(self.path)    # stale: its run is gone
                continue
            with os.fdopen(fd, "w") as f:
                f.write(f"{os.getpid()}\n")
            return self
        raise FolderLocked(f"could not take the lock {self.path}")

    def __exit__(self, *exc):
        try:
            with open(self.path) as f:
                mine = f.read().strip() == str(os.getpid())
            if mine:
                os.remove(self.path)
        except OSError:
            pass
