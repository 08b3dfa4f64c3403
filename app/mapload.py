"""A map uploaded in the browser, read into an occupancy grid with :mod:`fds_core.maps`' own readers.

What the *Load scenario or map* button takes besides a scenario JSON:

* a ROS ``map.yaml`` and its image, as a ``.zip`` holding both (the image where the YAML names it, relative
  to the YAML's folder in the archive), or the YAML first and then its image (the YAML waits for it);
* a MovingAI ``.map``;
* a bare PGM or PNG image, at the resolution the Map folder gives (origin (0, 0)).

Every problem is a :class:`~fds_core.maps.MapError` with one line naming the file and the field, the readers'
own (a truncated ``.map``, a YAML without ``resolution``, a file that is not an image, a map over
2048 × 2048); nothing here parses a map format.  A grid read here is held by the session's
:class:`~fds_core.mapscene.MapHolder`, never by the process-wide cache, so two people's uploads never evict
each other's.
"""

from __future__ import annotations

import io
import posixpath
import zipfile
from dataclasses import dataclass
from pathlib import PurePosixPath

from fds_core.maps import MapError, OccupancyGrid, parse_movingai, parse_ros_yaml
from fds_core.maps._files import MAX_IMAGE_BYTES, MAX_MOVINGAI_BYTES, MAX_YAML_BYTES
from fds_core.maps.images import DEFAULT_THRESHOLDS, grid_from_image
from fds_core.maps.readers import RosMapMeta
from fds_core.scenario import MAX_FILE_BYTES

#: The endings the upload button reads as maps (a scenario is ``.json``; anything else is refused).
YAML_SUFFIXES = (".yaml", ".yml")
IMAGE_SUFFIXES = (".pgm", ".png")
MAP_UPLOAD_SUFFIXES = (*YAML_SUFFIXES, ".map", *IMAGE_SUFFIXES, ".zip")
#: Entries of a ``.zip`` looked at, at most (a map is two files; this is generous).
MAX_ZIP_ENTRIES = 64


def is_map_upload(name: str) -> bool:
    return PurePosixPath(name.lower()).suffix in MAP_UPLOAD_SUFFIXES


@dataclass(frozen=True)
class Waiting:
    """A ``map.yaml`` read, waiting for the image it names."""

    yaml: str  # the YAML's file name
    meta: RosMapMeta

    @property
    def image(self) -> str:
        return PurePosixPath(self.meta.image.replace("\\", "/")).name

    def message(self) -> str:
        return f"{self.yaml} read: now load its image {self.image} (or a .zip holding both)"


class MapUploads:
    """One session's map uploads: the YAML waiting for its image, and reading each file into a grid."""

    def __init__(self) -> None:
        self.waiting: Waiting | None = None

    def read(self, name: str, content: bytes, resolution: float = 1.0) -> OccupancyGrid | Waiting:
        """The grid of an uploaded file ``name``, or :class:`Waiting` for a YAML that needs its image.

        ``resolution``: a bare image's, in map units per cell.  Unknown cells are read as blocked (the map's
        ``unknown`` setting frees them).  A :class:`MapError` names what is wrong."""
        if len(content) > MAX_FILE_BYTES:
            raise MapError(f"{name}: file is larger than {MAX_FILE_BYTES // 1000} kB")
        if not content:
            raise MapError(f"{name}: empty file")
        suffix = PurePosixPath(name.lower()).suffix
        waiting, self.waiting = self.waiting, None  # any upload ends the wait, one way or another
        if suffix in YAML_SUFFIXES:
            self.waiting = Waiting(name, parse_ros_yaml(content, name))
            return self.waiting
        if suffix == ".map":
            return parse_movingai(content, name)
        if suffix in IMAGE_SUFFIXES:
            if waiting is None:
                return _bare_image(content, name, resolution)
            if name != waiting.image:
                raise MapError(
                    f"{waiting.yaml}: image: it names {waiting.image!r}, not {name!r}; load {waiting.image},"
                    f" or load {name} again to read it as a bare image"
                )
            return _ros_image(waiting.meta, content, name)
        if suffix == ".zip":
            return read_zip(name, content, resolution)
        raise MapError(f"{name}: not a map file (.yaml with its image, .zip, .map, .pgm or .png)")


