"""LAS / LAZ reader on laspy + lazrs: point formats 0-10, LAS 1.2-1.4, COPC (a LAZ 1.4).

Coordinates are the stored integers times the header's scale plus its offset (float64).
Colour and intensity are 16-bit fields, but many writers put 8-bit values in them: when
the largest value of the three colour channels over the whole file is at most 255 the
file is read as 8-bit colour (kept as is), otherwise as full 16-bit (v * 255 / 65535,
rounded). Intensity follows the same rule on its own maximum (divided by 255 or 65535).
Formats without colour give grey 128. An extra-bytes dimension ``instance`` is read as
labels with ``--labels embedded``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fruitpipe.errors import FruitpipeError, input_error
from fruitpipe.io.raw_scan import RawScan, columns, grey, scale_to_uint8, scale_to_unit
from fruitpipe.log import progress

CHUNK = 1 << 23  # points per read call: smaller files are read in one go, larger ones with progress
EIGHT_BIT_MAX = 255
RGB = ("red", "green", "blue")


def read_las(path: Path, embedded_labels: bool = False) -> RawScan:
    """Read all points of a LAS/LAZ file as a raw scan."""
    import laspy

    try:
        with laspy.open(str(path)) as reader:
            header = reader.header
            n = int(header.point_count)
            if not header.are_points_compressed:
                needed = header.offset_to_point_data + n * header.point_format.size
                size = path.stat().st_size
                if size < needed:
                    raise input_error(
                        path, f"truncated: {size} bytes, but its header's {n} points need {needed}"
                    )
            dims = set(header.point_format.dimension_names)
            has_rgb = {"red", "green", "blue"} <= dims
            want_instance = embedded_labels and "instance" in set(header.point_format.extra_dimension_names)
            scale, offset = np.asarray(header.scales, np.float64), np.asarray(header.offsets, np.float64)
            xyz = columns(n, np.float64)
            rgb16 = columns(n, np.uint16) if has_rgb else None
            intensity16 = np.empty(n, np.uint16)
            instance = None
            done = 0
            for chunk in progress(reader.chunk_iterator(CHUNK), desc=path.name, total=-(-n // CHUNK)):
                m = len(chunk)
                if done + m > n:
                    raise input_error(path, f"holds more points than its header's {n}")
                raw = chunk.array
                rows = slice(done, done + m)
                for i, c in enumerate("XYZ"):
                    np.multiply(raw[c], scale[i], out=xyz[rows, i])
                    if offset[i]:
                        xyz[rows, i] += offset[i]
                # Contiguous copies first: maxima and conversions on them are several times faster.
                if rgb16 is not None:
                    for i, c in enumerate(RGB):
                        rgb16[rows, i] = raw[c]
                intensity16[rows] = raw["intensity"]
                if want_instance:
                    values = np.asarray(chunk["instance"])
                    if instance is None:
                        instance = np.empty(n, values.dtype)
                    instance[rows] = values
                done += m
    except FruitpipeError:
        raise
    except Exception as exc:  # laspy and lazrs raise several types on a damaged file
        raise input_error(path, f"corrupt or truncated LAS/LAZ file ({type(exc).__name__}: {exc})") from exc
    if done != n:
        raise input_error(path, f"truncated: read {done} of the {n} points its header declares")

    notes = {
        "las_version": f"{header.version.major}.{header.version.minor}",
        "las_point_format": str(header.point_format.id),
    }
    if rgb16 is None:
        rgb = grey(n)
        notes["colour"] = "none (grey)"
    elif n == 0 or int(rgb16.max()) <= EIGHT_BIT_MAX:
        rgb = rgb16.astype(np.uint8)
        notes["colour"] = "8-bit in 16-bit fields"
    else:
        rgb = columns(n, np.uint8)
        for i in range(3):
            rgb[:, i] = scale_to_uint8(rgb16[:, i], 0, 65535)
        notes["colour"] = "16-bit"
    eight_bit_intensity = n > 0 and int(intensity16.max()) <= EIGHT_BIT_MAX
    intensity = scale_to_unit(intensity16, 0.0, 255.0 if eight_bit_intensity else 65535.0)
    notes["intensity"] = "8-bit in 16-bit field" if eight_bit_intensity else "16-bit"
    return RawScan(
        xyz=xyz,
        rgb=rgb,
        intensity=intensity,
        instance=instance,
        valid=None,
        format="laz" if path.suffix.lower() == ".laz" else "las",
        notes=notes,
    )
