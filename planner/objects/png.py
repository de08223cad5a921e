"""A PNG's header, read without decoding a pixel: the check every image gets before a decoder
sees it (textures in object specs, observations, result images).

A 31 KB PNG can declare 16000x16000 pixels and cost a decoder gigabytes, so the declared size is
checked first, from the IHDR chunk. The chunk walk also refuses what is not one plain PNG: SVG or
other bytes named .png, data after IEND (HTML appended to an image), animation chunks.
Stdlib only (struct, zlib's CRC).
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass

SIGNATURE = b"\x89PNG\r\n\x1a\n"
#: The largest image anywhere, pixels (width * height).
MAX_PIXELS = 8192 * 8192
#: The largest decoded image, bytes: an 8-bit RGBA image at MAX_PIXELS.
MAX_DECODED_BYTES = MAX_PIXELS * 4
# Allowed bit depths per colour type (PNG spec, table 11.1) and the channels of each type.
_DEPTHS = {0: (1, 2, 4, 8, 16), 2: (8, 16), 3: (1, 2, 4, 8), 4: (8, 16), 6: (8, 16)}
_CHANNELS = {0: 1, 2: 3, 3: 1, 4: 2, 6: 4}
_ANIMATION = (b"acTL", b"fcTL", b"fdAT")


class PngRefused(ValueError):
    """Bytes that are not one plain PNG within the caps; the message says why, briefly."""


@dataclass(frozen=True, slots=True)
class PngHeader:
    width_px: int
    height_px: int
    bit_depth: int
    colour_type: int

    @property
    def decoded_bytes(self) -> int:
        """The raw scanlines a decoder inflates: one filter byte plus the packed row each."""
        row_bits = self.width_px * _CHANNELS[self.colour_type] * self.bit_depth
        return self.height_px * (1 + (row_bits + 7) // 8)


def _ihdr(body: bytes) -> PngHeader:
    if len(body) != 13:
        raise PngRefused(f"IHDR is {len(body)} bytes, not 13")
    width, height, depth, colour, compression, filtering, interlace = struct.unpack(
        ">IIBBBBB", body
    )
    if not (1 <= width < 2**31 and 1 <= height < 2**31):
        raise PngRefused(f"{width}x{height} is not a valid size")
    if depth not in _DEPTHS.get(colour, ()):
        raise PngRefused(f"colour type {colour} with bit depth {depth} is not valid PNG")
    if compression != 0 or filtering != 0 or interlace not in (0, 1):
        raise PngRefused("unknown compression, filter or interlace method")
    return PngHeader(width, height, depth, colour)


def check_header(
    data: bytes, max_pixels: int = MAX_PIXELS, max_decoded_bytes: int = MAX_DECODED_BYTES
) -> PngHeader:
    """The header of a PNG whose structure is sound and whose size is within the caps.

    Walks every chunk (length, type, CRC) without inflating IDAT: IHDR first, at least one IDAT,
    IEND last with nothing after it, no animation. Raises PngRefused otherwise.
    """
    if not data.startswith(SIGNATURE):
        raise PngRefused("missing PNG signature")
    view = memoryview(data)
    pos = len(SIGNATURE)
    header: PngHeader | None = None
    idat = False
    while True:
        if pos + 12 > len(data):
            raise PngRefused("truncated: no IEND chunk")
        length, kind = struct.unpack(">I4s", view[pos : pos + 8])
        end = pos + 12 + length
        if length >= 2**31 or end > len(data):
            raise PngRefused(f"chunk {kind!r} runs past the end of the data")
        body = view[pos + 8 : end - 4]
        (crc,) = struct.unpack(">I", view[end - 4 : end])
        if zlib.crc32(body, zlib.crc32(kind)) != crc:
            raise PngRefused(f"chunk {kind!r} has a bad CRC")
        if header is None:
            if kind != b"IHDR":
                raise PngRefused("the first chunk is not IHDR")
            header = _ihdr(bytes(body))
            if header.width_px * header.height_px > max_pixels:
                raise PngRefused(
                    f"{header.width_px}x{header.height_px} is too large: "
                    f"at most {max_pixels} pixels"
                )
            if header.decoded_bytes > max_decoded_bytes:
                raise PngRefused(
                    f"decodes to {header.decoded_bytes} bytes: at most {max_decoded_bytes}"
                )
        elif kind in _ANIMATION:
            raise PngRefused("an animated PNG")
        idat = idat or kind == b"IDAT"
        pos = end
        if kind == b"IEND":
            break
    assert header is not None  # the loop breaks only after the first chunk (IHDR)
    if not idat:
        raise PngRefused("no IDAT chunk (no pixels)")
    if pos != len(data):
        raise PngRefused(f"{len(data) - pos} bytes after IEND")
    return header