def _bare_image(content: bytes, name: str, resolution: float) -> OccupancyGrid:
    return grid_from_image(content, name, resolution, (0.0, 0.0), DEFAULT_THRESHOLDS, "blocked")


def _ros_image(meta: RosMapMeta, content: bytes, name: str) -> OccupancyGrid:
    return grid_from_image(content, name, meta.resolution, meta.origin, meta.thresholds, "blocked")


def read_zip(name: str, content: bytes, resolution: float = 1.0) -> OccupancyGrid:
    """A ``.zip`` holding a map: one ``map.yaml`` and the image it names, or one ``.map``, or one image."""
    try:
        archive = zipfile.ZipFile(io.BytesIO(content))
        entries = [i for i in archive.infolist() if not i.is_dir()][: MAX_ZIP_ENTRIES + 1]
    except (zipfile.BadZipFile, ValueError, OSError):
        raise MapError(f"{name}: not a zip archive (or a damaged one)") from None
    if len(entries) > MAX_ZIP_ENTRIES:
        raise MapError(f"{name}: holds more than {MAX_ZIP_ENTRIES} files; a map is its YAML and its image")
    by_kind: dict[str, list[zipfile.ZipInfo]] = {"yaml": [], "map": [], "image": []}
    for info in entries:
        suffix = PurePosixPath(info.filename.lower()).suffix
        kind = "yaml" if suffix in YAML_SUFFIXES else "map" if suffix == ".map" else "image"
        if kind != "image" or suffix in IMAGE_SUFFIXES:
            by_kind[kind].append(info)
    for kind, what in (("yaml", "map.yaml"), ("map", ".map file"), ("image", "image")):
        found = by_kind[kind]
        if len(found) > 1:
            names = ", ".join(PurePosixPath(i.filename).name for i in found[:4])
            raise MapError(f"{name}: holds {len(found)} {what}s ({names}); one map per archive")
        if found:
            return _from_zip(archive, name, kind, found[0], resolution)
    raise MapError(f"{name}: holds no map (a map.yaml with its image, a .map, or a PGM/PNG image)")


def _from_zip(
    archive: zipfile.ZipFile, name: str, kind: str, info: zipfile.ZipInfo, resolution: float
) -> OccupancyGrid:
    member = PurePosixPath(info.filename).name
    if kind == "map":
        return parse_movingai(_member(archive, name, info, MAX_MOVINGAI_BYTES), member)
    if kind == "image":
        return _bare_image(_member(archive, name, info, MAX_IMAGE_BYTES), member, resolution)
    meta = parse_ros_yaml(_member(archive, name, info, MAX_YAML_BYTES), member)
    wanted = posixpath.normpath(posixpath.join(posixpath.dirname(info.filename), meta.image.replace("\\", "/")))
    image = next((i for i in archive.infolist() if posixpath.normpath(i.filename) == wanted), None)
    if image is None:
        raise MapError(f"{member}: image: no file {meta.image!r} beside the YAML in {name}")
    return _ros_image(meta, _member(archive, name, image, MAX_IMAGE_BYTES), PurePosixPath(image.filename).name)


def _member(archive: zipfile.ZipFile, name: str, info: zipfile.ZipInfo, cap: int) -> bytes:
    """A file of the archive, never more than ``cap`` + 1 bytes of it decompressed."""
    member = PurePosixPath(info.filename).name
    if info.file_size > cap:
        raise MapError(f"{member}: {info.file_size // 1000} kB in {name}, more than a map's {cap // 1000} kB")
    try:
        with archive.open(info) as f:
            data = f.read(cap + 1)
    except (zipfile.BadZipFile, RuntimeError, NotImplementedError, OSError, EOFError) as e:
        why = "encrypted" if "encrypted" in str(e) or "password" in str(e) else "damaged or in a method not read"
        raise MapError(f"{member}: cannot be read from {name} ({why})") from None
    if len(data) > cap:
        raise MapError(f"{member}: more than a map's {cap // 1000} kB in {name}")
    if not data:
        raise MapError(f"{member}: empty file in {name}")
    return data
