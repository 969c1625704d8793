"""What the plot tests ask of a written figure: a PNG file (its eight-byte signature) of
at least ``min_bytes``, so an empty or truncated figure fails."""

from pathlib import Path

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def is_png(path: Path, min_bytes: int = 1000) -> bool:
    return path.read_bytes()[:8] == PNG_SIGNATURE and path.stat().st_size >= min_bytes
