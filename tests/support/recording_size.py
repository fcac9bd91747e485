"""What a cartlab recording's bytes are spent on, per topic and per part of the file.

Usage: recording_size.py REC.mcap TICKS
Prints, per tick of the session (TICKS of them): the file; its chunks (compressed, as written)
and its message indexes; and per topic the JSON or protobuf payload, that payload alone in
zstd (level 3, in pieces of the chunks' size) and its message index entries (16 B a message).
Then the chunks recompressed at other zstd levels, with the time it took. Reproduces the
figures of README.md, "What a recording costs".
"""

import collections
import os
import sys
import time

import zstandard
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader

PIECE = 900_000


def zstd_size(blobs, level):
    total, buf = 0, bytearray()
    for b in blobs:
        buf += b
        if len(buf) >= PIECE:
            total += len(zstandard.ZstdCompressor(level=level).compress(bytes(buf)))
            buf.clear()
    if buf:
        total += len(zstandard.ZstdCompressor(level=level).compress(bytes(buf)))
    return total


def main(path, ticks):
    size = os.path.getsize(path)
    chunks, chunk_bytes, index_bytes = [], 0, 0
    with open(path, "rb") as f:
        for rec in StreamReader(f, skip_magic=False, emit_chunks=True).records:
            kind = type(rec).__name__
            if kind == "Chunk":
                chunk_bytes += len(rec.data)
                chunks.append(zstandard.ZstdDecompressor().decompress(rec.data, max_output_size=rec.uncompressed_size))
            elif kind == "MessageIndex":
                # opcode, length, channel id, array length, 16 B an entry
                index_bytes += 1 + 8 + 2 + 4 + 16 * len(rec.records)
    per_topic = collections.defaultdict(list)
    with open(path, "rb") as f:
        for _s, ch, m in make_reader(f).iter_messages():
            per_topic[ch.topic].append(m.data)
    print(f"{path}: {size} bytes, {size / ticks:.1f} B/tick, {size / ticks * 3.6e6 / 1e6:.0f} MB an hour at 1 kHz")
    print(f"  chunks {chunk_bytes / ticks:.1f} B/tick, message indexes {index_bytes / ticks:.1f} B/tick, "
          f"the rest {(size - chunk_bytes - index_bytes) / ticks:.1f} B/tick")
    print(f"  {'topic':16s} {'msgs':>7s} {'payload':>9s} {'zstd':>7s} {'index':>7s}   (B/tick)")
    for topic, msgs in sorted(per_topic.items(), key=lambda kv: -sum(map(len, kv[1]))):
        raw = sum(map(len, msgs))
        print(f"  {topic:16s} {len(msgs):7d} {raw / ticks:9.1f} {zstd_size(msgs, 3) / ticks:7.1f} {16 * len(msgs) / ticks:7.1f}")
    for level in (3, 9, 15, 19):
        t = time.perf_counter()
        z = sum(len(zstandard.ZstdCompressor(level=level).compress(c)) for c in chunks)
        dt = time.perf_counter() - t
        raw = sum(map(len, chunks))
        print(f"  chunks at zstd {level:2d}: {z / ticks:6.1f} B/tick, {raw / dt / 1e6:6.0f} MB/s of JSON on one core")


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]))
