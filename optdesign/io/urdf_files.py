"""Reading the URDF file a robot file names: plain URDF, or xacro expanded on the way in."""

from __future__ import annotations

import re
from pathlib import Path

from ..errors import RobotFileError
from ..limits import read_text_capped

__all__ = ["read_urdf_text", "is_xacro"]



#: What only a xacro file holds: its elements (``<xacro:macro>``, ``<xacro:include>``, ...) or
#: its substitutions (``${h}``, ``$(find pkg)``), outside comments. The namespace declaration
#: alone is not one: many plain URDFs keep ``xmlns:xacro`` (and commented-out xacro) from the
#: xacro they were expanded from.
_XACRO_MARK = re.compile(r"<\s*xacro:|\$\{|\$\(")
_COMMENT = re.compile(r"<!--.*?-->", re.DOTALL)


def is_xacro(path: Path, text: str | None = None) -> bool:
    """Whether ``path`` is a xacro file: by its suffix, or by xacro elements or substitutions in its text."""
    if path.suffix.lower() == ".xacro" or path.name.lower().endswith(".urdf.xacro"):
        return True
    return text is not None and _XACRO_MARK.search(_COMMENT.sub("", text)) is not None


def _expanded_name(path: Path) -> str:
    """A name for the expanded URDF beside ``path``, never ``path`` itself."""
    stem = path.name.removesuffix(".xacro").removesuffix(".urdf")
    out = f"{stem}.urdf"
    return f"{stem}.expanded.urdf" if out == path.name else out


def _expand_xacro(path: Path, where: str) -> str:
    try:
        import xacro
    except ImportError:
        raise RobotFileError(f"{where}: {path} is a xacro file; expand it first (xacro {path.name} > "
                             f"{_expanded_name(path)}) and name the .urdf, or pip install "
                             "'optdesign-calib[xacro]' to expand it on loading.") from None
    try:
        return str(xacro.process_file(str(path)).toprettyxml(indent="  "))
    except Exception as e:  # xacro raises its own and XML errors; any of them is a bad file here
        msg = " ".join(str(e).split()) or type(e).__name__
        raise RobotFileError(f"{where}: cannot expand xacro file {path}: {msg}.") from None


def read_urdf_text(path: Path, where: str) -> str:
    """The URDF text of ``path`` (a xacro file expanded); one-line RobotFileError when it cannot be read."""
    if is_xacro(path):
        return _expand_xacro(path, where)
    # Capped at optdesign.limits.MAX_ROBOT_FILE_BYTES: ``urdf = "/dev/zero"`` never ends.
    text = read_text_capped(path, "MAX_ROBOT_FILE_BYTES", f"URDF file {path}", where, RobotFileError)
    if is_xacro(path, text):
        return _expand_xacro(path, where)
    return text
