"""The staged writing of an export folder: every file is written in a temporary folder and moved
into the output folder only when all are written, so a failed export leaves that folder as it was.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

from qsynth.core.errors import ExportError

__all__ = ["target_directory", "Staging"]


def target_directory(directory) -> Path:
    """The output folder, checked: a folder or nothing yet, in an existing parent folder."""
    d = Path(directory)
    if d.exists() and not d.is_dir():
        raise ExportError(f"output directory {str(d)!r} exists and is not a directory")
    parent = Path(os.path.abspath(d)).parent
    if not d.exists() and not parent.is_dir():
        raise ExportError(f"cannot create the output directory {str(d)!r}: its parent folder {str(parent)!r} does "
                          "not exist")
    return d


class Staging:
    """The export's files, written in a temporary folder and moved into place only at the end.

    The temporary folder lies beside the target (in its parent) when the target does not exist
    yet, and is renamed to it at :meth:`publish`; inside an existing target (so on its file
    system) otherwise, each file then moved over its namesake (an overwritten file is kept
    aside until every move succeeded, and put back if one fails). Leaving the ``with`` block
    removes the temporary folder, so an export that fails at any point, before or during
    :meth:`publish`, leaves the output directory as it was. Other files of an existing
    target are not touched.
    """

    def __init__(self, target: Path):
        self.target = Path(os.path.abspath(target))
        self._tmp = None
        self.dir = None

    def __enter__(self) -> "Staging":
        where = self.target if self.target.is_dir() else self.target.parent
        try:
            self._tmp = Path(tempfile.mkdtemp(prefix=".qsynth-export-", dir=where))
            self.dir = self._tmp / "out"
            self.dir.mkdir()  # default permissions (mkdtemp's folder is private)
        except OSError as exc:
            self.__exit__(None, None, None)
            raise ExportError(f"cannot write in {str(where)!r}: {exc.strerror or exc}") from exc
        return self

    def __exit__(self, *exc) -> bool:
        if self._tmp is not None:
            shutil.rmtree(self._tmp, ignore_errors=True)
        return False

    def publish(self) -> None:
        """Move the staged files into the target (see the class docstring)."""
        names = sorted(p.name for p in self.dir.iterdir())
        if not self.target.exists():
            try:
                os.rename(self.dir, self.target)
                return
            except OSError as exc:
                raise ExportError(f"cannot create the output directory {str(self.target)!r}: "
                                  f"{exc.strerror or exc}") from exc
        for n in names:
            t = self.target / n
            if os.path.lexists(t) and (t.is_dir() or not (t.is_file() or t.is_symlink())):
                raise ExportError(f"cannot write {str(t)!r}: something other than a file has that name")
        aside = self._tmp / "replaced"
        aside.mkdir()
        done = []  # (name, had a namesake)
        try:
            for n in names:
                t = self.target / n
                had = os.path.lexists(t)
                if had:
                    os.replace(t, aside / n)
                done.append((n, had))
                os.replace(self.dir / n, t)
        except BaseException as exc:
            for n, had in reversed(done):
                t = self.target / n
                if not os.path.lexists(self.dir / n) and os.path.lexists(t):
                    os.unlink(t)  # ours: moved in before the failure
                if had:
                    os.replace(aside / n, t)
            if isinstance(exc, OSError):
                raise ExportError(f"cannot move the exported files into {str(self.target)!r}: "
                                  f"{exc.strerror or exc}") from exc
            raise
